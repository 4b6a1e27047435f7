"""The learned baseline's settings: the architecture and the training recipe (no torch import), and
the format tag of the files policy.tools.train_lcbc writes."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

FORMAT = "lcbc-v1"  # of the weights and checkpoint files policy.tools.train_lcbc writes


@dataclass(frozen=True)
class LCBCConfig:
    """The architecture and the training recipe; stored in each checkpoint."""

    static_size: int = 64          # static camera resized to static_size^2 (from 200^2)
    gripper_size: int = 64         # gripper camera resized (from 84^2)
    channels: tuple[int, ...] = (32, 64, 64, 128)  # conv blocks, each stride 2
    keypoints: int = 32            # spatial-softmax keypoints per view
    hidden: int = 512
    chunk: int = 10                # actions predicted per query (ACT-style chunks)
    mixtures: int = 0              # 0: one chunk regressed with L1; k >= 1: a mixture of k diagonal
                                   # Gaussians over the chunk (negative log-likelihood; acting takes the
                                   # mean of the most probable component)
    lang_dim: int = 384            # sentence embedding size (all-MiniLM-L6-v2)
    obs_dim: int = 15              # robot_obs
    dropout: float = 0.1
    # training recipe
    lr: float = 3e-4
    weight_decay: float = 1e-4
    batch: int = 64
    steps: int = 20_000
    shift: int = 4                 # random-shift augmentation (pixels, at the resized size)
    gripper_weight: float = 0.1    # weight of the gripper's BCE beside the L1 of the rest
    paraphrase: bool = True        # train on every train phrasing of a window's task, not its one annotation
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        for name in ("static_size", "gripper_size", "keypoints", "hidden", "chunk", "lang_dim", "obs_dim", "batch",
                     "steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"LCBCConfig.{name} must be >= 1, got {getattr(self, name)}")
        if int(self.mixtures) < 0:
            raise ValueError(f"LCBCConfig.mixtures must be 0 (L1 head) or >= 1 (components), got {self.mixtures}")
        if not self.channels:
            raise ValueError("LCBCConfig.channels must name at least one block")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"LCBCConfig.dropout must be in [0, 1), got {self.dropout}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LCBCConfig":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown LCBCConfig field(s) {unknown}; known: {', '.join(sorted(names))}")
        return cls(**d)

    @classmethod
    def parse(cls, spec: str) -> "LCBCConfig":
        """``chunk=10,static_size=96,channels=32-64-64-128`` -> a config (defaults elsewhere)."""
        from sim.specs import parse_bool, parse_options

        base = cls().as_dict()
        for key, val in parse_options(spec, "LCBC").items():
            if key not in base:
                raise ValueError(f"bad LCBC option '{key}={val}'; give key=value with a key of: {', '.join(base)}")
            cur = base[key]
            if isinstance(cur, bool):
                base[key] = parse_bool(val, f"LCBC option {key}")
            elif isinstance(cur, list):
                base[key] = [int(x) for x in val.split("-")]
            else:
                base[key] = type(cur)(val)
        return cls.from_dict(base)
