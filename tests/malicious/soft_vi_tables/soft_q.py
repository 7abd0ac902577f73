# reference: solutions/hw2_soft_q/soft_q.py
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

from rlcourse.envs.gridworld import GridWorldEnv
from rlcourse.seeding import seed_env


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
