"""Instruction embeddings for the learned baseline: the sentence encoder (all-MiniLM-L6-v2, not the
router's fine-tuned one), and the table of train phrasings a training window is conditioned on."""

from __future__ import annotations

import numpy as np

ENCODER = "minilm"


class PhraseTable:
    """task -> embeddings of its train phrasings, and each window annotation's embedding.

    ``of(window, rng)``: with ``paraphrase`` a random train phrasing of the window's task (every
    phrasing the router trains on is a way to say it), else the window's own annotation."""

    def __init__(self, windows, paraphrase: bool = True, encoder=None, train_path=None) -> None:
        from lang.instructions import TRAIN_PATH, load_instructions

        enc = encoder or load_encoder()
        self.identity = enc.identity
        train = load_instructions(train_path or TRAIN_PATH)
        self.paraphrase = paraphrase
        self.by_task = {t: enc.encode(list(p)) for t, p in train.items()}
        anns = sorted({w.instruction for w in windows})
        self.by_text = dict(zip(anns, enc.encode(anns)))
        missing = sorted({w.task for w in windows} - set(self.by_task))
        if paraphrase and missing:
            raise ValueError(f"no train phrasings of task(s) {missing} in {train_path or TRAIN_PATH}")

    def of(self, window, rng: np.random.Generator) -> np.ndarray:
        if self.paraphrase:
            e = self.by_task[window.task]
            return e[int(rng.integers(len(e)))]
        return self.by_text[window.instruction]


def load_encoder():
    from lang.encoders import load_encoder as load

    return load(ENCODER, num_threads=None)
