"""The network of the learned baseline: two small convolutional encoders (static and gripper
camera) whose blocks are FiLM-conditioned on the instruction's sentence embedding, a spatial
softmax per view, the proprioception, and a head that predicts a chunk of relative actions.

    net = LCBCNet(LCBCConfig())
    cont, grip = net(static, gripper, robot_obs, lang)   # (B, chunk, 6) in [-1, 1], (B, chunk) logits

Inputs: ``static`` (B, 3, S, S) and ``gripper`` (B, 3, G, G) float images in [0, 1];
``robot_obs`` (B, 15) already normalised; ``lang`` (B, d) the instruction's embedding.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class LCBCConfig:
    """The architecture and the training recipe; stored in each checkpoint."""

    static_size: int = 64          # static camera resized to static_size^2 (from 200^2)
    gripper_size: int = 64         # gripper camera resized (from 84^2)
    channels: tuple[int, ...] = (32, 64, 64, 128)  # conv blocks, each stride 2
    keypoints: int = 32            # spatial-softmax keypoints per view
    hidden: int = 512
    chunk: int = 10                # actions predicted per query (ACT-style chunks)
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
        base = cls().as_dict()
        for part in filter(None, (p.strip() for p in spec.split(","))):
            key, sep, val = part.partition("=")
            if not sep or key not in base:
                raise ValueError(f"bad LCBC option {part!r}; give key=value with a key of: {', '.join(base)}")
            cur = base[key]
            if isinstance(cur, bool):
                if val.lower() not in ("true", "false"):
                    raise ValueError(f"LCBC option {key} takes true or false, got {val!r}")
                base[key] = val.lower() == "true"
            elif isinstance(cur, list):
                base[key] = [int(x) for x in val.split("-")]
            else:
                base[key] = type(cur)(val)
        return cls.from_dict(base)


class FiLMBlock(nn.Module):
    """conv 3x3 stride 2 -> GroupNorm -> FiLM(lang) -> ReLU."""

    def __init__(self, cin: int, cout: int, lang_dim: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3, stride=2, padding=1)
        self.norm = nn.GroupNorm(min(8, cout), cout)
        self.film = nn.Linear(lang_dim, 2 * cout)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, x: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.film(lang).chunk(2, dim=-1)
        h = self.norm(self.conv(x))
        return F.relu(h * (1 + gamma[..., None, None]) + beta[..., None, None])


class SpatialSoftmax(nn.Module):
    """Per keypoint channel, the expected (x, y) of a softmax over the feature map: (B, 2K)."""

    def __init__(self, cin: int, keypoints: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(cin, keypoints, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.proj(x)
        b, k, hh, ww = h.shape
        p = torch.softmax(h.flatten(2), dim=-1).view(b, k, hh, ww)
        ys = torch.linspace(-1, 1, hh, device=x.device)
        xs = torch.linspace(-1, 1, ww, device=x.device)
        return torch.cat([(p.sum(2) * xs).sum(-1), (p.sum(3) * ys).sum(-1)], dim=-1)


class ViewEncoder(nn.Module):
    def __init__(self, cfg: LCBCConfig) -> None:
        super().__init__()
        chans = (3, *cfg.channels)
        self.blocks = nn.ModuleList(FiLMBlock(a, b, cfg.lang_dim) for a, b in zip(chans[:-1], chans[1:]))
        self.keys = SpatialSoftmax(chans[-1], cfg.keypoints)
        self.pool = nn.Linear(chans[-1], cfg.keypoints)  # a global-average summary beside the keypoints

    def forward(self, img: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        h = img * 2 - 1
        for blk in self.blocks:
            h = blk(h, lang)
        return torch.cat([self.keys(h), self.pool(h.mean((2, 3)))], dim=-1)


class LCBCNet(nn.Module):
    def __init__(self, cfg: LCBCConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.static = ViewEncoder(cfg)
        self.gripper = ViewEncoder(cfg)
        self.lang = nn.Sequential(nn.Linear(cfg.lang_dim, 128), nn.ReLU())
        self.obs = nn.Sequential(nn.Linear(cfg.obs_dim, 64), nn.ReLU())
        width = 2 * 3 * cfg.keypoints + 128 + 64
        self.head = nn.Sequential(
            nn.Linear(width, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.chunk * 7))

    def forward(self, static, gripper, robot_obs, lang):
        z = torch.cat([self.static(static, lang), self.gripper(gripper, lang), self.lang(lang), self.obs(robot_obs)], -1)
        out = self.head(z).view(-1, self.cfg.chunk, 7)
        return torch.tanh(out[..., :6]), out[..., 6]
