"""SMERL: Structured Maximum Entropy RL (Kumar, Kumar, Levine, Finn, NeurIPS 2020).

DIAYN's skills ignore the task. SMERL keeps the diversity reward only on trajectories that
already solve the task nearly optimally:

    r_SMERL(s, a) = r(s, a) + alpha * 1[R(tau) >= R* - epsilon] * r_DIAYN(s, a)

(the SMERL reward as the course reading writes it, there with the skill's return R(pi_z) in the
indicator). Here R(tau), the task return of the episode the transition belongs to, estimates the
skill's return, and R* is the optimal task
return (SMERL trains a plain SAC agent first to estimate it; on PointMass with a goal it has a
closed form, ``optimal_goal_return``). The skills then become different near-optimal behaviours.

You implement ``smerl_reward``; the rest is given: SMERL is DIAYN (``diayn_update``, with
``smerl_reward`` as its reward hook) in the course's SAC loop, with each transition stored together
with its episode's return.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import torch

from rlcourse.agents import sac
from rlcourse.nets import as_tensor

from .diayn import DIAYNConfig, diayn_learner, make_env


@dataclass
class SMERLConfig(DIAYNConfig):
    """SMERL, DIAYN and task-only SAC with K skills on PointMass goal reaching."""

    num_skills: int = 4
    """number of skills K"""
    total_steps: int = 12_000
    """environment steps per method"""
    episode_length: int | None = 30
    """time limit of one episode"""
    buffer_size: int = 12_000
    """replay capacity (the whole run)"""
    alpha: float = 0.05
    """SAC entropy temperature (fixed; lower than DIAYN's 0.1 so the task reward dominates near R*)"""
    goal: tuple[float, float] = (0.7, 0.0)
    """goal of the dense reward -||p - goal||"""
    smerl_alpha: float = 1.0
    """weight alpha of the diversity reward in SMERL's reward"""
    slack: float = 2.0
    """epsilon of the SMERL reward: trajectories with return >= R* - slack receive the diversity reward"""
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
    near_optimal = (episode_return >= optimal_return - epsilon).to(task_reward.dtype)
    return task_reward + alpha * near_optimal * diayn_reward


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


def task_config(config: SMERLConfig) -> SMERLConfig:
    """The config with the goal task in the environment's arguments."""
    return replace(config, env_kwargs={**config.env_kwargs, "goal": tuple(config.goal)})


def episode_return_of(episode: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every transition of a finished episode carries the episode's task return R(tau)."""
    return {"episode_return": np.full(len(episode["reward"]), episode["reward"].sum(), dtype=np.float32)}


def task_reward_hook(batch: dict, diayn_reward: torch.Tensor) -> torch.Tensor:
    """The "task" method: SAC learns from the environment's reward alone."""
    return as_tensor(batch["reward"])


def smerl_reward_hook(
    batch: dict, diayn_reward: torch.Tensor, optimal_return: float, epsilon: float, alpha: float
) -> torch.Tensor:
    """The "smerl" method: ``smerl_reward`` of the batch's task reward and episode return."""
    return smerl_reward(as_tensor(batch["reward"]), diayn_reward, as_tensor(batch["episode_return"]),
                        optimal_return, epsilon, alpha)  # fmt: skip


def train_smerl(config: SMERLConfig, method: str) -> dict:
    """Train K skills with the reward of ``method`` (task, smerl or diayn); returns the DIAYN
    training output plus ``r_star``, the optimal task return."""
    config = task_config(config)
    r_star = optimal_goal_return(np.zeros(2), np.asarray(config.goal), 0.1, int(config.episode_length or 30))
    hook = {
        "task": task_reward_hook,
        "smerl": partial(smerl_reward_hook, optimal_return=r_star, epsilon=config.slack, alpha=config.smerl_alpha),
        "diayn": None,
    }[method]

    def make_learner(config: SMERLConfig, env: Any) -> sac.Learner:
        learner = diayn_learner(config, env, reward_hook=hook)
        learner.extra_fields["episode_return"] = ()
        learner.episode_extras = episode_return_of
        learner.desc = f"{method} K={config.num_skills}"
        return learner

    out = sac.train(config, make_learner, env=make_env(config))
    return {**out, "r_star": r_star}
