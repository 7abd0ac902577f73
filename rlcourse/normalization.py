"""Running input/target standardisation for learned models (skill dynamics, discriminators, ...).

``RunningNorm`` keeps the exact mean and variance of everything it has been shown (Chan et al.'s
parallel update, so one row or a whole batch at a time give the same numbers) and standardises
with a *snapshot* of them that is refreshed every ``refresh_every`` calls of ``update``::

    norm = RunningNorm(dim=2, refresh_every=100)
    norm.update(new_rows)              # (n, 2): accumulate; the snapshot moves every 100 updates
    y = norm.normalize(x)              # (x - mean) / std with the snapshot; numpy or torch in, same out
    x = norm.denormalize(y)            # its inverse
    state = norm.state_dict()          # plain tensors: travels with the model's weights

Why not batch normalisation: a batch-norm layer standardises by the statistics of the batch it
is given in training mode and by moving averages in evaluation mode, so the same transition
gets a different value depending on a train/eval switch and on its batch-mates (the official
DADS code feeds ``is_training`` placeholders for this). Here the statistics belong to the data
seen so far, not to a batch, and they only move at refreshes: between two refreshes the model,
its loss and the rewards computed from it all see one fixed scale.

The module is an ``nn.Module`` only so that its statistics are buffers of a model's
``state_dict``; it has no parameters and no gradient flows into the statistics.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class RunningNorm(nn.Module):
    """Standardise ``dim``-dimensional data by running statistics, refreshed every ``refresh_every`` updates.

    Args:
        dim: size of the last axis (0 is allowed: an empty input, e.g. a model that sees z only).
        refresh_every: the snapshot used by ``normalize`` is refreshed on the 1st, (N+1)-th,
            (2N+1)-th, ... call of ``update`` (N = ``refresh_every``); 1 refreshes on every call.
        eps: added to the variance before the square root, so constant dimensions divide by
            ``sqrt(eps)`` instead of 0.

    Until the first ``update`` the snapshot is mean 0, variance 1 (the identity map).
    """

    count: torch.Tensor
    running_mean: torch.Tensor
    running_var: torch.Tensor
    mean: torch.Tensor
    var: torch.Tensor
    updates: torch.Tensor

    def __init__(self, dim: int, refresh_every: int = 1, eps: float = 1e-6):
        super().__init__()
        if dim < 0:
            raise ValueError(f"dim must be >= 0, got {dim}")
        if refresh_every < 1:
            raise ValueError(f"refresh_every must be >= 1, got {refresh_every}")
        if eps <= 0:
            raise ValueError(f"eps must be positive, got {eps}")
        self.dim, self.refresh_every, self.eps = int(dim), int(refresh_every), float(eps)
        f64 = torch.float64
        # the exact statistics of all data seen so far (population variance)
        self.register_buffer("count", torch.zeros((), dtype=f64))
        self.register_buffer("running_mean", torch.zeros(dim, dtype=f64))
        self.register_buffer("running_var", torch.ones(dim, dtype=f64))
        # the snapshot that normalize/denormalize use
        self.register_buffer("mean", torch.zeros(dim, dtype=f64))
        self.register_buffer("var", torch.ones(dim, dtype=f64))
        self.register_buffer("updates", torch.zeros((), dtype=torch.int64))

    @property
    def std(self) -> torch.Tensor:
        """``sqrt(var + eps)`` of the snapshot, float64 (dim,)."""
        return torch.sqrt(self.var + self.eps)

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Add the rows of ``x`` (n, dim) (or one row (dim,)) to the running statistics.

        Every ``refresh_every``-th call (starting with the first) also copies them into the snapshot.
        """
        x = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).detach().to(torch.float64)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"RunningNorm({self.dim}).update expects (n, {self.dim}) rows, got {tuple(x.shape)}")
        if not torch.isfinite(x).all():
            raise ValueError("RunningNorm.update got NaN or inf")
        n_b = x.shape[0]
        if n_b > 0:
            mean_b = x.mean(0)
            var_b = (x - mean_b).pow(2).mean(0)
            n_a = self.count.clone()
            n = n_a + n_b
            delta = mean_b - self.running_mean
            # Chan, Golub & LeVeque (1979): merge two sets' (count, mean, sum of squared deviations)
            m2 = self.running_var * n_a + var_b * n_b + delta.pow(2) * n_a * n_b / n
            self.running_mean += delta * (n_b / n)
            self.running_var.copy_(m2 / n)
            self.count.copy_(n)
        if int(self.updates) % self.refresh_every == 0 and self.count > 0:
            self.refresh()
        self.updates += 1

    @torch.no_grad()
    def refresh(self) -> None:
        """Copy the running statistics into the snapshot now."""
        self.mean.copy_(self.running_mean)
        self.var.copy_(self.running_var)

    def _apply_affine(self, x, scale: torch.Tensor, shift: torch.Tensor, inverse: bool):
        if isinstance(x, torch.Tensor):
            s, m = scale.to(x.dtype), shift.to(x.dtype)
            return x * s + m if inverse else (x - m) / s
        arr = np.asarray(x)
        dtype = arr.dtype if arr.dtype.kind == "f" else np.float64
        s, m = scale.numpy().astype(dtype), shift.numpy().astype(dtype)
        return (arr * s + m if inverse else (arr - m) / s).astype(dtype, copy=False)

    def normalize(self, x):
        """``(x - mean) / std`` with the snapshot, over the last axis; numpy in, numpy out; tensors
        keep their dtype and stay differentiable in ``x``."""
        return self._apply_affine(x, self.std, self.mean, inverse=False)

    def denormalize(self, y):
        """``y * std + mean``: the inverse of :meth:`normalize`."""
        return self._apply_affine(y, self.std, self.mean, inverse=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.normalize(x)

    def extra_repr(self) -> str:
        return f"dim={self.dim}, refresh_every={self.refresh_every}, eps={self.eps}"
