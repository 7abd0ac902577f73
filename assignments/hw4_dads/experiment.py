"""Experiments of hw4: ``python -m assignments.hw4_dads.experiment NAME [--seed S] [--out DIR] [flags]``.

- ``pointmass_discrete``: DADS with K = 8 one-hot skills on a 20-wide PointMass arena; skill
  traces, the model's predicted trajectories against the real ones and the
  held-out DADS reward of fresh rollouts.
- ``pointmass_continuous``: DADS with z ~ U(-1, 1)^2; the heading each z ends up with over a grid
  of skills, traces, prediction error and held-out reward.
- ``mpc``: zero-shot goal reaching by planning in skill space with the learned model (MPPI)
  against random skills, the best fixed skill, and DIAYN's skills (your hw3 DIAYN) with a
  skill-dynamics model fitted afterwards and the same discrete planner as DADS's discrete skills.
- ``mpc_seeds``: ``mpc`` at ``--num-seeds`` consecutive seeds; each method's mean and range over them.
- ``mujoco``: DADS on the official Ant (x-y prior, D = 2, L = 100); smoke-sized by default.
- ``ant``: DADS on the Ant as the official off-policy Ant config trains it (``AntDADSConfig``:
  reward scale, learned temperature, lr, warm-up from the initial policy), measured at the end:
  the skills' displacement against a random policy's, the model's held-out prediction error
  against a constant predictor's, and zero-shot MPC to goals 2-5 m away; smoke-sized by default
  (``DADS_ANT_FLAGS`` is a long run's flag set).

Each writes ``metrics.json`` and its plots into ``--out`` (default ``runs/NAME-seedS``).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rlcourse.experiment import Experiment, Headline, main, parallel_map
from rlcourse.plotting import plot_curves, plot_traces, savefig
from rlcourse.skills import evaluate_skills, rollout_skills

from ..hw3_diayn.diayn import DIAYNConfig
from ..hw3_diayn.diayn import make_env as make_diayn_env
from ..hw3_diayn.diayn import train as train_diayn
from .dads import (
    DADSAntConfig,
    DADSConfig,
    compute_dads_reward,
    dynamics_io,
    fit_skill_dynamics,
    make_env,
    make_predictor,
    sample_skills,
    train,
    transitions,
)
from .planning import (
    MPCConfig,
    best_fixed_controller,
    discrete_controller,
    env_executor,
    evaluate_controllers,
    mppi_controller,
    random_skill_controller,
    sample_goals,
)


@dataclass
class DiscreteDADSConfig(DADSConfig):
    """DADS with K discrete one-hot skills on PointMass."""

    discrete: bool = True
    """one-hot skills, uniform over K = skill_dim"""
    skill_dim: int = 8
    """K, the one-hot width of the discrete skill vector: eight skills, as in hw3's DIAYN"""
    total_steps: int = 20_000
    """environment steps. The skills are set after 10k, but the 10,000-step replay then still holds
    the first, random and slower, steps, so the model's predicted paths fall short of the real ones
    (final-position error 2.2 at 10k, 0.5 at 20k, seed 0)"""


@dataclass
class MPCExperimentConfig(MPCConfig):
    """Goal reaching by planning with learned skills: DADS (continuous and discrete), DIAYN, baselines."""

    dads_steps: int = 20_000
    """training steps of DADS with continuous skills (D = 2), planned with MPPI"""
    dads_discrete_steps: int = 10_000
    """training steps of DADS with K discrete skills, planned by trying every skill (0: skip)"""
    num_skills: int = 8
    """K: discrete skills of DADS and of DIAYN"""
    diayn_steps: int = 15_000
    """training steps of DIAYN (your hw3 DIAYN, on the same arena and episodes)"""
    fit_episodes: int = 10
    """rollouts per DIAYN skill that the after-the-fact skill-dynamics model is fitted to"""
    fit_steps: int = 2_000
    """Adam steps of that fit"""
    fixed_grid: int = 5
    """the best fixed continuous skill is chosen from a fixed_grid x fixed_grid grid over [-1, 1]^2"""
    env_kwargs: dict[str, Any] = field(default_factory=lambda: {"size": 10.0})
    """the arena of every method (PointMass keyword arguments)"""


@dataclass
class AntDADSConfig(DADSAntConfig):
    """DADS on the Ant as the official off-policy Ant run trains it (google-research/dads,
    ``configs/ant_xy_offpolicy.txt`` with ``dads_off.py`` and TF-Agents' SAC): the reward scaled by
    1 / agent_entropy, a temperature learned against TF-Agents' default target entropy, lr 3e-4,
    2,000 warm-up steps from the initial policy, 500 collected steps then 64 agent and 8 model
    updates, a 10k buffer, 200-step episodes, C = 4, L = 100. Two measured changes make a step
    cheap enough for a CPU (``python -m benchmarks.ant_throughput --levers``): the reward's prior
    draws are shared by the batch, and the networks are narrower than the official 512 units."""

    total_steps: int = 3_000
    """environment steps (smoke-sized: the warm-up and one update phase; a long run is
    ``DADS_ANT_FLAGS``; the official run is 10,000 iterations of 500 steps, 5M)"""
    learning_starts: int = 2_000
    """the official initial_collect_steps: no updates before, the initial policy acts (random_warmup off)"""
    random_warmup: bool = False
    """the official initial collection runs the (untrained) collect policy, not uniform actions"""
    lr: float = 3e-4
    """the official agent_lr of the actor, the critics and the temperature"""
    alpha: float = 1.0
    """the temperature's initial value: TF-Agents' SAC starts from initial_log_alpha = 0"""
    learn_alpha: bool = True
    """TF-Agents' SAC, which the official agent extends, always learns the temperature"""
    target_entropy: float | None = -4.0
    """TF-Agents' default target entropy, -dim(A) / 2 (the Ant's 8 motors)"""
    reward_scale: float = 10.0
    """the official reward_scale_factor = 1 / agent_entropy with agent_entropy = 0.1"""
    batched_log_prob: bool = True
    """the off-policy correction's behaviour log-probabilities in one call per update phase, not per step"""
    shared_prior_draws: bool = True
    """the reward's L prior draws shared by the batch: unbiased per transition, L rows instead of L x B"""
    hidden: tuple[int, ...] = (128, 128)
    """actor and critics: narrower than the official 512 units, which cost several times as much per
    Ant step (``python -m benchmarks.ant_throughput --levers`` measures each width)"""
    dynamics_hidden: tuple[int, ...] = (128, 128)
    """skill dynamics (official 512; under the x-y prior it maps z alone to a mixture over Delta)"""
    eval_grid: int = 3
    """the displacement is measured on an eval_grid x eval_grid grid of z over [-1, 1]^2 (mean action)"""
    eval_episodes: int = 2
    """episodes per skill of the displacement measurement (and of the random policy's)"""
    heldout_skills: int = 16
    """prior skills whose stochastic rollouts (one episode each) score the model's prediction error"""
    mpc_goals: int = 10
    """goals of the zero-shot MPC evaluation, at a uniform distance in [goal_min_distance,
    goal_max_distance] from the origin and a uniform direction"""
    goal_min_distance: float = 2.0
    """nearest goal (metres)"""
    goal_max_distance: float = 5.0
    """farthest goal (metres)"""
    mpc_episode_length: int = 200
    """environment steps of one goal-reaching episode"""
    primitive_horizon: int = 10
    """H_Z: steps each planned skill is held (the official primitive_horizon)"""
    fixed_grid: int = 3
    """the best fixed skill is chosen per goal from a fixed_grid x fixed_grid grid over [-1, 1]^2"""


#: the flag set of a long Ant DADS run (``ant`` experiment)
DADS_ANT_FLAGS: tuple[str, ...] = ("--seed", "0", "--total-steps", "1000000")


# ---------------------------------------------------------------------------------------------
# measurements shared by the experiments


def skill_vectors(config: DADSConfig, skills: list) -> list[np.ndarray]:
    """What the wrapper appends for each skill: one-hots of indices, or the z's themselves."""
    if config.discrete:
        return [np.eye(config.skill_dim, dtype=np.float32)[int(k)] for k in skills]
    return [np.asarray(z, dtype=np.float32) for z in skills]


def heldout_reward(result: dict, config: DADSConfig, skills: list, episodes: int, seed: int) -> float:
    """The mean DADS reward of fresh rollouts (stochastic policy, new seeds) under the final model."""
    traces = rollout_skills(result["policy"], partial(make_env, config), skills, episodes, seed)
    data = transitions(traces, skill_vectors(config, skills))
    s_tilde, z, delta = dynamics_io(data["obs"], data["next_obs"], config.skill_dim, config.obs_dims,
                                    config.coord_dims)  # fmt: skip
    reward = compute_dads_reward(result["model"], s_tilde, z, delta, np.random.default_rng(seed), config.discrete,
                                 config.prior_samples)  # fmt: skip
    return float(reward.mean())


def predicted_vs_actual(result: dict, config: DADSConfig, skills: list, seed: int) -> tuple[list, list]:
    """Each skill from the same start: the real trajectory (the policy's mean action) and the one the
    model predicts, o_{t+1} = o_t + E_q[Delta] (what the planner simulates)."""
    actual = [tz[0][:, list(result["obs_dims"])] for tz in
              rollout_skills(result["policy"], partial(make_env, config), skills, 1, seed, deterministic=True)]
    predict = make_predictor(result["model"], result["input_positions"])
    predicted = []
    for z, real in zip(skill_vectors(config, skills), actual):
        o = [real[0].astype(np.float64)]
        for _ in range(len(real) - 1):
            o.append(predict(o[-1][None], z[None])[0])
        predicted.append(np.array(o))
    return actual, predicted


def prediction_error(actual: list, predicted: list) -> float:
    """Mean distance between the predicted and the real final positions."""
    return float(np.mean([np.linalg.norm(a[-1, :2] - p[-1, :2]) for a, p in zip(actual, predicted)]))


def plot_training(history: list[dict], out: Path, log_bound: float) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    rows = [h for h in history if "dads_reward" in h]
    steps = np.array([h["step"] for h in rows])
    plot_curves(axes[0], steps, {"DADS reward (batch mean)": np.array([h["dads_reward"] for h in rows])})
    axes[0].axhline(log_bound, ls=":", color="0.5", label="ceiling log(L + 1)")
    axes[0].legend()
    axes[0].set(xlabel="environment steps", ylabel="nats")
    plot_curves(axes[1], steps, {"log q(Delta | z)": np.array([h["log_q"] for h in rows])})
    axes[1].legend()
    axes[1].set(xlabel="environment steps", ylabel="standardised units")
    savefig(fig, out, "curves")


def plot_predictions(actual: list, predicted: list, out: Path, size: float, title: str) -> None:
    fig, ax = plt.subplots(figsize=(4.4, 4.4))
    plot_traces(ax, actual, list(range(len(actual))), size=size, title=title)
    cmap = plt.get_cmap("tab10" if len(actual) <= 10 else "tab20")
    for i, p in enumerate(predicted):
        ax.plot(p[:, 0], p[:, 1], "--", color=cmap(i % cmap.N), lw=1.5, alpha=0.9)
    savefig(fig, out, "predictions")


def arena(config: DADSConfig) -> float:
    return float(config.env_kwargs.get("size", 1.0))


# ---------------------------------------------------------------------------------------------
# the experiments


def run_pointmass_discrete(config: DADSConfig, out: Path) -> dict:
    result = train(config)
    k = config.skill_dim
    ev = evaluate_skills(result["policy"], partial(make_env, config), k, 4, seed=config.seed + 100_000,
                         features=config.obs_dims)  # fmt: skip
    fig, ax = plt.subplots(figsize=(4.4, 4.4))
    traces = [t for tz in ev["traces"] for t in tz[:3]]
    plot_traces(ax, traces, [z for z, tz in enumerate(ev["traces"]) for _ in tz[:3]], size=arena(config),
                title=f"DADS, K={k}: 3 rollouts per skill")  # fmt: skip
    savefig(fig, out, "traces")
    actual, predicted = predicted_vs_actual(result, config, list(range(k)), config.seed + 200_000)
    plot_predictions(actual, predicted, out, arena(config), "real (solid) vs predicted (dashed)")
    plot_training(result["history"], out, np.log(k))
    return {
        "heldout_dads_reward": heldout_reward(result, config, list(range(k)), 4, config.seed + 300_000),
        "reward_ceiling": float(np.log(k)),
        "prediction_error": prediction_error(actual, predicted),
        "skill_accuracy": ev["skill_accuracy"],
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
        "train_seconds": result["train_seconds"],
        "history": result["history"],
    }


def skill_grid(n: int) -> np.ndarray:
    """An n x n grid over [-1, 1]^2, row-major in (z_1, z_2)."""
    g = np.linspace(-1.0, 1.0, n)
    return np.array([[a, b] for a in g for b in g], dtype=np.float32)


def run_pointmass_continuous(config: DADSConfig, out: Path) -> dict:
    if config.discrete or config.skill_dim != 2:
        raise ValueError("pointmass_continuous draws a map over z in [-1, 1]^2: use continuous skills, skill_dim=2")
    result = train(config)
    n = 21
    grid = skill_grid(n)
    finals = np.array([tz[0][-1, :2] - tz[0][0, :2] for tz in rollout_skills(
        result["policy"], partial(make_env, config), list(grid), 1, config.seed + 100_000, deterministic=True)])
    heading = np.arctan2(finals[:, 1], finals[:, 0]).reshape(n, n)
    reach = np.linalg.norm(finals, axis=1).reshape(n, n)
    fig, axes = plt.subplots(1, 2, figsize=(8.8, 3.9))
    im = axes[0].imshow(heading.T, origin="lower", extent=(-1, 1, -1, 1), cmap="hsv", vmin=-np.pi, vmax=np.pi)
    fig.colorbar(im, ax=axes[0], label="final heading (rad)")
    axes[0].set(xlabel="$z_1$", ylabel="$z_2$", title="where each skill ends up: heading")
    im = axes[1].imshow(reach.T, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis")
    fig.colorbar(im, ax=axes[1], label="distance travelled")
    axes[1].set(xlabel="$z_1$", ylabel="$z_2$", title=f"... and how far ({config.episode_length} steps)")
    for ax in axes:
        ax.grid(False)
    savefig(fig, out, "heading")
    probe = list(skill_grid(3))
    actual, predicted = predicted_vs_actual(result, config, probe, config.seed + 200_000)
    plot_predictions(actual, predicted, out, arena(config), "3 x 3 grid of z: real vs predicted")
    plot_training(result["history"], out, np.log(config.prior_samples + 1))
    return {
        "heldout_dads_reward": heldout_reward(result, config, list(skill_grid(5)), 2, config.seed + 300_000),
        "reward_ceiling": float(np.log(config.prior_samples + 1)),
        "prediction_error": prediction_error(actual, predicted),
        "mean_distance_travelled": float(reach.mean()),
        "train_seconds": result["train_seconds"],
        "history": result["history"],
    }


def _dads_config(config: MPCExperimentConfig, **kw: Any) -> DADSConfig:
    return DADSConfig(seed=config.seed, env_kwargs=dict(config.env_kwargs), episode_length=config.episode_length,
                      **kw)  # fmt: skip


def run_mpc(config: MPCExperimentConfig, out: Path) -> dict:
    """Every method meets the same goals from the same starts (goal j: environment seed seed + 1000 + j)."""
    timings: dict[str, float] = {}
    clock = _Clock(timings)
    goals = sample_goals(np.random.default_rng([config.seed, 7]), config.num_goals, config.goal_low, config.goal_high,
                         np.zeros(2), config.min_goal_distance)  # fmt: skip
    controllers = {}
    # DADS, continuous skills, MPPI
    dcfg = _dads_config(config, total_steps=config.dads_steps)
    dads = train(dcfg)
    clock.lap("dads_train")
    execute = env_executor(dads["policy"], partial(make_env, dcfg), dads["obs_dims"], config.primitive_horizon)
    predict = make_predictor(dads["model"], dads["input_positions"])
    controllers["dads"] = mppi_controller(predict, execute, config, dcfg.skill_dim)
    controllers["random"] = random_skill_controller(execute, config, lambda rng: rng.uniform(-1, 1, dcfg.skill_dim))
    controllers["best_fixed"] = best_fixed_controller(execute, config, skill_grid(config.fixed_grid))
    eye = np.eye(config.num_skills)
    # DADS, discrete skills, the discrete planner
    if config.dads_discrete_steps > 0:
        kcfg = _dads_config(config, total_steps=config.dads_discrete_steps, discrete=True, skill_dim=config.num_skills)
        disc = train(kcfg)
        clock.lap("dads_discrete_train")
        kexec = env_executor(disc["policy"], partial(make_env, kcfg), disc["obs_dims"], config.primitive_horizon)
        kpred = make_predictor(disc["model"], disc["input_positions"])
        controllers["dads_discrete"] = discrete_controller(kpred, kexec, config, config.num_skills)
    # DIAYN (hw3), a skill-dynamics model fitted afterwards, the same discrete planner
    acfg = DIAYNConfig(seed=config.seed, num_skills=config.num_skills, total_steps=config.diayn_steps,
                       env_kwargs=dict(config.env_kwargs), episode_length=config.episode_length)  # fmt: skip
    diayn = train_diayn(acfg)
    make_a = partial(make_diayn_env, acfg)
    traces = rollout_skills(diayn["agent"], make_a, list(range(config.num_skills)), config.fit_episodes,
                            seed=config.seed + 500_000)  # fmt: skip
    model = fit_skill_dynamics(transitions(traces, list(eye.astype(np.float32))), config.num_skills, obs_dims=(0, 1),
                               coord_dims=(0, 1), hidden=dcfg.dynamics_hidden, steps=config.fit_steps,
                               seed=config.seed)  # fmt: skip
    clock.lap("diayn_train_and_fit")
    aexec = env_executor(diayn["agent"], make_a, (0, 1), config.primitive_horizon)
    controllers["diayn"] = discrete_controller(make_predictor(model, []), aexec, config, config.num_skills)
    controllers["diayn_best_fixed"] = best_fixed_controller(aexec, config, eye)

    table = evaluate_controllers(controllers, goals, seed=config.seed + 1000, success_radius=config.success_radius)
    clock.lap("evaluation")
    examples = {name: table["paths"][name][:4] for name in ("dads", "diayn", "random", "best_fixed")}
    _plot_mpc(table, examples, goals[:4], out, float(config.env_kwargs.get("size", 1.0)))
    return {**{k: table[k] for k in ("normalized_distance", "final_distance", "success_rate", "per_goal")},
            "goals": goals, "phase_seconds": timings}  # fmt: skip


@dataclass
class MPCSeedsConfig(MPCExperimentConfig):
    """The ``mpc`` experiment at seeds seed, seed + 1, ...: the mean and the range of every method."""

    num_seeds: int = 5
    """how many seeds, from --seed on (each about 2.3 CPU-minutes)"""
    workers: int = 1
    """seeds at once, each in its own process"""


def _mpc_one_seed(config: MPCSeedsConfig, seed: int) -> dict:
    """One seed of ``mpc`` (its plots go to a scratch folder: the summary has its own)."""
    one = MPCExperimentConfig(**{f: getattr(config, f) for f in MPCExperimentConfig.__dataclass_fields__})
    one.seed = seed
    cpu = time.process_time()
    with tempfile.TemporaryDirectory() as scratch:
        metrics = run_mpc(one, Path(scratch))
    return {**{k: metrics[k] for k in ("normalized_distance", "final_distance", "success_rate")},
            "cpu_seconds": time.process_time() - cpu}  # fmt: skip


def run_mpc_seeds(config: MPCSeedsConfig, out: Path) -> dict:
    """``mpc`` over seeds: per method the per-seed values, their mean, min and max (the lecture's table)."""
    seeds = [config.seed + i for i in range(config.num_seeds)]
    rows = parallel_map(_mpc_one_seed, [(config, s) for s in seeds], config.workers)
    metrics: dict[str, Any] = {"seeds": seeds, "cpu_seconds_per_seed": [r["cpu_seconds"] for r in rows]}
    for key in ("normalized_distance", "final_distance", "success_rate"):
        metrics[key] = {}
        for method in rows[0][key]:
            vals = [float(r[key][method]) for r in rows]
            metrics[key][method] = {"per_seed": vals, "mean": float(np.mean(vals)), "min": min(vals),
                                    "max": max(vals)}  # fmt: skip
    # DIAYN's planner minus DADS's discrete one, seed by seed (the same planner, the same goals)
    gap = [r["normalized_distance"]["diayn"] - r["normalized_distance"]["dads_discrete"] for r in rows]
    metrics["diayn_minus_dads_discrete"] = {"per_seed": gap, "min": min(gap), "max": max(gap)}
    names = list(metrics["normalized_distance"])
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.boxplot([metrics["normalized_distance"][n]["per_seed"] for n in names], showmeans=True)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=25)
    ax.axhline(1.0, ls=":", color="0.5")
    ax.set(ylabel="normalised distance (lower is better)", title=f"goal reaching over seeds {seeds[0]}-{seeds[-1]}")
    savefig(fig, out, "mpc_seeds")
    return metrics


class _Clock:
    """Wall-clock and CPU seconds of consecutive phases, into ``timings`` (``NAME`` and ``NAME_cpu``)."""

    def __init__(self, timings: dict[str, float]):
        self.timings = timings
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def lap(self, name: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        self.timings[name], self.timings[f"{name}_cpu"] = wall - self.wall, cpu - self.cpu
        self.wall, self.cpu = wall, cpu


def _plot_mpc(table: dict, examples: dict, goals: np.ndarray, out: Path, size: float) -> None:
    names = list(table["normalized_distance"])
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.8), gridspec_kw={"width_ratios": [1.3, 1]})
    nd = [table["per_goal"][n]["normalized_distance"] for n in names]
    axes[0].boxplot(nd, showmeans=True)
    axes[0].set_xticks(range(1, len(names) + 1), names, rotation=25)
    axes[0].axhline(1.0, ls=":", color="0.5")
    axes[0].set(ylabel="normalised distance (lower is better)", title="goal reaching, one box per method")
    ax = axes[1]
    colors = {"dads": "C0", "diayn": "C3", "random": "0.6", "best_fixed": "C2"}
    lim = max(3.5, float(np.abs(goals).max()) + 1)
    for name, paths in examples.items():
        for j, p in enumerate(paths):
            ax.plot(p[:, 0], p[:, 1], color=colors[name], lw=1.2, alpha=0.85, label=name if j == 0 else None)
    ax.plot(goals[:, 0], goals[:, 1], "k*", ms=10, label="goals")
    ax.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", title="four goals, each method")
    ax.legend(fontsize=7, loc="lower left")
    savefig(fig, out, "mpc")


def run_mujoco(config: DADSAntConfig, out: Path) -> dict:
    """Smoke-sized by default; see the README for the full command and its cost per 1,000 steps."""
    result = train(config)
    probe = list(skill_grid(3)) if not config.discrete else list(range(config.skill_dim))
    traces = rollout_skills(result["policy"], partial(make_env, config), probe, 1, config.seed + 100_000,
                            deterministic=True)  # fmt: skip
    xy = [tz[0][:, list(result["obs_dims"])] for tz in traces]
    fig, ax = plt.subplots(figsize=(4.4, 4.4))
    plot_traces(ax, xy, list(range(len(xy))), size=None, title=f"DADS on {config.env_id}: x-y of a 3 x 3 grid of z")
    savefig(fig, out, "traces")
    # the cost of a long run: collection per step, and updates per step once they run (after learning_starts)
    collect = (result["train_seconds"] - result["update_seconds"]) / config.total_steps
    update = result["update_seconds"] / max(config.total_steps - config.learning_starts, 1)
    return {
        "seconds_per_1k_steps": 1000 * (collect + update),
        "update_seconds_per_1k_steps": 1000 * update,
        "mean_distance_travelled": float(np.mean([np.linalg.norm(t[-1] - t[0]) for t in xy])),
        "last": result["history"][-1] if result["history"] else {},
        "train_seconds": result["train_seconds"],
        "train_cpu_seconds": result["train_cpu_seconds"],
    }


class _RandomActions:
    """Uniformly random actions: how far the body gets by flailing (the displacement's yardstick)."""

    def __init__(self, low: np.ndarray, high: np.ndarray, seed: int):
        self.low, self.high, self.rng = low, high, np.random.default_rng(seed)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        return self.rng.uniform(self.low, self.high, size=(len(obs), len(self.low))).astype(np.float32)


def ring_goals(rng: np.random.Generator, n: int, low: float, high: float) -> np.ndarray:
    """``n`` goals (n, 2) at a uniform distance in [low, high] from the origin, uniform direction."""
    r, a = rng.uniform(low, high, n), rng.uniform(-np.pi, np.pi, n)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def displacement_curve(displacements: list, bins: int = 20) -> dict[str, list[float]]:
    """The training episodes' x-y displacement, averaged over ``bins`` equal spans of steps."""
    if not displacements:
        return {"step": [], "displacement": []}
    steps, disp = np.array(displacements, dtype=np.float64).T
    edges = np.linspace(0, steps.max(), bins + 1)
    rows = [(float(edges[i + 1]), float(disp[(steps > edges[i]) & (steps <= edges[i + 1])].mean()))
            for i in range(bins) if np.any((steps > edges[i]) & (steps <= edges[i + 1]))]  # fmt: skip
    return {"step": [r[0] for r in rows], "displacement": [r[1] for r in rows]}


def run_ant(config: AntDADSConfig, out: Path) -> dict:
    """Train DADS on the Ant, then measure: displacement, held-out prediction error, zero-shot MPC."""
    result = train(config)
    policy, model = result["policy"], result["model"]
    make = partial(make_env, config)
    xy = list(config.coord_dims)
    # 1. how far the skills carry the body in one episode, against uniformly random actions
    probe = list(skill_grid(config.eval_grid))
    traces = rollout_skills(policy, make, probe, config.eval_episodes, config.seed + 100_000, deterministic=True)
    space = make().action_space
    rand = rollout_skills(_RandomActions(space.low, space.high, config.seed), make, probe, config.eval_episodes,
                          config.seed + 100_000)  # fmt: skip
    disp = float(np.mean([np.linalg.norm(t[-1, xy] - t[0, xy]) for tz in traces for t in tz]))
    rand_disp = float(np.mean([np.linalg.norm(t[-1, xy] - t[0, xy]) for tz in rand for t in tz]))
    # 2. the model's one-step x-y prediction on fresh stochastic rollouts, against the best constant
    zs = list(sample_skills_for(config, config.heldout_skills, config.seed + 200_000))
    held = rollout_skills(policy, make, zs, 1, config.seed + 200_000)
    s_tilde, z, delta = dynamics_io(**transitions(held, zs), skill_dim=config.skill_dim, obs_dims=result["obs_dims"],
                                    coord_dims=config.coord_dims)  # fmt: skip
    pred = model.predict_delta(s_tilde, z)
    err = float((pred - delta).norm(dim=1).mean())
    const_err = float((delta - delta.mean(0)).norm(dim=1).mean())
    # 3. zero-shot goal reaching with the learned model (MPPI), random skills and the best fixed skill
    mcfg = MPCConfig(seed=config.seed, primitive_horizon=config.primitive_horizon,
                     episode_length=config.mpc_episode_length, num_goals=config.mpc_goals)  # fmt: skip
    goals = ring_goals(np.random.default_rng([config.seed, 7]), config.mpc_goals, config.goal_min_distance,
                       config.goal_max_distance)  # fmt: skip
    execute = env_executor(policy, make, result["obs_dims"], config.primitive_horizon)
    predict = make_predictor(model, result["input_positions"])
    controllers = {
        "dads": mppi_controller(predict, execute, mcfg, config.skill_dim),
        "random": random_skill_controller(execute, mcfg, lambda rng: rng.uniform(-1, 1, config.skill_dim)),
        "best_fixed": best_fixed_controller(execute, mcfg, skill_grid(config.fixed_grid)),
    }
    table = evaluate_controllers(controllers, goals, seed=config.seed + 1000, success_radius=1.0)
    curve = displacement_curve(result["displacements"])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    plot_traces(axes[0], [tz[0][:, xy] for tz in traces], list(range(len(traces))), size=None,
                title=f"DADS on the Ant, {config.total_steps:,} steps: a 3 x 3 grid of z")  # fmt: skip
    axes[1].plot(curve["step"], curve["displacement"], marker="o")
    axes[1].axhline(rand_disp, ls=":", color="0.5", label="random actions")
    axes[1].set(xlabel="environment steps", ylabel="x-y displacement per episode", title="training episodes")
    axes[1].legend()
    savefig(fig, out, "ant")
    collect = (result["train_seconds"] - result["update_seconds"]) / config.total_steps
    return {
        "displacement_ratio": disp / max(rand_disp, 1e-9),
        "skill_displacement": disp,
        "random_displacement": rand_disp,
        "prediction_error_ratio": err / max(const_err, 1e-9),
        "prediction_error": err,
        "constant_prediction_error": const_err,
        "normalized_distance": table["normalized_distance"],
        "final_distance": table["final_distance"],
        "success_rate": table["success_rate"],
        "goals": goals,
        "total_steps": config.total_steps,
        "displacement_curve": curve,
        "seconds_per_1k_steps": 1000 * (collect + result["update_seconds"] / max(config.total_steps, 1)),
        "last": result["history"][-1] if result["history"] else {},
        "train_seconds": result["train_seconds"],
        "train_cpu_seconds": result["train_cpu_seconds"],
    }


def sample_skills_for(config: DADSConfig, n: int, seed: int) -> np.ndarray:
    """``n`` skills from the prior (your ``sample_skills``) on a generator of ``seed``."""
    return sample_skills(np.random.default_rng(seed), n, config.skill_dim, config.discrete)


EXPERIMENTS = [
    Experiment(
        "pointmass_discrete",
        DiscreteDADSConfig,
        run_pointmass_discrete,
        "DADS with K = 8 skills on PointMass: traces, predicted vs real trajectories, held-out DADS reward",
        lecture_args=(),
    ),
    Experiment(
        "pointmass_continuous",
        DADSConfig,
        run_pointmass_continuous,
        "DADS with z ~ U(-1, 1)^2 on PointMass: the final heading over a grid of z, predictions, reward",
        lecture_args=(),
    ),
    Experiment(
        "mpc",
        MPCExperimentConfig,
        run_mpc,
        "zero-shot goal reaching: MPPI over DADS skills vs random, best fixed skill and DIAYN + fitted model",
        headlines=(Headline(
            ("--seed", "0"), ("--dads-steps", "3000", "--dads-discrete-steps", "2000", "--diayn-steps", "2000",
                              "--num-goals", "5"),
            "Sharma et al. 2020, Dynamics-Aware Unsupervised Discovery of Skills",
            "zero-shot goal reaching by planning in skill space",
            "planning with DADS skills and their model reaches new goals; DIAYN's skills with a model fitted "
            "afterwards plan worse",
            "normalised distance dads {normalized_distance.dads:.2f}, diayn {normalized_distance.diayn:.2f}, "
            "best_fixed {normalized_distance.best_fixed:.2f}, random {normalized_distance.random:.2f}", "mpc.png"),),
    ),
    Experiment(
        "mpc_seeds",
        MPCSeedsConfig,
        run_mpc_seeds,
        "the mpc experiment over seeds: each method's mean normalised distance, final distance and success, and range",
        headlines=(Headline(  # ten seeds of about 2.3 CPU-minutes each: `make reproduce` only
            ("--seed", "0", "--num-seeds", "10"),
            ("--num-seeds", "2", "--dads-steps", "3000", "--dads-discrete-steps", "2000", "--diayn-steps", "2000",
             "--num-goals", "5"),
            "Sharma et al. 2020", "zero-shot goal reaching by planning in skill space, over seeds",
            "planning with DADS skills and their model reaches new goals at every seed; DIAYN's skills with a "
            "model fitted afterwards plan worse",
            "normalised distance over seeds 0-9, mean [min, max]: dads {normalized_distance.dads.mean:.2f} "
            "[{normalized_distance.dads.min:.2f}, {normalized_distance.dads.max:.2f}], diayn "
            "{normalized_distance.diayn.mean:.2f} [{normalized_distance.diayn.min:.2f}, "
            "{normalized_distance.diayn.max:.2f}], best_fixed {normalized_distance.best_fixed.mean:.2f}, random "
            "{normalized_distance.random.mean:.2f}", "mpc_seeds.png", figures=False),),
    ),
    Experiment(
        "mujoco",
        DADSAntConfig,
        run_mujoco,
        "DADS on Ant-v5 with the x-y prior (D = 2, L = 100); smoke-sized by default (see the README)",
        headlines=(Headline(  # its lecture figure (100k steps) comes from `make reproduce`, not `make figures`
            ("--seed", "0", "--total-steps", "100000"), ("--total-steps", "2000"),
            "Sharma et al. 2020", "Ant skills under the x-y prior",
            "Ant skills whose x-y motion the skill dynamics predicts (millions of steps in the paper)",
            "{mean_distance_travelled:.2f} travelled per episode after 100k steps (no gait yet)", "traces.png",
            figures=False),),
    ),
    Experiment(
        "ant",
        AntDADSConfig,
        run_ant,
        "DADS on the Ant as the official off-policy config trains it: displacement, prediction error, MPC",
        headlines=(Headline(
            (*DADS_ANT_FLAGS, "--checkpoint", "runs/checkpoints/hw4_dads-ant.ckpt"),
            ("--total-steps", "2500", "--mpc-goals", "2", "--eval-grid", "2", "--heldout-skills", "2"),
            "Sharma et al. 2020", "Ant skills under the x-y prior; zero-shot MPC to goals",
            "Ant skills that walk in different directions, a skill-dynamics model that predicts them, and "
            "planning with that model to reach new goals",
            "displacement {displacement_ratio:.1f}x a random policy's, x-y prediction error "
            "{prediction_error_ratio:.2f}x a constant predictor's, MPC normalised distance dads "
            "{normalized_distance.dads:.2f}, best_fixed {normalized_distance.best_fixed:.2f}, random "
            "{normalized_distance.random:.2f} after {total_steps} steps", "ant.png", figures=False),),
    ),
]


if __name__ == "__main__":
    main(EXPERIMENTS)
