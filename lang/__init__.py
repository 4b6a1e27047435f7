"""Language: instruction sets, sentence encoders, fine-tuning and the K-Means instruction router.

    from lang import get_router
    router = get_router()                # fine-tuned MiniLM, built on first use, then cached
    task, confidence = router.route("pull the drawer open")   # -> ("open_drawer", 1.0)

See lang/README.md. Heavy libraries (torch, sentence-transformers, scikit-learn) load lazily.
"""

from lang.build import RouterSettings, get_router
from lang.encoders import DEFAULT_ENCODER, load_encoder
from lang.finetune import FinetuneConfig
from lang.router import UNKNOWN, InstructionRouter, Route

__all__ = ["DEFAULT_ENCODER", "FinetuneConfig", "InstructionRouter", "Route", "RouterSettings", "UNKNOWN",
           "get_router", "load_encoder"]
