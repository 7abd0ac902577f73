"""SMERL: Structured Maximum Entropy RL (Kumar, Kumar, Levine, Finn, NeurIPS 2020).

DIAYN's skills ignore the task. SMERL keeps the diversity reward only on trajectories that
already solve the task nearly optimally:

    r_SMERL(s, a) = r(s, a) + alpha * 1[R(tau) >= R* - epsilon] * r_DIAYN(s, a)        (SMERL Eq. 2)

where R(tau) is the task return of the episode the transition belongs to and R* the optimal task
return (SMERL trains a plain SAC agent first to estimate it; on PointMass with a goal it has a
closed form, ``optimal_goal_return``). The skills then become different near-optimal solutions.

You implement ``smerl_reward``; the loop is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rlcourse.agents.sac import SACAgent, SACConfig
from rlcourse.buffers import ReplayBuffer
from rlcourse.logger import progress
from rlcourse.nets import as_tensor
from rlcourse.seeding import seed_everything
from rlcourse.wrappers import SkillWrapper

from .diayn import Discriminator, discriminator_input, discriminator_loss, pseudo_reward, sample_skill, skill_prior


@dataclass
class SMERLConfig:
    """SMERL, DIAYN and task-only SAC with K skills on PointMass goal reaching."""

    seed: int = 0
    """random seed"""
    skills: int = 4
    """number of skills K"""
    total_steps: int = 12_000
    """environment steps per method"""
    episode_length: int = 30
    """time limit of one episode"""
    goal: tuple[float, float] = (0.7, 0.0)
    """goal of the dense reward -||p - goal||"""
    smerl_alpha: float = 1.0
    """weight alpha of the diversity reward in SMERL's reward"""
    epsilon: float = 2.0
    """slack epsilon: trajectories with return >= R* - epsilon receive the diversity reward"""
    methods: tuple[str, ...] = ("task", "smerl", "diayn")
    """which rewards to train with: task (r only), smerl, diayn (pseudo-reward only)"""


# ---------------------------------------------------------------------------------------------
# what you implement


def smerl_reward(
    task_reward: torch.Tensor,
    diayn_reward: torch.Tensor,
    episode_return: torch.Tensor,
    optimal_return: float,
    epsilon: float,
    alpha: float,
) -> torch.Tensor:
    """SMERL's reward r + alpha * 1[R >= R* - epsilon] * r_DIAYN, per transition.

    Args:
        task_reward, diayn_reward: (B,) float.
        episode_return: (B,) float, task return R of the episode each transition came from.
        optimal_return: R*, the (estimated) optimal task return.
        epsilon: slack (>= 0); alpha: weight of the diversity reward (> 0).

    Returns (B,) float. The indicator is on the episode's return, not on the step's reward.
    """
    raise NotImplementedError(
        "TODO(student): gate the DIAYN reward by whether the episode's return is within epsilon of R*"
    )


# ---------------------------------------------------------------------------------------------
# ---- given: do not edit below ----


def optimal_goal_return(start: np.ndarray, goal: np.ndarray, max_speed: float, steps: int) -> float:
    """Return of the optimal PointMass policy for reward -||p_{t+1} - goal||: full speed towards
    the goal in each axis (actions are clipped per axis, so the diagonal is faster)."""
    p, ret = np.asarray(start, dtype=np.float64).copy(), 0.0
    for _ in range(steps):
        p = p + np.clip(goal - p, -max_speed, max_speed)
        ret -= float(np.linalg.norm(p - goal))
    return ret


def train_smerl(config: SMERLConfig, method: str) -> dict:
    """Train K skills with the reward of ``method``; returns the agent and the last returns."""
    rng = seed_everything(config.seed, torch_threads=1)
    k = config.skills
    base = gym.make("rlcourse/PointMass-v0", goal=config.goal, max_episode_steps=config.episode_length)
    env = SkillWrapper(base, k)
    r_star = optimal_goal_return(np.zeros(2), np.asarray(config.goal), 0.1, config.episode_length)
    obs_dim = env.observation_space.shape[0]
    agent = SACAgent(obs_dim, 2, SACConfig(hidden=(64, 64), lr=1e-3, alpha=0.05, learn_alpha=False, tau=0.01))
    disc = Discriminator(2, k)
    disc_opt = torch.optim.Adam(disc.parameters(), lr=1e-3)
    prior = skill_prior(k)
    log_p_z = torch.as_tensor(np.log(prior), dtype=torch.float32)
    buf = ReplayBuffer(
        config.total_steps,
        {
            "obs": (obs_dim,),
            "action": (2,),
            "reward": (),
            "next_obs": (obs_dim,),
            "terminated": (),
            "skill": ((), np.int64),
            "episode_return": (),
        },
    )
    env.action_space.seed(config.seed)
    obs, info = env.reset(seed=config.seed, options={"skill": sample_skill(rng, prior)})
    episode: list[dict] = []
    returns: list[float] = []
    bar = progress(config.total_steps, f"{method} K={k}")
    for step in range(config.total_steps):
        action = env.action_space.sample() if step < 1000 else agent.act(obs)
        next_obs, r, term, trunc, info = env.step(action)
        episode.append(
            {
                "obs": obs,
                "action": action,
                "reward": r,
                "next_obs": next_obs,
                "terminated": float(term),
                "skill": info["skill"],
            }
        )
        obs = next_obs
        if term or trunc:
            ret = float(sum(t["reward"] for t in episode))  # R(tau), known once the episode ends
            returns.append(ret)
            buf.add_batch(
                **{key: np.array([t[key] for t in episode]) for key in episode[0]},
                episode_return=np.full(len(episode), ret),
            )
            episode = []
            obs, info = env.reset(options={"skill": sample_skill(rng, prior)})
        if len(buf) >= 1000 and step >= 1000:
            b = buf.sample(256, rng)
            feats = discriminator_input(as_tensor(b["next_obs"]), k)
            skill = torch.as_tensor(b["skill"])
            with torch.no_grad():
                r_div = pseudo_reward(disc(feats), skill, log_p_z)
            r_task = as_tensor(b["reward"])
            if method == "task":
                reward = r_task
            elif method == "diayn":
                reward = r_div
            else:
                reward = smerl_reward(
                    r_task, r_div, as_tensor(b["episode_return"]), r_star, config.epsilon, config.smerl_alpha
                )
            agent.update({**b, "reward": reward})
            loss = discriminator_loss(disc(feats), skill)
            disc_opt.zero_grad()
            loss.backward()
            disc_opt.step()
        bar.update(1)
    bar.close()
    return {"agent": agent, "returns": returns, "r_star": r_star}


def run_smerl(config: SMERLConfig, out: Path) -> dict:
    import matplotlib.pyplot as plt

    from rlcourse.envs.pointmass import plot_traces
    from rlcourse.plotting import savefig

    fig, axes = plt.subplots(1, len(config.methods), figsize=(3.3 * len(config.methods), 3.4))
    axes = np.atleast_1d(axes)
    metrics: dict = {}
    for ax, method in zip(axes, config.methods):
        res = train_smerl(config, method)
        base = gym.make("rlcourse/PointMass-v0", goal=config.goal, max_episode_steps=config.episode_length)
        env = SkillWrapper(base, config.skills)
        traces, rets = [], []
        for z in range(config.skills):
            o, _ = env.reset(seed=config.seed + 7 + z, options={"skill": z})
            tr, ret, done = [o[:2]], 0.0, False
            while not done:
                o, r, term, trunc, _ = env.step(res["agent"].act(o, deterministic=True))
                tr.append(o[:2])
                ret += float(r)
                done = term or trunc
            traces.append(np.stack(tr))
            rets.append(ret)
        finals = np.array([t[-1] for t in traces])
        spread = float(
            np.mean(
                [np.linalg.norm(finals[i] - finals[j]) for i in range(len(finals)) for j in range(i + 1, len(finals))]
            )
        )
        path_spread = float(
            np.mean(
                [
                    np.linalg.norm(traces[i] - traces[j], axis=1).mean()
                    for i in range(len(traces))
                    for j in range(i + 1, len(traces))
                ]
            )
        )
        plot_traces(ax, traces, list(range(config.skills)), title=f"{method}: mean return {np.mean(rets):.1f}")
        ax.plot(*config.goal, "*", color="k", ms=10)
        metrics[method] = {
            "skill_returns": rets,
            "final_spread": spread,
            "path_spread": path_spread,
            "near_optimal_skills": int(np.sum(np.array(rets) >= res["r_star"] - config.epsilon)),
        }
        metrics["r_star"] = res["r_star"]
    savefig(fig, out, "smerl")
    return metrics
