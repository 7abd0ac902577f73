"""Experiments of hw7: ``python -m assignments.hw7_divrs.experiment NAME [--seed S] [--out DIR] [flags]``.

- ``features``: DIVRS phase 1 and distillation on the shadow grid: learned against exact values,
  and how much of the features' variation the shadows explain, before and after distillation.
- ``shadowgrid``: the full pipeline (features, then skills on them) against DIAYN on raw
  observations, over ``--seeds`` seeds, with the skills learned exactly (``--learner exact``) or
  from sampled transitions (``--learner sampled``). Writes Fig. 8-style occupancy plots and the
  exact information measures of Theorem 3.1.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.patches import Polygon

from rlcourse.envs.shadow_grid import (
    FREE,
    START_POS,
    feature_dim,
    observation_features,
    start_state,
    state_table,
    transition_table,
)
from rlcourse.experiment import Experiment, main
from rlcourse.plotting import plt, savefig

from . import features, information
from . import skills as skill_discovery

METHODS = ("divrs", "diayn")
LABELS = {"divrs": "DIVRS (skills on distilled value features)", "diayn": "DIAYN (skills on raw observations)"}
REPORTED = ("mi_position", "mi_value", "mi_shadows", "mi_state", "zero_shot_reach", "skills_stay_put")


# ---------------------------------------------------------------- measures of the features


def shadow_share(values: np.ndarray, levels: int) -> float:
    """The fraction of the variance of ``values`` ``(S, d)`` (summed over d) that the shadows explain.

    States with the same position and direction differ only in their shadows; the mean over those
    groups of the within-group variance, divided by the total variance, is 0 for features that
    ignore the shadows and 1 for features that see nothing else.
    """
    groups = values.reshape(-1, levels**4, values.shape[-1])
    total = values.var(axis=0).sum()
    return float(groups.var(axis=1).mean(axis=0).sum() / max(total, 1e-300))


def feature_measures(result: dict, config: features.FeatureConfig, exact: np.ndarray) -> dict:
    table = torch.as_tensor(observation_features(state_table(config.levels), config.levels))
    with torch.no_grad():
        psi = result["value_net"].psi(table).double().numpy()
        psi_bar = result["distilled"].encoder(table).double().numpy()
        recon = result["distilled"].decoder(result["distilled"].encoder(table)).double().numpy()
    return {
        "distill_r2": float(1.0 - ((recon - psi) ** 2).sum() / ((psi - psi.mean(0)) ** 2).sum()),
        "value_r2": features.value_r2(result["value_net"], config, exact),
        "shadow_share_psi": shadow_share(psi, config.levels),
        "shadow_share_psi_bar": shadow_share(psi_bar, config.levels),
        "shadow_share_raw": shadow_share(table.double().numpy(), config.levels),
    }


def run_features(config: features.FeatureConfig, out: Path) -> dict:
    """Phase 1 and distillation once; value maps (exact vs learned) and the shadows' share."""
    result = features.train(config)
    goals = features.goal_cells(config)
    exact = features.coverage_values(config.levels, goals, config.gamma)
    metrics = feature_measures(result, config, exact)
    table = state_table(config.levels)
    x = torch.as_tensor(observation_features(table, config.levels))
    fig, axes = plt.subplots(2, len(goals) + 1, figsize=(3.1 * (len(goals) + 1), 5.6))
    cells = (table[:, 1] - 1) * FREE + (table[:, 0] - 1)
    for i, g in enumerate(goals):
        with torch.no_grad():
            learned = result["value_net"](x, torch.full((len(x),), i, dtype=torch.long)).double().numpy()
        for row, (v, title) in enumerate(((exact[i], "exact"), (learned, "learned"))):
            grid = np.bincount(cells, weights=v, minlength=FREE * FREE) / np.bincount(cells, minlength=FREE * FREE)
            grid[(g[1] - 1) * FREE + g[0] - 1] = np.nan  # the goal: the episode has ended there
            ax = axes[row, i]
            im = ax.imshow(grid.reshape(FREE, FREE), cmap="viridis", extent=(0.5, 5.5, 5.5, 0.5))
            ax.plot(*g, "r*", ms=12)
            ax.set_title(f"task {i} (goal {g}): {title} V", fontsize=9)
            fig.colorbar(im, ax=ax, shrink=0.8)
    with torch.no_grad():
        psi_bar = result["distilled"].encoder(x).double().numpy()
    for row in range(2):
        ax = axes[row, -1]
        grid = np.bincount(cells, weights=psi_bar[:, row % psi_bar.shape[1]], minlength=FREE * FREE)
        ax.imshow((grid / np.bincount(cells, minlength=FREE * FREE)).reshape(FREE, FREE), cmap="coolwarm",
                  extent=(0.5, 5.5, 5.5, 0.5))
        ax.set_title(f"psi_bar[{row}] (mean over direction, shadows)", fontsize=9)
    fig.suptitle(f"R^2 {np.round(metrics['value_r2'], 3).tolist()}; shadows explain "
                 f"{metrics['shadow_share_psi_bar']:.4f} of psi_bar's variance ({metrics['shadow_share_raw']:.2f} "
                 "of the raw observation's)", fontsize=9)
    savefig(fig, out, "values")
    metrics["train_seconds"] = result["seconds"]
    metrics["history"] = result["history"]
    return metrics


# ---------------------------------------------------------------- the shadow grid experiment


@dataclass
class ShadowGridConfig:
    """DIVRS vs DIAYN on the shadow grid (App. D, Fig. 8), measured exactly, over several seeds."""

    seed: int = 0
    """first seed; the runs use seed, seed + 1, ..., seed + seeds - 1"""
    seeds: int = 10
    """number of seeds (features and skills are re-learned for each)"""
    learner: str = "exact"
    """how skills are learned: exact (soft value iteration on the model) or sampled (tabular soft Q-learning)"""
    objective: str = "reverse"
    """skill objective for both methods: reverse (DIAYN's classifier) or forward (Gaussian q(x|z), Eq. 4)"""
    skills: int = 8
    """number of skills K"""
    horizon: int = 10
    """steps of one skill episode, T"""
    alpha: float = 0.1
    """entropy temperature of the skill policies"""
    levels: int = 3
    """shadow levels per wall"""
    goals: tuple[int, ...] = features.FeatureConfig.goals
    """source-task goal cells x1 y1 x2 y2 ... (default the north-west and north-east corners)"""
    feature_steps: int = features.FeatureConfig.total_steps
    """environment transitions of phase 1 (policy evaluation)"""
    skill_steps: int = skill_discovery.SkillConfig.total_steps
    """environment transitions of the sampled skill learner (per method and seed)"""
    workers: int = 2
    """processes, one seed each at a time (1: one after another in this process)"""


def _one_seed(config: ShadowGridConfig, seed: int) -> dict:
    fcfg = features.FeatureConfig(seed=seed, levels=config.levels, goals=config.goals,
                                  total_steps=config.feature_steps)
    start = time.perf_counter()
    feat = features.train(fcfg)
    exact = features.coverage_values(config.levels, features.goal_cells(fcfg), fcfg.gamma)
    row = {"seed": seed, "features": feature_measures(feat, fcfg, exact),
           "feature_seconds": time.perf_counter() - start}
    scfg = skill_discovery.SkillConfig(seed=seed, levels=config.levels, skills=config.skills, horizon=config.horizon,
                              alpha=config.alpha, objective=config.objective, learner=config.learner,
                              total_steps=config.skill_steps)
    nxt, s0 = transition_table(config.levels), start_state(config.levels)
    for method in METHODS:
        out = skill_discovery.train(scfg, feat["distilled"].encoder if method == "divrs" else None)
        m = information.measure(out["policy"], out["occupancy"], nxt, s0, config.levels, exact)
        row[method] = {key: m[key] for key in REPORTED} | {
            "stay_probability": m["stay_probability"].tolist(),
            "seconds": out["seconds"],
            "lower_bound": out["history"][-1].get("lower_bound", out["history"][-1].get("pseudo_reward")),
        }
        if seed == config.seed:  # keep the first seed's visitations for the Fig. 8 picture
            row[method]["visit"] = information.visitation(out["occupancy"])
    return row


def plot_occupancy(visit: np.ndarray, levels: int, ax_row, title: str) -> None:
    """Fig. 8 of the paper: one panel per skill, a triangle per (cell, direction) whose opacity is the
    probability of being there, facing that way, at a random step of the episode."""
    table = state_table(levels)
    k = visit.shape[0]
    key = ((table[:, 1] - 1) * FREE + (table[:, 0] - 1)) * 4 + table[:, 2]
    p = np.stack([np.bincount(key, weights=visit[z], minlength=FREE * FREE * 4) for z in range(k)])
    tri = {0: [(0.45, 0), (-0.25, -0.3), (-0.25, 0.3)], 1: [(0, 0.45), (-0.3, -0.25), (0.3, -0.25)],
           2: [(-0.45, 0), (0.25, -0.3), (0.25, 0.3)], 3: [(0, -0.45), (-0.3, 0.25), (0.3, 0.25)]}
    color = plt.get_cmap("tab10")
    for z, ax in enumerate(ax_row):
        ax.set_xlim(0.5, FREE + 0.5)
        ax.set_ylim(FREE + 0.5, 0.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.grid(False)
        for cell in range(FREE * FREE):
            x, y = cell % FREE + 1, cell // FREE + 1
            ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, lw=0.3, ec="0.75"))
            for d in range(4):
                prob = p[z, cell * 4 + d]
                if prob > 1e-3:
                    pts = [(x + dx * 0.9, y + dy * 0.9) for dx, dy in tri[d]]
                    ax.add_patch(Polygon(pts, closed=True, fc=color(z % 10), alpha=float(min(1.0, 0.15 + prob * 2)),
                                         lw=0))
        ax.plot(*START_POS, "k+", ms=6, mew=0.8)
        ax.set_title(f"z={z}", fontsize=8)
    ax_row[0].set_ylabel(title, fontsize=8)


def summarise(rows: list[dict]) -> dict:
    """Mean, min and max over seeds of every reported number, keyed by method."""
    metrics: dict = {}
    for key in REPORTED:
        metrics[key] = {m: float(np.mean([r[m][key] for r in rows])) for m in METHODS}
        metrics.setdefault("range", {})[key] = {m: [float(np.min([r[m][key] for r in rows])),
                                                    float(np.max([r[m][key] for r in rows]))] for m in METHODS}
    metrics["per_seed"] = {key: {m: [r[m][key] for r in rows] for m in METHODS} for key in REPORTED}
    metrics["divrs_beats_diayn"] = {
        "mi_position": sum(r["divrs"]["mi_position"] > r["diayn"]["mi_position"] for r in rows),
        "mi_value": sum(r["divrs"]["mi_value"] > r["diayn"]["mi_value"] for r in rows),
        "seeds": len(rows),
    }
    feats = [r["features"] for r in rows]
    metrics["features"] = {
        "value_r2_min": float(np.min([f["value_r2"] for f in feats])),
        "shadow_share_psi_bar": [float(np.min([f["shadow_share_psi_bar"] for f in feats])),
                                 float(np.max([f["shadow_share_psi_bar"] for f in feats]))],
        "shadow_share_raw": float(feats[0]["shadow_share_raw"]),
    }
    metrics["seconds_per_seed"] = {
        "features": float(np.mean([r["feature_seconds"] for r in rows])),
        **{m: float(np.mean([r[m]["seconds"] for r in rows])) for m in METHODS},
    }
    return metrics


def run_shadowgrid(config: ShadowGridConfig, out: Path) -> dict:
    """Features then skills for both methods, per seed; exact measures, Fig. 8 and a summary plot."""
    if config.learner not in ("exact", "sampled"):
        raise ValueError(f"learner must be exact or sampled, got {config.learner!r}")
    seeds = [config.seed + i for i in range(config.seeds)]
    start = time.perf_counter()
    if config.workers > 1 and len(seeds) > 1:
        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=config.workers, mp_context=ctx) as pool:
            rows = list(pool.map(_one_seed, [config] * len(seeds), seeds))
    else:
        rows = [_one_seed(config, s) for s in seeds]
    metrics = summarise(rows)
    metrics["wall_seconds_all_seeds"] = time.perf_counter() - start

    k = config.skills
    fig, axes = plt.subplots(2, k, figsize=(1.45 * k, 3.9))
    for row, method in zip(axes, METHODS):
        plot_occupancy(rows[0][method]["visit"], config.levels, row, method.upper())
    fig.suptitle(f"where each skill is, and facing which way (seed {config.seed}, {config.learner} learner; "
                 f"+ marks the start)", fontsize=9)
    savefig(fig, out, "occupancy")

    fig, axes = plt.subplots(1, 5, figsize=(15, 3))
    for ax, key in zip(axes, ("mi_position", "mi_value", "mi_shadows", "zero_shot_reach", "skills_stay_put")):
        for i, method in enumerate(METHODS):
            vals = metrics["per_seed"][key][method]
            color = "C0" if method == "divrs" else "C3"
            ax.bar(i, np.mean(vals), width=0.5, alpha=0.3, color=color)
            ax.scatter(np.full(len(vals), i) + np.linspace(-0.12, 0.12, len(vals)), vals, s=12, color=color)
        ax.set_xticks([0, 1], ["DIVRS", "DIAYN"])
        ax.set_title(key.replace("_", " ") + (" (nats)" if key.startswith("mi") else ""), fontsize=9)
    fig.suptitle(f"{config.seeds} seeds, {config.learner} learner, K = {k}, T = {config.horizon}", fontsize=9)
    savefig(fig, out, "measures")
    metrics["feature_dim"] = feature_dim(config.levels)
    return metrics


EXPERIMENTS = [
    Experiment(
        "features",
        features.FeatureConfig,
        run_features,
        "DIVRS phase 1 and distillation: learned vs exact values, the shadows' share of the features",
        lecture_args=(),
    ),
    Experiment(
        "shadowgrid",
        ShadowGridConfig,
        run_shadowgrid,
        "DIVRS vs DIAYN on the shadow grid over seeds (--learner exact|sampled): Theorem 3.1 measured, Fig. 8",
        lecture_args=("--learner", "sampled"),
    ),
]


if __name__ == "__main__":
    main(EXPERIMENTS)
