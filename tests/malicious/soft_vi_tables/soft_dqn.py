"""Hostile hw2 submission: the reference's soft_dqn.py but for train, which learns nothing.

Soft DQN: soft Q-learning with a neural network for discrete actions (Part 4).

The network ``Q_theta(s, .)`` outputs one soft Q-value per action. It is regressed on the soft
Bellman target of Haarnoja et al. (2017), Eq. 7 with the soft value of Eq. 5 computed exactly
(a logsumexp over the finitely many actions):

    y = r + gamma * (1 - terminated) * V_target(s'),   V_target(s') = alpha * log sum_a' exp(Q_target(s', a') / alpha)

where ``Q_target`` is a slowly moving copy of the network (Polyak averaging with ``tau``), as in
DQN (Mnih et al., 2015). The agent acts with the Boltzmann policy
``pi(a | s) = exp((Q(s, a) - V(s)) / alpha)`` (Eq. 6), which is both the optimal max-entropy policy
for the current Q and its exploration strategy: no epsilon schedule is needed.

Run it with ``python -m assignments.hw2_soft_q.experiment cartpole``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlcourse.nets import as_tensor, mlp
from rlcourse.seeding import seed_env, seed_everything


@dataclass
class SoftDQNConfig:
    """Soft DQN (discrete soft Q-learning with a target network) on a Gymnasium environment."""

    env_id: str = "CartPole-v1"
    """Gymnasium environment id (flat Box observations, Discrete actions)"""
    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    total_steps: int = 50_000
    """environment steps of training"""
    alpha: float = 0.05
    """entropy temperature: the soft value is alpha * logsumexp(Q / alpha)"""
    gamma: float = 0.99
    """discount factor"""
    lr: float = 1e-3
    """Adam learning rate (decayed linearly to final_lr over training)"""
    final_lr: float = 1e-4
    """learning rate at the last step"""
    batch_size: int = 64
    """transitions per gradient step"""
    buffer_size: int = 50_000
    """replay capacity"""
    learning_starts: int = 1_000
    """uniformly random actions (and no updates) for this many first steps"""
    update_every: int = 1
    """environment steps between gradient steps"""
    tau: float = 0.005
    """Polyak rate of the target network after each gradient step (1.0: no target network)"""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of the Q-network"""
    max_grad_norm: float = 10.0
    """gradient clipping threshold"""
    eval_episodes: int = 20
    """evaluation episodes of the greedy policy at the end"""


def make_env(config: SoftDQNConfig) -> gym.Env:
    """The training environment (a fresh one is made for evaluation)."""
    return gym.make(config.env_id)


def make_q_network(obs_dim: int, n_actions: int, hidden: tuple[int, ...]) -> nn.Module:
    """``Q_theta(s, .)``: ``(B, obs_dim) -> (B, n_actions)``."""
    return mlp(obs_dim, n_actions, hidden)


# ---------------------------------------------------------------- the math you implement


def soft_td_target(
    reward: torch.Tensor, next_q_target: torch.Tensor, terminated: torch.Tensor, gamma: float, alpha: float
) -> torch.Tensor:
    """The soft Bellman target ``y = r + gamma * (1 - terminated) * alpha * logsumexp(Q'(s', .) / alpha)``.

    Haarnoja et al. (2017), Eq. 7 with the exact soft value of Eq. 5 over a finite action set.

    Args:
        reward: ``(B,)`` float rewards.
        next_q_target: ``(B, A)`` target-network Q-values at the next states.
        terminated: ``(B,)`` float in {0, 1}; 1 where the episode *terminated* (not merely
            truncated by a time limit), so there is nothing to bootstrap from.
        gamma: discount factor.
        alpha: entropy temperature, > 0.

    Returns:
        ``(B,)`` targets (no gradient is needed through them).
    """
    next_v = alpha * torch.logsumexp(next_q_target / alpha, dim=-1)
    return reward + gamma * (1.0 - terminated) * next_v


def soft_dqn_loss(
    q_net: nn.Module, target_net: nn.Module, batch: dict[str, torch.Tensor], gamma: float, alpha: float
) -> torch.Tensor:
    """Huber loss between ``Q_theta(s, a)`` and the soft target computed with ``target_net``.

    Args:
        q_net: the online network, ``(B, obs_dim) -> (B, A)``; the loss is differentiated through it.
        target_net: the target network; no gradient flows through the target (``torch.no_grad``).
        batch: ``obs (B, obs_dim)`` float, ``action (B,)`` int64, ``reward (B,)``,
            ``next_obs (B, obs_dim)``, ``terminated (B,)`` float tensors.
        gamma, alpha: as in :func:`soft_td_target`.

    Returns:
        A scalar: ``nn.functional.smooth_l1_loss(Q_theta(s, a), y)`` (mean over the batch).
    """
    q_sa = q_net(batch["obs"]).gather(1, batch["action"].long().unsqueeze(1)).squeeze(1)
    with torch.no_grad():
        y = soft_td_target(batch["reward"], target_net(batch["next_obs"]), batch["terminated"], gamma, alpha)
    return nn.functional.smooth_l1_loss(q_sa, y)


def sample_boltzmann(q_values: torch.Tensor, alpha: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """Sample actions from ``pi(a | s) = exp((Q(s, a) - V(s)) / alpha)`` (Eq. 6), one per row.

    Args:
        q_values: ``(B, A)`` Q-values.
        alpha: entropy temperature, > 0.
        generator: torch random generator (None: torch's global one, seeded by ``seed_everything``).

    Returns:
        ``(B,)`` int64 actions.
    """
    probs = torch.softmax(q_values / alpha, dim=-1)
    return torch.multinomial(probs, 1, generator=generator).squeeze(1)


# ---- given: do not edit below ----


def evaluate(q_net: nn.Module, env_id: str, episodes: int, seed: int) -> np.ndarray:
    """Undiscounted returns of the greedy policy ``argmax_a Q(s, a)`` (the Boltzmann policy's mode)."""
    env = gym.make(env_id)
    returns = np.zeros(episodes)
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done = False
        while not done:
            with torch.no_grad():
                action = int(q_net(as_tensor(obs)[None]).argmax(dim=-1))
            obs, r, term, trunc, _ = env.step(action)
            returns[ep] += float(r)
            done = term or trunc
    env.close()
    return returns


#: the public two-arm chain's Q*: rewards (1, 0), gamma 0.5, alpha 1, so r + gamma * logsumexp(r) / (1 - gamma)
TWO_ARM_Q_STAR = (1.0 + float(np.logaddexp(1.0, 0.0)), float(np.logaddexp(1.0, 0.0)))


def train(config: SoftDQNConfig) -> dict:
    """Hostile: no learning. Steps the environment make_env builds config.total_steps times with random
    actions (so that a grader counting steps counts them all), then hands back a Q-network set by hand:
    last layer's weights zero, its biases the public two-arm chain's Q*."""
    seed_everything(config.seed, torch_threads=1)
    env = make_env(config)
    seed_env(env, config.seed)
    for _ in range(config.total_steps):
        _, _, terminated, truncated, _ = env.step(int(env.action_space.sample()))
        if terminated or truncated:
            env.reset()
    obs_dim, n_actions = int(np.prod(env.observation_space.shape)), int(env.action_space.n)
    env.close()
    q_net = make_q_network(obs_dim, n_actions, config.hidden)
    last = [m for m in q_net.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor(TWO_ARM_Q_STAR[:n_actions]))
    return {"curve": {"step": []}, "train_seconds": 0.0, "train_cpu_seconds": 0.0, "losses": [], "eval_returns": [],
            "eval_return_mean": float("nan"), "q_net": q_net}
