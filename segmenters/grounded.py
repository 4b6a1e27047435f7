"""``grounded``: phrase grounding (GLIP / Grounding DINO style): a phrase -> boxes -> the best box -> a mask.

A grounding backend takes the image and a text prompt and returns boxes scored for the phrase;
the best box becomes a mask by one of the box-to-mask ways of ``segmenters.box_mask``
(GrabCut in the box, colour clustering in the box, FastSAM's box prompt, or the filled box).
No box above the thresholds (the object is not in view, or the phrase does not ground) gives an
all-False mask.

Backends (the ``backend`` option):

- ``gdino``: transformers' ``GroundingDinoForObjectDetection`` and ``GroundingDinoProcessor``
  from a local checkpoint folder (``model=PATH``; e.g. IDEA-Research/grounding-dino-tiny saved with
  ``save_pretrained``). Nothing is downloaded: loading is ``local_files_only`` with
  HF_HUB_OFFLINE=1. Post-processing is the processor's
  ``post_process_grounded_object_detection`` with ``box_threshold`` / ``text_threshold``.
- ``sim`` (the default): the GLIP-style grounded model of ``segmenters.grounded_sim``, trained
  on renders of scenes A-C by ``python -m segmenters.tools.grounded_train``: the phrase, embedded by
  lang's sentence encoder, is aligned with the region features of a small net; blobs of aligned
  regions are the boxes. Weights ship as ``segmenters/weights/grounded_sim.pt`` (``weights=PATH``
  for another). Its box-to-mask way ``heat`` keeps the aligned pixels in the box.

A backend is an object with ``detect(image, text, view) -> (boxes (K, 4) xyxy pixels, scores (K,),
labels [str])`` and ``identity() -> dict`` (and ``mask_in_box`` when it has a ``heat`` mask);
``_BACKENDS`` maps the option's value to its loader. ``box_mask=auto`` is, per view, the way
measured best on A-C for the backend: for sim the aligned pixels (``heat``) in the static view and
GrabCut in the gripper view (results/segmentation.md), for gdino GrabCut (on ground-truth boxes).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from segmenters.base import VIEWS, Option, Query, Requirements, Segmenter, check_image
from segmenters.box_mask import BOX_MASKS, BoxToMask
from segmenters.grounded_sim import UNSEEN
from segmenters.runtimes import runtime_options

DEFAULT_BACKEND = "sim"
DEFAULT_BOX_MASK = "auto"
GDINO_BOX_MASK = "grabcut"  # measured on ground-truth boxes with python -m segmenters.tools.grounded_boxmask
# per view, by the A-C columns of python -m segmenters.tools.bench (results/segmentation.md): heat 0.908 / 0.826,
# grabcut 0.869 / 0.882 (static / gripper IoU); scene D was not looked at for the choice
SIM_BOX_MASK = {"static": "heat", "gripper": "grabcut"}
GDINO_BOX_THRESHOLD = 0.35
# measured side by side on one thread (python -m segmenters.tools.bench_runtime, results/performance.md)
DEFAULT_RUNTIME = "openvino"  # f32: 1.32x torch, masks equal to torch on all 240 x 9 x 2 queries
BOX_MASK_CHOICES = ("auto", "heat", *BOX_MASKS)
GDINO_EXPECTED = ("a Grounding DINO checkpoint folder (config.json with model_type 'grounding-dino', the model "
                  "weights, and the processor's files: preprocessor / processor config and tokenizer), e.g. "
                  "IDEA-Research/grounding-dino-tiny written by save_pretrained")


# ------------------------------------------------------------------------------ helpers
def folder_digest(path: str | Path) -> str:
    """The short (12 hex) digest of a checkpoint folder grounded's identity carries (``sim.cache.folder_digest``)."""
    from sim.cache import folder_digest as sha1

    return sha1(path)[:12]


def prompt_text(phrase: str) -> str:
    """Grounding DINO's text format: lower case, ending with a full stop ("the red block.")."""
    text = " ".join(phrase.strip().lower().split())
    return text if text.endswith(".") else text + "."


def check_gdino_folder(path: str | Path) -> Path:
    """The folder, if it looks like a Grounding DINO checkpoint; else a ValueError naming the path and
    what was expected."""
    import json

    p = Path(path).expanduser()
    if not p.exists():
        raise ValueError(f"grounded: model folder {str(p)!r} does not exist; expected {GDINO_EXPECTED}")
    if not p.is_dir():
        raise ValueError(f"grounded: model {str(p)!r} is not a folder; expected {GDINO_EXPECTED}")
    cfg = p / "config.json"
    if not cfg.is_file():
        raise ValueError(f"grounded: model folder {str(p)!r} has no config.json; expected {GDINO_EXPECTED}")
    try:
        model_type = json.loads(cfg.read_text()).get("model_type")
    except (ValueError, AttributeError) as e:
        raise ValueError(f"grounded: {str(cfg)!r} is not a readable model config ({e}); expected {GDINO_EXPECTED}") \
            from None
    if str(model_type).replace("-", "_") != "grounding_dino":  # transformers writes 'grounding-dino'
        raise ValueError(f"grounded: model folder {str(p)!r} holds a {model_type!r} model, not 'grounding-dino'; "
                         f"expected {GDINO_EXPECTED}")
    return p


class GroundingDinoBackend:
    """transformers' Grounding DINO from a local folder: ``detect(image, text)`` -> boxes, scores, labels."""

    name = "gdino"

    def __init__(self, folder: str | Path, *, box_threshold: float, text_threshold: float, imgsz: int = 0,
                 device: str = "cpu") -> None:
        self.folder = check_gdino_folder(folder)
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
        import torch
        from transformers import GroundingDinoForObjectDetection, GroundingDinoProcessor

        torch.set_num_threads(1)
        try:
            self.processor = GroundingDinoProcessor.from_pretrained(str(self.folder), local_files_only=True)
            self.model = GroundingDinoForObjectDetection.from_pretrained(str(self.folder), local_files_only=True)
        except Exception as e:  # noqa: BLE001 - re-raised with the path and what was expected
            why = str(e).strip().splitlines()[0] if str(e).strip() else ""
            raise ValueError(f"grounded: model folder {str(self.folder)!r} could not be loaded "
                             f"({type(e).__name__}: {why}); expected {GDINO_EXPECTED}") from e
        tok = getattr(self.processor, "tokenizer", None)
        if tok is None or len(tok) < 2:  # offline, some tokenizer classes come back degenerate instead of raising
            raise ValueError(f"grounded: the tokenizer in {str(self.folder)!r} did not load (got {tok!r}); "
                             f"expected {GDINO_EXPECTED}")
        self.model.to(device).eval()
        self.device = device
        self.box_threshold, self.text_threshold, self.imgsz = box_threshold, text_threshold, imgsz
        self.digest = folder_digest(self.folder)

    def identity(self) -> dict[str, Any]:
        return {"model_sha1": self.digest}

    def detect(self, image: np.ndarray, text: str, view: str = "static") -> tuple[np.ndarray, np.ndarray, list[str]]:
        """Boxes (K, 4) [x1, y1, x2, y2] in the image's pixels, their scores (K,) and the matched text,
        best first, for the boxes above the thresholds (the view does not matter here)."""
        import torch

        kwargs: dict[str, Any] = {}
        if self.imgsz:
            kwargs["size"] = {"shortest_edge": self.imgsz, "longest_edge": self.imgsz}
        inputs = self.processor(images=image, text=prompt_text(text), return_tensors="pt", **kwargs).to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        result = self.processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], threshold=self.box_threshold, text_threshold=self.text_threshold,
            target_sizes=[image.shape[:2]])[0]
        scores = result["scores"].detach().cpu().numpy().astype(np.float32)
        boxes = result["boxes"].detach().cpu().numpy().astype(np.float32).reshape(-1, 4)
        labels = list(result.get("text_labels") or [])
        order = np.argsort(-scores, kind="stable")
        return boxes[order], scores[order], [labels[i] for i in order] if labels else [""] * len(order)


def _load_gdino(settings: Mapping[str, Any]) -> GroundingDinoBackend:
    if not settings["model"]:
        raise ValueError(f"grounded: backend 'gdino' needs a local Grounding DINO checkpoint folder: pass "
                         f"model=/path/to/folder ({GDINO_EXPECTED}); nothing is downloaded (the default backend "
                         f"'sim' needs no folder)")
    t = settings["box_threshold"]
    return GroundingDinoBackend(settings["model"], box_threshold=GDINO_BOX_THRESHOLD if t < 0 else t,
                                text_threshold=settings["text_threshold"], imgsz=settings["imgsz"],
                                device=settings["device"])


def _load_sim(settings: Mapping[str, Any]):
    from segmenters.grounded_sim import SimGroundingBackend

    if settings["model"]:
        raise ValueError(f"grounded: model={settings['model']!r} is a Grounding DINO folder, which backend 'sim' "
                         f"does not read; pass backend=gdino with it, or weights=PATH for a sim checkpoint")
    return SimGroundingBackend(settings["weights"], box_threshold=settings["box_threshold"],
                               device=settings["device"], unseen=settings["unseen"], runtime=settings["runtime"],
                               precision=settings["precision"])


# the backend option's values -> loaders
_BACKENDS: dict[str, Callable[[Mapping[str, Any]], Any]] = {"sim": _load_sim, "gdino": _load_gdino}


class GroundedSegmenter(Segmenter):
    name = "grounded"
    summary = ("phrase grounding (GLIP / Grounding DINO): the phrase's best box -> a mask (default: a GLIP-style "
               "model trained on A-C renders; backend gdino: a local Grounding DINO folder)")
    options = (
        Option("backend", str, DEFAULT_BACKEND, "grounding model: 'sim' (GLIP-style, trained on A-C renders, shipped) "
                                                "or 'gdino' (transformers Grounding DINO from the model folder)",
               choices=tuple(_BACKENDS)),
        Option("weights", str, "sim", "backend sim: a shipped name, 'sim' (segmenters/weights/grounded_sim.pt) or "
                                      "'sim_rand' (trained with domain randomisation), or a "
                                      "checkpoint path written by python -m segmenters.tools.grounded_train"),
        Option("model", str, "", "backend gdino: path to a local Grounding DINO checkpoint folder (save_pretrained "
                                 "of model and processor); required there"),
        Option("prompt", str, "object", "text to ground: the query object's phrase ('the red block.'), the "
                                        "query's instruction phrase, or (backend sim, for measuring) one of the "
                                        "object's phrasings never used in training",
               choices=("object", "phrase", "probe")),
        Option("unseen", str, "nearest", "backend sim: a phrase not trained on is grounded as the trained phrase "
                                         "nearest to it by the encoder's cosine similarity (nearest), or by the "
                                         "learned projection of its own embedding (raw)",
               choices=UNSEEN),
        Option("box_threshold", float, -1.0, "least box score kept (-1: the backend's own: 0.35 for gdino, the "
                                             "calibrated one per view for sim)"),
        Option("text_threshold", float, 0.25, "least token score for a box's matched text"),
        Option("box_mask", str, DEFAULT_BOX_MASK, "box -> mask: auto (sim: heat in the static view, grabcut in the "
                                                  "gripper view; gdino: grabcut), the aligned pixels "
                                                  "in the box (heat, backend sim), GrabCut in the box, k-means colour "
                                                  "clusters in the box, FastSAM's box prompt, or the filled box",
               choices=BOX_MASK_CHOICES),
        Option("fastsam_weights", str, "sim", "box_mask=fastsam: FastSAM checkpoint ('sim': the shipped one)"),
        Option("imgsz", int, 0, "backend gdino: resize images to this many pixels a side (0: the processor's own)"),
        Option("device", str, "cpu", "torch device: cpu, cuda, cuda:0, ..."),
        *runtime_options(DEFAULT_RUNTIME, "backend sim: "),
    )
    requirements = Requirements(weights=("backend sim: segmenters/weights/grounded_sim.pt (shipped)",
                                         "backend gdino: a local Grounding DINO checkpoint folder (option model)",
                                         "box_mask=fastsam: segmenters/weights/fastsam_sim.pt"),
                                device="cpu or cuda", packages=("transformers", "opencv-python"))

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        s = self.settings
        if s["box_threshold"] != -1.0 and not 0.0 <= s["box_threshold"] <= 1.0:
            raise ValueError(f"grounded: box_threshold={s['box_threshold']} must be -1 (the backend's own) or lie "
                             f"in [0, 1]")
        if not 0.0 <= s["text_threshold"] <= 1.0:
            raise ValueError(f"grounded: text_threshold={s['text_threshold']} must lie in [0, 1]")
        if s["backend"] != "sim" and s["box_mask"] == "heat":
            raise ValueError(f"grounded: box_mask='heat' needs backend 'sim' (backend {s['backend']!r} has no "
                             f"alignment map); choose one of: auto, {', '.join(BOX_MASKS)}")
        if s["backend"] != "sim" and s["prompt"] == "probe":
            raise ValueError("grounded: prompt='probe' (phrasings never used in training) is for backend 'sim'")
        if s["backend"] != "sim" and s["unseen"] != "nearest":
            raise ValueError(f"grounded: unseen={s['unseen']!r} is for backend 'sim' (gdino reads the phrase itself)")
        if s["backend"] != "sim" and (s["runtime"] not in (DEFAULT_RUNTIME, "torch") or s["precision"] != "f32"):
            raise ValueError("grounded: runtime / precision are for backend 'sim' (gdino runs on torch)")
        if s["imgsz"] < 0:
            raise ValueError(f"grounded: imgsz={s['imgsz']} must be 0 (the processor's) or positive")
        if s["box_mask"] != "auto":
            self.box_mask = {v: s["box_mask"] for v in VIEWS}
        else:
            self.box_mask = dict(SIM_BOX_MASK) if s["backend"] == "sim" else {v: GDINO_BOX_MASK for v in VIEWS}
        self.box_to_mask = {w: BoxToMask(w, s["fastsam_weights"], s["device"])
                            for w in sorted(set(self.box_mask.values())) if w != "heat"}
        self.backend = _BACKENDS[s["backend"]](s)

    def identity(self) -> dict[str, Any]:
        ways = set(self.box_mask.values())
        way: dict[str, Any] = {}
        for fn in self.box_to_mask.values():
            way.update(fn.identity())
        way["box_mask"] = ways.pop() if len(ways) == 1 else ",".join(f"{v}={w}" for v, w in self.box_mask.items())
        return {**super().identity(), **self.backend.identity(), **way}

    def text_for(self, query: Query, image: np.ndarray | None = None) -> str:
        """The prompt: the object's phrase; with ``prompt=phrase`` the instruction phrase (if any); with
        ``prompt=probe`` one of the object's unseen phrasings, picked by the image's hash."""
        from segmenters.fastsam_scorer import PHRASES

        if self.settings["prompt"] == "phrase" and query.phrase.strip():
            return prompt_text(query.phrase)
        if self.settings["prompt"] == "probe":
            from segmenters.grounded_sim import probe_phrase

            return prompt_text(probe_phrase(query.object, image if image is not None else np.zeros(1, np.uint8)))
        return prompt_text(PHRASES[query.object][0])

    def detect(self, image: np.ndarray, view: str, query: Query) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """The backend's boxes (K, 4) xyxy pixels, scores (K,) and matched text for the query, best first."""
        image = check_image(image, view)
        return self.backend.detect(image, self.text_for(self._check_query(query), image), view)

    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        text = self.text_for(query, image)
        boxes, _, _ = self.backend.detect(image, text, view)
        if not len(boxes):
            return np.zeros(image.shape[:2], bool)
        way = self.box_mask[view]
        if way == "heat":
            return self.backend.mask_in_box(image, view, text, boxes[0])
        return np.asarray(self.box_to_mask[way](image, view, boxes[0]), dtype=bool)
