"""Part 4: soft DQN (targets, loss, Boltzmann sampling, a seeded learning check in a chain served from the grader)."""

import numpy as np
import torch

from assignments.hw2_soft_q.soft_dqn import make_q_network
from autograder.api import graded
from autograder.grader.artefacts import load_network
from autograder.grader.learning import LearningCheck
from autograder.hw2_soft_q.environment import served_two_arm_chain
from autograder.hw2_soft_q.references import boltzmann, soft_v


def _huber(x: np.ndarray) -> float:
    ax = np.abs(x)
    return float(np.mean(np.where(ax < 1.0, 0.5 * x**2, ax - 0.5)))


def _soft_td_target(sub, grade):
    """soft_td_target: r + gamma * (1 - terminated) * alpha * logsumexp(Q'(s') / alpha)"""
    rng = np.random.default_rng(5)
    r = rng.normal(size=6)
    q_next = rng.normal(size=(6, 3)) * 4
    term = np.array([0, 1, 0, 0, 1, 0], dtype=np.float64)
    gamma, alpha = 0.9, 0.5
    got = grade.array(sub.probe("call_torch", "soft_dqn.soft_td_target", r, q_next, term, gamma, alpha),
                      shape=(6,), name="soft_td_target")
    expected = r + gamma * (1 - term) * soft_v(q_next, alpha)
    hint = ""
    if np.allclose(got, r + gamma * (1 - term) * q_next.max(1)):
        hint = " (this is the hard max target of DQN)"
    elif np.allclose(got, r + gamma * (1 - term) * alpha * np.log(np.exp(q_next).sum(1))):
        hint = " (alpha is missing inside the logsumexp: logsumexp(Q / alpha))"
    elif np.allclose(got, r + gamma * soft_v(q_next, alpha)):
        hint = " (terminated transitions must not bootstrap)"
    grade.part(2, np.allclose(got, expected, atol=1e-8), f"soft_td_target is off{hint}")


def _soft_dqn_loss(sub, grade):
    """soft_dqn_loss: Huber loss of Q(s, a) against the soft target from the *target* network"""
    out = sub.probe("soft_dqn_loss_case", seed=3, gamma=0.9, alpha=0.5)
    a = out["action"].astype(int)
    q_sa = out["q_obs"][np.arange(len(a)), a]
    y_target = out["reward"] + 0.9 * (1 - out["terminated"]) * soft_v(out["q_next_target"], 0.5)
    y_online = out["reward"] + 0.9 * (1 - out["terminated"]) * soft_v(out["q_next_online"], 0.5)
    expected = _huber(q_sa - y_target)
    loss = out["loss"]
    hint = ""
    if np.isclose(loss, _huber(q_sa - y_online), rtol=1e-4):
        hint = ": the target was computed with the online network; use target_net for Q(s', .)"
    elif np.isclose(loss, float(np.mean((q_sa - y_target) ** 2)), rtol=1e-4):
        hint = ": this is the mean squared error; use nn.functional.smooth_l1_loss (Huber)"
    grade.part(2, np.isclose(loss, expected, rtol=1e-4, atol=1e-6),
               f"soft_dqn_loss = {loss:.6f}, expected {expected:.6f}{hint}")
    grade.part(1, out["q_grad_sq"] > 0 and out["target_grad_sq"] == 0,
               "gradients must flow into q_net only: compute the target under torch.no_grad() (or detach it)")


def _sample_boltzmann_frequencies(sub, grade):
    """sample_boltzmann: action frequencies match softmax(Q / alpha) (20,000 draws per row)"""
    q = np.array([[1.0, 0.0, -1.0], [0.2, 0.3, 0.25], [50.0, 49.0, 0.0]])
    alpha, n = 0.5, 20_000
    counts = np.asarray(sub.probe("sample_boltzmann_counts", q, alpha, n), dtype=np.float64)
    grade.check(counts.shape == q.shape, f"expected counts of shape {q.shape}, got {counts.shape}")
    p = boltzmann(q, alpha)
    sigma = np.sqrt(n * p * (1 - p)) + 1.0
    ok = np.all(np.abs(counts - n * p) < 5 * sigma)
    hint = ""
    if np.all(np.abs(counts - n * boltzmann(q, 1.0)) < 5 * sigma):
        hint = " (they match softmax(Q): divide by alpha)"
    greedy = np.all(counts.argmax(1) == q.argmax(1)) and np.all(counts.max(1) == n)
    if greedy:
        hint = (" (every draw is the argmax: that is the greedy policy, not the Boltzmann one; without sampling the "
                "agent never explores and the soft value is wrong)")
    grade.part(3, ok, f"frequencies {np.round(counts / n, 3).tolist()} differ from softmax(Q / alpha) = "
               f"{np.round(p, 3).tolist()}{hint}")


@graded(points=8, visibility="visible")
def test_soft_dqn_math(sub, grade):
    """soft DQN: the soft TD target, the Huber loss with the target network, Boltzmann sampling"""
    grade.sections([
        (2, lambda: _soft_td_target(sub, grade)),
        (3, lambda: _soft_dqn_loss(sub, grade)),
        (3, lambda: _sample_boltzmann_frequencies(sub, grade)),
    ])


def two_arm_metrics(grade, out) -> dict[str, float]:
    """The given make_q_network with the returned weights, evaluated at the chain's one state, against
    Q* of the rewards the grader's chain paid (``out["served"]``)."""
    net = load_network(grade, make_q_network(1, 2, (32,)), out, "q_net", "Q-network")
    with torch.no_grad():
        q = grade.array(net(torch.zeros(1, 1))[0].double().numpy(), shape=(2,), name="learned Q(s, .)")
    q_star = out["served"].q_star()
    return {"q0": float(q[0]), "q1": float(q[1]), "q_star0": float(q_star[0]), "q_star1": float(q_star[1]),
            "max_error": float(np.max(np.abs(q - q_star)))}


GAMMA, ALPHA, TOTAL_STEPS, TIME_LIMIT = 0.5, 1.0, 3000, 5
CHECKS = {"two_arm": LearningCheck("soft_dqn_two_arm", {"alpha": ALPHA, "gamma": GAMMA, "total_steps": TOTAL_STEPS,
                                                        "time_limit": TIME_LIMIT}, 4, two_arm_metrics,
                                   served_two_arm_chain(TOTAL_STEPS, GAMMA, ALPHA, TIME_LIMIT))}  # fmt: skip

TWO_ARM_THRESHOLD = 0.02
"""max |Q - Q*| at the chain's state, Q* of the secret rewards. The problem is noiseless, so the reference's
error is tiny: over seeds 0-19 (4 is graded), each with its own secret draw, in the served chain (``python -m
benchmarks.thresholds hw2_soft_q --check two_arm``): [3.5e-6, 8.5e-6], mean 5.9e-6 (graded seed 4.5e-6); the
graded seed under 21 secret draws [1.9e-6, 8.5e-6] (``--secret-draws 20``,
``benchmarks/results/thresholds_secrets.json``); with the public rewards (1, 0) it was [2.9e-6, 4.0e-6]. At
the worst corners of the secret range, a hard max target is off by 0.079 (gap 2.5) and a truncation stored as
termination by 0.19 (better arm 0.5, gap 2.5), so both fail at every draw. The threshold was 0.1 while the
rewards were public; at 0.02 a guessed network lands within it for about 1 draw in 10,000 (Q* of the secret
rewards is uniform over 15 units of area, the box around a guess is 0.04 wide), and the network set by hand to
the public chain's Q* is off by at least 0.5 (the draw keeps that distance; median 1.95 over 2,000 draws)."""


# 90 s: the 3,000 steps and 601 resets are 3,601 round trips to the grader, about 0.5 s of CPU (the grading
# command of the reference, this test only, median of five runs on two busy cores: 10.3 s of CPU served
# against 9.8 s with the chain in the child)
@graded(points=3, visibility="hidden", timeout=90)
def test_soft_dqn_learns_two_arm_chain(sub, grade):
    """train: soft DQN learns Q* of a one-state chain with a 5-step time limit (no terminal states)

    One state, two actions, gamma = 0.5, alpha = 1, episodes truncated after 5 steps and never
    terminated, so Q* = r + gamma * alpha * logsumexp(r / alpha) / (1 - gamma). Your train() runs in
    the sandbox, but the chain is the grader's: the environment make_env builds steps it, and it pays
    each arm a reward of its own choosing for this check (the better one 0.5 to 2.5, the other 0.5 to
    2.5 less), so only a network learned from its steps holds that Q*. A network from a run that did
    not take its 3,000 steps there earns nothing. The grader evaluates the returned network at the
    chain's state; the reference is within 1e-5 of Q*. Treating truncation as termination, or a hard
    max, is off by 0.08 or more.
    """
    m = CHECKS["two_arm"].run(sub, grade)
    q = np.array([m["q0"], m["q1"]])
    q_star = np.array([m["q_star0"], m["q_star1"]])
    err = m["max_error"]
    hint = ""
    if np.all(q < q_star - TWO_ARM_THRESHOLD):
        hint = (": the values are too low; a time-limit truncation is not a terminal state (store `terminated`, "
                "not `terminated or truncated`), and the soft value exceeds the max")
    grade.part(3, err < TWO_ARM_THRESHOLD,
               f"learned Q = {np.round(q, 3).tolist()}, expected {np.round(q_star, 3).tolist()}{hint}")
