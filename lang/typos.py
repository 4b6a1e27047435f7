"""Seeded typing errors: the corruption that defines the mistyped held-out sets.

    corrupt("open the drawer", "swap", 2, seed=0)      # 'opne the darwer' (one error per word where it can)
    corrupted_set({"open_drawer": ["open the drawer"]}, "drop", 1, seed=0)

Six kinds (``KINDS``), each error one edit of a sentence:

- ``swap``: two neighbouring letters of a word change places (``drawer`` -> ``darwer``);
- ``drop``: a letter of a word is left out (``drawer`` -> ``drwer``);
- ``double``: a letter of a word is typed twice (``drawer`` -> ``drawwer``);
- ``neighbour``: a letter is replaced by a key next to it on a QWERTY keyboard (``drawer`` -> ``dtawer``);
- ``join``: the space between two words is left out (``the drawer`` -> ``thedrawer``);
- ``case_punct``: capitals and punctuation: the whole sentence shouted, a word in capitals, the
  punctuation dropped, or a stray mark added (``!!``, ``?``, ``,``, ``.``).

Letter errors go to words of three or more letters, a different word for each error while there
are enough (a short sentence may take two errors in one word). The random choices come from
``random.Random`` seeded by the seed, the kind, the count and the sentence itself, so a sentence's
corruption does not depend on which other sentences are in the set, and the same seed gives the
same sets on every machine. Which seed defines which held-out set is written in
``lang/data/README`` (``lang.data``'s docstring) and in results/clustering.md.
"""

from __future__ import annotations

import hashlib
import random
import re
from typing import Mapping

KINDS: tuple[str, ...] = ("swap", "drop", "double", "neighbour", "join", "case_punct")
LETTER_KINDS = ("swap", "drop", "double", "neighbour")

_ROWS = ("qwertyuiop", "asdfghjkl", "zxcvbnm")
_OFFSETS = (0.0, 0.25, 0.75)  # each row's shift to the right on a staggered keyboard


def _neighbours() -> dict[str, str]:
    pos = {c: (r, i + _OFFSETS[r]) for r, row in enumerate(_ROWS) for i, c in enumerate(row)}
    return {c: "".join(d for d, (r2, x2) in pos.items() if d != c and abs(r2 - r) <= 1 and abs(x2 - x) <= 1.0)
            for c, (r, x) in pos.items()}


NEIGHBOURS: dict[str, str] = _neighbours()
_WORD = re.compile(r"[A-Za-z]+")


def _rng(text: str, kind: str, n: int, seed: int) -> random.Random:
    digest = hashlib.sha256(f"{seed}\0{kind}\0{n}\0{text}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


def _check(kind: str, n: int) -> None:
    if kind not in KINDS:
        raise ValueError(f"unknown typo kind {kind!r}; choose one of: {', '.join(KINDS)}")
    if n < 0:
        raise ValueError(f"the number of errors must be >= 0, got {n}")


def _letter_edit(word: str, kind: str, rng: random.Random) -> str:
    if kind == "swap":
        spots = [i for i in range(len(word) - 1) if word[i].lower() != word[i + 1].lower()]
        if not spots:
            return word
        i = rng.choice(spots)
        return word[:i] + word[i + 1] + word[i] + word[i + 2:]
    i = rng.randrange(len(word))
    if kind == "drop":
        return word[:i] + word[i + 1:]
    if kind == "double":
        return word[:i + 1] + word[i] + word[i + 1:]
    keys = NEIGHBOURS.get(word[i].lower(), "")
    if not keys:
        return word
    c = rng.choice(keys)
    return word[:i] + (c.upper() if word[i].isupper() else c) + word[i + 1:]


def _letter_errors_distinct(text: str, kind: str, n: int, rng: random.Random) -> str:
    """``n`` letter errors, on ``n`` different words while the sentence has enough of them."""
    spans = [(m.start(), m.end()) for m in _WORD.finditer(text) if len(m.group()) >= 3]
    if not spans:
        return text
    picks = rng.sample(range(len(spans)), min(n, len(spans)))
    picks += [rng.randrange(len(spans)) for _ in range(n - len(picks))]
    # edit from the right so the earlier spans stay valid; a word picked twice is edited twice in place
    for idx in sorted(set(picks), reverse=True):
        a, b = spans[idx]
        word = text[a:b]
        for _ in range(picks.count(idx)):
            word = _letter_edit(word, kind, rng)
        text = text[:a] + word + text[b:]
    return text


def _join(text: str, n: int, rng: random.Random) -> str:
    for _ in range(n):
        gaps = [m.start() for m in re.finditer(r"(?<=[A-Za-z]) (?=[A-Za-z])", text)]
        if not gaps:
            break
        i = rng.choice(gaps)
        text = text[:i] + text[i + 1:]
    return text


_MARKS = ("!!", "?", ",", ".")


def _case_punct(text: str, n: int, rng: random.Random) -> str:
    ops = ["shout", "word_caps", "no_punct", "mark"]
    if not re.search(r"[^\w\s]", text):
        ops.remove("no_punct")
    chosen = rng.sample(ops, min(n, len(ops)))
    chosen += [rng.choice(["word_caps", "mark"]) for _ in range(n - len(chosen))]
    for op in chosen:
        if op == "shout":
            text = text.upper()
        elif op == "word_caps":
            words = list(_WORD.finditer(text))
            if words:
                m = rng.choice(words)
                text = text[:m.start()] + m.group().upper() + text[m.end():]
        elif op == "no_punct":
            text = re.sub(r"\s+", " ", re.sub(r"[^\w\s'-]", "", text)).strip()
        else:
            mark = rng.choice(_MARKS)
            gaps = [m.end() for m in _WORD.finditer(text)]
            i = rng.choice(gaps) if gaps and mark in (",", ".") else len(text.rstrip())
            text = text[:i] + mark + text[i:]
    return text


def corrupt(text: str, kind: str, n: int, *, seed: int = 0) -> str:
    """``text`` with ``n`` typing errors of ``kind`` (``KINDS``), the same for the same arguments."""
    _check(kind, n)
    if n == 0:
        return text
    rng = _rng(text, kind, n, seed)
    if kind in LETTER_KINDS:
        return _letter_errors_distinct(text, kind, n, rng)
    if kind == "join":
        return _join(text, n, rng)
    return _case_punct(text, n, rng)


def corrupted_set(instructions: Mapping[str, list[str]], kind: str, n: int, *, seed: int = 0) -> dict[str, list[str]]:
    """Every phrasing of ``{task: [phrasing, ...]}`` with ``n`` errors of ``kind``, in the same order.
    A corruption that leaves a phrasing unchanged (no word long enough, no gap to join) keeps it."""
    _check(kind, n)
    return {task: [corrupt(p, kind, n, seed=seed) for p in ps] for task, ps in instructions.items()}
