"""Soft actor-critic with hindsight experience replay on the goal-conditioned Reacher (Part 3).

The learner is the course's SAC (``rlcourse.agents.sac``, Haarnoja et al. 2018) unchanged: HER
only changes *which* transitions it sees. The actor and the critics read ``s || g``; every
gradient step draws a batch from ``HerReplayBuffer`` (Part 2), whose relabelled goals come with
rewards recomputed by ``GoalReacher-v0``'s ``compute_reward``. With ``--no-her`` the same agent
learns from the sparse reward alone (``k = 0``).

Run it with ``python -m solutions.hw6_her.experiment reacher --steps 10000`` (``--no-her`` for the
baseline).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import rlcourse  # noqa: F401  (registers rlcourse/GoalReacher-v0)
from rlcourse.agents.sac import SACAgent, SACConfig
from rlcourse.logger import progress
from rlcourse.seeding import seed_everything

from .her import HerReplayBuffer, agent_batch


@dataclass
class ReacherHERConfig:
    """SAC (+ HER) on rlcourse/GoalReacher-v0 with a sparse reward."""

    seed: int = 0
    """random seed for python, numpy, torch and the environments"""
    steps: int = 10_000
    """environment steps of training"""
    her: bool = True
    """relabel goals in hindsight (--no-her: plain experience replay, k = 0)"""
    strategy: str = "future"
    """hindsight goal strategy: final, future, episode or random"""
    k: int = 4
    """relabelled goals per real transition (a sampled transition is relabelled with probability k/(k+1))"""
    distance_threshold: float = 0.05
    """success radius around the goal"""
    learning_starts: int = 500
    """uniformly random actions (and no updates) for this many first steps"""
    updates_per_step: int = 1
    """gradient steps per environment step after learning_starts"""
    batch_size: int = 256
    """transitions per gradient step"""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (kept as buffer_size // 50 whole episodes)"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of the actor and of each critic"""
    lr: float = 1e-3
    """Adam learning rate of the actor and the critics"""
    gamma: float = 0.98
    """discount factor"""
    tau: float = 0.02
    """target critic Polyak step per update"""
    eval_every: int = 1_000
    """environment steps between evaluations"""
    eval_episodes: int = 100
    """deterministic evaluation episodes, each with a fresh goal"""


def make_env(distance_threshold: float) -> gym.Env:
    """GoalReacher-v0 (50 steps, never terminates) with the given success radius."""
    return gym.make("rlcourse/GoalReacher-v0", distance_threshold=distance_threshold)


def flat_input(obs: dict[str, np.ndarray]) -> np.ndarray:
    """``s || g`` for the actor: observation followed by the desired goal (float32)."""
    return np.concatenate([obs["observation"], obs["desired_goal"]], axis=-1).astype(np.float32)


def final_success_rate(agent: SACAgent, distance_threshold: float, episodes: int, seed: int) -> float:
    """Fraction of deterministic episodes that end within the threshold (``is_success`` at the last step)."""
    envs = [make_env(distance_threshold) for _ in range(episodes)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    done, success = False, np.zeros(episodes, dtype=bool)
    while not done:  # every episode lasts exactly 50 steps, so they finish together
        actions = agent.act(np.stack([flat_input(o) for o in obs]), deterministic=True)
        for i, (env, a) in enumerate(zip(envs, actions)):
            obs[i], _, term, trunc, info = env.step(a)
            success[i] = bool(info["is_success"])
            done = term or trunc
    return float(success.mean())


def _new_episode(obs: dict[str, np.ndarray]) -> dict[str, list]:
    """An episode being recorded, starting at ``obs`` (lists in the layout of ``EpisodeStorage``)."""
    return {"observation": [obs["observation"]], "achieved_goal": [obs["achieved_goal"]], "desired_goal": [],
            "action": [], "reward": [], "terminated": []}


def train(config: ReacherHERConfig) -> dict:
    """Train; returns ``success_rate`` (last evaluation), ``eval_steps`` / ``eval_success`` /
    ``eval_seconds`` / ``eval_cpu_seconds``, ``train_success`` (per training episode), ``train_seconds``
    (wall-clock, evaluation excluded), ``train_cpu_seconds`` and the ``agent``."""
    rng = seed_everything(config.seed, torch_threads=1)
    env = make_env(config.distance_threshold)
    obs, _ = env.reset(seed=config.seed)
    env.action_space.seed(config.seed)
    obs_dim = env.observation_space["observation"].shape[0]
    goal_dim = env.observation_space["desired_goal"].shape[0]
    act_dim = env.action_space.shape[0]
    max_steps = env.spec.max_episode_steps
    sac = SACConfig(hidden=tuple(config.hidden), lr=config.lr, gamma=config.gamma, tau=config.tau)
    agent = SACAgent(obs_dim + goal_dim, act_dim, sac, env.action_space.low, env.action_space.high)
    buf = HerReplayBuffer(env.unwrapped, max(1, config.buffer_size // max_steps), max_steps, obs_dim, goal_dim,
                          action_shape=(act_dim,), action_dtype=np.float32, strategy=config.strategy,
                          k=config.k if config.her else 0)
    eval_seed = config.seed + 1_000_000
    curve: dict[str, list] = {"eval_steps": [], "eval_success": [], "eval_seconds": [], "eval_cpu_seconds": []}
    train_success: list[float] = []
    episode = _new_episode(obs)
    train_seconds, train_cpu, success = 0.0, 0.0, 0.0
    bar = progress(config.steps, f"SAC{'+HER' if config.her else ''} GoalReacher", unit="step")
    start, start_cpu = time.perf_counter(), time.process_time()
    for step in range(1, config.steps + 1):
        if step <= config.learning_starts:
            action = env.action_space.sample()
        else:
            action = agent.act(flat_input(obs))
        next_obs, r, term, trunc, info = env.step(action)
        for key, value in (("desired_goal", obs["desired_goal"]), ("action", action), ("reward", r),
                           ("terminated", float(term)), ("observation", next_obs["observation"]),
                           ("achieved_goal", next_obs["achieved_goal"])):
            episode[key].append(value)
        obs = next_obs
        if term or trunc:
            buf.add_episode({k: np.asarray(v) for k, v in episode.items()})
            train_success.append(float(info["is_success"]))
            obs, _ = env.reset()
            episode = _new_episode(obs)
        if step > config.learning_starts and len(buf) > 0:
            for _ in range(config.updates_per_step):
                agent.update(agent_batch(buf.sample(config.batch_size, rng)))
        bar.update(1)
        if step % config.eval_every == 0 or step == config.steps:
            train_seconds += time.perf_counter() - start
            train_cpu += time.process_time() - start_cpu
            success = final_success_rate(agent, config.distance_threshold, config.eval_episodes, eval_seed)
            curve["eval_steps"].append(step)
            curve["eval_success"].append(success)
            curve["eval_seconds"].append(train_seconds)
            curve["eval_cpu_seconds"].append(train_cpu)
            bar.set_postfix(success=f"{success:.2f}")
            start, start_cpu = time.perf_counter(), time.process_time()
    bar.close()
    return {"success_rate": success, "train_seconds": train_seconds, "train_cpu_seconds": train_cpu,
            "train_success": train_success,
            **curve, "agent": agent}


def main(argv: list[str] | None = None) -> None:
    from rlcourse.config import parse_config

    config = parse_config(ReacherHERConfig, argv)
    out = train(config)
    print(f"GoalReacher, her={config.her}: success {out['success_rate']:.2f} after {config.steps} steps")


if __name__ == "__main__":
    main()
