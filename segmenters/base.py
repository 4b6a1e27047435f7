"""The Segmenter interface: ``segment(image, view, query) -> bool mask (H, W)`` and its batched form.

A segmenter turns one camera image into a binary mask of the object of interest. The query says
what that object is (``Query.object``), and carries the instruction phrase and the task for
backends that prompt with text. Per-image side inputs that some backends need (the ground-truth
part-id image for the privileged oracle, later perhaps depth) travel in ``extras``; a backend
names the ones it needs in ``Requirements.inputs`` and ignores the rest, so a caller can pass all
it has.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from sim.tasks import check_object, check_task, primary_object

VIEWS: tuple[str, ...] = ("static", "gripper")
NATIVE_SIZE: dict[str, tuple[int, int]] = {"static": (200, 200), "gripper": (84, 84)}  # (H, W) of our cameras


@dataclass(frozen=True)
class Query:
    """What to segment: ``object`` (one of sim.tasks.OBJECTS), the instruction phrase, the task."""

    object: str
    phrase: str = ""
    task: str | None = None

    def __post_init__(self) -> None:
        check_object(self.object)
        if not isinstance(self.phrase, str):
            raise ValueError(f"phrase must be a string, got {type(self.phrase).__name__} {self.phrase!r}")
        if self.task is not None:
            check_task(self.task)

    @staticmethod
    def for_task(task: str, phrase: str = "", block: str | None = None) -> "Query":
        """The query of ``task``'s primary object; tasks that name no block need ``block``."""
        return Query(primary_object(task, block), phrase, task)


@dataclass(frozen=True)
class Option:
    """One constructor option of a segmenter: what the CLI lists and validates."""

    name: str
    type: type  # str, int, float or bool
    default: Any
    help: str
    choices: tuple | None = None

    def coerce(self, value: Any, owner: str) -> Any:
        """``value`` checked (and parsed, if it is a CLI string) against this option's type and choices."""
        t = self.type
        if isinstance(value, str) and t is not str:
            text = value.strip().lower()
            try:
                if t is bool:
                    from sim.specs import parse_bool

                    value = parse_bool(text)
                else:
                    value = t(text)
            except ValueError:
                raise ValueError(f"{owner}: option {self.name}={value!r} is not a {t.__name__}") from None
        elif t is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, t) or (t is int and isinstance(value, bool)):
            raise ValueError(f"{owner}: option {self.name} must be a {t.__name__}, "
                             f"got {type(value).__name__} {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"{owner}: option {self.name}={value!r}; choose one of: "
                             f"{', '.join(map(str, self.choices))}")
        return value


@dataclass(frozen=True)
class Requirements:
    """What a segmenter needs to run."""

    weights: tuple[str, ...] = ()  # files or folders it loads (described in words; options give the paths)
    device: str = "cpu"  # "cpu", "cuda" or "cpu or cuda"
    inputs: tuple[str, ...] = ()  # per-image extras it reads, e.g. ("seg",): a ground-truth part-id image
    packages: tuple[str, ...] = ()  # Python packages beyond the project's dependencies
    privileged: bool = False  # reads simulator state a real robot does not have (tables label it so)


def check_image(image: Any, view: str, *, batched: bool = False) -> np.ndarray:
    """Return ``image`` as a uint8 array (H, W, 3) ((N, H, W, 3) if ``batched``) or raise a ValueError
    naming the bad view, shape or dtype."""
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; choose one of: {', '.join(VIEWS)}")
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy array, got {type(image).__name__}")
    want = "(N, H, W, 3)" if batched else "(H, W, 3)"
    if image.ndim != (4 if batched else 3) or image.shape[-1] != 3 or min(image.shape[-3:-1], default=0) < 1:
        raise ValueError(f"{view} image must have shape {want} (RGB), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"{view} image must have dtype uint8, got {image.dtype}")
    return image


class Segmenter(ABC):
    """Base of every backend. Subclasses set ``name``, ``options``, ``requirements`` and implement
    ``_segment`` (one image) and, if they can do better than a loop, ``_segment_batch``."""

    name: ClassVar[str]
    summary: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()
    requirements: ClassVar[Requirements] = Requirements()

    def __init__(self, **options: Any) -> None:
        self.settings = self.resolve_options(options)

    @classmethod
    def resolve_options(cls, given: Mapping[str, Any]) -> dict[str, Any]:
        """Defaults overlaid with ``given``; an unknown or badly typed option is a ValueError."""
        valid = {o.name: o for o in cls.options}
        unknown = sorted(set(given) - set(valid))
        if unknown:
            listed = ", ".join(f"{o.name} ({o.type.__name__}, default {o.default!r})" for o in cls.options) or "(none)"
            raise ValueError(f"unknown option(s) {', '.join(map(repr, unknown))} for segmenter {cls.name!r}; "
                             f"valid options: {listed}")
        return {name: (opt.coerce(given[name], cls.name) if name in given else opt.default)
                for name, opt in valid.items()}

    # ------------------------------------------------------------------ API
    def segment(self, image: np.ndarray, view: str, query: Query,
                extras: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """Bool mask (H, W) of ``query.object`` in ``image`` (uint8 RGB (H, W, 3)) seen from ``view``;
        all False when the object is not in view."""
        image = check_image(image, view)
        query = self._check_query(query)
        needed = self._check_extras(extras, image.shape[:2], batched=False)
        mask = self._segment(image, view, query, needed)
        return self._check_mask(mask, image.shape[:2])

    def segment_batch(self, images: np.ndarray, view: str, query: Query,
                      extras: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """Bool masks (N, H, W) of one query in a batch (N, H, W, 3) of one view; extras are (N, H, W).
        Equals ``segment`` applied image by image."""
        images = check_image(images, view, batched=True)
        query = self._check_query(query)
        needed = self._check_extras(extras, images.shape[:3], batched=True)
        masks = self._segment_batch(images, view, query, needed)
        return self._check_mask(masks, images.shape[:3])

    def identity(self) -> dict[str, Any]:
        """What determines this segmenter's masks (name and settings), e.g. to key a cache of masks."""
        return {"name": self.name, **self.settings}

    def label(self) -> str:
        """A row label for tables: the name, non-default settings, and "(privileged)" where it applies."""
        changed = [f"{o.name}={self.settings[o.name]}" for o in self.options if self.settings[o.name] != o.default]
        text = self.name + (f" [{', '.join(changed)}]" if changed else "")
        return text + (" (privileged)" if self.requirements.privileged else "")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.settings.items())
        return f"{type(self).__name__}({args})"

    # ------------------------------------------------------------ backends
    @abstractmethod
    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        """One validated image -> bool mask (H, W)."""

    def _segment_batch(self, images: np.ndarray, view: str, query: Query,
                       extras: Mapping[str, np.ndarray]) -> np.ndarray:
        out = np.zeros(images.shape[:3], dtype=bool)
        for i in range(len(images)):
            out[i] = self._segment(images[i], view, query, {k: v[i] for k, v in extras.items()})
        return out

    # ----------------------------------------------------------- checking
    @staticmethod
    def _check_query(query: Any) -> Query:
        if not isinstance(query, Query):
            raise ValueError(f"query must be a segmenters.Query, got {type(query).__name__} {query!r}")
        return query

    def _check_extras(self, extras: Mapping[str, np.ndarray] | None, shape: tuple[int, ...],
                      batched: bool) -> dict[str, np.ndarray]:
        extras = dict(extras or {})
        missing = [k for k in self.requirements.inputs if k not in extras]
        if missing:
            raise ValueError(f"segmenter {self.name!r} needs extras {', '.join(map(repr, missing))} "
                             f"(per-image arrays of shape {'(N, H, W)' if batched else '(H, W)'}); "
                             f"got {sorted(extras) or 'none'}")
        out = {}
        for k in self.requirements.inputs:
            arr = np.asarray(extras[k])
            if arr.shape != tuple(shape):
                raise ValueError(f"extras[{k!r}] must have shape {tuple(shape)} to match the image, got {arr.shape}")
            out[k] = arr
        return out

    def _check_mask(self, mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        mask = np.asarray(mask)
        if mask.shape != tuple(shape) or mask.dtype != bool:
            raise RuntimeError(f"segmenter {self.name!r} returned a {mask.dtype} mask of shape {mask.shape}; "
                               f"the interface promises bool {tuple(shape)}")
        return mask
