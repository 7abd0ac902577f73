"""Part 1: the goal-conditioned DQN target (against a per-transition loop) and bit flipping with HER
(its episodes served from the grader)."""

import numpy as np

from assignments.hw6_her.dqn import GoalQNetwork
from autograder.api import graded
from autograder.grader.artefacts import load_network
from autograder.grader.learning import LearningCheck
from autograder.hw6_her.environment import served_bitflip


def _ref_target(reward, terminated, next_q, gamma, clip):
    out = []
    for r, d, q in zip(reward, terminated, next_q):
        y = r + (0.0 if d else gamma * max(q))
        if clip:
            y = min(0.0, max(-1.0 / (1.0 - gamma), y))
        out.append(y)
    return np.array(out)


@graded(points=3, visibility="visible")
def test_goal_conditioned_target(sub, grade):
    """goal_conditioned_target: r + gamma (1 - terminated) max_a' Q', clipped to [-1/(1-gamma), 0]"""
    rng = np.random.default_rng(0)
    n, a, gamma = 32, 5, 0.9
    reward = -(rng.random(n) < 0.7).astype(np.float32)
    terminated = (rng.random(n) < 0.3).astype(np.float32)
    next_q = rng.uniform(-12.0, 1.0, size=(n, a)).astype(np.float32)  # outside the clip range on both sides
    got = grade.array(sub.call("dqn.goal_conditioned_target", reward, terminated, next_q, gamma, clip=False),
                      shape=(n,), name="goal_conditioned_target(..., clip=False)")
    live = terminated == 0
    want = _ref_target(reward, terminated, next_q, gamma, clip=False)
    grade.part(1, bool(np.allclose(got[live], want[live], atol=1e-5)),
               "for non-terminal transitions the target is r + gamma * max_a' next_q[a'] (the max over "
               "actions of the target network, not the mean or the first action)")
    grade.part(1, bool(np.allclose(got[~live], want[~live], atol=1e-5)),
               "a terminal transition (terminated = 1) must not bootstrap: its target is the reward alone")
    got_c = grade.array(sub.call("dqn.goal_conditioned_target", reward, terminated, next_q, gamma, clip=True),
                        shape=(n,), name="goal_conditioned_target(..., clip=True)")
    want_c = _ref_target(reward, terminated, next_q, gamma, clip=True)
    grade.part(1, bool(np.allclose(got_c, want_c, atol=1e-5)),
               f"with clip=True the target must lie in [-1/(1-gamma), 0] = [{-1 / (1 - gamma):.1f}, 0]: "
               "clip after adding the bootstrap term")


#: the grader's own evaluation goals: fresh episodes the student's code never saw
EVAL_SEED = 31_337_000
BITS, CYCLES, EPISODES_PER_CYCLE = 10, 40, 16
"""the config train() is given (``episodes_per_cycle`` its default); its episodes are the grader's"""


def bitflip_metrics(grade, out) -> dict[str, float]:
    """The given GoalQNetwork with the returned weights, greedy on 200 goals of the grader's environment
    (the one it was trained in, under the same secret: ``out["served"]``)."""
    q = load_network(grade, GoalQNetwork(BITS, (256,)), out, "q", "Q-network")
    return {"success": out["served"].greedy_success(q, 200, EVAL_SEED)}


CHECKS = {"bitflip_her": LearningCheck("train_bitflip", {"bits": BITS, "cycles": CYCLES}, 3, bitflip_metrics,
                                       served_bitflip(BITS, CYCLES * EPISODES_PER_CYCLE))}

BITFLIP_THRESHOLD = 0.6
"""greedy success rate on 10 bits after 40 cycles, on 200 goals of the grader's environment. Reference
over seeds 0-19 and 3 (the graded one), each with its own secret draw, in the served environment
(``python -m benchmarks.thresholds hw6_her``): [0.870, 0.955], mean 0.909 (graded seed 0.900; over
21 draws of the secret the graded seed gave [0.875, 0.960], mean 0.909: ``--seeds 3 --secret-draws 20``,
``benchmarks/results/thresholds_secrets.json``); about 7 s of CPU per run. When the
child held the environment: [0.895, 0.960], mean 0.932. Without HER the same budget stays near 0;
hand-written weights of "flip the first differing bit" reach at most 0.275 under a secret that swaps
two bits, their best case, and 0.0008 on average (0.02 at most) over 200 draws of the secret."""


# 60 s: the served episodes take about 5,700 round trips, which add about 1 s of CPU to the check (the
# whole grading command of the reference, this test only: 12.7 s of CPU served against 11.4 s with the
# environment in the child, three runs each); the test stays under 15 s on a quiet core, inside 3x.
@graded(points=4, visibility="hidden", timeout=60)
def test_bitflip_learns_with_her(sub, grade):
    """bit flipping, 10 bits: DQN + HER (future, k = 4) reaches a high greedy success rate in 40 cycles

    Your train() runs in the sandbox, but its episodes are the grader's: the environments
    make_bitflip_env builds step the grader's bit flipping, which shows the bits under a secret mask
    and the actions under a secret permutation, so only what your code learns from them counts. A
    network from a run that did not take its 640 episodes there earns nothing. train() hands back the
    Q-network's weights; the grader builds the given GoalQNetwork with them and measures the greedy
    policy on 200 goals of its own, in the same environment.
    """
    rate = CHECKS["bitflip_her"].run(sub, grade)["success"]
    grade.check(rate >= BITFLIP_THRESHOLD,
                f"greedy success rate {rate:.2f} on 10 bits after 40 cycles (the reference reaches 0.8 or more): "
                "check that relabelled rewards use the new goal, future goals include ag_(t+1), the target "
                "does not bootstrap on terminated transitions, and the relabel fraction is k / (k + 1)")
