"""DIVRS on Ant (Sec. 4.1, App. F, Table 3a), the whole pipeline at a budget you choose.

1. **Coverage** (Alg. 1, App. F.1): the uniformly random policy on ``rlcourse/Ant-v0`` (gear 30, x-y
   in the observation) from start positions drawn over a square, ``coverage_steps`` transitions.
2. **Value features** (Alg. 2): ``V(s, i) = f(psi(s) ⊙ w(e_i))`` for three sparse source tasks
   (reward 1 within ``goal_radius`` of goal i, which ends the task's episode), trained by your
   ``policy_evaluation_loss`` on minibatches of the coverage transitions (the policy is fixed, so
   its transitions can be stored and reused). All three tasks' rewards and terminations come from
   the same transition: where it ends, relative to each goal.
3. **Distillation** (Alg. 3, App. F.2): your ``distillation_loss`` into an 8-wide bottleneck
   ``psi_bar`` on coverage states.
4. **Skills** (Sec. 4.1, App. F.3): 16 skills by forward MI on the frozen ``psi_bar`` (DIVRS) with
   SAC (``continuous.py``), and the baselines of Table 3a: DIAYN (reverse MI on the full state),
   DIAYN with the x-y prior, forward-MI DIAYN on the full state, and SAC trained on each test goal.
5. **Zero-shot reaching** (Sec. 4.1.3): ``eval_goals`` goals drawn in the 4 m x 4 m box around the
   origin; for each goal, every skill is rolled out once from the origin and the one that reaches
   the goal first is kept (DIAYN's protocol); its success over ``eval_episodes - 1`` further
   episodes is the score. SAC gets the environment steps that choosing among the skills costs
   (``skills * episode_length`` per goal), as in the paper.

The DIAYN baselines are **hw3's code**, imported from the hw3 package beside this one
(``from ..hw3_diayn.diayn import DIAYNConfig, train``): in a student's repository they run the
student's own hw3 solution, so finish hw3 before running them.

Source tasks (the paper draws them in Fig. 10 but gives no coordinates): three goals on a circle of
radius 2 m at 0, 120 and 240 degrees. They are not collinear, so the three values, each a function
of the distance to its goal under the random policy, pin down the position; and the origin, where
skills start, lies 2 m from each, where every value still changes with position.

Everything in this file is given.
"""

from __future__ import annotations

import os
import pickle
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rlcourse.agents import sac
from rlcourse.agents.sac import SACTrainConfig
from rlcourse.envs.ant import GOAL_RADIUS, make_ant
from rlcourse.experiment import parallel_map
from rlcourse.logger import progress
from rlcourse.seeding import seed_env, seed_everything
from rlcourse.skills import make_skill_env, rollout_skills

from ..hw3_diayn.diayn import DIAYNConfig
from ..hw3_diayn.diayn import train as train_diayn
from . import continuous
from .features import Distilled, FactoredValue, distillation_loss, policy_evaluation_loss

METHODS = ("divrs", "diayn", "diayn_xy", "fwd_mi", "fwd_mi_xy", "sac")
"""the six rows of Table 3a: DIVRS (forward MI on the distilled features), reverse-MI DIAYN on the
whole state and on x-y, forward-MI DIAYN on the whole state and on x-y, SAC from scratch"""
LABELS = {"divrs": "DIVRS (forward MI on psi_bar)", "diayn": "DIAYN", "diayn_xy": "DIAYN + x-y prior",
          "fwd_mi": "forward-MI DIAYN", "fwd_mi_xy": "forward-MI DIAYN + x-y prior",
          "sac": "SAC on each goal"}  # fmt: skip
#: the observation's parts (rlcourse/Ant-v0: qpos then qvel), for the saliency of the features (Fig. 2)
GROUPS = {"x-y position": (0, 1), "height, orientation": (2, 3, 4, 5, 6), "joint angles": tuple(range(7, 15)),
          "body velocities": tuple(range(15, 21)), "joint velocities": tuple(range(21, 29))}  # fmt: skip
EVAL_SEED = 7_000_000
"""the goals and the evaluation rollouts are drawn from seeds far from every training seed"""


SET_BY_PIPELINE = ("env_id", "env_kwargs", "seed", "total_steps", "episode_length", "eval_every", "eval_episodes",
                   "log_every", "checkpoint", "checkpoint_every")
"""the fields of ``AntConfig.sac`` that the pipeline sets for each method (not on the command line)"""
CHECKPOINT_EVERY = 50_000
"""skill steps between a method's SAC checkpoints (with ``checkpoint_dir``)"""


def ant_sac() -> SACTrainConfig:
    """The skill learners' SAC on the Ant: 256-256 networks, Adam at 3e-4 (App. H), a fixed temperature
    0.1, Polyak step 0.005, 256 transitions per update from a 1M replay, 5,000 uniformly random first
    steps, one update per environment step."""
    return SACTrainConfig(hidden=(256, 256), lr=3e-4, alpha=0.1, learn_alpha=False, tau=0.005, batch_size=256,
                          buffer_size=1_000_000, learning_starts=5_000, updates_per_step=1.0)  # fmt: skip


@dataclass
class AntConfig:
    """DIVRS on Ant: coverage, value features, distillation, skills and baselines, zero-shot reaching."""

    seed: int = 0
    """random seed of every phase"""
    goals: tuple[float, ...] = (2.0, 0.0, -1.0, 1.732, -1.0, -1.732)
    """source-task goals as a flat list x1 y1 x2 y2 x3 y3 (three points 2 m from the origin, 120 degrees apart)"""
    goal_radius: float = GOAL_RADIUS
    """a goal is reached within this distance (metres), for the source and the test tasks"""
    gamma: float = 0.995
    """discount factor of the source tasks: a horizon of about 200 steps, in which the random Ant drifts about
    0.9 m, so the values still change with position 2 m from a goal (at the origin)"""
    coverage_xy: float = 3.5
    """coverage episodes start with the torso's x-y uniform in [-coverage_xy, coverage_xy]^2"""
    coverage_envs: int = 16
    """coverage environments stepped together"""
    coverage_steps: int = 100_000
    """transitions of the random coverage policy (the paper: 20M of PPO, the value loss flat after 500k)"""
    coverage_episode_length: int = 200
    """time limit of a coverage episode (a truncation: the TD target bootstraps through it)"""
    td_steps: int = 3_000
    """gradient steps of policy evaluation on minibatches of the coverage transitions"""
    td_batch_size: int = 512
    """coverage transitions per TD step (each scored for all three tasks)"""
    lr: float = 1e-3
    """initial AdamW learning rate of the value network (decays linearly to 0)"""
    weight_decay: float = 1e-5
    """decoupled weight decay of the value network"""
    embed_dim: int = 64
    """width of psi(s) and w(e_i) (App. F.1: 64)"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden layers of psi and of the distilled encoder (App. F.1-F.2: 256, 256)"""
    head_hidden: tuple[int, ...] = (64,)
    """hidden layers of the value head f (App. F.1: 64)"""
    bottleneck: int = 8
    """width of psi_bar (App. F.2: 8)"""
    distill_steps: int = 2_000
    """gradient steps of distillation on minibatches of coverage states"""
    distill_lr: float = 1e-3
    """initial AdamW learning rate of distillation (decays linearly to 0)"""
    l1: float = 1e-3
    """lambda_1 of the L1 penalty on psi_bar"""
    distill_weight_decay: float = 1e-4
    """decoupled weight decay of the distilled networks"""
    num_skills: int = 16
    """number of skills K of every skill method"""
    skill_steps: int = 100_000
    """environment steps of each skill method (the paper: 3M)"""
    skill_xy: float = 1.0
    """skill episodes start with x-y uniform in [-skill_xy, skill_xy]^2 (App. C: random starts); tests start at 0"""
    episode_length: int = 200
    """time limit of a skill episode and of a test episode (10 s of simulated time)"""
    disc_lr: float = 3e-4
    """Adam learning rate of the reverse-MI discriminators"""
    disc_noise: float = 0.0
    """standard deviation (metres of x-y, or units of the state) of the noise on the DIAYN discriminators'
    inputs while they are trained (hw3's ``disc_noise``; 0: none, as in the paper)"""
    sac: SACTrainConfig = field(default_factory=ant_sac, metadata={"fixed": SET_BY_PIPELINE})
    """the SAC of every skill method and of the SAC baseline (networks, learning rate, temperature,
    Polyak step, batch, replay, random first steps, updates per step: ``--sac.hidden``, ``--sac.lr``, ...);
    the environment, seed, budget and episode length come from this config"""
    sigma: float = 0.3
    """forward MI: fixed standard deviation of q(x | z), in units of the standardised features"""
    mean_lr: float = 0.01
    """forward MI: step of the means per update"""
    methods: tuple[str, ...] = METHODS
    """which methods to train: divrs, diayn, diayn_xy, forward_diayn, sac"""
    eval_goals: int = 10
    """test goals, uniform in [-2, 2]^2 (Sec. 4.1.3)"""
    eval_episodes: int = 3
    """episodes per skill from the origin: the first chooses the skill for each goal, the others score it"""
    workers: int = 1
    """processes for the methods (each one runs one method at a time)"""
    checkpoint_dir: str | None = None
    """folder of the pipeline's resumable state (None: none): phase 1's result, each finished method's
    result, and each running skill method's SAC checkpoint (every 50,000 steps). A rerun of the same
    config (methods and workers may differ) reuses what is there and resumes what stopped, so the
    table can be made one method at a time, over several sittings. Phase 1 does not depend on
    ``skill_steps`` and SAC checkpoints resume up to a larger budget, so a copy of a finished folder
    without its ``*.result.pkl`` files continues that table's methods to more skill steps"""


# ---------------------------------------------------------------------------------------------
# environments


def goal_points(config: AntConfig) -> np.ndarray:
    """The source goals as a ``(n, 2)`` array."""
    g = np.asarray(config.goals, dtype=np.float64)
    if g.size < 2 or g.size % 2:
        raise ValueError(f"goals must be a flat list x1 y1 x2 y2 ..., got {config.goals}")
    return g.reshape(-1, 2)


def test_goals(config: AntConfig) -> np.ndarray:
    """``(eval_goals, 2)`` test goals, uniform in the 4 x 4 box around the origin (fixed per seed)."""
    return np.random.default_rng(EVAL_SEED + config.seed).uniform(-2.0, 2.0, size=(config.eval_goals, 2))


def sac_fields(config: AntConfig) -> dict[str, Any]:
    """The fields a skill method takes from ``config.sac``: all of SAC's but those the pipeline sets."""
    return {f.name: getattr(config.sac, f.name) for f in fields(SACTrainConfig) if f.name not in SET_BY_PIPELINE}


def skill_config(config: AntConfig, objective: str, checkpoint: str | None = None) -> continuous.SkillSACConfig:
    """The SAC skill learner of ``continuous.py`` on the Ant, with this pipeline's budget."""
    return continuous.SkillSACConfig(
        checkpoint=checkpoint, checkpoint_every=CHECKPOINT_EVERY,
        env_id="rlcourse/Ant-v0", env_kwargs={"xy_noise": config.skill_xy}, num_skills=config.num_skills,
        objective=objective,
        seed=config.seed, total_steps=config.skill_steps, episode_length=config.episode_length,
        sigma=config.sigma, mean_lr=config.mean_lr, disc_lr=config.disc_lr, disc_hidden=(300, 300),
        log_every=max(1, config.skill_steps // 50), **sac_fields(config),
    )  # fmt: skip


def diayn_config(config: AntConfig, xy_prior: bool, checkpoint: str | None = None) -> DIAYNConfig:
    """hw3's DIAYN on the Ant with the same SAC settings and budget (App. F.3: a 300-300 discriminator
    there; hw3's discriminator has the policy's hidden sizes)."""
    return DIAYNConfig(
        checkpoint=checkpoint, checkpoint_every=CHECKPOINT_EVERY,
        env_id="rlcourse/Ant-v0", env_kwargs={"xy_noise": config.skill_xy}, num_skills=config.num_skills,
        xy_prior=xy_prior,
        seed=config.seed, total_steps=config.skill_steps, episode_length=config.episode_length,
        disc_lr=config.disc_lr, disc_noise=config.disc_noise, log_every=max(1, config.skill_steps // 50),
        **sac_fields(config),
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# networks


class Standardise(nn.Module):
    """``(s - mean) / std`` with fixed statistics of the coverage states (buffers)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(np.maximum(std, 1e-6), dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


# ---------------------------------------------------------------------------------------------
# phase 1: coverage, value features, distillation


def collect_coverage(config: AntConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``coverage_steps`` transitions of the uniformly random policy from random x-y starts.

    Returns float32 ``obs`` and ``next_obs`` ``(N, 29)`` and the Ant's own ``terminated`` (it fell
    over) and ``truncated`` ``(N,)``, in the order they happened, environment by environment.
    """
    n = config.coverage_envs
    envs = [make_ant(episode_length=config.coverage_episode_length, xy_noise=config.coverage_xy) for _ in range(n)]
    obs = np.stack([seed_env(env, config.seed * 1000 + i)[0] for i, env in enumerate(envs)])
    rounds = max(1, config.coverage_steps // n)
    dim = obs.shape[1]
    out = {"obs": np.empty((rounds, n, dim), np.float32), "next_obs": np.empty((rounds, n, dim), np.float32),
           "terminated": np.zeros((rounds, n), np.float32), "truncated": np.zeros((rounds, n), np.float32)}  # fmt: skip
    bar = progress(rounds * n, "Ant coverage (random policy)", unit="step")
    for t in range(rounds):
        actions = rng.uniform(-1.0, 1.0, size=(n, envs[0].action_space.shape[0])).astype(np.float32)
        out["obs"][t] = obs
        for j, env in enumerate(envs):
            nxt, _, term, trunc, _ = env.step(actions[j])
            out["next_obs"][t, j] = nxt
            out["terminated"][t, j], out["truncated"][t, j] = term, trunc
            obs[j] = env.reset()[0] if term or trunc else nxt
        bar.update(n)
    bar.close()
    return {k: v.transpose(1, 0, *range(2, v.ndim)).reshape(rounds * n, *v.shape[2:]) for k, v in out.items()}


def task_rewards(next_xy: np.ndarray, goals: np.ndarray, radius: float) -> np.ndarray:
    """``(N, n_tasks)`` sparse rewards: 1 where the transition ends within ``radius`` of each goal."""
    dist = np.linalg.norm(next_xy[:, None, :] - goals[None, :, :], axis=-1)
    return (dist <= radius).astype(np.float32)


def train_features(config: AntConfig, data: dict[str, np.ndarray], rng: np.random.Generator) -> dict:
    """Policy evaluation of the coverage data on the source tasks, then distillation (Alg. 2-3).

    Returns ``value_net``, ``distilled``, ``standardise`` (the input statistics both read),
    ``encoder`` (``Standardise`` then ``psi_bar``: the feature map of phase 2) and ``history``.
    """
    goals = goal_points(config)
    n_tasks = len(goals)
    std = Standardise(data["obs"].mean(0), data["obs"].std(0))
    with torch.no_grad():
        x, x2 = std(torch.as_tensor(data["obs"])), std(torch.as_tensor(data["next_obs"]))
    reward = torch.as_tensor(task_rewards(data["next_obs"][:, :2], goals, config.goal_radius))
    # a task's episode ends at its goal, or when the Ant falls over
    term = torch.clamp(reward + torch.as_tensor(data["terminated"])[:, None], max=1.0)
    trunc = torch.as_tensor(data["truncated"])
    n, dim = x.shape
    net = FactoredValue(dim, n_tasks, config.embed_dim, tuple(config.hidden), tuple(config.head_hidden))
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1.0 - i / config.td_steps)
    tasks = torch.arange(n_tasks).repeat(config.td_batch_size)
    history: list[dict] = []
    bar = progress(config.td_steps + config.distill_steps, "Ant value features")
    for it in range(config.td_steps):
        idx = torch.as_tensor(rng.integers(n, size=config.td_batch_size)).repeat_interleave(n_tasks)
        loss = policy_evaluation_loss(net, x[idx], tasks, reward[idx, tasks], x2[idx], term[idx, tasks], trunc[idx],
                                      config.gamma)  # fmt: skip
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if (it + 1) % 100 == 0:
            history.append({"phase": "td", "step": it + 1, "loss": loss.item()})
        bar.update(1)
    distilled = Distilled(dim, config.embed_dim, config.bottleneck, tuple(config.hidden))
    dopt = torch.optim.AdamW(distilled.parameters(), lr=config.distill_lr, weight_decay=config.distill_weight_decay)
    dsched = torch.optim.lr_scheduler.LambdaLR(dopt, lambda i: 1.0 - i / config.distill_steps)
    for it in range(config.distill_steps):
        idx = torch.as_tensor(rng.integers(n, size=config.td_batch_size))
        loss = distillation_loss(distilled, net.psi, x[idx], config.l1)
        dopt.zero_grad(set_to_none=True)
        loss.backward()
        dopt.step()
        dsched.step()
        if (it + 1) % 100 == 0:
            history.append({"phase": "distill", "step": it + 1, "loss": loss.item()})
        bar.update(1)
    bar.close()
    encoder = nn.Sequential(std, distilled.encoder).requires_grad_(False)
    return {"value_net": net, "distilled": distilled, "standardise": std, "encoder": encoder, "history": history}


def saliency(fn: nn.Module, states: np.ndarray) -> dict[str, float]:
    """Fig. 2's question: which parts of the state a network reads. The share of each part in
    ``sum_j E|d fn(s)_j / d s_i| * std(s_i)``, grouped as :data:`GROUPS` (shares sum to 1)."""
    s = torch.as_tensor(states, dtype=torch.float32).clone().requires_grad_(True)
    out = fn(s)
    grads = torch.zeros_like(s)
    for j in range(out.shape[1]):
        (g,) = torch.autograd.grad(out[:, j].sum(), s, retain_graph=True)
        grads += g.abs()
    weight = grads.mean(0).detach().numpy() * states.std(0)
    total = max(float(weight.sum()), 1e-300)
    return {name: float(weight[list(idx)].sum() / total) for name, idx in GROUPS.items()}


# ---------------------------------------------------------------------------------------------
# phase 2 and the zero-shot test


def skill_env(config: AntConfig):
    """The test environment of skills: the Ant from the origin (Ant-v5's small reset noise only)."""
    return make_skill_env("rlcourse/Ant-v0", config.num_skills, episode_length=config.episode_length,
                          env_kwargs={"xy_noise": 0.0})  # fmt: skip


def hits(traces: list[np.ndarray], goals: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each trace and goal: reached (bool) and the first step within ``radius`` (inf if never)."""
    reached = np.zeros((len(traces), len(goals)), dtype=bool)
    first = np.full((len(traces), len(goals)), np.inf)
    for i, tr in enumerate(traces):
        d = np.linalg.norm(tr[1:, None, :2] - goals[None, :, :], axis=-1)  # (T, n_goals)
        inside = d <= radius
        reached[i] = inside.any(0)
        first[i] = np.where(reached[i], inside.argmax(0) + 1, np.inf)
    return reached, first


def zero_shot(traces: list[list[np.ndarray]], goals: np.ndarray, radius: float) -> dict[str, Any]:
    """Sec. 4.1.3 with skill selection: episode 0 of every skill chooses (the earliest to reach each
    goal), the other episodes of the chosen skill score it. ``traces[z][e]`` is a ``(T + 1, >= 2)`` trace."""
    k, e = len(traces), len(traces[0])
    reached = np.zeros((k, e, len(goals)), dtype=bool)
    first = np.zeros((k, e, len(goals)))
    for z in range(k):
        reached[z], first[z] = hits(traces[z], goals, radius)
    chosen = first[:, 0].argmin(axis=0)  # (n_goals,): the skill that got there first (0 when none did)
    scored = reached[:, 1:] if e > 1 else reached[:, :1]
    success = scored[chosen, :, np.arange(len(goals))].mean(axis=1)
    finals = np.array([[tr[-1, :2] for tr in tz] for tz in traces])
    return {"zero_shot_return": float(success.mean()), "per_goal": success.tolist(), "chosen_skills": chosen.tolist(),
            "any_skill_reaches": float(reached[:, 0].any(0).mean()),
            "mean_final_distance_from_origin": float(np.linalg.norm(finals, axis=-1).mean())}  # fmt: skip


def evaluate_skill_policy(policy: Any, config: AntConfig) -> dict[str, Any]:
    """Every skill ``eval_episodes`` times from the origin (deterministic), scored on the test goals."""
    traces = rollout_skills(policy, lambda: skill_env(config), list(range(config.num_skills)), config.eval_episodes,
                            EVAL_SEED + config.seed, deterministic=True)  # fmt: skip
    out = zero_shot(traces, test_goals(config), config.goal_radius)
    out["traces"] = [[tr[:, :2] for tr in tz] for tz in traces]
    return out


def train_sac_baseline(config: AntConfig) -> dict[str, Any]:
    """SAC on each test goal's sparse task for ``skills * episode_length`` steps (what choosing among the
    skills costs), then its deterministic policy on ``eval_episodes - 1`` episodes from the origin."""
    budget = config.num_skills * config.episode_length
    goals = test_goals(config)
    success, seconds = [], 0.0
    for i, g in enumerate(goals):
        # plain SAC on the task: its temperature tuned from SAC's own default (the skill methods fix theirs)
        cfg = replace(config.sac, env_id="rlcourse/Ant-v0", seed=config.seed + i, total_steps=budget,
                      learning_starts=min(config.sac.learning_starts, budget // 4), buffer_size=budget,
                      log_every=budget, alpha=SACTrainConfig.alpha, learn_alpha=True)  # fmt: skip
        out = sac.train(cfg, env=make_ant(goal=g, goal_radius=config.goal_radius, episode_length=config.episode_length))
        seconds += out["train_seconds"]
        env = make_ant(goal=g, goal_radius=config.goal_radius, episode_length=config.episode_length)
        wins = []
        for ep in range(max(1, config.eval_episodes - 1)):
            obs, _ = env.reset(seed=EVAL_SEED + config.seed + 1 + ep)
            done, got = False, 0.0
            while not done:
                obs, r, term, trunc, _ = env.step(out["agent"].act(obs, deterministic=True))
                got, done = got + r, term or trunc
            wins.append(got)
        success.append(float(np.mean(wins)))
    return {"zero_shot_return": float(np.mean(success)), "per_goal": success, "train_seconds": seconds,
            "env_steps": budget * len(goals)}  # fmt: skip


def train_method(config: AntConfig, method: str, features: dict | None, coverage_states: np.ndarray) -> dict:
    """Train one method of Table 3a and score it on the test goals (resuming its SAC run from
    ``checkpoint_dir`` when one stopped there)."""
    start = time.perf_counter()
    if method == "sac":
        res = train_sac_baseline(config)
        res["wall_seconds"] = time.perf_counter() - start
        return res
    ckpt = None if config.checkpoint_dir is None else str(Path(config.checkpoint_dir) / f"{method}.ckpt")
    states = torch.as_tensor(coverage_states)
    if method in ("diayn", "diayn_xy"):
        out = train_diayn(diayn_config(config, xy_prior=method == "diayn_xy", checkpoint=ckpt))
        reads = out["discriminator"] if out["dims"] is None else None  # the x-y prior reads only x-y
    elif method == "divrs":
        fmap = continuous.FeatureMap(features["encoder"]).standardise(states, False)
        reads = features["encoder"]
        out = continuous.train(skill_config(config, "forward", ckpt), fmap)
    elif method in ("fwd_mi", "fwd_mi_xy"):
        # every state dimension, or the x-y prior (the torso's x-y), each standardised
        dims = (0, 1) if method == "fwd_mi_xy" else None
        fmap = continuous.FeatureMap(dims=dims, dim=coverage_states.shape[1]).standardise(states, True)
        reads = None
        out = continuous.train(skill_config(config, "forward", ckpt), fmap)
    else:
        raise ValueError(f"unknown method {method!r}; choose from {METHODS}")
    res = evaluate_skill_policy(out["agent"], config)
    if reads is not None:
        res["saliency"] = saliency(reads, coverage_states[:2000])
    last = out["history"][-1] if out["history"] else {}
    res.update({"train_seconds": out["train_seconds"], "train_cpu_seconds": out["train_cpu_seconds"],
                "pseudo_reward": last.get("pseudo_reward"), "wall_seconds": time.perf_counter() - start})  # fmt: skip
    return res


def _method_job(args: tuple) -> tuple[str, dict]:
    config, method, features, states = args
    torch.set_num_threads(1)
    saved = None if config.checkpoint_dir is None else Path(config.checkpoint_dir) / f"{method}.result.pkl"
    if saved is not None and saved.exists():
        return method, {**_load(saved, config), "read_back": True}
    result = train_method(config, method, features, states)
    if saved is not None:
        _save(saved, config, result)
    return method, result


def _same_run(config: AntConfig, phase1: bool = False) -> dict[str, Any]:
    """What a saved phase or method must match: the config but the fields that only schedule the work
    (and, for phase 1, ``skill_steps``, which phase 1 does not read)."""
    skip = ("methods", "workers", "checkpoint_dir") + (("skill_steps",) if phase1 else ())
    return {k: v for k, v in asdict(config).items() if k not in skip}


def _save(path: Path, config: AntConfig, value: Any, phase1: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump({"config": _same_run(config, phase1), "value": value}, f)
    os.replace(tmp, path)


def _load(path: Path, config: AntConfig, phase1: bool = False) -> Any:
    with open(path, "rb") as f:
        saved = pickle.load(f)
    if phase1:  # a folder written while phase 1's key still held skill_steps
        saved["config"].pop("skill_steps", None)
    if saved["config"] != _same_run(config, phase1):
        raise ValueError(f"{path} was made by another config; use another --checkpoint-dir or remove it")
    return saved["value"]


def train(config: AntConfig) -> dict:
    """The whole pipeline; returns ``features`` (phase 1's networks and history), ``coverage`` (a sample
    of coverage states), ``results`` (per method: zero-shot return, traces, timings) and ``seconds``
    per phase. With ``checkpoint_dir``, phase 1 and every finished method are kept there and reused
    (``read_back``: whether any part was)."""
    bad = [m for m in config.methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown methods {bad}; choose from {METHODS}")
    phase1 = None if config.checkpoint_dir is None else Path(config.checkpoint_dir) / "phase1.pkl"
    loaded_phase1 = phase1 is not None and phase1.exists()
    if loaded_phase1:
        feats, states, coverage_xy, seconds = _load(phase1, config, phase1=True)
    else:
        rng = seed_everything(config.seed, torch_threads=1)
        seconds: dict[str, float] = {}
        start = time.perf_counter()
        data = collect_coverage(config, rng)
        seconds["coverage"] = time.perf_counter() - start
        start = time.perf_counter()
        feats = train_features(config, data, rng)
        seconds["features"] = time.perf_counter() - start
        states = data["next_obs"][rng.permutation(len(data["next_obs"]))[:20_000]]
        coverage_xy = data["next_obs"][:, :2]
        if phase1 is not None:
            _save(phase1, config, (feats, states, coverage_xy, seconds), phase1=True)
    jobs = [(config, m, feats, states) for m in config.methods]
    results = dict(parallel_map(_method_job, [(j,) for j in jobs], config.workers))
    for m, r in results.items():
        seconds[m] = r["wall_seconds"]
    read_back = loaded_phase1 or any(r.get("read_back") for r in results.values())
    return {"features": feats, "coverage": states, "coverage_xy": coverage_xy, "results": results,
            "phase_seconds": seconds, "read_back": read_back}  # fmt: skip
