"""Segmenters by name: ``get_segmenter("hsv", params=...)``, ``list_segmenters()``, ``describe(name)``.

Backends are registered as ``"module:Class"`` strings and imported on first use, so listing the
choices never imports a heavy library. A new backend subclasses ``segmenters.base.Segmenter``,
declares its ``options`` and ``requirements``, and adds one ``register`` line (here, or from its
own package).
"""

from __future__ import annotations

import importlib
from typing import Any

from segmenters.base import Segmenter

_REGISTRY: dict[str, str] = {
    "fastsam": "segmenters.fastsam:FastSAMSegmenter",
    "grounded": "segmenters.grounded:GroundedSegmenter",
    "hsv": "segmenters.hsv:HSVSegmenter",
    "oracle": "segmenters.oracle:OracleSegmenter",
}


def register(name: str, target: str | type[Segmenter], *, replace: bool = False) -> None:
    """Make ``name`` buildable: ``target`` is a Segmenter subclass or its ``"module:Class"`` path."""
    if not name or not name.replace("_", "").isalnum():
        raise ValueError(f"segmenter name {name!r} must be letters, digits and underscores")
    if name in _REGISTRY and not replace:
        raise ValueError(f"segmenter {name!r} is already registered ({_REGISTRY[name]}); pass replace=True")
    if isinstance(target, type):
        target = f"{target.__module__}:{target.__qualname__}"
    _REGISTRY[name] = target


def list_segmenters() -> list[str]:
    """Names that ``get_segmenter`` accepts, sorted."""
    return sorted(_REGISTRY)


def segmenter_class(name: str) -> type[Segmenter]:
    """The class registered under ``name``; an unknown name is a ValueError listing the choices."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown segmenter {name!r}; choose one of: {', '.join(list_segmenters())}")
    module, _, attr = _REGISTRY[name].partition(":")
    cls = getattr(importlib.import_module(module), attr)
    if not (isinstance(cls, type) and issubclass(cls, Segmenter)):
        raise TypeError(f"{_REGISTRY[name]} (registered as {name!r}) is not a segmenters.base.Segmenter")
    return cls


def get_segmenter(name: str, **options: Any) -> Segmenter:
    """Build the segmenter ``name`` with ``options`` (validated against the ones it declares)."""
    return segmenter_class(name)(**options)


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """``"hsv"`` or ``"hsv:positional=false,params=my.json"`` -> (name, {option: text}) (sim.specs' grammar;
    the ``:`` between options of earlier specs, ``hsv:positional=false:params=my.json``, reads the same)."""
    from sim.specs import parse_spec as parse

    return parse(spec, "segmenter spec")


def from_spec(spec: str) -> Segmenter:
    """Build a segmenter from a CLI spec such as ``"hsv:positional=false"`` (values parsed by type)."""
    name, options = parse_spec(spec)
    return get_segmenter(name, **options)


def describe(name: str) -> str:
    """A few lines for ``--help`` and errors: summary, options with types and defaults, requirements."""
    cls = segmenter_class(name)
    r = cls.requirements
    lines = [f"{name}: {cls.summary}"]
    for o in cls.options:
        choices = f"; one of {', '.join(map(str, o.choices))}" if o.choices else ""
        lines.append(f"  {o.name} ({o.type.__name__}, default {o.default!r}{choices}): {o.help}")
    needs = [f"device {r.device}"]
    if r.weights:
        needs.append("weights: " + ", ".join(r.weights))
    if r.inputs:
        needs.append("per-image inputs: " + ", ".join(r.inputs))
    if r.packages:
        needs.append("packages: " + ", ".join(r.packages))
    if r.privileged:
        needs.append("PRIVILEGED (reads simulator ground truth)")
    lines.append("  needs: " + "; ".join(needs))
    return "\n".join(lines)
