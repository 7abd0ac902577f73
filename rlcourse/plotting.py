"""Plotting helpers: a headless backend, one style, saving figures next to ``metrics.json``, learning
curves with their standard error, and skill traces."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # experiments run headless (CI, remote machines)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 110, "axes.grid": True, "grid.alpha": 0.3})


def savefig(fig: matplotlib.figure.Figure, out: Path, name: str) -> Path:
    """Save ``fig`` as ``out/name.png`` and close it (tight layout unless the figure has a layout engine)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.png"
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def mean_and_stderr(curves: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over ``axis`` (runs)."""
    curves = np.asarray(curves, dtype=float)
    n = curves.shape[axis]
    return curves.mean(axis=axis), curves.std(axis=axis, ddof=1 if n > 1 else 0) / np.sqrt(n)


def plot_curves(ax, x: np.ndarray, curves: dict[str, np.ndarray], *, smooth: int = 1) -> None:
    """Plot mean +- standard error over runs for each labelled ``(runs, T)`` array."""
    for label, c in curves.items():
        c = np.asarray(c, dtype=float)
        if c.ndim == 1:
            c = c[None]
        if smooth > 1:
            kernel = np.ones(smooth) / smooth
            c = np.stack([np.convolve(r, kernel, mode="valid") for r in c])
        m, se = mean_and_stderr(c)
        xs = np.asarray(x)[: m.shape[0]]
        ax.plot(xs, m, label=label)
        ax.fill_between(xs, m - se, m + se, alpha=0.25)
    ax.legend()


def plot_traces(
    ax,
    traces: Sequence[np.ndarray],
    labels: Sequence[int] | None = None,
    size: float | None = 1.0,
    title: str | None = None,
    dims: tuple[int, int] = (0, 1),
) -> None:
    """Draw x-y traces ``(T, >= 2)`` on ``ax``, coloured by ``labels`` (the skill of each trace).

    Start points are black dots, end points coloured crosses. ``size`` draws the square arena
    ``[-size, size]^2`` (PointMass) and fixes the limits; ``None`` lets the traces set them (MuJoCo).
    ``dims`` are the columns plotted as x and y.
    """
    labels = list(range(len(traces))) if labels is None else list(labels)
    k = max(labels) + 1 if labels else 1
    cmap = plt.get_cmap("tab10" if k <= 10 else "tab20")
    i, j = dims
    for tr, lab in zip(traces, labels):
        tr = np.asarray(tr)
        color = cmap(lab % cmap.N)
        ax.plot(tr[:, i], tr[:, j], color=color, alpha=0.7, lw=1)
        ax.plot(tr[-1, i], tr[-1, j], "x", color=color, ms=6)
        ax.plot(tr[0, i], tr[0, j], ".", color="k", ms=3)
    if size is not None:
        ax.plot([-size, size, size, -size, -size], [-size, -size, size, size, -size], color="0.3", lw=1)
        ax.set_xlim(-1.05 * size, 1.05 * size)
        ax.set_ylim(-1.05 * size, 1.05 * size)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
