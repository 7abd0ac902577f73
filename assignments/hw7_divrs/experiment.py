"""Experiments of hw7: ``python -m assignments.hw7_divrs.experiment NAME [--seed S] [--out DIR] [flags]``.

- ``features``: DIVRS phase 1 and distillation on the shadow grid: learned against exact values,
  and how much of the features' variation the shadows explain, before and after distillation.
- ``shadowgrid``: the full pipeline (features, then skills on them) against DIAYN on raw
  observations, over ``--num-seeds`` seeds, with the skills learned exactly (``--learner exact``) or
  from sampled transitions (``--learner sampled``). Writes Fig. 8-style occupancy plots and the
  exact information measures of Theorem 3.1.
- ``fwd_rev``: forward- vs reverse-MI skills with SAC on PointMass-v0 from random starts (App. C,
  Figs. 6-7), over ``--num-seeds`` seeds: how consistently each skill ends in one place.
- ``ant``: the pipeline on Ant (Sec. 4.1, Table 3a) at the budget of its flags: coverage, value
  features, distillation, DIVRS skills and the baselines (hw3's DIAYN), zero-shot goal reaching.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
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
from rlcourse.experiment import Experiment, Headline, main, parallel_map
from rlcourse.plotting import plot_traces, plt, savefig

from . import ant, continuous, features, information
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
    metrics["train_seconds"] = result["train_seconds"]
    metrics["history"] = result["history"]
    return metrics


# ---------------------------------------------------------------- the shadow grid experiment


@dataclass
class ShadowGridConfig:
    """DIVRS vs DIAYN on the shadow grid (App. D, Fig. 8), measured exactly, over several seeds."""

    seed: int = 0
    """first seed; the runs use seed, seed + 1, ..., seed + seeds - 1"""
    num_seeds: int = 10
    """number of seeds (features and skills are re-learned for each)"""
    learner: str = "exact"
    """how skills are learned: exact (soft value iteration on the model) or sampled (tabular soft Q-learning)"""
    objective: str = "reverse"
    """skill objective for both methods: reverse (DIAYN's classifier) or forward (Gaussian q(x|z), Eq. 4)"""
    num_skills: int = 8
    """number of skills K"""
    episode_length: int = 10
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
    scfg = skill_discovery.SkillConfig(seed=seed, levels=config.levels, num_skills=config.num_skills,
                              episode_length=config.episode_length, alpha=config.alpha, objective=config.objective,
                              learner=config.learner, total_steps=config.skill_steps)
    nxt, s0 = transition_table(config.levels), start_state(config.levels)
    for method in METHODS:
        out = skill_discovery.train(scfg, feat["distilled"].encoder if method == "divrs" else None)
        m = information.measure(out["policy"], out["occupancy"], nxt, s0, config.levels, exact)
        row[method] = {key: m[key] for key in REPORTED} | {
            "stay_probability": m["stay_probability"].tolist(),
            "train_seconds": out["train_seconds"],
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
        **{m: float(np.mean([r[m]["train_seconds"] for r in rows])) for m in METHODS},
    }
    return metrics


def run_shadowgrid(config: ShadowGridConfig, out: Path) -> dict:
    """Features then skills for both methods, per seed; exact measures, Fig. 8 and a summary plot."""
    if config.learner not in ("exact", "sampled"):
        raise ValueError(f"learner must be exact or sampled, got {config.learner!r}")
    seeds = [config.seed + i for i in range(config.num_seeds)]
    start = time.perf_counter()
    rows = parallel_map(_one_seed, [(config, s) for s in seeds], config.workers)
    metrics = summarise(rows)
    metrics["wall_seconds_all_seeds"] = time.perf_counter() - start

    k = config.num_skills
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
    fig.suptitle(f"{config.num_seeds} seeds, {config.learner} learner, K = {k}, T = {config.episode_length}",
                 fontsize=9)
    savefig(fig, out, "measures")
    metrics["feature_dim"] = feature_dim(config.levels)
    return metrics


# ---------------------------------------------------------------- forward vs reverse MI on a point mass


@dataclass
class FwdRevConfig(continuous.SkillSACConfig):
    """Forward- vs reverse-MI skills with SAC on PointMass-v0 from random starts (App. C, Fig. 7), over seeds."""

    objective: str = "both"
    """which objectives to train: both (the comparison), reverse or forward"""
    num_seeds: int = 10
    """number of seeds (seed, seed + 1, ...); each trains every objective once"""
    workers: int = 2
    """processes, one run (seed and objective) each at a time (1: one after another in this process)"""
    split_radius: float = 0.1
    """a skill counts as split when its final positions lie farther than this from their mean, on average"""
    wall_tol: float = 1e-3
    """a final position within this of the arena's edge counts as on a wall (the walls clip the point, so a
    skill pushed into a wall or corner ends there with zero spread whatever its objective)"""


def wall_measures(traces: list[list[np.ndarray]], size: float, tol: float) -> dict:
    """Where the final positions of ``traces`` (per skill, a list of ``(T + 1, >= 2)`` arrays) lie against
    the walls of the arena ``[-size, size]^2``: the fraction on a wall, the fraction in a corner (both
    coordinates at a wall: one point, so zero spread by construction), the skills whose every final
    position is on a wall, and the mean spread of the skills with no final position on a wall (None if
    none): the only spreads the clipping cannot have made small."""
    finals = np.array([[t[-1, :2] for t in tz] for tz in traces], dtype=np.float64)  # (K, episodes, 2)
    at = np.abs(finals) >= size - tol
    wall, corner = at.any(-1), at.all(-1)
    free = ~wall.any(-1)
    spreads = np.linalg.norm(finals - finals.mean(1, keepdims=True), axis=-1).mean(-1)
    return {"on_wall": float(wall.mean()), "in_corner": float(corner.mean()),
            "pinned_skills": int(wall.all(-1).sum()), "free_skills": int(free.sum()),
            "free_spread": float(spreads[free].mean()) if free.any() else None}  # fmt: skip


def _fwd_rev_one(config: FwdRevConfig, seed: int, objective: str) -> dict:
    cfg = replace(config, seed=seed, objective=objective)
    out = continuous.train(cfg)
    # the grader-style evaluation: fresh random starts (seeds far from training's), deterministic skills
    ev = continuous.evaluate(out["agent"], cfg, config.eval_episodes, seed=1_000_000 + seed)
    spread = np.asarray(ev["final_spread"])
    row = {"seed": seed, "objective": objective, "final_spread": float(spread.mean()),
           "final_spread_per_skill": spread.tolist(), "skill_accuracy": ev["skill_accuracy"],
           "split_skills": int((spread > config.split_radius).sum()),
           "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
           "train_seconds": out["train_seconds"], "train_cpu_seconds": out["train_cpu_seconds"],
           "pseudo_reward": out["history"][-1].get("pseudo_reward") if out["history"] else None,
           **wall_measures(ev["traces"], float(cfg.env_kwargs.get("size", 1.0)), config.wall_tol)}  # fmt: skip
    if seed == config.seed:
        row["traces"] = ev["traces"]
    return row


def run_fwd_rev(config: FwdRevConfig, out: Path) -> dict:
    """Both objectives for every seed; per-skill spreads of the final positions, how many of them the walls
    hold (``wall_measures``), held-out accuracy, Fig. 7."""
    objectives = continuous.OBJECTIVES if config.objective == "both" else (config.objective,)
    if any(o not in continuous.OBJECTIVES for o in objectives):
        raise ValueError(f"objective must be both, reverse or forward, got {config.objective!r}")
    jobs = [(config.seed + i, o) for i in range(config.num_seeds) for o in objectives]
    start = time.perf_counter()
    rows = parallel_map(_fwd_rev_one, [(config, s, o) for s, o in jobs], config.workers)
    by = {o: [r for r in rows if r["objective"] == o] for o in objectives}
    keys = ("final_spread", "skill_accuracy", "split_skills", "mean_pairwise_final_distance",
            "on_wall", "in_corner", "pinned_skills", "free_skills")
    metrics: dict = {key: {o: float(np.mean([r[key] for r in by[o]])) for o in objectives} for key in keys}
    metrics["range"] = {key: {o: [float(np.min([r[key] for r in by[o]])), float(np.max([r[key] for r in by[o]]))]
                              for o in objectives} for key in keys}  # fmt: skip
    metrics["per_seed"] = {key: {o: [r[key] for r in by[o]] for o in objectives} for key in (*keys, "free_spread")}
    metrics["final_spread_per_skill"] = {o: [r["final_spread_per_skill"] for r in by[o]] for o in objectives}
    metrics["seconds_per_run"] = {o: float(np.mean([r["train_seconds"] for r in by[o]])) for o in objectives}
    metrics["cpu_seconds_per_run"] = {o: float(np.mean([r["train_cpu_seconds"] for r in by[o]])) for o in objectives}
    metrics["wall_seconds_all_runs"] = time.perf_counter() - start

    fig, axes = plt.subplots(2, len(objectives), figsize=(4.2 * len(objectives), 8.2), squeeze=False)
    for col, o in enumerate(objectives):
        traces = next(r["traces"] for r in by[o] if "traces" in r)
        shown = [t for tz in traces for t in tz[:3]]
        labels = [z for z, tz in enumerate(traces) for _ in tz[:3]]
        plot_traces(axes[0, col], shown, labels, title=f"{o} MI: 3 rollouts per skill")
        ax = axes[1, col]
        cmap = plt.get_cmap("tab10" if config.num_skills <= 10 else "tab20")
        for z, tz in enumerate(traces):
            finals = np.array([t[-1, :2] for t in tz])
            ax.scatter(finals[:, 0], finals[:, 1], s=40, color=cmap(z % cmap.N), alpha=0.6, marker="x")
        ax.plot([-1, 1, 1, -1, -1], [-1, -1, 1, 1, -1], color="0.3", lw=1)
        ax.set(xlim=(-1.05, 1.05), ylim=(-1.05, 1.05), aspect="equal")
        ax.set_title(f"final positions of {config.eval_episodes} random starts per skill\n"
                     f"spread per skill {metrics['final_spread'][o]:.3f}, on a wall {metrics['on_wall'][o]:.0%}, "
                     f"in a corner {metrics['in_corner'][o]:.0%} (mean of {config.num_seeds} seeds)", fontsize=9)
    fig.suptitle(f"PointMass-v0 from random starts, K = {config.num_skills}, {config.total_steps} steps "
                 f"(seed {config.seed})", fontsize=9)
    savefig(fig, out, "traces")
    return metrics


# ---------------------------------------------------------------- Ant (Sec. 4.1, Table 3a)

PAPER_TABLE_3A = {"divrs": 0.954, "diayn": 0.360, "diayn_xy": 0.972, "fwd_mi": 0.384, "fwd_mi_xy": 0.947,
                  "sac": 0.174}  # fmt: skip
"""Table 3a of the paper: zero-shot return on unseen goals (mean over goals and seeds)"""


def _value_maps(result: dict, config: ant.AntConfig, out: Path) -> None:
    """V(s, i) of each source task and the first distilled features over the x-y plane, the rest of the
    state at the Ant's initial pose (at rest)."""
    env = ant.make_ant()
    pose = np.concatenate([env.unwrapped.init_qpos, np.zeros(env.unwrapped.model.nv)]).astype(np.float32)
    lim = config.coverage_xy
    xs = np.linspace(-lim, lim, 61)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)
    states = np.repeat(pose[None], len(grid), 0)
    states[:, :2] = grid
    feats = result["features"]
    with torch.no_grad():
        x = feats["standardise"](torch.as_tensor(states))
        values = [feats["value_net"](x, torch.full((len(x),), i, dtype=torch.long)).numpy()
                  for i in range(len(ant.goal_points(config)))]  # fmt: skip
        psi_bar = feats["encoder"](torch.as_tensor(states)).numpy()
    panels = [(v, f"task {i}: V(s, {i})") for i, v in enumerate(values)]
    panels += [(psi_bar[:, j], f"psi_bar[{j}]") for j in range(min(2, psi_bar.shape[1]))]
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.3 * (len(panels) + 1), 3.2))
    for ax, (v, title) in zip(axes, panels):
        im = ax.imshow(v.reshape(len(xs), len(xs)), origin="lower", extent=(-lim, lim, -lim, lim), cmap="viridis")
        for g in ant.goal_points(config):
            ax.add_patch(plt.Circle(tuple(g), config.goal_radius, fill=False, color="w", lw=1))
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    xy = result["coverage_xy"]
    axes[-1].hist2d(xy[:, 0], xy[:, 1], bins=40, range=[[-lim - 1, lim + 1]] * 2, cmap="Greys")
    axes[-1].set_title("coverage states (x-y)", fontsize=9)
    axes[-1].set_aspect("equal")
    fig.suptitle("phase 1 on Ant: values of the random policy and the distilled features at the resting pose",
                 fontsize=9)
    savefig(fig, out, "values")


def run_ant(config: ant.AntConfig, out: Path) -> dict:
    """The Ant pipeline once; Table 3a's zero-shot returns, Fig. 1-style traces, Fig. 2-style saliency."""
    result = ant.train(config)
    res = result["results"]
    metrics: dict = {
        "success": {m: r["zero_shot_return"] for m, r in res.items()},
        "position_saliency": {m: r["saliency"]["x-y position"] for m, r in res.items() if "saliency" in r},
        "skill_steps": {m: config.skill_steps for m in res if m != "sac"},
        "paper_success": {m: PAPER_TABLE_3A[m] for m in res},
        "any_skill_reaches": {m: r["any_skill_reaches"] for m, r in res.items() if "any_skill_reaches" in r},
        "mean_final_distance_from_origin": {m: r["mean_final_distance_from_origin"] for m, r in res.items()
                                            if "traces" in r},  # fmt: skip
        "saliency": {m: r["saliency"] for m, r in res.items() if "saliency" in r},
        "pseudo_reward": {m: r.get("pseudo_reward") for m, r in res.items() if "traces" in r},
        "per_goal": {m: r["per_goal"] for m, r in res.items()},
        "test_goals": ant.test_goals(config),
        "phase_seconds": result["phase_seconds"],
        "seconds_per_1k_skill_steps": {m: 1000 * r["train_seconds"] / config.skill_steps for m, r in res.items()
                                       if "traces" in r},  # fmt: skip
        "cpu_seconds_per_1k_skill_steps": {m: 1000 * r["train_cpu_seconds"] / config.skill_steps
                                           for m, r in res.items() if "train_cpu_seconds" in r},  # fmt: skip
        "feature_history": result["features"]["history"],
    }
    if result["read_back"]:  # a table made over several sittings: its parts' time, not this sitting's
        parts = result["phase_seconds"]
        metrics["wall_seconds"] = parts["coverage"] + parts["features"] + sum(
            r.get("train_seconds", r["wall_seconds"]) for r in res.values())
    _value_maps(result, config, out)
    skill_methods = [m for m in res if "traces" in res[m]]
    if skill_methods:
        goals = ant.test_goals(config)
        fig, axes = plt.subplots(1, len(skill_methods), figsize=(3.6 * len(skill_methods), 3.8), squeeze=False)
        for ax, m in zip(axes[0], skill_methods):
            traces = res[m]["traces"]
            plot_traces(ax, [t for tz in traces for t in tz], [z for z, tz in enumerate(traces) for _ in tz],
                        size=None)  # fmt: skip
            ax.add_patch(plt.Rectangle((-1, -1), 2, 2, fill=False, color="0.6", lw=1))  # 2 m x 2 m, for scale
            for g, ok in zip(goals, res[m]["per_goal"]):
                ax.add_patch(plt.Circle(tuple(g), config.goal_radius, fill=False, color="g" if ok > 0 else "r", lw=0.8))
            ax.set(xlim=(-3.2, 3.2), ylim=(-3.2, 3.2))
            ax.set_title(f"{ant.LABELS[m]}\nzero-shot {res[m]['zero_shot_return']:.2f}", fontsize=9)
        fig.suptitle(f"{config.num_skills} skills from the origin after {config.skill_steps} steps (grey: 2 m x 2 m; "
                     "circles: test goals, green if reached)", fontsize=9)
        savefig(fig, out, "traces")
    fig, ax = plt.subplots(figsize=(1.3 * len(res) + 2, 3.2))
    names = list(res)
    ax.bar(range(len(names)), [res[m]["zero_shot_return"] for m in names], color="C0", alpha=0.7, label="ours")
    ax.scatter(range(len(names)), [PAPER_TABLE_3A[m] for m in names], color="k", marker="_", s=300,
               label="paper (Table 3a)")  # fmt: skip
    ax.set_xticks(range(len(names)), [ant.LABELS[m].split(" (")[0] for m in names], rotation=20, fontsize=8)
    ax.set(ylim=(0, 1.05), ylabel="zero-shot return")
    ax.legend(fontsize=8)
    ax.set_title(f"{config.eval_goals} test goals, {config.skill_steps} skill steps per method", fontsize=9)
    savefig(fig, out, "zero_shot")
    return metrics


#: the flag set of Table 3a's long Ant runs (``ant`` experiment): the skill phase with 0.25 updates per step
#: (not 1) and 128-unit actor and critics (not 256) (the CPU per step of each:
#: ``python -m benchmarks.ant_throughput --levers``)
DIVRS_ANT_FLAGS: tuple[str, ...] = ("--seed", "0", "--skill-steps", "500000", "--sac.updates-per-step", "0.25",
                                    "--sac.hidden", "128", "128")  # fmt: skip
TABLE_3A_QUICK: tuple[str, ...] = ("--coverage-steps", "3200", "--td-steps", "20", "--distill-steps", "20",
                                   "--num-skills", "2", "--skill-steps", "1000", "--eval-goals", "2",
                                   "--eval-episodes", "1", "--sac.hidden", "32", "32")  # fmt: skip
"""the quick flags of the Table 3a rows (``make reproduce QUICK=1``)"""
TABLE_3A_OURS = ("success divrs {success.divrs:.2f}, diayn {success.diayn:.2f}, diayn_xy {success.diayn_xy:.2f}, "
                 "fwd_mi {success.fwd_mi:.2f}, fwd_mi_xy {success.fwd_mi_xy:.2f}, sac {success.sac:.2f}; saliency on "
                 "position divrs {position_saliency.divrs:.2f} vs diayn {position_saliency.diayn:.2f} "
                 "({skill_steps.divrs} skill steps per method)")  # fmt: skip
"""what the Table 3a rows report"""


def table_3a_noise_row(steps: str, quick_steps: str, name: str, detail: str, claim: str) -> Headline:
    """A longer run of the blurred-discriminator table (``ant_noise``): ``steps`` skill steps per method,
    each continued from the shorter table's checkpoints (copy its folder without ``*.result.pkl``)."""
    return Headline(
        ("--seed", "0", "--skill-steps", steps, "--sac.updates-per-step", "0.25", "--sac.hidden", "128", "128",
         "--disc-noise", "0.5", "--checkpoint-dir", f"runs/checkpoints/hw7_divrs-{name}"),
        (*TABLE_3A_QUICK, "--skill-steps", quick_steps, "--disc-noise", "0.5"),
        "Smith et al. 2022", f"Table 3a as the row above {detail}", claim,
        TABLE_3A_OURS, "zero_shot.png", name, figures=False)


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
        headlines=(Headline(
            ("--seed", "0", "--learner", "sampled"),
            ("--num-seeds", "1", "--feature-steps", "51200", "--skill-steps", "20000"),
            "Smith et al. 2022, Learning Skills Diverse in Value-Relevant Features", "Theorem 3.1, App. D / Fig. 8",
            "skills on value-relevant features carry more information about value than DIAYN's on raw "
            "observations, and fewer of them stay at the start playing with the shadows",
            "I(Z; V) {mi_value.divrs:.2f} vs {mi_value.diayn:.2f} nats (DIVRS ahead on "
            "{divrs_beats_diayn.mi_value} of {divrs_beats_diayn.seeds} seeds); skills staying put "
            "{skills_stay_put.divrs:.1f} vs {skills_stay_put.diayn:.1f} of 8", "occupancy.png"),
            Headline(  # the lecture's exact-learner table
                ("--seed", "0", "--learner", "exact"),
                ("--num-seeds", "1", "--feature-steps", "51200", "--learner", "exact"),
                "Smith et al. 2022", "Theorem 3.1 (skills from an exact planner)",
                "with optimal skills, those on value-relevant features carry more information about value "
                "than DIAYN's on raw observations",
                "I(Z; V) {mi_value.divrs:.2f} vs {mi_value.diayn:.2f} nats (DIVRS ahead on "
                "{divrs_beats_diayn.mi_value} of {divrs_beats_diayn.seeds} seeds); I(Z; shadows) "
                "{mi_shadows.divrs:.2f} vs {mi_shadows.diayn:.2f}", "occupancy.png", "shadowgrid_exact"),
            Headline(  # the lecture's longer sampled run
                ("--seed", "0", "--learner", "sampled", "--num-seeds", "3", "--skill-steps", "400000"),
                ("--num-seeds", "1", "--feature-steps", "51200", "--skill-steps", "20000"),
                "Smith et al. 2022", "Theorem 3.1, App. D (twice the skill steps)",
                "the gap in information about value holds with longer skill training",
                "I(Z; V) {mi_value.divrs:.2f} vs {mi_value.diayn:.2f} nats (DIVRS ahead on "
                "{divrs_beats_diayn.mi_value} of {divrs_beats_diayn.seeds} seeds); I(Z; shadows) "
                "{mi_shadows.divrs:.2f} vs {mi_shadows.diayn:.2f}", "occupancy.png", "shadowgrid_400k",
                figures=False),
        ),
    ),
    Experiment(
        "fwd_rev",
        FwdRevConfig,
        run_fwd_rev,
        "forward vs reverse MI skills with SAC on PointMass-v0 from random starts (App. C, Fig. 7), over seeds",
        lecture_args=("--num-seeds", "3"),  # make figures stays within 15 min; the headline has 10 seeds
        headlines=(Headline(
            ("--seed", "0", "--num-seeds", "10"), ("--num-seeds", "1", "--total-steps", "3000"),
            "Smith et al. 2022", "App. C, Fig. 7 (point mass, random starts)",
            "forward-MI skills reach one place from any start; reverse-MI skills split the plane into regions",
            "final spread per skill {final_spread.forward:.3f} (forward) vs {final_spread.reverse:.3f} (reverse); "
            "split skills {split_skills.forward:.1f} vs {split_skills.reverse:.1f} of 8 "
            "(mean of {config.num_seeds} seeds)",
            "traces.png", "fwd_rev_10_seeds", figures=False),),
    ),
    Experiment(
        "ant",
        ant.AntConfig,
        run_ant,
        "DIVRS on Ant vs DIAYN and forward-MI DIAYN (each with and without the x-y prior) and SAC: zero-shot "
        "goal reaching (Table 3a); --checkpoint-dir DIR makes it resumable, one method at a time",
        headlines=(Headline(
            (*DIVRS_ANT_FLAGS, "--checkpoint-dir", "runs/checkpoints/hw7_divrs-ant"),
            TABLE_3A_QUICK,
            "Smith et al. 2022", "Table 3a and Fig. 2 (Ant, zero-shot reaching of 10 unseen goals)",
            "DIVRS skills reach unseen goals as well as DIAYN with the hand-made x-y prior, far better than "
            "DIAYN, forward-MI DIAYN and SAC with the same budget",
            TABLE_3A_OURS, "zero_shot.png", figures=False),
            Headline(
            (*DIVRS_ANT_FLAGS, "--disc-noise", "0.5", "--checkpoint-dir", "runs/checkpoints/hw7_divrs-ant_noise"),
            (*TABLE_3A_QUICK, "--disc-noise", "0.5"),
            "Smith et al. 2022", "Table 3a with the reverse-MI discriminators trained on x-y and states blurred by "
            "Gaussian noise (the --disc-noise flag; not the paper's)",
            "once DIAYN's reward no longer saturates, its skills walk and reach goals, and DIVRS still leads it",
            TABLE_3A_OURS, "zero_shot.png", "ant_noise", figures=False),
            table_3a_noise_row("1000000", "2000", "ant_noise_1m",
                               "with twice the skill steps (a third of the paper's 3M)",
                               "DIVRS's zero-shot success approaches the paper's with more skill steps, and stays "
                               "ahead of DIAYN"),
            table_3a_noise_row("1500000", "3000", "ant_noise_1500k",
                               "with half as many skill steps again (half the paper's 3M)",
                               "DIVRS reaches the paper's level, far ahead of DIAYN, and DIAYN with the hand-made "
                               "x-y prior catches up with more skill steps")),
    ),
]


if __name__ == "__main__":
    main(EXPERIMENTS)
