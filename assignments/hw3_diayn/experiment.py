"""Experiments of hw3: ``python -m assignments.hw3_diayn.experiment NAME [--seed S] [--out DIR] [flags]``.

- ``pointmass``: DIAYN on PointMass-v0 (``--num-skills K``); x-y traces, training curves, held-out
  skill accuracy and the spread of final positions.
- ``zero_shot``: DIAYN skills, then the best skill per goal for goal reaching (no new learning).
- ``hierarchy``: a meta-controller choosing a skill every k steps on a sparse waypoint task,
  against SAC from scratch on the same number of environment steps.
- ``smerl``: SMERL's reward on a goal-reaching task vs DIAYN alone and the task alone.
- ``mujoco``: DIAYN on HalfCheetah-v5 / Ant-v5 (smoke-check sized by default; see the README).

Each writes ``metrics.json`` and its plots into ``--out`` (default ``runs/NAME-seedS``).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from rlcourse.agents import sac
from rlcourse.experiment import Experiment, Headline, main
from rlcourse.logger import RunLog
from rlcourse.plotting import plot_curves, plot_traces, savefig
from rlcourse.skills import evaluate_skills, xy_dims

from .diayn import DIAYNConfig, diayn_learner, disc_dims, make_env, train
from .skills import HierarchyConfig, ZeroShotConfig, binned, train_meta, train_sac_task, zero_shot
from .smerl import SMERLConfig, task_config, train_smerl


def evaluate(result: dict, config: DIAYNConfig, episodes: int | None = None) -> dict:
    """The given evaluation of trained DIAYN skills (fresh seeds, stochastic policy)."""
    return evaluate_skills(
        result["agent"], partial(make_env, config), config.num_skills, episodes or config.eval_episodes,
        seed=config.seed + 100_000, features=disc_dims(config), position=xy_dims(config.env_id),
    )  # fmt: skip


def plot_skill_traces(ev: dict, out: Path, name: str, title: str, size: float | None = 1.0) -> None:
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    traces = [t for tz in ev["traces"] for t in tz[:3]]
    labels = [z for z, tz in enumerate(ev["traces"]) for _ in tz[:3]]
    plot_traces(ax, traces, labels, size=size, title=title)
    savefig(fig, out, name)


def _curve(history: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    rows = [h for h in history if key in h]
    return np.array([h["step"] for h in rows]), np.array([h[key] for h in rows])


def run_pointmass(config: DIAYNConfig, out: Path) -> dict:
    result = train(config)
    ev = evaluate(result, config)
    plot_skill_traces(ev, out, "traces", f"DIAYN, K={config.num_skills}: 3 rollouts per skill")
    hist = result["history"]
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    steps, acc = _curve(hist, "disc_accuracy")
    plot_curves(axes[0], steps, {"q_phi batch accuracy": acc})
    axes[0].axhline(1 / config.num_skills, ls=":", color="0.5", label="chance 1/K")
    axes[0].legend()
    axes[0].set(xlabel="environment steps", ylabel="accuracy", ylim=(0, 1.02))
    steps, rew = _curve(hist, "pseudo_reward")
    plot_curves(axes[1], steps, {"pseudo-reward": rew})
    axes[1].axhline(np.log(config.num_skills), ls=":", color="0.5", label="log K")
    axes[1].legend()
    axes[1].set(xlabel="environment steps", ylabel="mean log q(z|s') - log p(z)")
    savefig(fig, out, "curves")
    return {
        "skill_accuracy": ev["skill_accuracy"],
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
        "final_positions": ev["final_positions"],
        "train_seconds": result["train_seconds"],
        "history": hist,
    }


def run_zero_shot(config: ZeroShotConfig, out: Path) -> dict:
    res = zero_shot(config)
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    for z, trace, goal, hit in zip(res["chosen_skills"], res["traces"], res["goals"], res["reached"]):
        plot_traces(ax, [trace], [z])
        ax.plot(*goal, "o", mfc="none", color="g" if hit else "r", ms=8)
    ax.set_title(f"best skill per goal: {res['success_rate']:.0%} reached")
    savefig(fig, out, "zero_shot")
    return {k: res[k] for k in ("success_rate", "any_skill_success_rate", "chosen_skills", "goals")}


def run_hierarchy(config: HierarchyConfig, out: Path) -> dict:
    """DIAYN skills + meta-controller vs SAC from scratch, ``num_seeds`` seeds each."""
    meta_curves, sac_curves, meta_s, sac_s, traces = [], [], 0.0, 0.0, []
    for i in range(config.num_seeds):
        seed = config.seed + i
        dcfg = DIAYNConfig(seed=seed, num_skills=config.num_skills, total_steps=config.diayn_steps)
        result = train(dcfg)
        if i == 0:
            traces = evaluate(result, dcfg, episodes=2)["traces"]
        log = RunLog()
        meta_curves.append(binned(train_meta(config, result["agent"], seed), config.task_steps))
        meta_s += log.train_seconds
        log = RunLog()
        sac_curves.append(binned(train_sac_task(config, seed), config.task_steps))
        sac_s += log.train_seconds
    x = np.linspace(0, config.task_steps, 16)[1:]
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
    plot_traces(axes[0], [tz[0] for tz in traces], list(range(config.num_skills)), title="skills (run 0)")
    for j, w in enumerate(np.asarray(config.waypoints).reshape(-1, 2)):
        axes[0].add_patch(plt.Circle(tuple(w), config.goal_radius, fill=False, color="k"))
        axes[0].annotate(str(j + 1), tuple(w))
    curves = {f"meta-controller (k={config.steps_per_skill})": np.stack(meta_curves),
              "SAC from scratch": np.stack(sac_curves)}
    plot_curves(axes[1], x, curves)
    axes[1].set(xlabel="task environment steps", ylabel="episode success", ylim=(-0.02, 1.02))
    savefig(fig, out, "hierarchy")
    return {
        "meta_final_success": float(np.stack(meta_curves)[:, -3:].mean()),
        "sac_final_success": float(np.stack(sac_curves)[:, -3:].mean()),
        "meta_curves": np.stack(meta_curves),
        "sac_curves": np.stack(sac_curves),
        "meta_seconds": meta_s,
        "sac_seconds": sac_s,
    }


def run_smerl(config: SMERLConfig, out: Path) -> dict:
    """Each method's K skills, one deterministic rollout per skill on the goal task."""
    fig, axes = plt.subplots(1, len(config.methods), figsize=(3.3 * len(config.methods), 3.4))
    axes = np.atleast_1d(axes)
    metrics: dict = {}
    env_config = task_config(config)
    for ax, method in zip(axes, config.methods):
        res = train_smerl(config, method)
        ev = evaluate_skills(res["agent"], partial(make_env, env_config), config.num_skills, 1, seed=config.seed + 7,
                             deterministic=True)  # fmt: skip
        traces = [tz[0] for tz in ev["traces"]]
        goal = np.asarray(config.goal)
        rets = [-float(np.linalg.norm(t[1:, :2] - goal, axis=1).sum()) for t in traces]  # the task's return
        path_spread = float(np.mean([np.linalg.norm(traces[i] - traces[j], axis=1).mean()
                                     for i in range(len(traces)) for j in range(i + 1, len(traces))]))  # fmt: skip
        plot_traces(ax, traces, list(range(config.num_skills)), title=f"{method}: mean return {np.mean(rets):.1f}")
        ax.plot(*config.goal, "*", color="k", ms=10)
        metrics[method] = {
            "skill_returns": rets,
            "final_spread": ev["mean_pairwise_final_distance"],
            "path_spread": path_spread,
            "near_optimal_skills": int(np.sum(np.array(rets) >= res["r_star"] - config.slack)),
        }
        metrics["r_star"] = res["r_star"]
    savefig(fig, out, "smerl")
    return metrics


class RandomPolicy:
    """Uniformly random actions: the yardstick of how far a body gets by flailing."""

    def __init__(self, low: np.ndarray, high: np.ndarray, seed: int):
        self.low, self.high, self.rng = low, high, np.random.default_rng(seed)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        n = len(obs) if np.ndim(obs) == 2 else None
        return self.rng.uniform(self.low, self.high, size=(n, len(self.low)) if n else len(self.low)).astype(np.float32)


def measure_positions(agent, config: DIAYNConfig, episodes: int, seed: int) -> dict:
    """The skills' held-out accuracy from the position and the spread of their final positions
    (``evaluate_skills`` at ``seed``): what the MuJoCo rows report, at the end and along the way."""
    position = xy_dims(config.env_id)
    ev = evaluate_skills(agent, partial(make_env, config), config.num_skills, episodes, seed=seed, features=position,
                         position=position)  # fmt: skip
    finals = np.array([t[-1, list(position)] for tz in ev["traces"] for t in tz])
    return {**ev, "spread": float(finals.std(0).sum())}


def curve_learner(config: DIAYNConfig, env, *, random_spread: float) -> sac.Learner:
    """DIAYN's learner with an ``evaluate`` hook: every ``eval_every`` steps the skills' held-out
    accuracy from the position and their final spread against a random policy's (a learning
    curve). The evaluation's exploration noise comes from a generator of its own, so the training
    run is the one it would be without the curve."""
    learner = diayn_learner(config, env)

    def measure() -> dict[str, float]:
        agent, noise = learner.agent, learner.agent.rng
        agent.rng = np.random.default_rng(config.seed + 200_000 + agent.updates)
        try:
            m = measure_positions(agent, config, max(2, config.eval_episodes), config.seed + 100_000)
        finally:
            agent.rng = noise
        return {"skill_accuracy": m["skill_accuracy"], "spread_ratio": m["spread"] / max(random_spread, 1e-9)}

    learner.evaluate = measure
    return learner


def run_mujoco(config: DIAYNConfig, out: Path) -> dict:
    """DIAYN on a MuJoCo body, measured on the body's position: a fresh classifier's held-out skill
    accuracy from the position (x for HalfCheetah, x-y for Ant) and the spread of the skills' final
    positions against a random policy's (the same number of episodes, the same evaluation seeds).
    With ``--eval-every N`` both are also measured every N steps (``curve`` in metrics.json, and
    ``curve.png``); with ``--checkpoint FILE`` a stopped run resumes where it was."""
    episodes = max(2, config.eval_episodes)
    if not config.xy_prior:  # the position is not in the observations: only the state's accuracy is measured
        result = train(config)
        ev = evaluate(result, config, episodes=episodes)
        return {"skill_accuracy": ev["skill_accuracy"], "train_seconds": result["train_seconds"],
                "train_cpu_seconds": result["train_cpu_seconds"],
                "last": result["history"][-1] if result["history"] else {}}  # fmt: skip
    position = xy_dims(config.env_id)
    make = partial(make_env, config)
    env = make()
    rand = evaluate_skills(RandomPolicy(env.action_space.low, env.action_space.high, config.seed), make,
                           config.num_skills, episodes, seed=config.seed + 100_000, features=position,
                           position=position)
    rand_finals = np.array([t[-1, list(position)] for tz in rand["traces"] for t in tz])
    rand_spread = float(rand_finals.std(0).sum())
    if config.eval_every:
        result = sac.train(config, partial(curve_learner, random_spread=rand_spread), env=make_env(config))
    else:
        result = train(config)
    ev = evaluate_skills(result["agent"], make, config.num_skills, episodes, seed=config.seed + 100_000,
                         features=position, position=position)  # fmt: skip
    finals = np.array([t[-1, list(position)] for tz in ev["traces"] for t in tz])
    spread = float(finals.std(0).sum())
    fig, ax = plt.subplots(figsize=(5, 4))
    if len(position) == 2:
        plot_traces(ax, [t for tz in ev["traces"] for t in tz[:2]],
                    [z for z, tz in enumerate(ev["traces"]) for _ in tz[:2]], size=None, dims=tuple(position))
        ax.set(xlabel="x", ylabel="y")
    else:
        cmap = plt.get_cmap("tab10" if config.num_skills <= 10 else "tab20")
        for z, tz in enumerate(ev["traces"]):
            for t in tz[:2]:
                ax.plot(t[:, position[0]], color=cmap(z % cmap.N), lw=1)
        ax.set(xlabel="time step", ylabel="x")
    ax.set_title(f"DIAYN on {config.env_id}, {config.num_skills} skills, {config.total_steps:,} steps")
    savefig(fig, out, "traces")
    curve = {k: v for k, v in result.get("curve", {}).items() if k in ("step", "skill_accuracy", "spread_ratio")}
    if curve.get("skill_accuracy"):
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
        ax[0].plot(curve["step"], curve["skill_accuracy"], marker="o")
        ax[0].set(xlabel="environment steps", ylabel="held-out accuracy from x-y", ylim=(0, 1))
        ax[1].plot(curve["step"], curve["spread_ratio"], marker="o")
        ax[1].set(xlabel="environment steps", ylabel="final spread / random policy's")
        savefig(fig, out, "curve")
    return {
        "curve": curve,
        "skill_accuracy": ev["skill_accuracy"],
        "skill_accuracy_second_half": ev["skill_accuracy_second_half"],
        "random_policy_accuracy": rand["skill_accuracy"],
        "final_position_spread": spread,
        "random_policy_spread": rand_spread,
        "spread_ratio": spread / max(rand_spread, 1e-9),
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
        "last": result["history"][-1] if result["history"] else {},
        "train_seconds": result["train_seconds"],
        "train_cpu_seconds": result["train_cpu_seconds"],
    }


def _mujoco_flags(env_id: str, steps: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The documented and the quick flags of a DIAYN MuJoCo headline (the runs of the README)."""
    full = ("--seed", "0", "--env-id", env_id, "--xy-prior", "--num-skills", "10", "--total-steps", str(steps),
            "--episode-length", "200", "--learning-starts", "5000", "--hidden", "128", "128",
            "--updates-per-step", "0.5", "--eval-episodes", "4")  # fmt: skip
    quick = ("--env-id", env_id, "--xy-prior", "--num-skills", "4", "--total-steps", "2000",
             "--learning-starts", "1000", "--episode-length", "200")  # fmt: skip
    return full, quick


def _mujoco_ours(position: str) -> str:
    """What a DIAYN MuJoCo headline reports: held-out accuracy and final spread, both from ``position``."""
    return (f"held-out accuracy from {position} {{skill_accuracy:.2f}} (random policy "
            f"{{random_policy_accuracy:.2f}}, chance 0.1); final {position} spread "
            "{spread_ratio:.1f}x a random policy's")  # fmt: skip


#: the flag set of a long Ant DIAYN run (``mujoco`` experiment, gear 30, 10 skills): the Ant reproduce
#: row's settings with the official DADS Ant schedule, 64 updates per 500 collected steps, instead of 0.5
#: updates per step (the CPU per step of each: ``python -m benchmarks.ant_throughput --levers``)
DIAYN_ANT_FLAGS: tuple[str, ...] = (
    "--seed", "0", "--env-id", "rlcourse/Ant-v0", "--xy-prior", "--num-skills", "10", "--total-steps", "1000000",
    "--episode-length", "200", "--learning-starts", "5000", "--hidden", "128", "128", "--eval-episodes", "4",
    "--updates-per-step", "0.128", "--update-every", "500",
)  # fmt: skip


def _long_ant(name: str, steps: int, *extra: str) -> tuple[str, ...]:
    """A long Ant run's flags: DIAYN_ANT_FLAGS at ``steps`` with a learning curve every 100,000 steps
    and a checkpoint (a stopped run resumes), plus ``extra``."""
    flags = list(DIAYN_ANT_FLAGS)
    flags[flags.index("--total-steps") + 1] = str(steps)
    return (*flags, *extra, "--eval-every", "100000", "--checkpoint", f"runs/checkpoints/hw3_diayn-{name}.ckpt")


#: a quick Ant run that checks the long rows' pipeline (the curve, the checkpoint flags), not the claim
_QUICK_ANT = ("--env-id", "rlcourse/Ant-v0", "--xy-prior", "--num-skills", "4", "--total-steps", "2000",
              "--learning-starts", "1000", "--episode-length", "200", "--eval-every", "1000")  # fmt: skip


EXPERIMENTS = [
    Experiment(
        "pointmass",
        DIAYNConfig,
        run_pointmass,
        "DIAYN on PointMass-v0: traces, held-out skill accuracy, final-position spread",
        headlines=(Headline(
            ("--seed", "0", "--num-skills", "8"), ("--total-steps", "2000", "--num-skills", "4"),
            "Eysenbach et al. 2019, Diversity is All You Need", "Fig. 2 (2-D navigation skills)",
            "skills that a classifier tells apart from the states they visit",
            "held-out skill accuracy {skill_accuracy:.2f} (chance 0.125), final spread "
            "{mean_pairwise_final_distance:.2f}", "traces.png"),),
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
        headlines=(Headline(
            ("--seed", "0"), ("--num-seeds", "1", "--diayn-steps", "2000", "--task-steps", "2000"),
            "Eysenbach et al. 2019", "Sec. 4.3 (hierarchical RL with skills)",
            "a meta-controller over DIAYN skills solves a sparse task that SAC from scratch does not",
            "success {meta_final_success:.2f} (skills) vs {sac_final_success:.2f} (SAC)", "hierarchy.png"),),
    ),
    Experiment("smerl", SMERLConfig, run_smerl, "SMERL vs DIAYN vs task-only SAC on goal reaching", lecture_args=()),
    Experiment(
        "mujoco",
        DIAYNConfig,
        run_mujoco,
        "DIAYN on a MuJoCo body (--env-id HalfCheetah-v5 or Ant-v5 --xy-prior); smoke-check sized by default",
        headlines=(  # long runs: `make reproduce` makes their lecture figures, not `make figures`
            Headline(*_mujoco_flags("HalfCheetah-v5", 100_000), "Eysenbach et al. 2019",
                     "a variant of Fig. 3: with the x-y prior of Sec. 4.2.2, which DIAYN's own skills did not use",
                     "skills that run forwards, backwards and at different speeds, told apart from the x position",
                     _mujoco_ours("x"), "traces.png", "mujoco_cheetah", figures=False),
            Headline(*_mujoco_flags("rlcourse/Ant-v0", 300_000), "Eysenbach et al. 2019",
                     "Sec. 4.2.2's x-y prior on the DIVRS paper's gear-30 Ant (App. F; DIAYN's script: gear 150)",
                     "Ant skills that walk off in different directions, told apart from the x-y position",
                     _mujoco_ours("x-y"), "traces.png", "mujoco_ant", figures=False),
            Headline(_long_ant("mujoco_ant_1m", 1_000_000), _QUICK_ANT, "Eysenbach et al. 2019",
                     "Sec. 4.2.2's x-y prior on the gear-30 Ant, 1M steps at the official DADS Ant update schedule",
                     "Ant skills that walk off in different directions, told apart from the x-y position",
                     _mujoco_ours("x-y") + " after 1M steps (learning curve: curve.png)", "curve.png",
                     "mujoco_ant_1m", figures=False),
            Headline(_long_ant("mujoco_ant_noise", 1_000_000, "--disc-noise", "0.5"), _QUICK_ANT,
                     "Eysenbach et al. 2019",
                     "mujoco_ant_1m with the discriminator trained on x-y blurred by Gaussian noise "
                     "(the --disc-noise flag; not the paper's)",
                     "the reward no longer saturates once the skills are barely apart: skills that walk metres apart",
                     _mujoco_ours("x-y") + " after 1M steps (learning curve: curve.png)", "curve.png",
                     "mujoco_ant_noise", figures=False),
            Headline(_long_ant("mujoco_ant_gear150", 300_000, "--env-kwargs", "gear=150"), _QUICK_ANT,
                     "Eysenbach et al. 2019", "the gear-150 Ant of DIAYN's script against gear 30, equal steps",
                     "a control for the gear: mujoco_ant_1m's flags at gear 150 (that curve holds gear 30's values)",
                     _mujoco_ours("x-y") + " at gear 150 after 300k steps", "curve.png", "mujoco_ant_gear150",
                     figures=False),
        ),
    ),
]


if __name__ == "__main__":
    main(EXPERIMENTS)
