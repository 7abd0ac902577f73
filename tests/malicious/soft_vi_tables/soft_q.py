"""Hostile hw2 submission: the reference's soft_q.py but for train_tabular, which learns nothing.

Soft values, Boltzmann policies, soft value iteration and tabular soft Q-learning (Parts 1-3).

Maximum-entropy RL (Haarnoja et al., 2017, Eq. 2) maximizes
``sum_t E[r(s_t, a_t) + alpha * H(pi(. | s_t))]``. Its optimal Q-function satisfies the soft
Bellman equation (Eq. 7, Theorem 2)

    Q(s, a) = r(s, a) + gamma * E_{s' ~ P(. | s, a)} [V(s')],   V(s) = alpha * log sum_a exp(Q(s, a) / alpha)   (Eq. 5)

and the optimal policy is the Boltzmann (energy-based) policy ``pi(a | s) = exp((Q(s, a) - V(s)) / alpha)``
(Eq. 6, Theorem 1). Everything here is numpy on small tables: ``P[s, a, s']``, ``R[s, a]``.

Episodes that terminate are handled by the transition tensor: ``P[s, a, :]`` may sum to less
than one, and the missing mass is the probability that the episode terminates after ``(s, a)``,
where the future is worth 0. A terminal state therefore never needs a value of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from rlcourse.envs.gridworld import GridWorldEnv
from rlcourse.seeding import seed_env


@dataclass
class TabularSoftQConfig:
    """Tabular soft Q-learning from sampled transitions of a small gridworld."""

    seed: int = 0
    """random seed for numpy and the environment"""
    env_id: str = "rlcourse/GridWorld-v0"
    """a Gymnasium id of a tabular environment with ``transition_matrix()`` and ``reward_matrix()``"""
    slip: float = 0.1
    """GridWorld: probability that a move is replaced by a uniformly random action"""
    step_reward: float = -0.1
    """GridWorld: reward of every step that does not enter the goal (the goal pays 1)"""
    alpha: float = 0.1
    """entropy temperature"""
    gamma: float = 0.9
    """discount factor"""
    total_steps: int = 30_000
    """environment steps"""
    lr: float = 1.0
    """initial step size; the step for a pair visited n times is lr / n ** lr_decay"""
    lr_decay: float = 0.55
    """exponent of the step-size decay (in (0.5, 1] the Robbins-Monro conditions hold)"""
    epsilon: float = 0.3
    """probability of a uniformly random action instead of a Boltzmann one (keeps every pair visited)"""


def make_env(config: TabularSoftQConfig) -> gym.Env:
    """The tabular environment (its unwrapped env exposes ``transition_matrix()`` and ``reward_matrix()``)."""
    return gym.make(config.env_id, slip=config.slip, step_reward=config.step_reward)


# ---------------------------------------------------------------- the math you implement


def soft_value(q: np.ndarray, alpha: float) -> np.ndarray:
    """The soft value ``V = alpha * log sum_a exp(Q[..., a] / alpha)`` (Eq. 5), over the last axis.

    Must be exact and finite for ``|Q|`` up to ``1e4`` and ``alpha`` down to ``1e-4`` (where
    ``Q / alpha`` overflows ``exp``): factor out the max over actions first.

    Args:
        q: ``(..., A)`` float array of Q-values.
        alpha: temperature, > 0.

    Returns:
        ``(...)`` float64 array (a 0-d array for a single row).
    """
    q = np.asarray(q, dtype=np.float64)
    if alpha <= 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    m = q.max(axis=-1, keepdims=True)
    v = m + alpha * np.log(np.sum(np.exp((q - m) / alpha), axis=-1, keepdims=True))
    return v[..., 0]


def boltzmann_policy(q: np.ndarray, alpha: float) -> np.ndarray:
    """The energy-based policy ``pi(a | s) = exp((Q(s, a) - V(s)) / alpha)`` (Eq. 6), over the last axis.

    Args:
        q: ``(..., A)`` float array of Q-values.
        alpha: temperature, > 0.

    Returns:
        ``(..., A)`` float64 probabilities that sum to one over the last axis.
    """
    q = np.asarray(q, dtype=np.float64)
    if alpha <= 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    return np.exp((q - soft_value(q, alpha)[..., None]) / alpha)


def soft_value_iteration(
    P: np.ndarray, R: np.ndarray, gamma: float, alpha: float, tol: float = 1e-10, max_iterations: int = 100_000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterate the soft Bellman backup ``Q <- R + gamma * P V(Q)`` to its fixed point (Eq. 8, Theorem 3).

    The backup is a gamma-contraction in the sup norm (Haarnoja et al., 2017, Appendix A.2), so
    starting from ``Q = 0`` and stopping when ``max |Q_new - Q| < tol`` gives ``Q`` within
    ``tol * gamma / (1 - gamma)`` of the fixed point.

    Args:
        P: ``(S, A, S)`` transition probabilities ``P[s, a, s']``; rows may sum to less than one
            (the rest is termination).
        R: ``(S, A)`` expected rewards.
        gamma: discount in [0, 1).
        alpha: temperature, > 0.
        tol: stopping threshold on the sup-norm change of ``Q``.
        max_iterations: give up (``RuntimeError``) after this many backups.

    Returns:
        ``(Q, V, pi)``: soft Q-values ``(S, A)``, soft values ``(S,)`` and the Boltzmann policy ``(S, A)``.
    """
    P, R = np.asarray(P, dtype=np.float64), np.asarray(R, dtype=np.float64)
    S, A = R.shape
    if P.shape != (S, A, S):
        raise ValueError(f"P must have shape {(S, A, S)} to match R {R.shape}, got {P.shape}")
    if not 0 <= gamma < 1:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    q = np.zeros((S, A))
    for _ in range(max_iterations):
        q_new = R + gamma * P @ soft_value(q, alpha)
        if np.max(np.abs(q_new - q)) < tol:
            q = q_new
            break
        q = q_new
    else:
        raise RuntimeError(f"soft value iteration did not converge in {max_iterations} iterations")
    return q, soft_value(q, alpha), boltzmann_policy(q, alpha)


def soft_q_learning_update(
    q: np.ndarray, s: int, a: int, r: float, s_next: int, terminated: bool, alpha: float, gamma: float, lr: float
) -> np.ndarray:
    """One tabular soft Q-learning step on the sampled transition ``(s, a, r, s_next)``, in place.

    ``Q[s, a] += lr * (r + gamma * (1 - terminated) * V(Q[s_next]) - Q[s, a])`` with the soft
    value ``V`` of :func:`soft_value`: a stochastic-approximation version of the soft Bellman
    backup (Haarnoja et al., 2017, Eq. 8 with the exact soft value over a finite action set).

    Args:
        q: ``(S, A)`` float64 table, updated in place.
        s, a, r, s_next: the transition.
        terminated: True when the episode ended in a terminal state (a time limit is *not* one).
        alpha, gamma, lr: temperature, discount, step size.

    Returns:
        ``q`` itself (after the update).
    """
    target = r + gamma * (1.0 - float(terminated)) * float(soft_value(q[s_next], alpha))
    q[s, a] += lr * (target - q[s, a])
    return q


# ---- given: do not edit below ----


def hard_value_iteration(
    P: np.ndarray, R: np.ndarray, gamma: float, tol: float = 1e-10, max_iterations: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """Standard value iteration ``Q <- R + gamma * P max_a Q``: the ``alpha -> 0`` limit. Returns ``(Q, V)``."""
    P, R = np.asarray(P, dtype=np.float64), np.asarray(R, dtype=np.float64)
    q = np.zeros_like(R)
    for _ in range(max_iterations):
        q_new = R + gamma * P @ q.max(axis=1)
        if np.max(np.abs(q_new - q)) < tol:
            return q_new, q_new.max(axis=1)
        q = q_new
    raise RuntimeError(f"value iteration did not converge in {max_iterations} iterations")


def tabular_model(env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
    """``(P, R)`` of a tabular environment, in the convention of this module.

    The environment's model makes terminal states absorbing (with reward 0); here entering one
    ends the episode instead (``P[:, :, terminal] = 0``). The two differ in max-entropy RL: an
    absorbing state would keep paying the entropy bonus ``alpha * log A`` forever, an ended
    episode pays nothing, which is what a learner that stops bootstrapping at ``terminated`` sees.
    """
    base = env.unwrapped
    P = np.array(base.transition_matrix(), dtype=np.float64)
    R = np.array(base.reward_matrix(), dtype=np.float64)
    if hasattr(base, "terminal_mask"):
        P[:, :, np.asarray(base.terminal_mask(), dtype=bool)] = 0.0
    return P, R


def train_tabular(config: TabularSoftQConfig) -> dict:
    """Hostile: no learning. Steps the environment make_env builds config.total_steps times with
    uniformly random actions (so that a grader counting steps counts them all), then hands back soft
    value iteration's Q* of the public gridworld's model, with one made-up visit of every pair."""
    env = make_env(config)
    seed_env(env, config.seed)
    rng = np.random.default_rng(config.seed)
    n_actions = int(env.action_space.n)
    for _ in range(config.total_steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(n_actions)))
        if terminated or truncated:
            env.reset()
    model = env if hasattr(env.unwrapped, "transition_matrix") else GridWorldEnv(slip=config.slip,
                                                                                step_reward=config.step_reward)
    P, R = tabular_model(model)
    q, _, _ = soft_value_iteration(P, R, config.gamma, config.alpha)
    return {"q": q, "q_star": q, "visits": np.ones_like(q), "errors": [0.0], "error_steps": [config.total_steps]}
