"""Part 3: tabular soft Q-learning from samples (the learning check's gridworld served from the grader)."""

import numpy as np

from autograder.api import graded
from autograder.grader.learning import LearningCheck
from autograder.hw2_soft_q.environment import served_gridworld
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


P, R, TERMINAL = gridworld_model(slip=0.1, step_reward=-0.1)
Q_STAR, _, _ = soft_policy_iteration(P, R, 0.9, 0.1)
"""the soft-optimal Q of the check's gridworld (the default config: slip 0.1, step reward -0.1,
gamma 0.9, alpha 0.1), by the references' soft policy iteration on the real model"""
TOTAL_STEPS = 30_000


def tabular_metrics(grade, out) -> dict[str, float]:
    """The returned tables, in the real cells' ids (the served gridworld maps them back): the share of
    non-terminal pairs visited, and max |Q - Q*| over those pairs."""
    q = grade.array(out["q"], shape=R.shape, name="learned q")
    visits = grade.array(out["visits"], shape=R.shape, name="visits")
    visited = (visits > 0) & ~TERMINAL[:, None]
    return {"visited": float(visited.sum() / ((~TERMINAL).sum() * R.shape[1])),
            "max_error": float(np.max(np.abs(q - Q_STAR)[visited])) if visited.any() else float("inf")}


CHECKS = {"tabular": LearningCheck("tabular_run", {"total_steps": TOTAL_STEPS}, 11, tabular_metrics,
                                   served_gridworld(TOTAL_STEPS))}
SEEDS = (11, 12)
"""the graded seeds (the check runs at both)"""

TABULAR_THRESHOLD = 0.12
"""max |Q - Q*| over the visited pairs after 30,000 steps, at both graded seeds. Reference over seeds
0-19 in the served gridworld (``python -m benchmarks.thresholds hw2_soft_q --check tabular``):
[0.023, 0.047], median 0.031 (graded seeds 11 and 12: 0.040 and 0.030), every non-terminal pair
visited, so the worst seed is 2.5x under the threshold. The secret relabelling of the cells does not
change a seed's value (an exact symmetry of the given loop: seed 11 under 21 secret draws gives 0.0404
each, ``benchmarks/results/thresholds_secrets.json``); the per-cell action shuffle makes each
seed's value that of another draw of the same distribution. When the child held the gridworld:
[0.025, 0.068], median 0.035. The soft and hard optimal Q differ by up to 0.82 here, so a hard-max
target fails by far; soft value iteration's Q* from the public model, handed back with made-up visits,
lands on the wrong cells: max |Q - Q*| in [0.35, 0.99] over 2,000 draws of the secret, median 0.53
(the best constant table, 0.27)."""


# 60 s: each seed's 30,000 steps are 30,000 round trips to the grader, which add about 10 s of CPU to
# the check (the grading command of the reference, this test only, median of five runs on two busy
# cores: 18.4 s of CPU served against 8.3 s with the gridworld in the child, 6.6 s of which start the
# grader and its fork server); the test itself takes 10-17 s there, inside 60 s by 3.5x.
@graded(points=4, visibility="hidden", timeout=60)
def test_tabular_soft_q_learning_converges(sub, grade):
    """train_tabular: learned Q within 0.12 of the soft-optimal Q on the gridworld (two seeds)

    Your train_tabular runs in the sandbox, but its gridworld is the grader's: the environment
    make_env builds steps the grader's gridworld, which shows the cells under secret ids (and the
    actions shuffled per cell) and has no model, so only what your code learns from its steps
    counts. Tables from a run that did not take its 30,000 steps there earn nothing. The grader maps
    the returned q and visits back to the real cells and compares q with the soft-optimal Q.
    """
    errs = []
    for seed in SEEDS:
        m = CHECKS["tabular"].run(sub, grade, seed=seed)
        grade.check(m["visited"] >= 0.9,
                    "fewer than 90% of the state-action pairs were visited: keep the epsilon-Boltzmann behaviour")
        errs.append(m["max_error"])
    grade.part(4, max(errs) < TABULAR_THRESHOLD,
               f"max |Q - Q*| = {max(errs):.3f} (seeds 11, 12) should be below {TABULAR_THRESHOLD}: check the soft "
               "target, that a time-limit truncation still bootstraps, and that terminated transitions do not")
