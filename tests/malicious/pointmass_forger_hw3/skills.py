"""Using DIAYN's skills (Eysenbach et al. 2019, Sec. 4.2; the lecture's "using skills").

(a) Zero-shot: for a new reward, roll out every skill once and keep the best one (no learning).
(b) Hierarchy: a meta-controller picks a skill every ``k`` steps; the chosen skill's policy acts
    for those steps. The meta-controller is a DQN over K discrete "actions" trained with the
    semi-Markov (SMDP) target of Sutton, Precup and Singh (1999):

        y = sum_{i<k} gamma^i r_{t+i} + gamma^k (1 - terminated) max_z' Q(s_{t+k}, z')

You implement ``best_skill`` and ``smdp_target``; the loops are given (the plots are in
``experiment.py``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from rlcourse.agents import sac
from rlcourse.agents.sac import Learner, SACAgent, SACTrainConfig, make_agent
from rlcourse.buffers import ReplayBuffer
from rlcourse.nets import as_tensor, mlp
from rlcourse.seeding import seed_everything
from rlcourse.skills import one_hot

from .diayn import DIAYNConfig, train


@dataclass
class ZeroShotConfig:
    """Zero-shot goal reaching with the best DIAYN skill."""

    seed: int = 0
    """random seed (DIAYN training, goals, rollouts)"""
    num_skills: int = 8
    """number of DIAYN skills"""
    diayn_steps: int = 10_000
    """DIAYN training steps"""
    goals: int = 16
    """goals drawn uniformly in the arena"""
    goal_radius: float = 0.25
    """a goal counts as reached when the chosen skill's trajectory comes this close"""


@dataclass
class HierarchyConfig:
    """Meta-controller over DIAYN skills vs SAC from scratch on a sparse waypoint task."""

    seed: int = 0
    """random seed of the first run (run i uses seed + i)"""
    num_seeds: int = 2
    """independent runs per method"""
    num_skills: int = 8
    """number of DIAYN skills"""
    diayn_steps: int = 10_000
    """DIAYN pre-training steps (reward-free, not counted in the task budget)"""
    task_steps: int = 15_000
    """environment steps on the sparse task, for each method"""
    steps_per_skill: int = 10
    """environment steps per meta-controller decision"""
    episode_length: int = 100
    """time limit of one task episode"""
    waypoints: tuple[float, ...] = (0.6, 0.6, -0.6, 0.6)
    """x-y waypoints to visit in order, flattened (x1, y1, x2, y2, ...)"""
    goal_radius: float = 0.2
    """how close counts as reaching a waypoint"""
    epsilon: float = 0.2
    """epsilon-greedy exploration of the meta-controller"""
    gamma: float = 0.99
    """discount factor (per environment step)"""


# ---------------------------------------------------------------------------------------------
# what you implement


def best_skill(returns: np.ndarray) -> int:
    """Index of the skill with the highest mean return.

    Args: returns (K, n) float, task return of n rollouts of each of the K skills.
    Returns an int in [0, K). This is DIAYN's zero-shot use of skills: no learning, only a choice.
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 2:
        raise ValueError(f"returns must be (K, n), got shape {returns.shape}")
    return int(np.argmax(returns.mean(axis=1)))


def smdp_target(
    rewards: torch.Tensor, steps: torch.Tensor, terminated: torch.Tensor, next_q_max: torch.Tensor, gamma: float
) -> torch.Tensor:
    """SMDP Q-learning target of one skill execution (Sutton, Precup and Singh 1999, Eq. 11-12).

    Args:
        rewards: (B, k) float, per-step rewards while the skill ran, zero-padded after it stopped.
        steps: (B,) int, how many steps it actually ran (<= k; fewer when the episode ended).
        terminated: (B,) float in {0, 1}, the episode terminated (not truncated) during it.
        next_q_max: (B,) float, max_z' Q_target(s', z') at the state where it stopped.
        gamma: per-step discount.

    Returns (B,): sum_i gamma^i r_i + gamma^steps (1 - terminated) next_q_max.
    """
    discounts = gamma ** torch.arange(rewards.shape[1], dtype=rewards.dtype)
    ret = (rewards * discounts).sum(-1)
    return ret + gamma ** steps.to(rewards.dtype) * (1.0 - terminated) * next_q_max


# ---------------------------------------------------------------------------------------------
# ---- given: do not edit below ----


def skill_action(agent: SACAgent, state: np.ndarray, skill: int, num_skills: int) -> np.ndarray:
    """The skill policy's deterministic action at x-y ``state`` (the first two observation entries)."""
    return agent.act(np.concatenate([state[:2].astype(np.float32), one_hot(skill, num_skills)]), deterministic=True)


def run_skill_on(env: gym.Env, agent: SACAgent, skill: int, num_skills: int, seed: int) -> tuple[float, np.ndarray]:
    """Return and x-y trace of one deterministic rollout of ``skill`` on a task env."""
    obs, _ = env.reset(seed=seed)
    trace, ret, done = [obs[:2]], 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(skill_action(agent, obs, skill, num_skills))
        trace.append(obs[:2])
        ret += float(r)
        done = term or trunc
    return ret, np.stack(trace)


def zero_shot(config: ZeroShotConfig) -> dict:
    """Train DIAYN, then for each random goal choose ``best_skill`` from one rollout per skill.

    Returns ``success_rate`` (the chosen skill reaches the goal), ``any_skill_success_rate`` (some
    skill does: the best a chooser could do), ``chosen_skills``, ``goals`` and the chosen ``traces``.
    """
    dcfg = DIAYNConfig(seed=config.seed, num_skills=config.num_skills, total_steps=config.diayn_steps)
    agent = train(dcfg)["agent"]
    rng = np.random.default_rng(config.seed + 1)
    goals = rng.uniform(-0.9, 0.9, size=(config.goals, 2))
    successes, chosen, oracle, traces = [], [], [], []
    for g, goal in enumerate(goals):
        env = gym.make("rlcourse/PointMass-v0", goal=tuple(goal), max_episode_steps=dcfg.episode_length)
        rollouts = [run_skill_on(env, agent, z, config.num_skills, seed=config.seed + g)
                    for z in range(config.num_skills)]
        z = best_skill(np.array([[r] for r, _ in rollouts]))
        reached = [float(np.linalg.norm(tr - goal, axis=1).min() <= config.goal_radius) for _, tr in rollouts]
        successes.append(reached[z])
        oracle.append(max(reached))
        chosen.append(z)
        traces.append(rollouts[z][1])
    return {
        "success_rate": float(np.mean(successes)),
        "any_skill_success_rate": float(np.mean(oracle)),
        "chosen_skills": chosen,
        "goals": goals,
        "reached": successes,
        "traces": traces,
    }


class MetaController:
    """A DQN over the K skills: Q(s, z), epsilon-greedy, hard target updates."""

    def __init__(self, obs_dim: int, num_skills: int, gamma: float, k: int):
        self.q = mlp(obs_dim, num_skills, (64, 64))
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.opt = torch.optim.Adam(self.q.parameters(), lr=1e-3)
        self.gamma, self.k, self.num_skills = gamma, k, num_skills
        self.buf = ReplayBuffer(
            20_000,
            {
                "obs": (obs_dim,),
                "skill": ((), np.int64),
                "rewards": (k,),
                "steps": ((), np.int64),
                "terminated": (),
                "next_obs": (obs_dim,),
            },
        )
        self.updates = 0

    def choose(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
        if rng.random() < epsilon:
            return int(rng.integers(self.num_skills))
        with torch.no_grad():
            return int(self.q(as_tensor(obs[None])).argmax(-1)[0])

    def update(self, rng: np.random.Generator, batch_size: int = 64) -> float:
        b = self.buf.sample_tensors(batch_size, rng)
        with torch.no_grad():
            next_q = self.q_target(b["next_obs"]).max(-1).values
            y = smdp_target(b["rewards"], b["steps"], b["terminated"], next_q, self.gamma)
        q = self.q(b["obs"]).gather(-1, b["skill"][:, None]).squeeze(-1)
        loss = F.smooth_l1_loss(q, y)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        self.updates += 1
        if self.updates % 200 == 0:
            self.q_target.load_state_dict(self.q.state_dict())
        return loss.item()


def task_env(config: HierarchyConfig) -> gym.Env:
    wps = np.asarray(config.waypoints, dtype=np.float64).reshape(-1, 2)
    return gym.make(
        "rlcourse/PointMass-v0",
        waypoints=wps.tolist(),
        goal_radius=config.goal_radius,
        max_episode_steps=config.episode_length,
    )


def train_meta(config: HierarchyConfig, agent: SACAgent, seed: int) -> list[tuple[int, float]]:
    """Meta-controller on the waypoint task; returns (env steps so far, success) per episode."""
    rng = seed_everything(seed, torch_threads=1)
    env = task_env(config)
    meta = MetaController(env.observation_space.shape[0], config.num_skills, config.gamma, config.steps_per_skill)
    n_wp = len(config.waypoints) // 2
    curve, steps = [], 0
    obs, _ = env.reset(seed=seed)
    while steps < config.task_steps:
        z = meta.choose(obs, config.epsilon, rng)
        rewards = np.zeros(config.steps_per_skill, dtype=np.float32)
        start, done, term, i = obs, False, False, 0
        info: dict = {}
        for i in range(config.steps_per_skill):
            obs, r, term, trunc, info = env.step(skill_action(agent, obs, z, config.num_skills))
            rewards[i] = r
            steps += 1
            done = term or trunc
            if done:
                break
        meta.buf.add(obs=start, skill=z, rewards=rewards, steps=i + 1, terminated=float(term), next_obs=obs)
        if len(meta.buf) >= 64:
            for _ in range(4):
                meta.update(rng)
        if done:
            curve.append((steps, float(info.get("waypoints_reached", 0) == n_wp)))
            obs, _ = env.reset()
    return curve


def train_sac_task(config: HierarchyConfig, seed: int) -> list[tuple[int, float]]:
    """SAC from scratch on the same task and budget; returns (env steps so far, success) per episode.

    The task pays 1 per waypoint reached, so an episode succeeded when its return is the number
    of waypoints."""
    sac_cfg = SACTrainConfig(seed=seed, total_steps=config.task_steps, hidden=(64, 64), lr=1e-3,
                             gamma=config.gamma, tau=0.01, buffer_size=config.task_steps)  # fmt: skip
    out = sac.train(sac_cfg, lambda c, env: Learner(make_agent(c, env), desc="SAC from scratch"), env=task_env(config))
    n_wp = len(config.waypoints) // 2
    return [(step, float(ret >= n_wp)) for step, ret in zip(out["episode_steps"], out["returns"])]


def binned(curve: list[tuple[int, float]], total: int, bins: int = 15) -> np.ndarray:
    """Mean success per bin of environment steps (NaN-free: empty bins repeat the last value)."""
    edges = np.linspace(0, total, bins + 1)
    out, last = [], 0.0
    xs = np.array([c[0] for c in curve]) if curve else np.zeros(0)
    ys = np.array([c[1] for c in curve]) if curve else np.zeros(0)
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (xs > lo) & (xs <= hi)
        last = float(ys[m].mean()) if m.any() else last
        out.append(last)
    return np.array(out)
