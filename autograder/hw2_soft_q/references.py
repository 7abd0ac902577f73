"""Independent references for the graded tests (grader side only; never sent to the sandbox).

They use different algorithms from the ones students write: scipy's logsumexp and softmax, soft
*policy* iteration with exact linear solves for the soft Bellman fixed point, plain value
iteration for the ``alpha -> 0`` limit.
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp, softmax


def soft_v(q: np.ndarray, alpha: float) -> np.ndarray:
    return alpha * logsumexp(np.asarray(q, dtype=np.float64) / alpha, axis=-1)


def boltzmann(q: np.ndarray, alpha: float) -> np.ndarray:
    return softmax(np.asarray(q, dtype=np.float64) / alpha, axis=-1)


def soft_policy_iteration(P: np.ndarray, R: np.ndarray, gamma: float, alpha: float, iters: int = 200):
    """The soft-optimal ``(Q, V, pi)`` by soft policy iteration (Haarnoja et al., 2017, Appendix A.1).

    Evaluation solves ``(I - gamma P_pi) V = sum_a pi (R - alpha log pi)`` exactly; improvement sets
    ``pi <- softmax(Q / alpha)``. Converges superlinearly; stops when the policy stops moving.
    """
    S, A = R.shape
    pi = np.full((S, A), 1.0 / A)
    for _ in range(iters):
        r_pi = (pi * (R - alpha * np.log(pi))).sum(axis=1)
        P_pi = np.einsum("sa,sat->st", pi, P)
        V = np.linalg.solve(np.eye(S) - gamma * P_pi, r_pi)
        Q = R + gamma * P @ V
        new = boltzmann(Q, alpha)
        new = np.clip(new, 1e-300, None)
        if np.max(np.abs(new - pi)) < 1e-14:
            pi = new
            break
        pi = new
    r_pi = (pi * (R - alpha * np.log(pi))).sum(axis=1)
    V = np.linalg.solve(np.eye(S) - gamma * np.einsum("sa,sat->st", pi, P), r_pi)
    Q = R + gamma * P @ V
    return Q, soft_v(Q, alpha), boltzmann(Q, alpha)


def hard_value_iteration(P: np.ndarray, R: np.ndarray, gamma: float, tol: float = 1e-12) -> np.ndarray:
    q = np.zeros_like(R)
    while True:
        new = R + gamma * P @ q.max(axis=1)
        if np.max(np.abs(new - q)) < tol:
            return new
        q = new


def random_mdp(seed: int, S: int = 6, A: int = 3, terminate: float = 0.1):
    """A random MDP whose rows keep ``1 - terminate`` of their mass (the rest ends the episode)."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S) * 0.5, size=(S, A)) * (1.0 - terminate)
    R = rng.normal(size=(S, A))
    return P, R


def gridworld_model(slip: float, step_reward: float):
    """The course gridworld's model with entering the goal ending the episode (``P[:, :, goal] = 0``)."""
    from rlcourse.envs.gridworld import GridWorldEnv

    env = GridWorldEnv(slip=slip, step_reward=step_reward)
    P, R = env.transition_matrix(), env.reward_matrix()
    P[:, :, env.terminal_mask()] = 0.0
    return P, R, env.terminal_mask()
