"""segmenters: binary masks of the object of interest, by swappable backends.

    from segmenters import Query, get_segmenter
    seg = get_segmenter("hsv")
    mask = seg.segment(obs["rgb_static"], "static", Query.for_task("open_drawer", "pull the handle"))

Backends by name (``list_segmenters()``): ``hsv`` (the paper's colour ranges and positional
filters), ``fastsam`` (ultralytics' FastSAM with sim-trained weights and a language prompt
scorer), ``grounded`` (GLIP-style phrase grounding: phrase -> boxes -> mask) and ``oracle``
(ground truth, privileged). The library reads the shared vocabulary from ``sim.tasks`` and
``sim.parts`` and the cache folder, digests and atomic writes from ``sim.cache`` (all three
standard library only), and nothing else of sim. The tools (``segmenters.tools``: renders, bench,
hsv_fit, the trainers and the grounded probes) may use the simulator.
See segmenters/README.md.
"""

from segmenters.base import NATIVE_SIZE, VIEWS, Option, Query, Requirements, Segmenter, check_image
from sim.tasks import BLOCK_FREE_TASKS, BLOCKS, OBJECTS, TASK_OBJECTS, primary_object, task_objects
from segmenters.registry import describe, from_spec, get_segmenter, list_segmenters, register

__all__ = [
    "BLOCKS", "BLOCK_FREE_TASKS", "NATIVE_SIZE", "OBJECTS", "Option", "Query", "Requirements", "Segmenter",
    "TASK_OBJECTS", "VIEWS", "check_image", "describe", "from_spec", "get_segmenter", "list_segmenters",
    "primary_object", "register", "task_objects",
]
