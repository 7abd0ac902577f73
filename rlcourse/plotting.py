"""Plotting helpers: a headless backend, one style, and saving figures next to ``metrics.json``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # experiments run headless (CI, remote machines)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 110, "axes.grid": True, "grid.alpha": 0.3})


def savefig(fig: matplotlib.figure.Figure, out: Path, name: str) -> Path:
    """Save ``fig`` as ``out/name.png`` and close it."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.png"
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
