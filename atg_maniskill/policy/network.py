"""The noise-prediction networks of Diffusion Policy, both FiLM-conditioned on the diffusion step and
the observation window:

- ``ConditionalUnet1D`` (Chi et al., low-dim variant): a 1-D temporal U-Net over the action sequence;
- ``ConditionalResidualMLP``: a residual MLP over the flattened action sequence. On this project's
  2-core CPU it trained about 16 times more samples per second than the ``cpu`` U-Net (docs/policy.md):
  its work is a few large matrix products instead of many small convolutions.

Shapes: actions ``x: (B, T_pred, A)``, timesteps ``k: (B,)``, condition ``cond: (B, T_obs * O)``.
``build_network`` makes either from a preset name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class UNetSize:
    down_dims: tuple[int, ...]
    """Channels of the U-Net's levels (the prediction horizon halves at each but the last)."""
    step_embed_dim: int
    """Width of the diffusion-step embedding."""
    kernel_size: int = 5
    n_groups: int = 8


@dataclass(frozen=True)
class MLPSize:
    width: int
    """Width of the residual stream."""
    depth: int
    """Residual blocks (each: LayerNorm, FiLM, a 4x-wide hidden layer)."""
    step_embed_dim: int


NETWORK_PRESETS: dict[str, UNetSize | MLPSize] = {
    "smoke": UNetSize((32, 64), 32),
    "cpu": UNetSize((64, 128, 256), 64),  # ManiSkill's baseline size: 1/4 of the widths, ~1/15 of the parameters
    "paper": UNetSize((256, 512, 1024), 256),  # Chi et al.'s published low-dim sizes
    "mlp": MLPSize(256, 3, 64),
}


def build_network(name: str, action_dim: int, pred_horizon: int, cond_dim: int) -> nn.Module:
    """The noise network of preset ``name`` (a key of ``NETWORK_PRESETS``)."""
    size = NETWORK_PRESETS[name]
    if isinstance(size, MLPSize):
        return ConditionalResidualMLP(action_dim, pred_horizon, cond_dim, size)
    return ConditionalUnet1D(action_dim, cond_dim, size)


def _step_encoder(dim: int) -> nn.Sequential:
    return nn.Sequential(SinusoidalStepEmbedding(dim), nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim))


class SinusoidalStepEmbedding(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, k: torch.Tensor) -> torch.Tensor:  # (B,) -> (B, dim)
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000) * torch.arange(half, device=k.device) / (half - 1))
        angles = k.float()[:, None] * freqs[None]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


def _conv_block(c_in: int, c_out: int, kernel: int, groups: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish())


class FiLMResidualBlock(nn.Module):
    """Two conv blocks; the condition sets a per-channel scale and bias between them."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int):
        super().__init__()
        self.first = _conv_block(c_in, c_out, kernel, groups)
        self.second = _conv_block(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:  # x: (B, C, T), cond: (B, D)
        h = self.first(x)
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        return self.second(scale * h + bias) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    def __init__(self, action_dim: int, cond_dim: int, size: UNetSize):
        super().__init__()
        e = size.step_embed_dim
        self.step_encoder = _step_encoder(e)
        cond = e + cond_dim
        dims = (action_dim, *size.down_dims)
        block = lambda a, b: FiLMResidualBlock(a, b, cond, size.kernel_size, size.n_groups)  # noqa: E731
        levels = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(levels):
            last = i == len(levels) - 1
            self.down.append(
                nn.ModuleList(
                    [block(a, b), block(b, b), nn.Identity() if last else nn.Conv1d(b, b, 3, stride=2, padding=1)]
                )
            )
        mid = dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        for a, b in reversed(levels[1:]):  # every up level undoes one halving
            self.up.append(
                nn.ModuleList([block(2 * b, a), block(a, a), nn.ConvTranspose1d(a, a, 4, stride=2, padding=1)])
            )
        start = size.down_dims[0]
        self.head = nn.Sequential(
            _conv_block(start, start, size.kernel_size, size.n_groups), nn.Conv1d(start, action_dim, 1)
        )

    def forward(self, x: torch.Tensor, k: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x: (B, T_pred, A) noisy actions, k: (B,) steps, cond: (B, T_obs * O) -> noise (B, T_pred, A)."""
        c = torch.cat([self.step_encoder(k), cond], dim=-1)
        h = x.transpose(1, 2)  # (B, A, T)
        skips = []
        for first, second, down in self.down:
            h = second(first(h, c), c)
            skips.append(h)
            h = down(h)
        for block in self.mid:
            h = block(h, c)
        for first, second, up in self.up:
            h = second(first(torch.cat([h, skips.pop()], dim=1), c), c)
            h = up(h)
        return self.head(h).transpose(1, 2)


class FiLMResidualLayer(nn.Module):
    """h + MLP(FiLM(LayerNorm(h))): the condition sets a per-feature scale and bias."""

    def __init__(self, width: int, cond_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * width))
        self.mlp = nn.Sequential(nn.Linear(width, 4 * width), nn.Mish(), nn.Linear(4 * width, width))

    def forward(self, h: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).chunk(2, dim=-1)
        return h + self.mlp(self.norm(h) * (1 + scale) + bias)


class ConditionalResidualMLP(nn.Module):
    """The noise network as a residual MLP over the whole flattened action sequence."""

    def __init__(self, action_dim: int, pred_horizon: int, cond_dim: int, size: MLPSize):
        super().__init__()
        self.step_encoder = _step_encoder(size.step_embed_dim)
        cond = size.step_embed_dim + cond_dim
        flat = action_dim * pred_horizon
        self.inp = nn.Linear(flat + cond, size.width)
        self.layers = nn.ModuleList([FiLMResidualLayer(size.width, cond) for _ in range(size.depth)])
        self.out = nn.Sequential(nn.LayerNorm(size.width), nn.Linear(size.width, flat))

    def forward(self, x: torch.Tensor, k: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x: (B, T_pred, A) noisy actions, k: (B,) steps, cond: (B, T_obs * O) -> noise (B, T_pred, A)."""
        c = torch.cat([self.step_encoder(k), cond], dim=-1)
        h = self.inp(torch.cat([x.flatten(1), c], dim=-1))
        for layer in self.layers:
            h = layer(h, c)
        return self.out(h).view_as(x)
