"""Part 3: tabular soft Q-learning from samples."""

import numpy as np

from autograder.api import graded
from autograder.hw2_soft_q.references import gridworld_model, soft_policy_iteration, soft_v


@graded(points=3, visibility="visible")
def test_soft_q_learning_update(sub, grade):
    """soft_q_learning_update: one step towards r + gamma * (1 - terminated) * V_soft(s')"""
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4, 3))
    alpha, gamma, lr = 0.4, 0.9, 0.25
    expected = q.copy()
    target = 0.5 + gamma * soft_v(q[2], alpha)
    expected[1, 0] += lr * (target - expected[1, 0])
    got = grade.array(sub.call("soft_q.soft_q_learning_update", q.copy(), 1, 0, 0.5, 2, False, alpha, gamma, lr),
                      shape=(4, 3), name="the updated q")
    hint = ""
    if np.isclose(got[1, 0], q[1, 0] + lr * (0.5 + gamma * q[2].max() - q[1, 0])):
        hint = " (you bootstrapped from max_a Q(s', a): soft Q-learning uses the soft value)"
    grade.part(2, np.allclose(got, expected, atol=1e-10),
               f"Q[s, a] after one update is {got[1, 0]:.6f}, expected {expected[1, 0]:.6f}{hint}; only Q[s, a] "
               "may change")
    expected_t = q.copy()
    expected_t[3, 2] += lr * (-1.0 - expected_t[3, 2])
    got_t = grade.array(sub.call("soft_q.soft_q_learning_update", q.copy(), 3, 2, -1.0, 0, True, alpha, gamma, lr),
                        shape=(4, 3), name="the updated q (terminated)")
    grade.part(1, np.allclose(got_t, expected_t, atol=1e-10),
               "with terminated=True the target is just r: there is no next state to bootstrap from")


@graded(points=4, visibility="hidden", timeout=60)
def test_tabular_soft_q_learning_converges(sub, grade):
    """train_tabular: learned Q within 0.12 of the soft-optimal Q on the gridworld (two seeds)

    Reference over seeds 0-19 (30,000 steps, default config): max |Q - Q*| over the visited pairs
    in [0.025, 0.068], median 0.035 (every non-terminal pair is visited). The soft and hard optimal
    Q differ by up to 0.82 here, so a hard-max target fails by far. Threshold 0.12.
    """
    P, R, terminal = gridworld_model(slip=0.1, step_reward=-0.1)
    Q_star, _, _ = soft_policy_iteration(P, R, 0.9, 0.1)
    errs = []
    for seed in (11, 12):
        out = sub.probe("tabular_run", seed=seed, total_steps=30_000)
        q = grade.array(out["q"], shape=R.shape, name="learned q")
        visited = (out["visits"] > 0) & ~terminal[:, None]
        grade.check(visited.sum() >= 0.9 * (~terminal).sum() * R.shape[1],
                    "fewer than 90% of the state-action pairs were visited: keep the epsilon-Boltzmann behaviour")
        errs.append(float(np.max(np.abs(q - Q_star)[visited])))
    grade.part(4, max(errs) < 0.12,
               f"max |Q - Q*| = {max(errs):.3f} (seeds 11, 12) should be below 0.12: check the soft target, "
               "that a time-limit truncation still bootstraps, and that terminated transitions do not")
