"""``fastsam``: ultralytics' FastSAM (a class-agnostic YOLO-seg "segment everything" model) plus a prompt.

FastSAM proposes every object's mask in an image; a prompt then picks one. This backend runs
ultralytics' own ``FastSAM`` model and ``FastSAMPredictor`` (nothing re-implemented) and picks the
query object's mask with a language prompt:

- by default a small image-text scorer (``segmenters.fastsam_scorer``) in the role CLIP plays in
  FastSAM: each candidate mask is embedded into the sentence space of lang's encoder and compared
  with the object's phrase ("the red block"); the most probable mask wins, and no mask reaches the
  calibrated threshold when the object is out of view (an all-False mask);
- ``prompt=phrase``: the query's instruction phrase instead, spread over the objects by its
  similarity to their phrases;
- ``clip=PATH``: ultralytics' own text prompt, scored by a local OpenAI CLIP checkpoint (needs the
  ``clip`` package; neither can be downloaded here);
- ``segment_prompt(image, view, box=..., point=...)``: FastSAM's box and point prompts, for users.

Weights: ``weights=sim`` is the shipped ``segmenters/weights/fastsam_sim.pt``, a nano YOLO-seg
trained on renders of scenes A, B, C by ``python -m segmenters.tools.fastsam_train`` (see
``segmenters/weights/fastsam_sim.md``); any path to a real FastSAM-s.pt / FastSAM-x.pt or to a
checkpoint of ours loads the same way. Offline: ultralytics is imported lazily with
YOLO_OFFLINE=1, a writable config folder under the project cache, a local font, and no AMP check.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections import OrderedDict
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from segmenters.base import VIEWS, Option, Query, Requirements, Segmenter, check_image
from segmenters.runtimes import runtime_options
from sim.tasks import OBJECTS

WEIGHTS_DIR = Path(__file__).with_name("weights")
SHIPPED = "sim"  # the name of the shipped weights
DEFAULT_WEIGHTS = WEIGHTS_DIR / "fastsam_sim.pt"
EXPECTED = ("a FastSAM / YOLO-seg checkpoint (.pt) that ultralytics' FastSAM loads: FastSAM-s.pt, FastSAM-x.pt, "
            "or one written by python -m segmenters.tools.fastsam_train")
CLIP_HELP = ("text prompts through ultralytics need OpenAI's CLIP: install the clip package "
             "(pip install git+https://github.com/ultralytics/CLIP.git) and pass clip=/path/to/ViT-B-32.pt")
_CACHE_SIZE = 32
# measured side by side on one thread (python -m segmenters.tools.bench_runtime, results/performance.md)
DEFAULT_RUNTIME = "openvino"  # f32: 1.34x torch, masks equal to torch on all 240 x 9 x 2 queries


# ----------------------------------------------------------------------- ultralytics offline
def setup_ultralytics() -> Path:
    """Make ultralytics safe offline before it is imported; returns its config folder.

    YOLO_OFFLINE=1; YOLO_CONFIG_DIR a writable folder under the project cache (unless the caller
    set one); matplotlib's DejaVuSans.ttf as the Arial.ttf that training's plots look for; no
    logger integrations (ray, tensorboard, ...)."""
    os.environ["YOLO_OFFLINE"] = "1"
    from sim.cache import cache_dir

    cfg = Path(os.environ.get("YOLO_CONFIG_DIR") or cache_dir() / "ultralytics")
    os.environ["YOLO_CONFIG_DIR"] = str(cfg)
    font = cfg / "Ultralytics" / "Arial.ttf"
    if not font.exists():
        import matplotlib

        from sim.cache import atomic_path

        with atomic_path(font) as tmp:
            shutil.copyfile(Path(matplotlib.__file__).parent / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf", tmp)
    import ultralytics  # noqa: F401  (reads the environment at import)
    from ultralytics.utils import SETTINGS

    off = {k: False for k in ("raytune", "tensorboard", "wandb", "mlflow", "clearml", "comet", "dvc", "neptune",
                              "hub", "sync") if SETTINGS.get(k)}
    if off:
        SETTINGS.update(off)
    return cfg


def file_digest(path: str | Path) -> str:
    """The short (12 hex) content digest fastsam's identities carry (``sim.cache.file_digest``)."""
    from sim.cache import file_digest as sha1

    return sha1(path)[:12]


def resolve_weights(weights: str) -> Path:
    """The checkpoint file of the ``weights`` option (a shipped name such as "sim", or a path)."""
    from segmenters.shipped import resolve

    return resolve("fastsam", weights)


def scorer_path_for(weights_path: Path) -> Path:
    """Where a checkpoint's prompt scorer lies: ``<stem>.scorer.json`` beside it."""
    return weights_path.with_name(weights_path.stem + ".scorer.json")


def load_fastsam(path: str | Path):
    """ultralytics ``FastSAM`` on ``path``; a missing, broken or non-segmentation file is a ValueError
    naming the path and what was expected."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"fastsam weights {str(path)!r} do not exist; expected {EXPECTED}")
    if path.suffix != ".pt":
        raise ValueError(f"fastsam weights {str(path)!r} are not a .pt file; expected {EXPECTED}")
    setup_ultralytics()
    from ultralytics import FastSAM
    from ultralytics.nn.modules.head import Segment

    try:
        model = FastSAM(str(path))
    except Exception as e:  # noqa: BLE001 - re-raised with the path and what was expected
        why = str(e).strip().splitlines()[0] if str(e).strip() else ""  # ultralytics adds advice to download
        raise ValueError(f"fastsam weights {str(path)!r} could not be loaded ({type(e).__name__}: {why}); "
                         f"expected {EXPECTED}") from e
    head = getattr(getattr(model, "model", None), "model", [None])[-1]
    if not isinstance(head, Segment):
        raise ValueError(f"fastsam weights {str(path)!r} hold a {type(head).__name__} head, not a segmentation "
                         f"model; expected {EXPECTED}")
    return model


def predict(model, images: Sequence[np.ndarray], *, imgsz: int, conf: float, iou: float, device: str = "cpu",
            predictor=None, **prompts) -> list:
    """ultralytics' FastSAM predictor on RGB uint8 images (it reads numpy arrays as BGR), with masks at
    the images' own size (retina masks); ``prompts``: bboxes, points, labels, texts."""
    import torch

    kwargs = dict(imgsz=imgsz, conf=conf, iou=iou, retina_masks=True, device=device, verbose=False, save=False)
    if predictor is not None:
        kwargs["predictor"] = predictor
    bgr = [np.ascontiguousarray(im[..., ::-1]) for im in images]
    with torch.inference_mode():
        results = model.predict(bgr, **prompts, **kwargs)
    torch.set_num_threads(1)  # ultralytics' device selection sets its own count (small models run best on one)
    return results


def result_masks(result, shape: tuple[int, int]) -> np.ndarray:
    """The non-empty bool masks (K, H, W) of one ultralytics Results, at ``shape``."""
    if result.masks is None or len(result) == 0:
        return np.zeros((0, *shape), bool)
    masks = result.masks.data.cpu().numpy() > 0.5
    if masks.shape[1:] != tuple(shape):  # retina masks are at the image's size; be safe anyway
        import cv2

        masks = np.stack([cv2.resize(m.astype(np.uint8), shape[::-1], interpolation=cv2.INTER_NEAREST) > 0
                          for m in masks])
    return masks[masks.any(axis=(1, 2))]


def exported_model(weights_path: Path, weights_digest: str, runtime: str, imgsz: int, precision: str = "f32"):
    """ultralytics ``FastSAM`` on an ONNX or OpenVINO export of ``weights_path`` at ``imgsz`` (made once
    and cached), its session pinned to one thread (and, for OpenVINO, ``precision``)."""
    import ultralytics

    from segmenters.runtimes import cached_export, onnx_session, openvino_config

    setup_ultralytics()
    from ultralytics import FastSAM

    def make(tmp: Path) -> None:
        import warnings

        src = tmp / "model.pt"
        shutil.copyfile(weights_path, src)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch.jit tracing's deprecation notes
            FastSAM(str(src)).export(format=runtime, imgsz=imgsz, batch=1, device="cpu", dynamic=False,
                                     **({"simplify": True} if runtime == "onnx" else {}), verbose=False)
        src.unlink()

    import logging

    from ultralytics.utils import LOGGER

    level = LOGGER.level
    LOGGER.setLevel(logging.WARNING)  # export and load talk a lot; failures still raise
    try:
        folder = cached_export(f"fastsam-{weights_digest}-{runtime}-{imgsz}-ul{ultralytics.__version__}", make)
        target = folder / "model.onnx" if runtime == "onnx" else folder / "model_openvino_model"
        model = FastSAM(str(target))
        # ultralytics builds its runtime session at the first predict; then it is replaced by one on one thread
        predict(model, [np.zeros((imgsz, imgsz, 3), np.uint8)], imgsz=imgsz, conf=0.25, iou=0.7)
    finally:
        LOGGER.setLevel(level)
    backend = model.predictor.model.backend
    if runtime == "onnx":
        backend.session = onnx_session(target)
    else:
        from functools import partial

        import openvino as ov

        core = ov.Core()
        backend.compile_model = partial(core.compile_model, device_name="CPU", config=openvino_config(precision))
        backend.ov_compiled_model = backend.compile_model(core.read_model(str(target / "model.xml")))
    return model


class FastSAMSegmenter(Segmenter):
    name = "fastsam"
    summary = ("ultralytics FastSAM (class-agnostic masks) + a language prompt scorer trained on A-C "
               "(default weights: a nano YOLO-seg trained on A-C renders)")
    options = (
        Option("weights", str, SHIPPED, "a shipped name: 'sim' (segmenters/weights/fastsam_sim.pt), 'sim_rand' "
                                        "(trained with domain randomisation), or a path to a FastSAM "
                                        "checkpoint (FastSAM-s.pt, FastSAM-x.pt, or one from "
                                        "segmenters.tools.fastsam_train)"),
        Option("scorer", str, "auto", "prompt scorer JSON; 'auto': <weights stem>.scorer.json beside the weights if "
                                      "there, else the shipped one"),
        Option("prompt", str, "object", "text to prompt with: the query object's phrase ('the red block') or the "
                                        "query's instruction phrase", choices=("object", "phrase")),
        Option("threshold", float, -1.0, "least scorer probability of a kept mask (-1: the scorer's calibrated one)"),
        Option("imgsz", int, 0, "inference size in pixels (0: per view the size calibrated with the scorer, else "
                                "the checkpoint's training size)"),
        Option("conf", float, 0.25, "FastSAM's confidence threshold for candidate masks"),
        Option("iou", float, 0.7, "FastSAM's NMS IoU threshold"),
        Option("device", str, "cpu", "torch device: cpu, cuda, cuda:0, ... (runtime=torch only)"),
        *runtime_options(DEFAULT_RUNTIME),
        Option("clip", str, "", "path to a local OpenAI CLIP checkpoint (ViT-B-32.pt): prompt with ultralytics' own "
                                "CLIP text prompt instead of the scorer (off by default; needs the clip package)"),
    )
    requirements = Requirements(weights=("FastSAM / YOLO-seg checkpoint (shipped: segmenters/weights/fastsam_sim.pt)",
                                         "prompt scorer JSON (shipped: segmenters/weights/fastsam_sim.scorer.json)"),
                                device="cpu or cuda", packages=("ultralytics",))

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        s = self.settings
        if not 0.0 <= s["conf"] <= 1.0 or not 0.0 < s["iou"] <= 1.0:
            raise ValueError(f"fastsam: conf={s['conf']} must lie in [0, 1] and iou={s['iou']} in (0, 1]")
        if s["imgsz"] < 0 or (s["imgsz"] and s["imgsz"] % 32):
            raise ValueError(f"fastsam: imgsz={s['imgsz']} must be 0 (the checkpoint's) or a positive multiple of 32")
        if s["threshold"] != -1.0 and not 0.0 <= s["threshold"] <= 1.0:
            raise ValueError(f"fastsam: threshold={s['threshold']} must be -1 (calibrated) or in [0, 1]")
        self.weights_path = resolve_weights(s["weights"])
        self.model = load_fastsam(self.weights_path)
        self.weights_digest = file_digest(self.weights_path)
        from segmenters.fastsam_scorer import PromptScorer

        if s["scorer"] == "auto":
            beside = scorer_path_for(self.weights_path)
            self.scorer_path = beside if beside.is_file() else scorer_path_for(DEFAULT_WEIGHTS)
        else:
            self.scorer_path = Path(s["scorer"]).expanduser()
        self.scorer = PromptScorer.load(self.scorer_path)
        # inference size per view: the option; else the scorer's calibrated sizes if it was calibrated on
        # these weights; else the checkpoint's training size (a real FastSAM's 1024, say)
        ckpt = getattr(self.model, "ckpt", None)
        train_args = ckpt.get("train_args", {}) if isinstance(ckpt, dict) else {}
        own = self.scorer.meta.get("weights_sha1") == self.weights_digest and set(self.scorer.imgsz) == set(VIEWS)
        self.imgsz = {v: s["imgsz"] or (self.scorer.imgsz[v] if own else int(train_args.get("imgsz") or 640))
                      for v in VIEWS}
        self.clip_path = None
        if s["clip"]:
            self.clip_path = self._check_clip(s["clip"])
        if s["runtime"] != "torch":
            from segmenters.runtimes import check_runtime

            check_runtime(s["runtime"], "fastsam")
            if s["device"] != "cpu":
                raise ValueError(f"fastsam: runtime={s['runtime']} runs on the CPU; device={s['device']} "
                                 "needs runtime=torch")
        if s["precision"] != "f32" and s["runtime"] != "openvino":
            raise ValueError(f"fastsam: precision={s['precision']} applies to runtime=openvino only "
                             f"(runtime={s['runtime']})")
        self._exported: dict[str, Any] = {}
        self._cache: OrderedDict = OrderedDict()
        self._encoder = None
        self._predictor_cls = None

    # ------------------------------------------------------------------ identity
    def identity(self) -> dict[str, Any]:
        out = {**super().identity(), "weights_sha1": self.weights_digest, "scorer_sha1": self.scorer.digest,
               "imgsz_used": self.imgsz}
        if self.clip_path is not None:
            out["clip_sha1"] = file_digest(self.clip_path)
        return out

    # -------------------------------------------------------------- prediction
    def network(self, view: str):
        """The ultralytics model that runs ``view``: the torch checkpoint, or its export for the runtime."""
        runtime = self.settings["runtime"]
        if runtime == "torch":
            return self.model
        if view not in self._exported:
            self._exported[view] = exported_model(self.weights_path, self.weights_digest, runtime, self.imgsz[view],
                                                  self.settings["precision"])
        return self._exported[view]

    def _predict(self, images: Sequence[np.ndarray], view: str, **prompts) -> list:
        s = self.settings
        model = self.model if "texts" in prompts else self.network(view)  # CLIP text prompts: the torch path
        return predict(model, images, imgsz=self.imgsz[view], conf=s["conf"], iou=s["iou"], device=s["device"],
                       predictor=self._predictor_cls, **prompts)

    def candidates(self, images: np.ndarray, view: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per image: FastSAM's candidate masks (K, H, W) and the scorer's class probabilities (K, C).
        Kept for the last few images, so nine queries on one frame run FastSAM once."""
        from segmenters.fastsam_scorer import mask_features

        keys = [(view, hashlib.blake2b(im.tobytes(), digest_size=16).hexdigest()) for im in images]
        found = {k: self._cache[k] for k in keys if k in self._cache}
        todo = [i for i, k in enumerate(keys) if k not in found]
        # one image per forward pass (ultralytics' predict batch of 1), so a batch equals the loop exactly
        for i, res in zip(todo, self._predict([images[i] for i in todo], view) if todo else []):
            masks = result_masks(res, images[i].shape[:2])
            found[keys[i]] = (masks, self.scorer.probabilities(mask_features(images[i], masks, view)))
        for k in keys:
            self._cache[k] = found[k]
            self._cache.move_to_end(k)
        while len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)
        return [found[k] for k in keys]

    def _probabilities_for(self, probs: np.ndarray, query: Query) -> tuple[np.ndarray, int]:
        """(probabilities (K, C'), column) of the query's text: the object's own class, or with
        ``prompt=phrase`` a first column mixing the objects by the phrase's similarity to their phrases."""
        if self.settings["prompt"] == "phrase" and query.phrase:
            w = self.scorer.phrase_weights(self._encode(query.phrase))
            objective = probs[:, :len(OBJECTS)] @ w
            probs = np.concatenate([objective[:, None], probs], axis=1)
            return probs, 0
        return probs, OBJECTS.index(query.object)

    def _mask(self, masks: np.ndarray, probs: np.ndarray, view: str, query: Query) -> np.ndarray:
        from segmenters.fastsam_scorer import choose

        probs, cls = self._probabilities_for(probs, query)
        t = self.settings["threshold"]
        t = self.scorer.thresholds[view] if t == -1.0 else t
        return choose(probs, masks, cls, t)

    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        if self.clip_path is not None:
            return self._segment_clip(image, view, query)
        (masks, probs), = self.candidates(image[None], view)
        if not len(masks):
            return np.zeros(image.shape[:2], bool)
        return self._mask(masks, probs, view, query)

    def _segment_batch(self, images: np.ndarray, view: str, query: Query,
                       extras: Mapping[str, np.ndarray]) -> np.ndarray:
        if self.clip_path is not None:
            return super()._segment_batch(images, view, query, extras)
        out = np.zeros(images.shape[:3], bool)
        for i, (masks, probs) in enumerate(self.candidates(images, view)):
            if len(masks):
                out[i] = self._mask(masks, probs, view, query)
        return out

    def _encode(self, phrase: str) -> np.ndarray:
        if self._encoder is None:
            from lang.encoders import load_encoder

            self._encoder = load_encoder(self.scorer.meta.get("encoder_name", "minilm"))
            if self._encoder.identity != self.scorer.encoder:
                raise ValueError(f"fastsam: the scorer {self.scorer.source!r} was trained with encoder "
                                 f"{self.scorer.encoder!r}, but {self._encoder.identity!r} loaded")
        return self._encoder.encode([phrase])[0]

    # ------------------------------------------------------------ user prompts
    def segment_prompt(self, image: np.ndarray, view: str, box: Sequence | None = None,
                       point: Sequence | None = None, labels: Sequence[int] | None = None,
                       text: str | None = None) -> np.ndarray:
        """FastSAM's own prompts: the union of the masks ultralytics' predictor picks for ``box``
        ([x1, y1, x2, y2] or a list of them, pixels), ``point`` ([x, y] or a list; ``labels`` 1 =
        foreground, 0 = background) and ``text`` (needs the ``clip`` option). Bool (H, W)."""
        image = check_image(image, view)
        if box is None and point is None and text is None:
            raise ValueError("segment_prompt needs box=[x1, y1, x2, y2], point=[x, y] or text=...")
        prompts: dict[str, Any] = {}
        if box is not None:
            b = np.asarray(box, dtype=float)
            if b.shape[-1:] != (4,) or b.ndim > 2:
                raise ValueError(f"box must be [x1, y1, x2, y2] or a list of them, got {box!r}")
            prompts["bboxes"] = b.reshape(-1, 4).tolist()
        if point is not None:
            pts = np.asarray(point, dtype=float)
            if pts.shape[-1:] != (2,) or pts.ndim > 2:
                raise ValueError(f"point must be [x, y] or a list of them, got {point!r}")
            prompts["points"] = pts.reshape(-1, 2).round().astype(int).tolist()
            n = len(prompts["points"])
            if labels is not None and len(labels) != n:
                raise ValueError(f"labels has {len(labels)} entries for {n} point(s)")
            prompts["labels"] = [int(v) for v in labels] if labels is not None else [1] * n
        if text is not None:
            if self.clip_path is None:
                raise ValueError(f"fastsam: text prompts need the clip option; {CLIP_HELP}")
            self._use_clip()
            prompts["texts"] = [text]
        result = self._predict([image], view, **prompts)[0]
        masks = result_masks(result, image.shape[:2])
        return masks.any(axis=0) if len(masks) else np.zeros(image.shape[:2], bool)

    # ---------------------------------------------------------------- CLIP text
    @staticmethod
    def _check_clip(path: str) -> Path:
        import importlib.util

        p = Path(path).expanduser()
        if not p.is_file():
            raise ValueError(f"fastsam: clip checkpoint {str(p)!r} does not exist; {CLIP_HELP}")
        if importlib.util.find_spec("clip") is None:  # ultralytics would try to pip-install it
            raise ValueError(f"fastsam: option clip={path!r} but the clip package is not installed; {CLIP_HELP}")
        return p

    def _use_clip(self) -> None:
        """Route ultralytics' text prompt to the local CLIP checkpoint (its own code downloads one)."""
        if self._predictor_cls is not None:
            return
        import torch
        import clip as openai_clip
        from ultralytics.models.fastsam import FastSAMPredictor
        from ultralytics.nn.text_model import CLIP

        clip_path = str(self.clip_path)

        class LocalCLIP(CLIP):
            def __init__(self, size: str, device) -> None:  # noqa: ARG002 - the size is the checkpoint's
                torch.nn.Module.__init__(self)
                self.model, self.image_preprocess = openai_clip.load(clip_path, device=device)
                self.to(device)
                self.device = device
                self.eval()

        class LocalCLIPPredictor(FastSAMPredictor):
            def _clip_inference(self, images, texts):
                if not hasattr(self, "clip"):
                    self.clip = LocalCLIP("local", self.device)
                return super()._clip_inference(images, texts)

        self._predictor_cls = LocalCLIPPredictor

    def _segment_clip(self, image: np.ndarray, view: str, query: Query) -> np.ndarray:
        from segmenters.fastsam_scorer import PHRASES

        text = query.phrase if (self.settings["prompt"] == "phrase" and query.phrase) else PHRASES[query.object][0]
        return self.segment_prompt(image, view, text=text)
