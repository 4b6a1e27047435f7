"""The ``grounded`` segmenter's default backend (``backend=sim``): GLIP-style phrase grounding trained on A-C.

GLIP turns detection into phrase-region alignment: every region of the image gets a feature
vector, the phrase gets one from a language model, and a region's score for the phrase is their
dot product. This is that formulation at a small scale:

- regions are the cells of a stride-2 feature map (a small U-Net over RGB, two coordinate
  channels and a view flag, so that the net may learn where things sit in each camera);
- the phrase is embedded by lang's sentence encoder (all-MiniLM-L6-v2, frozen) and mapped by a
  learned linear layer into the region space; ``logit = <region, phrase> / sqrt(D) + bias(phrase)``;
- boxes are the connected blobs of cells whose probability reaches the threshold (calibrated per
  view on held-out A-C renders), scored by their peak, best first; the best box becomes the mask
  (by default the aligned cells inside it: ``box_mask=heat`` of ``segmenters.grounded``).

Because the text side is a sentence embedding, a phrasing never seen in training ("the crimson
cube", "the handle of the drawer") lands near the trained ones. Through the learned projection
alone, new wordings of parts ground but new colour words do not (the projection saw five colours);
so by default (``unseen="nearest"``) an unseen phrase is aligned as the trained phrase nearest to it
in the encoder's space, which is exact because the logit is linear in the phrase embedding
(``unseen="raw"`` projects its own embedding). The ``PROBE_PHRASES`` below are kept out of
training to measure this.

Training (``python -m segmenters.tools.grounded_train``) uses renders of scenes A, B, C only. The
checkpoint (``segmenters/weights/grounded_sim.pt``, torch) holds the weights, the net's shape, the
calibrated thresholds, the encoder's identity and the embeddings of the training and probe phrases
(so the canonical prompts need no encoder at run time; any other phrase loads it lazily).
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from segmenters.base import VIEWS
from sim.tasks import OBJECTS

FORMAT = 1
WEIGHTS_DIR = Path(__file__).with_name("weights")
DEFAULT_WEIGHTS = WEIGHTS_DIR / "grounded_sim.pt"
SHIPPED = "sim"
STRIDE = 2
IN_CHANNELS = 6  # RGB, x, y, view flag
# How a phrase the net was not trained on is aligned (see SimGroundingBackend.grounding_phrase). "nearest"
# was chosen on the A-C columns of the segmentation benchmark's unseen-phrasing rows (results/segmentation.md,
# grounded [prompt=probe] against grounded [prompt=probe, unseen=raw]); the learned 384 -> 32 projection,
# trained on five colour words, does not carry a new colour word ("the crimson cube") to its colour.
UNSEEN = ("nearest", "raw")
EXPECTED = "a grounded checkpoint (.pt) written by python -m segmenters.tools.grounded_train"

# Phrasings used in training, per object (the first is the canonical prompt).
TRAIN_PHRASES: dict[str, tuple[str, ...]] = {
    "red_block": ("the red block", "red block", "a red block", "the red cube", "red cube", "the red box"),
    "blue_block": ("the blue block", "blue block", "a blue block", "the blue cube", "blue cube", "the blue box"),
    "pink_block": ("the pink block", "pink block", "a pink block", "the pink cube", "pink cube", "the pink box"),
    "drawer_handle": ("the drawer handle", "drawer handle", "the drawer's handle", "the drawer grip",
                      "the drawer's grip"),
    "slider_handle": ("the slider handle", "slider handle", "the slider's handle", "the sliding door handle",
                      "the slider grip"),
    "button": ("the button", "button", "the push button", "the white button", "the round button"),
    "switch": ("the switch", "switch", "the light switch", "the lever", "the toggle switch"),
    "led": ("the led", "led", "the LED light", "the small light", "the indicator light"),
    "lightbulb": ("the lightbulb", "lightbulb", "the light bulb", "the bulb", "the lamp"),
}
# Never used in training: the unseen-phrasing probe.
PROBE_PHRASES: dict[str, tuple[str, ...]] = {
    "red_block": ("the crimson cube", "the scarlet block"),
    "blue_block": ("the navy cube", "the azure block"),
    "pink_block": ("the rose-coloured cube", "the magenta block"),
    "drawer_handle": ("the handle of the drawer", "the knob for opening the drawer"),
    "slider_handle": ("the handle of the sliding door", "the grip for moving the slider"),
    "button": ("the button you press", "the pressable knob"),
    "switch": ("the flip switch", "the toggle for the light"),
    "led": ("the light-emitting diode", "the tiny status light"),
    "lightbulb": ("the glass bulb", "the electric bulb"),
}
# Phrases of things that are not objects of interest (or not in the scene): trained to ground nowhere.
NULL_PHRASES: tuple[str, ...] = ("the table", "the desk", "the wooden drawer", "the sliding door", "the robot arm",
                                 "the gripper", "the wall", "the shelf", "the green block", "the yellow block")


def normalize_phrase(text: str) -> str:
    """Lower case, single spaces, no trailing full stop (Grounding DINO's format is 'the red block.')."""
    return " ".join(text.strip().lower().split()).rstrip(".").strip()


def anchor_phrases() -> list[str]:
    """The phrases the net was trained on (objects' phrasings and the null phrases), normalized, in order."""
    out = [p for ps in TRAIN_PHRASES.values() for p in ps]
    return list(dict.fromkeys(normalize_phrase(p) for p in (*out, *NULL_PHRASES)))


def all_phrases() -> list[str]:
    out = [p for ps in TRAIN_PHRASES.values() for p in ps] + [p for ps in PROBE_PHRASES.values() for p in ps]
    return list(dict.fromkeys(normalize_phrase(p) for p in (*out, *NULL_PHRASES)))


# ----------------------------------------------------------------------------------- network
def build_net(width: int = 16, dim: int = 32, text_dim: int = 384):
    """The alignment net: U-Net region features (B, dim, H/2, W/2) and a text projection."""
    import torch
    from torch import nn

    def block(i: int, o: int, stride: int = 1, dilation: int = 1) -> nn.Module:
        return nn.Sequential(nn.Conv2d(i, o, 3, stride, padding=dilation, dilation=dilation, bias=False),
                             nn.GroupNorm(4, o), nn.ReLU(inplace=True))

    class AlignNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            w = width
            self.config = {"width": width, "dim": dim, "text_dim": text_dim}
            self.e0 = block(IN_CHANNELS, w)
            self.e1 = block(w, 2 * w, 2)
            self.e2 = block(2 * w, 3 * w, 2)
            self.e3 = nn.Sequential(block(3 * w, 4 * w, 2), block(4 * w, 4 * w, dilation=2),
                                    block(4 * w, 4 * w, dilation=4))
            self.d2 = block(7 * w, 3 * w)
            self.d1 = nn.Sequential(nn.Conv2d(5 * w, 2 * w, 1, bias=False), nn.GroupNorm(4, 2 * w),
                                    nn.ReLU(inplace=True), block(2 * w, 2 * w))
            self.head = nn.Conv2d(2 * w, dim, 1)
            self.text_proj = nn.Linear(text_dim, dim)
            self.text_bias = nn.Linear(text_dim, 1)

        def features(self, x: torch.Tensor) -> torch.Tensor:
            import torch.nn.functional as F

            e1 = self.e1(self.e0(x))
            e2 = self.e2(e1)
            e3 = self.e3(e2)
            d2 = self.d2(torch.cat([F.interpolate(e3, size=e2.shape[-2:], mode="bilinear", align_corners=False),
                                    e2], 1))
            d1 = self.d1(torch.cat([F.interpolate(d2, size=e1.shape[-2:], mode="bilinear", align_corners=False),
                                    e1], 1))
            return self.head(d1)

        def align(self, feats: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
            """Logits (B, P, h, w) of region features (B, D, h, w) against phrase embeddings (P, text_dim)."""
            t = self.text_proj(text)
            logits = torch.einsum("bdhw,pd->bphw", feats, t) / math.sqrt(t.shape[-1])
            return logits + self.text_bias(text).view(1, -1, 1, 1)

        def forward(self, x: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
            return self.align(self.features(x), text)

    return AlignNet()


def input_tensor(images: np.ndarray, view: str):
    """(B, IN_CHANNELS, H, W) float32 tensor of uint8 RGB images (B, H, W, 3) of one view."""
    import torch

    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; choose one of: {', '.join(VIEWS)}")
    images = np.asarray(images)
    B, H, W = images.shape[:3]
    rgb = images.astype(np.float32).transpose(0, 3, 1, 2) / 255.0 - 0.5
    ys, xs = np.meshgrid(np.linspace(-1, 1, H, dtype=np.float32), np.linspace(-1, 1, W, dtype=np.float32),
                         indexing="ij")
    extra = np.stack([xs, ys, np.full((H, W), 1.0 if view == "static" else -1.0, np.float32)])
    x = np.concatenate([rgb, np.broadcast_to(extra, (B, 3, H, W))], axis=1)
    return torch.from_numpy(np.ascontiguousarray(x))


def upsample_probs(logits, shape: tuple[int, int]) -> np.ndarray:
    """Sigmoid probabilities (B, P, H, W) float32 at the image's size from logits (B, P, h, w)."""
    import torch.nn.functional as F

    up = F.interpolate(logits, size=tuple(shape), mode="bilinear", align_corners=False)
    return up.sigmoid().detach().cpu().numpy().astype(np.float32)


def blobs(prob: np.ndarray, threshold: float, min_px: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Connected blobs of ``prob >= threshold``: boxes (K, 4) xyxy pixels, peak scores (K,), and the
    label image (H, W) int32 (blob k has label order[k] + 1), best first."""
    import cv2

    above = (prob >= threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(above, connectivity=8)
    boxes, scores, ids = [], [], []
    for k in range(1, n):
        x, y, w, h, area = stats[k]
        if area < min_px:
            continue
        boxes.append([x, y, x + w, y + h])
        scores.append(float(prob[labels == k].max()))
        ids.append(k)
    order = np.argsort(-np.asarray(scores, np.float32), kind="stable")
    boxes_a = np.asarray(boxes, np.float32).reshape(-1, 4)[order]
    scores_a = np.asarray(scores, np.float32)[order]
    relabel = np.zeros(n, np.int32)
    for rank, k in enumerate(np.asarray(ids, int)[order]):
        relabel[k] = rank + 1
    return boxes_a, scores_a, relabel[labels]


# ----------------------------------------------------------------------------------- checkpoint
def resolve_weights(weights: str) -> Path:
    """The checkpoint file of the ``weights`` option (a shipped name such as "sim", or a path)."""
    from segmenters.shipped import resolve

    return resolve("grounded", weights)


def save_checkpoint(path: Path, net, *, thresholds: dict[str, float], encoder: str, phrases: dict[str, np.ndarray],
                    meta: dict) -> None:
    """Write a checkpoint atomically (weights in float32, phrase embeddings in float16)."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save({"format": FORMAT, "kind": "grounded-sim", "config": dict(net.config),
                "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
                "thresholds": {v: float(thresholds[v]) for v in VIEWS}, "encoder": encoder,
                "phrases": {k: torch.from_numpy(np.asarray(e, np.float16)) for k, e in phrases.items()},
                "meta": meta}, buf)
    from sim.cache import atomic_write_bytes

    atomic_write_bytes(Path(path), buf.getvalue())


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint's dict; a missing or foreign file is a ValueError naming it and what was expected."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"grounded: weights {str(p)!r} do not exist; expected {EXPECTED}")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - re-raised with the path and what was expected
        why = str(e).strip().splitlines()[0] if str(e).strip() else ""
        raise ValueError(f"grounded: weights {str(p)!r} could not be read ({type(e).__name__}: {why}); "
                         f"expected {EXPECTED}") from e
    if not isinstance(ckpt, dict) or ckpt.get("kind") != "grounded-sim":
        raise ValueError(f"grounded: {str(p)!r} is not a grounded checkpoint; expected {EXPECTED}")
    if ckpt.get("format") != FORMAT:
        raise ValueError(f"grounded: {str(p)!r} has format {ckpt.get('format')!r}, this code reads {FORMAT}; "
                         f"retrain it with python -m segmenters.tools.grounded_train")
    return ckpt


class SimGroundingBackend:
    """``detect(image, text, view)`` -> boxes, scores, labels from the alignment map of a trained net."""

    name = "sim"

    def __init__(self, weights: str = SHIPPED, *, box_threshold: float = -1.0, device: str = "cpu",
                 unseen: str = "nearest", runtime: str = "torch", precision: str = "f32") -> None:
        import torch

        from segmenters.runtimes import PRECISIONS, check_runtime

        if unseen not in UNSEEN:
            raise ValueError(f"grounded: unseen={unseen!r} is not known; choose one of: {', '.join(UNSEEN)}")
        self.unseen = unseen
        self.runtime = check_runtime(runtime, "grounded")
        if precision not in PRECISIONS or (precision != "f32" and runtime != "openvino"):
            raise ValueError(f"grounded: precision={precision!r} must be one of {', '.join(PRECISIONS)}, "
                             "and other than "
                             f"f32 only with runtime=openvino (runtime={runtime})")
        if runtime != "torch" and device != "cpu":
            raise ValueError(f"grounded: runtime={runtime} runs on the CPU; device={device} needs runtime=torch")
        self.precision = precision
        self._sessions: dict[tuple[int, int], Any] = {}

        torch.set_num_threads(1)
        self.path = resolve_weights(weights)
        ckpt = load_checkpoint(self.path)
        self.net = build_net(**ckpt["config"])
        try:
            self.net.load_state_dict(ckpt["state_dict"])
        except RuntimeError as e:
            raise ValueError(f"grounded: weights {str(self.path)!r} do not fit the net they name ({e}); "
                             f"expected {EXPECTED}") from e
        self.net.to(device).eval()
        self.device = device
        from segmenters.fastsam import file_digest

        self.digest = file_digest(self.path)
        self.encoder_id = str(ckpt["encoder"])
        self.thresholds = {v: float(box_threshold) if box_threshold >= 0 else float(ckpt["thresholds"][v])
                           for v in VIEWS}
        self.meta = dict(ckpt.get("meta", {}))
        self._text = {k: v.float().numpy() for k, v in ckpt["phrases"].items()}
        self._encoder = None
        self._probs: OrderedDict = OrderedDict()
        self._anchors = [p for p in anchor_phrases() if p in self._text]  # the trained phrases in the table
        self._anchor_of: dict[str, str] = {}

    def identity(self) -> dict[str, Any]:
        return {"weights_sha1": self.digest, "thresholds": self.thresholds}

    def phrases(self) -> set[str]:
        """The phrases whose embeddings are at hand (the checkpoint's table and those embedded since)."""
        return set(self._text)

    def embed(self, text: str) -> np.ndarray:
        """The phrase's sentence embedding (from the checkpoint's table, else lang's encoder, loaded once)."""
        key = normalize_phrase(text)
        if key not in self._text:
            if self._encoder is None:
                from lang.encoders import encoder_identity, load_encoder

                name = self.encoder_id.split(":", 1)[0]
                if encoder_identity(name) != self.encoder_id:
                    raise ValueError(f"grounded: the checkpoint was trained with encoder {self.encoder_id!r}, "
                                     f"but {name!r} here is {encoder_identity(name)!r}; retrain the checkpoint")
                self._encoder = load_encoder(name)
            self._text[key] = self._encoder.encode([key])[0].astype(np.float32)
        return self._text[key]

    def grounding_phrase(self, text: str) -> str:
        """The phrase whose embedding is aligned: a trained phrase as it is; an unseen one, with
        ``unseen="nearest"``, the trained phrase (or null phrase) nearest to it by cosine similarity of
        the encoder's embeddings; with ``unseen="raw"`` the phrase itself (its own embedding projected)."""
        key = normalize_phrase(text)
        if self.unseen == "raw" or key in self._anchors or not self._anchors:
            return key
        if key not in self._anchor_of:
            q = self.embed(key)
            a = np.stack([self._text[p] for p in self._anchors])
            sims = a @ q / (np.linalg.norm(a, axis=1) * max(float(np.linalg.norm(q)), 1e-12))
            self._anchor_of[key] = self._anchors[int(np.argmax(sims))]
        return self._anchor_of[key]

    def probabilities(self, image: np.ndarray, view: str, text: str) -> np.ndarray:
        """The phrase's alignment probability per pixel (H, W) float32; the last few are kept."""
        import torch

        phrase = self.grounding_phrase(text)
        key = (view, phrase, hashlib.blake2b(image.tobytes(), digest_size=16).hexdigest())
        if key in self._probs:
            self._probs.move_to_end(key)
            return self._probs[key]
        with torch.inference_mode():
            x = input_tensor(image[None], view).to(self.device)
            t = torch.from_numpy(self.embed(phrase)[None]).to(self.device)
            prob = upsample_probs(self.logits(x, t), image.shape[:2])[0, 0]
        self._probs[key] = prob
        while len(self._probs) > 8:
            self._probs.popitem(last=False)
        return prob

    def logits(self, x, t):
        """The net's alignment logits (B, 1, h, w) for input tensor ``x`` and phrase embedding ``t`` (1, d), on
        the chosen runtime (ONNX / OpenVINO: an export per input size, made once and cached)."""
        import torch

        if self.runtime == "torch":
            return self.net(x, t)
        size = tuple(x.shape[-2:])
        run = self._sessions.get(size)
        if run is None:
            run = self._sessions[size] = self._exported(size, int(t.shape[-1]))
        return torch.from_numpy(np.asarray(run(x.numpy(), t.numpy())))

    def _exported(self, size: tuple[int, int], text_dim: int):
        import torch

        from segmenters.runtimes import cached_export, onnx_session, openvino_model

        def make(tmp: Path) -> None:
            import warnings

            x = torch.zeros(1, IN_CHANNELS, *size)
            with warnings.catch_warnings(), torch.inference_mode():
                warnings.simplefilter("ignore")
                torch.onnx.export(self.net, (x, torch.zeros(1, text_dim)), str(tmp / "model.onnx"), dynamo=False,
                                  input_names=["image", "text"], output_names=["logits"], opset_version=17)

        h, w = size
        folder = cached_export(f"grounded-{self.digest}-{h}x{w}-torch{torch.__version__.split('+')[0]}", make)
        if self.runtime == "onnx":
            session = onnx_session(folder / "model.onnx")
            return lambda x, t: session.run(None, {"image": x, "text": t})[0]
        compiled = openvino_model(folder / "model.onnx", self.precision)
        return lambda x, t: compiled([x, t])[0]

    def detect(self, image: np.ndarray, text: str, view: str = "static") -> tuple[np.ndarray, np.ndarray, list[str]]:
        prob = self.probabilities(image, view, text)
        boxes, scores, _ = blobs(prob, self.thresholds[view])
        return boxes, scores, [self.grounding_phrase(text)] * len(boxes)

    def mask_in_box(self, image: np.ndarray, view: str, text: str, box: Sequence[float]) -> np.ndarray:
        """The aligned pixels (probability at the threshold or above) inside ``box``: the blob's own mask."""
        prob = self.probabilities(image, view, text)
        x1, y1, x2, y2 = (int(round(v)) for v in box)
        out = np.zeros(prob.shape, bool)
        out[y1:y2, x1:x2] = prob[y1:y2, x1:x2] >= self.thresholds[view]
        return out


def probe_phrase(obj: str, image: np.ndarray) -> str:
    """One of the object's unseen phrasings, picked by the image's hash (deterministic per frame)."""
    options = PROBE_PHRASES[obj]
    return options[int(hashlib.blake2b(image.tobytes(), digest_size=4).hexdigest(), 16) % len(options)]


def check_objects_covered() -> None:
    missing = [o for o in OBJECTS if o not in TRAIN_PHRASES or o not in PROBE_PHRASES]
    if missing:  # pragma: no cover - a programming error
        raise AssertionError(f"grounded_sim: no phrases for {missing}")
    seen = {normalize_phrase(p) for ps in TRAIN_PHRASES.values() for p in ps}
    leak = [p for ps in PROBE_PHRASES.values() for p in ps if normalize_phrase(p) in seen]
    if leak:  # pragma: no cover - a programming error
        raise AssertionError(f"grounded_sim: probe phrases {leak} are also training phrases")
