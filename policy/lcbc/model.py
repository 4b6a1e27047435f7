"""The network of the learned baseline: two small convolutional encoders (static and gripper
camera) whose blocks are FiLM-conditioned on the instruction's sentence embedding, a spatial
softmax per view, the proprioception, and a head that predicts a chunk of relative actions.

    net = LCBCNet(LCBCConfig())
    cont, grip = net(static, gripper, robot_obs, lang)   # (B, chunk, 6) in [-1, 1], (B, chunk) logits

With ``cfg.mixtures = k >= 1`` the head is a mixture of k diagonal Gaussians over the whole chunk's
continuous actions (``net.mixture(...)``: means, log standard deviations, component logits, gripper
logits); ``net(...)`` then gives the mean of the most probable component, so acting stays one call.

Inputs: ``static`` (B, 3, S, S) and ``gripper`` (B, 3, G, G) float images in [0, 1];
``robot_obs`` (B, 15) already normalised; ``lang`` (B, d) the instruction's embedding.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from policy.lcbc.config import FORMAT, LCBCConfig  # noqa: F401  (FORMAT: re-exported)

LOG_STD_MIN, LOG_STD_MAX = -3.0, 0.0  # of a mixture component, per action dimension (actions lie in [-1, 1])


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
        k = cfg.mixtures
        outputs = cfg.chunk * 7 if k == 0 else k * cfg.chunk * 12 + k + cfg.chunk
        self.head = nn.Sequential(
            nn.Linear(width, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, outputs))
        n = k * cfg.chunk * 6  # a mixture head's outputs: means, log stds, component logits, gripper logits
        self._means, self._log_std, self._logits = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + k)
        if k:  # the components start equally likely, so that none takes every sample before the others move
            nn.init.zeros_(self.head[-1].weight[self._logits])
            nn.init.zeros_(self.head[-1].bias[self._logits])

    def _head(self, static, gripper, robot_obs, lang) -> torch.Tensor:
        z = torch.cat([self.static(static, lang), self.gripper(gripper, lang), self.lang(lang), self.obs(robot_obs)],
                      -1)
        return self.head(z)

    def mixture(self, static, gripper, robot_obs, lang):
        """(means (B, k, chunk, 6) in [-1, 1], log std (B, k, chunk, 6) in [LOG_STD_MIN, LOG_STD_MAX],
        component logits (B, k), gripper logits (B, chunk)) of a mixture head."""
        k, c = self.cfg.mixtures, self.cfg.chunk
        if k == 0:
            raise ValueError("LCBCNet.mixture: this network has the L1 head (mixtures=0)")
        out = self._head(static, gripper, robot_obs, lang)
        means = torch.tanh(out[:, self._means]).view(-1, k, c, 6)
        t = torch.tanh(out[:, self._log_std]).view(-1, k, c, 6)
        log_std = LOG_STD_MIN + 0.5 * (t + 1) * (LOG_STD_MAX - LOG_STD_MIN)
        return means, log_std, out[:, self._logits], out[:, self._logits.stop:]

    def forward(self, static, gripper, robot_obs, lang):
        if self.cfg.mixtures:
            means, _, logits, grip = self.mixture(static, gripper, robot_obs, lang)
            return most_probable(means, logits), grip
        out = self._head(static, gripper, robot_obs, lang).view(-1, self.cfg.chunk, 7)
        return torch.tanh(out[..., :6]), out[..., 6]


def most_probable(means, logits) -> torch.Tensor:
    """The chunk (B, chunk, 6) of each sample's most probable component: what the robot acts on."""
    return means[torch.arange(means.shape[0]), logits.argmax(-1)]


def mixture_nll(means, log_std, logits, target, mask) -> torch.Tensor:
    """Mean negative log-likelihood per action element of ``target`` (B, chunk, 6) under the mixture,
    over the steps ``mask`` (B, chunk) keeps (a chunk is one draw: its steps share the component)."""
    z = (target[:, None] - means) / log_std.exp()
    lp = -0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)           # (B, k, chunk, 6)
    lp = (lp * mask[:, None, :, None]).sum((2, 3))                           # (B, k)
    total = torch.logsumexp(torch.log_softmax(logits, -1) + lp, -1)          # (B,)
    return -total.sum() / (mask.sum() * means.shape[-1])
