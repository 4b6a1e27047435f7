"""The learned baseline: language-conditioned behaviour cloning (LCBC) on the same windows the
search policy searches.

Library: ``model`` (the network and its config), ``features`` (what it sees of an observation),
``data`` (training batches from a data set's windows), ``lang_table`` (instruction embeddings),
``policy`` (``LCBCPolicy``, a ``policy.base.Policy``). Training: ``python -m policy.tools.train_lcbc``.
"""

from policy.lcbc.model import LCBCConfig

__all__ = ["LCBCConfig"]
