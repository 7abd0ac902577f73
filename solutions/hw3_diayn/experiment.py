"""Experiments of hw3: ``python -m solutions.hw3_diayn.experiment NAME [--seed S] [--out DIR] [flags]``.

- ``pointmass``: DIAYN on PointMass-v0 (``--skills K``); x-y traces, training curves, held-out
  discriminator accuracy and the spread of final positions.
- ``zero_shot``: DIAYN skills, then the best skill per goal for goal reaching (no new learning).
- ``hierarchy``: a meta-controller choosing a skill every k steps on a sparse waypoint task,
  against SAC from scratch on the same number of environment steps.
- ``smerl``: SMERL's reward on a goal-reaching task vs DIAYN alone and the task alone.
- ``mujoco``: DIAYN on HalfCheetah-v5 / Ant-v5 (smoke-check sized by default; see the README).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from rlcourse.envs.pointmass import plot_traces
from rlcourse.experiment import Experiment, main
from rlcourse.plotting import plot_curves, savefig

from .diayn import DIAYNConfig, evaluate_skills, train
from .skills import (
    HierarchyConfig,
    ZeroShotConfig,
    run_hierarchy,
    run_zero_shot,
)
from .smerl import SMERLConfig, run_smerl


def plot_skill_traces(ev: dict, out: Path, name: str, title: str) -> None:
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    traces = [t for tz in ev["traces"] for t in tz[:3]]
    labels = [z for z, tz in enumerate(ev["traces"]) for _ in tz[:3]]
    plot_traces(ax, traces, labels, title=title)
    savefig(fig, out, name)


def run_pointmass(config: DIAYNConfig, out: Path) -> dict:
    start = time.perf_counter()
    result = train(config)
    train_seconds = time.perf_counter() - start
    ev = evaluate_skills(result["agent"], config, seed=config.seed + 100_000)
    plot_skill_traces(ev, out, "traces", f"DIAYN, K={config.skills}: 3 rollouts per skill")
    hist = result["history"]
    steps = np.array([h["step"] for h in hist if "disc_accuracy" in h])
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    plot_curves(
        axes[0], steps, {"q_phi batch accuracy": np.array([h["disc_accuracy"] for h in hist if "disc_accuracy" in h])}
    )
    axes[0].axhline(1 / config.skills, ls=":", color="0.5", label="chance 1/K")
    axes[0].legend()
    axes[0].set(xlabel="environment steps", ylabel="accuracy", ylim=(0, 1.02))
    plot_curves(axes[1], steps, {"pseudo-reward": np.array([h["pseudo_reward"] for h in hist if "pseudo_reward" in h])})
    axes[1].axhline(np.log(config.skills), ls=":", color="0.5", label="log K")
    axes[1].legend()
    axes[1].set(xlabel="environment steps", ylabel="mean log q(z|s') - log p(z)")
    savefig(fig, out, "curves")
    return {
        "discriminator_accuracy": ev["discriminator_accuracy"],
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
        "final_positions": ev["final_positions"].tolist(),
        "train_seconds": train_seconds,
        "history": hist,
    }


def run_mujoco(config: DIAYNConfig, out: Path) -> dict:
    """Smoke-check sized by default; the full runs need millions of steps (hours)."""
    result = train(config)
    hist = result["history"]
    ev = evaluate_skills(result["agent"], replace(config, eval_episodes=2), seed=config.seed + 100_000)
    return {
        "discriminator_accuracy": ev["discriminator_accuracy"],
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
        "last": hist[-1] if hist else {},
    }


EXPERIMENTS = [
    Experiment(
        "pointmass",
        DIAYNConfig,
        run_pointmass,
        "DIAYN on PointMass-v0: traces, held-out discriminator accuracy, final-position spread",
        lecture_args=("--skills", "8"),
    ),
    Experiment(
        "zero_shot",
        ZeroShotConfig,
        run_zero_shot,
        "pick the best DIAYN skill for each goal without further learning",
        lecture_args=(),
    ),
    Experiment(
        "hierarchy",
        HierarchyConfig,
        run_hierarchy,
        "meta-controller over DIAYN skills vs SAC from scratch on a sparse waypoint task",
        lecture_args=(),
    ),
    Experiment("smerl", SMERLConfig, run_smerl, "SMERL vs DIAYN vs task-only SAC on goal reaching", lecture_args=()),
    Experiment(
        "mujoco",
        DIAYNConfig,
        run_mujoco,
        "DIAYN on a MuJoCo body (--env-id HalfCheetah-v5 or Ant-v5 --xy-prior); smoke-check sized by default",
    ),
]


if __name__ == "__main__":
    main(EXPERIMENTS, prog="python -m solutions.hw3_diayn.experiment")
