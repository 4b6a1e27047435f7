"""``grounded``: phrase grounding (GLIP / Grounding DINO style): a phrase -> boxes -> the best box -> a mask.

A grounding backend takes the image and a text prompt and returns boxes scored for the phrase;
the best box becomes a mask by one of the box-to-mask ways of ``segmenters.grounded_boxmask``
(GrabCut in the box, colour clustering in the box, FastSAM's box prompt, or the filled box).
No box above the thresholds (the object is not in view, or the phrase does not ground) gives an
all-False mask.

Backends (the ``backend`` option):

- ``gdino``: transformers' ``GroundingDinoForObjectDetection`` and ``GroundingDinoProcessor``
  from a local checkpoint folder (``model=PATH``; e.g. IDEA-Research/grounding-dino-tiny saved with
  ``save_pretrained``). Nothing is downloaded: loading is ``local_files_only`` with
  HF_HUB_OFFLINE=1. Post-processing is the processor's
  ``post_process_grounded_object_detection`` with ``box_threshold`` / ``text_threshold``.
- ``sim``: **not built yet** (issue 8, phase 2): a GLIP-style grounded detector trained on
  renders of scenes A-C, the phrase embedded by lang's encoder and scored against region features,
  with weights shipped in the repository. It will become the default (``DEFAULT_BACKEND``); until
  then the default is ``gdino`` and building without ``model`` is a ValueError that says so.

A backend is an object with ``detect(image, text) -> (boxes (K, 4) xyxy pixels, scores (K,),
labels [str])`` and ``identity() -> dict``; ``_BACKENDS`` maps the option's value to its loader.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from segmenters.base import Option, Query, Requirements, Segmenter, check_image
from segmenters.grounded_boxmask import BOX_MASKS, BoxToMask

DEFAULT_BACKEND = "gdino"  # issue 8 phase 2: "sim" (the grounded model trained on A-C renders) replaces it
DEFAULT_BOX_MASK = "grabcut"  # measured with python -m segmenters.grounded_boxmask (README, "grounded")
GDINO_EXPECTED = ("a Grounding DINO checkpoint folder (config.json with model_type 'grounding-dino', the model "
                  "weights, and the processor's files: preprocessor / processor config and tokenizer), e.g. "
                  "IDEA-Research/grounding-dino-tiny written by save_pretrained")
SIM_NOT_BUILT = ("the sim-trained grounded backend ('sim', issue 8 phase 2: a GLIP-style detector trained on A-C "
                 "renders) is not built yet")


# ------------------------------------------------------------------------------ helpers
def folder_digest(path: str | Path) -> str:
    """sha1 (12 hex) of every file under ``path``: relative names, sizes and contents, in sorted order."""
    root = Path(path)
    h = hashlib.sha1()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = f.relative_to(root).as_posix()
        h.update(f"{rel}\0{f.stat().st_size}\0".encode())
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()[:12]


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

    def detect(self, image: np.ndarray, text: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """Boxes (K, 4) [x1, y1, x2, y2] in the image's pixels, their scores (K,) and the matched text,
        best first, for the boxes above the thresholds."""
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
                         f"model=/path/to/folder ({GDINO_EXPECTED}); nothing is downloaded; {SIM_NOT_BUILT}, "
                         f"so there is no default model yet")
    return GroundingDinoBackend(settings["model"], box_threshold=settings["box_threshold"],
                                text_threshold=settings["text_threshold"], imgsz=settings["imgsz"],
                                device=settings["device"])


def _load_sim(settings: Mapping[str, Any]):
    raise ValueError(f"grounded: {SIM_NOT_BUILT}; use backend=gdino with model=/path/to/a Grounding DINO folder")


# the backend option's values -> loaders; phase 2 replaces _load_sim and sets DEFAULT_BACKEND = "sim"
_BACKENDS: dict[str, Callable[[Mapping[str, Any]], Any]] = {"gdino": _load_gdino, "sim": _load_sim}


class GroundedSegmenter(Segmenter):
    name = "grounded"
    summary = ("phrase grounding (GLIP / Grounding DINO): the phrase's best box -> a mask (backend gdino: a local "
               "Grounding DINO folder; the sim-trained default is not built yet)")
    options = (
        Option("backend", str, DEFAULT_BACKEND, "grounding model: 'gdino' (transformers Grounding DINO from the "
                                                "model folder) or 'sim' (trained on A-C; not built yet)",
               choices=tuple(_BACKENDS)),
        Option("model", str, "", "backend gdino: path to a local Grounding DINO checkpoint folder (save_pretrained "
                                 "of model and processor); required"),
        Option("prompt", str, "object", "text to ground: the query object's phrase ('the red block.') or the "
                                        "query's instruction phrase", choices=("object", "phrase")),
        Option("box_threshold", float, 0.35, "least box score kept (post_process_grounded_object_detection)"),
        Option("text_threshold", float, 0.25, "least token score for a box's matched text"),
        Option("box_mask", str, DEFAULT_BOX_MASK, "box -> mask: GrabCut in the box, k-means colour clusters in the "
                                                  "box, FastSAM's box prompt, or the filled box", choices=BOX_MASKS),
        Option("fastsam_weights", str, "sim", "box_mask=fastsam: FastSAM checkpoint ('sim': the shipped one)"),
        Option("imgsz", int, 0, "backend gdino: resize images to this many pixels a side (0: the processor's own)"),
        Option("device", str, "cpu", "torch device: cpu, cuda, cuda:0, ..."),
    )
    requirements = Requirements(weights=("a local Grounding DINO checkpoint folder (option model)",
                                         "box_mask=fastsam: segmenters/weights/fastsam_sim.pt"),
                                device="cpu or cuda", packages=("transformers", "opencv-python"))

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        s = self.settings
        for key in ("box_threshold", "text_threshold"):
            if not 0.0 <= s[key] <= 1.0:
                raise ValueError(f"grounded: {key}={s[key]} must lie in [0, 1]")
        if s["imgsz"] < 0:
            raise ValueError(f"grounded: imgsz={s['imgsz']} must be 0 (the processor's) or positive")
        self.box_to_mask = BoxToMask(s["box_mask"], s["fastsam_weights"], s["device"])
        self.backend = _BACKENDS[s["backend"]](s)

    def identity(self) -> dict[str, Any]:
        return {**super().identity(), **self.backend.identity(), **self.box_to_mask.identity()}

    def text_for(self, query: Query) -> str:
        """The prompt: the object's phrase, or with ``prompt=phrase`` the instruction phrase (if any)."""
        from segmenters.fastsam_scorer import PHRASES

        if self.settings["prompt"] == "phrase" and query.phrase.strip():
            return prompt_text(query.phrase)
        return prompt_text(PHRASES[query.object][0])

    def detect(self, image: np.ndarray, view: str, query: Query) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """The backend's boxes (K, 4) xyxy pixels, scores (K,) and matched text for the query, best first."""
        image = check_image(image, view)
        return self.backend.detect(image, self.text_for(self._check_query(query)))

    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        boxes, _, _ = self.backend.detect(image, self.text_for(query))
        if not len(boxes):
            return np.zeros(image.shape[:2], bool)
        return np.asarray(self.box_to_mask(image, view, boxes[0]), dtype=bool)
