"""Spelling repair before routing: mistyped words put back to the train phrasings' words.

    speller = Speller.from_instructions(load_train())
    speller.correct("tunr teh light off")      # 'turn the light off'
    speller.correct("pushthe red block left")  # 'push the red block left'

Only word tokens (runs of letters) change; spaces, digits, punctuation and case of the words that
stay are kept, so a cleanly typed instruction comes back unchanged and is embedded exactly as
before. The sentence encoder is uncased, so shouting needs no repair. Per word, in order:

1. a word of the train phrasings' vocabulary stays;
2. a word that splits into two or more vocabulary words (``thedrawer``, ``youopenthe``) is split
   (``split_joined``), the split with the fewest pieces, then the most frequent pieces;
3. a real English word (a whole word of the base encoder's WordPiece vocabulary) that is not in
   the train vocabulary stays (``keep_english``): "sandwich" is not a misspelt "switch", so
   out-of-domain sentences keep their words and the gate still sees them as unrelated;
4. otherwise the nearest vocabulary word by optimal-string-alignment distance (a swap of two
   neighbouring letters counts one edit; rapidfuzz), within ``max_edits`` for the word's length,
   the most frequent on a tie, replaces it; with none that near it stays as typed.

With ``context`` (the default), the train phrasings' word pairs rank equally near words and repair
an English word a near word would pair with (``pin block`` -> ``pink block``). The router's
settings (``lang.build.RouterSettings.spelling``: these defaults but ``keep_english=False``) were
chosen by cross-validation on the train phrasings alone (``python -m lang.tools.typo_select``,
results/lang/typo_selection.md, stage 2).
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Mapping

_WORD = re.compile(r"[A-Za-z]+")
#: a piece of one or two letters splits off a joined word only when the train phrasings use it this
#: often ("a", "to", "on", "up"), so ``drawre`` is not read as ``draw re``
SHORT_PIECE_MIN_COUNT = 10


@dataclass(frozen=True)
class SpellerSettings:
    """What changes a repair. ``max_edits``: the edits allowed for words of length 1-3, 4-5 and
    6 or more (0 turns correction off for that length)."""

    max_edits: tuple[int, int, int] = (1, 1, 2)
    split_joined: bool = True
    keep_english: bool = True
    first_letter: bool = True  # on a tie, prefer a word with the typed first letter
    #: use the train phrasings' word pairs: among equally near words prefer one that follows the word
    #: before it or precedes the one after it in some train phrasing; and repair an English word that is
    #: not in the vocabulary when a word within one edit of it does that (``pin block`` -> ``pink block``)
    context: bool = True
    #: with ``context``, also repair a word that *is* in the vocabulary when the train phrasings never
    #: follow the word before it with it, but do with a vocabulary word that differs from it by one
    #: dropped letter or two swapped ones (``turn of the light`` -> ``turn off the light``: a typing
    #: error that made another real word)
    context_vocab: bool = False

    def __post_init__(self) -> None:
        if len(self.max_edits) != 3 or any((not isinstance(k, int)) or k < 0 or k > 3 for k in self.max_edits):
            raise ValueError(f"max_edits must be three integers in 0..3 (lengths 1-3, 4-5, 6+), got {self.max_edits!r}")

    def edits_for(self, n: int) -> int:
        return self.max_edits[0] if n <= 3 else self.max_edits[1] if n <= 5 else self.max_edits[2]

    @classmethod
    def from_dict(cls, d: Mapping) -> "SpellerSettings":
        return cls(max_edits=tuple(d["max_edits"]), split_joined=bool(d["split_joined"]),
                   keep_english=bool(d["keep_english"]), first_letter=bool(d.get("first_letter", True)),
                   context=bool(d.get("context", False)), context_vocab=bool(d.get("context_vocab", False)))

    def as_dict(self) -> dict:
        d = {"max_edits": list(self.max_edits), "split_joined": self.split_joined, "keep_english": self.keep_english,
             "first_letter": self.first_letter, "context": self.context}
        if self.context_vocab:  # only when set, so that routers fitted before the field existed keep their keys
            d["context_vocab"] = True
        return d


def _dropped_or_swapped(typed: str, word: str) -> bool:
    """Whether ``typed`` is ``word`` with one letter dropped, or with two neighbouring letters swapped."""
    if len(word) == len(typed) + 1:
        return any(word[:i] + word[i + 1:] == typed for i in range(len(word)))
    if len(word) == len(typed):
        diff = [i for i in range(len(word)) if word[i] != typed[i]]
        return len(diff) == 2 and diff[1] == diff[0] + 1 and word[diff[0]] == typed[diff[1]] \
            and word[diff[1]] == typed[diff[0]]
    return False


def vocabulary(texts: Iterable[str]) -> Counter:
    """Lower-cased word tokens of ``texts`` with their counts."""
    return Counter(w.lower() for t in texts for w in _WORD.findall(t))


def word_pairs(texts: Iterable[str]) -> frozenset[tuple[str, str]]:
    """Neighbouring lower-cased word tokens of ``texts``."""
    out = set()
    for t in texts:
        words = [w.lower() for w in _WORD.findall(t)]
        out.update(zip(words, words[1:]))
    return frozenset(out)


@lru_cache(maxsize=4)
def english_words(vocab_file: str | None = None) -> frozenset[str]:
    """Whole alphabetic words of a WordPiece ``vocab.txt`` (default: the base MiniLM's), about 21,700."""
    if vocab_file is None:
        from lang.encoders import DEFAULT_ENCODER, resolve_encoder

        vocab_file = str(resolve_encoder(DEFAULT_ENCODER)[1] / "vocab.txt")
    words = Path(vocab_file).read_text(encoding="utf-8").split("\n")
    return frozenset(w for w in (x.strip() for x in words) if w.isascii() and w.isalpha())


@dataclass
class Speller:
    """Repairs words against ``vocab`` (word -> count); see the module docstring."""

    vocab: Mapping[str, int]
    english: frozenset[str] = frozenset()
    settings: SpellerSettings = SpellerSettings()
    pairs: frozenset[tuple[str, str]] = frozenset()  # the train phrasings' neighbouring words (``context``)
    _words: list[str] = field(init=False, repr=False)
    _memo: dict[str, str] = field(init=False, repr=False, default_factory=dict)
    _pair_memo: dict[str, str | None] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        # most frequent first, so the first of equally near candidates is the most frequent
        self._words = sorted(self.vocab, key=lambda w: (-self.vocab[w], w))
        self._longest = max((len(w) for w in self._words), default=0)

    @classmethod
    def from_instructions(cls, instructions: Mapping[str, list[str]], settings: SpellerSettings = SpellerSettings(),
                          english: frozenset[str] | None = None) -> "Speller":
        """A speller over the words of ``{task: [phrasing, ...]}`` (the train set)."""
        if english is None:
            english = english_words() if settings.keep_english else frozenset()
        texts = [p for ps in instructions.values() for p in ps]
        return cls(vocabulary(texts), english, settings, word_pairs(texts) if settings.context else frozenset())

    # ------------------------------------------------------------------ words
    def _split(self, w: str) -> list[str] | None:
        """``w`` as two or more vocabulary words: fewest pieces, then the highest least-frequent piece."""
        n = len(w)
        best: list[tuple[int, int, list[str]] | None] = [None] * (n + 1)
        best[0] = (0, 10**9, [])
        for i in range(1, n + 1):
            for j in range(max(0, i - self._longest), i):
                if best[j] is None:
                    continue
                piece = w[j:i]
                if self.vocab.get(piece, 0) < (1 if len(piece) >= 3 else SHORT_PIECE_MIN_COUNT):
                    continue
                pieces, least, words = best[j]
                cand = (pieces + 1, min(least, self.vocab[piece]), words + [piece])
                if best[i] is None or (cand[0], -cand[1]) < (best[i][0], -best[i][1]):
                    best[i] = cand
        return best[n][2] if best[n] is not None and best[n][0] >= 2 else None

    def _nearest(self, w: str, k: int | None = None, prev: str | None = None, nxt: str | None = None,
                 need_context: bool = False) -> str | None:
        """The nearest vocabulary word within ``k`` edits (default: the edits allowed for its length);
        among equally near ones (``context``) one that pairs with a neighbour in the train phrasings, then
        a word with the same letters (a swap), then (``first_letter``) one with the same first letter
        (the first is rarely the one mistyped), then the most frequent. ``need_context``: only a word
        that pairs with a neighbour."""
        k = self.settings.edits_for(len(w)) if k is None else k
        if k == 0:
            return None
        from rapidfuzz.distance import OSA
        from rapidfuzz.process import extract

        hits = extract(w, self._words, scorer=OSA.distance, score_cutoff=k, limit=None)
        paired = (lambda c: (prev, c) in self.pairs or (c, nxt) in self.pairs) if self.settings.context else None
        if need_context:
            hits = [h for h in hits if paired and paired(h[0])]
        if not hits:
            return None
        letters = sorted(w)
        first = self.settings.first_letter
        return min(hits, key=lambda h: (h[1], bool(paired) and not paired(h[0]), sorted(h[0]) != letters,
                                        first and h[0][0] != w[0], -self.vocab[h[0]], h[0]))[0]

    def correct_word(self, word: str) -> str:
        """The repair of one word token (see the module docstring); the word itself when none applies."""
        low = word.lower()
        if low in self._memo:
            out = self._memo[low]
        else:
            out = low
            if low not in self.vocab:
                pieces = self._split(low) if self.settings.split_joined else None
                if pieces:
                    out = " ".join(pieces)
                elif not (self.settings.keep_english and low in self.english):
                    out = self._nearest(low) or low
            self._memo[low] = out
        return word if out == low else out

    def _vocab_in_context(self, prev: str, low: str, word: str) -> str:
        """A vocabulary word ``low`` after ``prev``: itself when the train phrasings have that pair, else
        the most frequent vocabulary word they do follow ``prev`` with that ``low`` could be typed for
        by dropping one of its letters or swapping two neighbouring ones (if any)."""
        if (prev, low) in self.pairs:
            return word
        key = f"{prev} {low}"
        if key not in self._pair_memo:
            from rapidfuzz.distance import OSA
            from rapidfuzz.process import extract

            hits = [h[0] for h in extract(low, self._words, scorer=OSA.distance, score_cutoff=1, limit=None)
                    if h[0] != low and (prev, h[0]) in self.pairs and _dropped_or_swapped(low, h[0])]
            self._pair_memo[key] = min(hits, key=lambda c: (-self.vocab[c], c)) if hits else None
        best = self._pair_memo[key]
        return word if best is None else best

    def cache_clear(self) -> None:
        """Forget the repairs made so far (they are memoised per word)."""
        self._memo.clear()
        self._pair_memo.clear()

    def correct(self, text: str) -> str:
        """``text`` with each mistyped word repaired; the rest kept as typed."""
        if not self.settings.context:
            return _WORD.sub(lambda m: self.correct_word(m.group()), text)
        spans = list(_WORD.finditer(text))
        first = [self.correct_word(m.group()) for m in spans]  # without context
        out = list(first)
        for i, m in enumerate(spans):
            low = m.group().lower()
            if low in self.vocab:
                if self.settings.context_vocab and i:
                    prev = first[i - 1].lower().split()[-1]
                    out[i] = self._vocab_in_context(prev, low, m.group())
                continue
            prev = first[i - 1].lower().split()[-1] if i else None
            nxt = first[i + 1].lower().split()[0] if i + 1 < len(spans) else None
            if " " in first[i]:
                continue  # a joined word, split
            if first[i] == m.group():  # kept: an English word, or nothing near
                if self.settings.keep_english and low in self.english:
                    out[i] = self._nearest(low, 1, prev, nxt, need_context=True) or m.group()
            else:  # repaired: re-rank the equally near words by their neighbours
                out[i] = self._nearest(low, None, prev, nxt) or first[i]
        pieces, at = [], 0
        for m, word in zip(spans, out):
            pieces += [text[at:m.start()], word]
            at = m.end()
        return "".join(pieces) + text[at:]
