"""The one grammar of option specs (standard library only, so that every layer reads it the same way).

A spec is ``NAME`` or ``NAME:KEY=VALUE,KEY=VALUE``: a segmenter (``hsv:positional=false``), a search
preset (``ours:switch_margin=0.2``), a policy configuration, a shift (``noise:1``). Booleans are
written ``true`` or ``false``; ``1``/``0`` and ``yes``/``no``, spellings of earlier runs, are still
read. Errors name the bad value and the valid choices, in one format: ``<what> <key>=<value>: ...``.
"""

from __future__ import annotations

BOOLEANS = {"true": True, "false": False}
#: spellings of earlier runs (results/ holds specs written with them), read as their booleans
OLD_BOOLEANS = {"1": True, "0": False, "yes": True, "no": False}


def parse_bool(text, what: str = "value") -> bool:
    """``true`` / ``false`` (any case; ``1``/``0``, ``yes``/``no`` of earlier specs too); else a ValueError
    ``<what>=<text> must be true or false``."""
    if isinstance(text, bool):
        return text
    word = str(text).strip().lower()
    if word in BOOLEANS:
        return BOOLEANS[word]
    if word in OLD_BOOLEANS:
        return OLD_BOOLEANS[word]
    raise ValueError(f"{what}={text!r} must be true or false")


def parse_options(text: str, what: str = "spec") -> dict[str, str]:
    """``KEY=VALUE,KEY=VALUE`` -> {key: text}; an item without ``=`` or a key given twice is a ValueError.
    ``:`` between options, as segmenter specs of earlier runs wrote them, is read as ``,``."""
    out: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in text.replace(":", ",").split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"{what} option {item!r} is not KEY=VALUE (options are separated by commas)")
        if key in out:
            raise ValueError(f"{what} option {key} is given twice")
        out[key] = value.strip()
    return out


def parse_spec(text: str, what: str = "spec", positional: str | None = None) -> tuple[str, dict[str, str]]:
    """``NAME`` or ``NAME:KEY=VALUE,KEY=VALUE`` -> (name, {key: text}). ``positional``: the key that a bare
    value after the name stands for (a shift's ``noise:1`` is ``noise:severity=1``)."""
    name, _, rest = str(text).strip().partition(":")
    name = name.strip()
    if not name:
        raise ValueError(f"bad {what} {text!r}: expected NAME[:KEY=VALUE,...]")
    rest = rest.strip()
    if positional and rest and "=" not in rest:
        return name, {positional: rest}
    try:
        return name, parse_options(rest, what)
    except ValueError as e:
        raise ValueError(f"bad {what} {text!r}: expected NAME[:KEY=VALUE,...] ({e})") from None


def format_spec(name: str, options: dict | None = None) -> str:
    """The canonical spelling: ``NAME:KEY=VALUE,KEY=VALUE`` (booleans as true / false)."""
    if not options:
        return name
    text = lambda v: str(v).lower() if isinstance(v, bool) else str(v)  # noqa: E731
    return name + ":" + ",".join(f"{k}={text(v)}" for k, v in options.items())
