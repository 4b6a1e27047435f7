"""The learned baseline: language-conditioned behaviour cloning (LCBC) on the same windows the
search policy searches.

Library: ``config`` (its settings), ``model`` (the network), ``features`` (what it sees of an observation),
``data`` (training batches from a data set's windows), ``lang_table`` (instruction embeddings),
``policy`` (``LCBCPolicy``, a ``policy.base.Policy``). Training: ``python -m policy.tools.train_lcbc``.
"""

from policy.lcbc.config import LCBCConfig

__all__ = ["LCBCConfig"]
