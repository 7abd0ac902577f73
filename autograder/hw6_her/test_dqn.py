"""Part 1: the goal-conditioned DQN target (against a per-transition loop) and bit flipping with HER."""

import numpy as np

from autograder.api import graded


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


@graded(points=4, visibility="hidden", timeout=60)
def test_bitflip_learns_with_her(sub, grade):
    """bit flipping, 10 bits: DQN + HER (future, k = 4) reaches a high greedy success rate in 40 cycles

    Measured on the reference over seeds 0-9 (40 cycles of 16 episodes, 40 updates each, about 2 s
    of CPU): success in [0.90, 0.96]; threshold 0.6. Without HER the same budget reaches [0.00, 0.01].
    """
    out = sub.probe("train_bitflip", seed=3, bits=10, cycles=40)
    rate = float(out["success_rate"])
    grade.check(rate >= 0.6,
                f"greedy success rate {rate:.2f} on 10 bits after 40 cycles (the reference reaches 0.8 or more): "
                "check that relabelled rewards use the new goal, future goals include ag_(t+1), the target "
                "does not bootstrap on terminated transitions, and the relabel fraction is k / (k + 1)")
