"""Small network helpers shared by every deep-RL assignment."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = (256, 256),
    activation: type[nn.Module] = nn.ReLU,
    out_activation: type[nn.Module] | None = None,
) -> nn.Sequential:
    """A fully connected network ``in_dim -> hidden... -> out_dim``."""
    layers: list[nn.Module] = []
    dims = [in_dim, *hidden]
    for a, b in zip(dims[:-1], dims[1:]):
        layers += [nn.Linear(a, b), activation()]
    layers.append(nn.Linear(dims[-1], out_dim))
    if out_activation is not None:
        layers.append(out_activation())
    return nn.Sequential(*layers)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging ``target <- (1 - tau) * target + tau * source`` (``tau = 1``: hard copy)."""
    for t, s in zip(target.parameters(), source.parameters()):
        t.lerp_(s, tau)


def as_tensor(x, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """numpy (or tensor) to a CPU tensor without a copy when possible."""
    return torch.as_tensor(x, dtype=dtype)
