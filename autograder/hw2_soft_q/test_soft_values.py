"""Parts 1-2: soft values, Boltzmann policies and soft value iteration."""

import numpy as np

from autograder.api import graded
from autograder.hw2_soft_q.references import (
    boltzmann,
    gridworld_model,
    hard_value_iteration,
    random_mdp,
    soft_policy_iteration,
    soft_v,
)


def _soft_value_matches_logsumexp(sub, grade):
    """soft_value: alpha * logsumexp(Q / alpha) over the last axis (scipy reference)"""
    rng = np.random.default_rng(0)
    q = rng.normal(size=(4, 5)) * 3
    ok = True
    for alpha in (0.1, 1.0, 3.0):
        got = grade.array(sub.call("soft_q.soft_value", q, alpha), shape=(4,), name=f"soft_value(q, {alpha})")
        ok &= np.allclose(got, soft_v(q, alpha), rtol=1e-10, atol=1e-10)
    grade.part(2, ok, "soft_value(q (4, 5), alpha) differs from alpha * logsumexp(q / alpha, axis=-1): is alpha "
               "inside the exponent as well as outside the log?")
    q3 = rng.normal(size=(2, 3, 6))
    got3 = grade.array(sub.call("soft_q.soft_value", q3, 0.5), shape=(2, 3), name="soft_value(q (2, 3, 6), 0.5)")
    got1 = grade.array(sub.call("soft_q.soft_value", q3[0, 0], 0.5), shape=(), name="soft_value(q (6,), 0.5)")
    grade.part(1, np.allclose(got3, soft_v(q3, 0.5), atol=1e-10) and np.isclose(got1, soft_v(q3[0, 0], 0.5)),
               "soft_value must reduce the last axis only, for any number of leading axes (and 1-D rows)")


def _soft_value_is_stable(sub, grade):
    """soft_value: exact and finite for |Q| = 1e4 and alpha = 1e-4"""
    q = np.array([[1e4, 1e4 - 1e-4, -1e4], [-1e4, -1e4, -1e4 + 2e-4], [3.0, 3.0, 3.0]])
    got = grade.array(sub.call("soft_q.soft_value", q, 1e-4), shape=(3,), name="soft_value(q, 1e-4)",
                      finite=False)
    grade.check(np.all(np.isfinite(got)), f"soft_value overflowed (got {got}): subtract the max over actions "
                "before exp, then add it back outside the log")
    grade.part(2, np.allclose(got, soft_v(q, 1e-4), rtol=0, atol=1e-7),
               f"soft_value(q, 1e-4) = {got}, expected {soft_v(q, 1e-4)}: compute m + alpha * log(sum(exp((q - m) "
               "/ alpha))) in float64, with m the max of each row (not of the whole array)")


def _boltzmann_policy_matches_softmax(sub, grade):
    """boltzmann_policy: exp((Q - V) / alpha) = softmax(Q / alpha), also for extreme Q"""
    rng = np.random.default_rng(1)
    q = rng.normal(size=(5, 4)) * 2
    got = grade.array(sub.call("soft_q.boltzmann_policy", q, 0.7), shape=(5, 4), name="boltzmann_policy(q, 0.7)")
    grade.part(2, np.allclose(got, boltzmann(q, 0.7), atol=1e-10),
               "boltzmann_policy(q, alpha) differs from softmax(q / alpha): divide (Q - V) by alpha, with V the "
               "soft value of the same row")
    q_ext = np.array([[1e4, 1e4 - 1e-4, 0.0], [-5e3, -5e3, -5e3]])
    got2 = grade.array(sub.call("soft_q.boltzmann_policy", q_ext, 1e-4), shape=(2, 3), finite=False,
                       name="boltzmann_policy(q, 1e-4)")
    grade.part(1, np.all(np.isfinite(got2)) and np.allclose(got2, boltzmann(q_ext, 1e-4), atol=1e-9),
               f"boltzmann_policy is unstable for |Q| = 1e4 and alpha = 1e-4 (got {got2}): use the stable soft value")


def _soft_vi_one_state_closed_form(sub, grade):
    """soft_value_iteration: one-state MDP, V = alpha * logsumexp(r / alpha) / (1 - gamma)"""
    r = np.array([[1.0, 0.0, -0.5]])
    P = np.ones((1, 3, 1))
    gamma, alpha = 0.8, 0.5
    out = sub.call("soft_q.soft_value_iteration", P, r, gamma, alpha)
    grade.check(isinstance(out, list) and len(out) == 3, "soft_value_iteration must return a tuple (Q, V, pi)")
    Q = grade.array(out[0], shape=(1, 3), name="Q")
    V = grade.array(out[1], shape=(1,), name="V")
    v_star = alpha * np.log(np.exp(r / alpha).sum()) / (1 - gamma)
    ok_v = np.isclose(V[0], v_star, atol=1e-7)
    ok_q = np.allclose(Q, r + gamma * v_star, atol=1e-7)
    hint = ""
    if np.isclose(V[0], r.max() / (1 - gamma), atol=1e-4):
        hint = " (you got the hard value max(r) / (1 - gamma): the backup must use the soft value)"
    grade.part(2, ok_v and ok_q, f"V = {V[0]:.6f}, expected alpha * logsumexp(r / alpha) / (1 - gamma) = "
               f"{v_star:.6f}{hint}; Q should be r + gamma * V")


def _soft_vi_is_the_soft_bellman_fixed_point(sub, grade):
    """soft_value_iteration: matches soft policy iteration (exact solves) on random MDPs with termination"""
    ok_q = ok_v = ok_pi = True
    for seed, (gamma, alpha) in enumerate([(0.9, 0.3), (0.95, 1.0), (0.5, 0.05)]):
        P, R = random_mdp(seed)
        Q_ref, V_ref, pi_ref = soft_policy_iteration(P, R, gamma, alpha)
        out = sub.call("soft_q.soft_value_iteration", P, R, gamma, alpha)
        grade.check(isinstance(out, list) and len(out) == 3, "soft_value_iteration must return (Q, V, pi)")
        Q = grade.array(out[0], shape=R.shape, name="Q")
        V = grade.array(out[1], shape=(R.shape[0],), name="V")
        pi = grade.array(out[2], shape=R.shape, name="pi")
        ok_q &= np.allclose(Q, Q_ref, atol=1e-7)
        ok_v &= np.allclose(V, V_ref, atol=1e-7)
        ok_pi &= np.allclose(pi, pi_ref, atol=1e-7)
    grade.part(1.5, ok_q, "Q is not the soft Bellman fixed point Q = R + gamma * P V, V = alpha logsumexp(Q / alpha): "
               "check the backup (P @ V over s') and that you iterate to the tolerance")
    grade.part(0.75, ok_v, "V should be the soft value of the returned Q")
    grade.part(0.75, ok_pi, "pi should be the Boltzmann policy exp((Q - V) / alpha) of the returned Q")


def _soft_vi_limits_of_alpha(sub, grade):
    """soft_value_iteration: alpha -> 0 gives hard value iteration; large alpha gives a uniform policy"""
    P, R = random_mdp(7, S=8, A=4)
    gamma = 0.9
    Q_hard = hard_value_iteration(P, R, gamma)
    out = sub.call("soft_q.soft_value_iteration", P, R, gamma, 1e-4)
    Q = grade.array(out[0], shape=R.shape, name="Q at alpha=1e-4")
    bound = 1e-4 * np.log(4) / (1 - gamma) + 1e-7  # 0 <= V_soft - V_hard <= alpha log A / (1 - gamma)
    below = float(np.min(Q - Q_hard))
    why = (f"soft Q is BELOW hard Q by {-below:.2e} somewhere: the soft value alpha logsumexp(Q / alpha) is never "
           "below max Q" if below < -1e-7 else f"Q - Q_hard reaches {np.max(Q - Q_hard):.2e}")
    grade.part(1, np.all(Q >= Q_hard - 1e-7) and np.all(Q <= Q_hard + bound),
               f"at alpha = 1e-4 soft Q should lie in [Q_hard, Q_hard + {bound:.1e}]; {why}")
    out = sub.call("soft_q.soft_value_iteration", P, R, gamma, 1e3)
    pi = grade.array(out[2], shape=R.shape, name="pi at alpha=1e3")
    grade.part(1, np.max(np.abs(pi - 0.25)) < 5e-3,
               f"at alpha = 1e3 the policy should be nearly uniform; max |pi - 1/A| = {np.max(np.abs(pi - 0.25)):.3f}")


def _soft_vi_gridworld(sub, grade):
    """soft_value_iteration: the course gridworld (slip 0.1, terminal goal) matches the reference"""
    P, R, _ = gridworld_model(slip=0.1, step_reward=-0.1)
    Q_ref, V_ref, pi_ref = soft_policy_iteration(P, R, 0.9, 0.1)
    out = sub.call("soft_q.soft_value_iteration", P, R, 0.9, 0.1)
    Q = grade.array(out[0], shape=R.shape, name="Q")
    grade.part(2, np.allclose(Q, Q_ref, atol=1e-7),
               f"gridworld soft Q is off by up to {np.max(np.abs(Q - Q_ref)):.2e}: rows of P may sum to less than 1 "
               "(termination); use P @ V as it is, without renormalizing")


@graded(points=8, visibility="visible")
def test_soft_value_and_boltzmann_policy(sub, grade):
    """soft_value and boltzmann_policy: scipy's logsumexp and softmax, stable for |Q| = 1e4, alpha = 1e-4"""
    grade.sections([
        (3, lambda: _soft_value_matches_logsumexp(sub, grade)),
        (2, lambda: _soft_value_is_stable(sub, grade)),
        (3, lambda: _boltzmann_policy_matches_softmax(sub, grade)),
    ])


@graded(points=5, visibility="visible")
def test_soft_value_iteration(sub, grade):
    """soft_value_iteration: closed form on one state; the soft Bellman fixed point on random MDPs"""
    grade.sections([
        (2, lambda: _soft_vi_one_state_closed_form(sub, grade)),
        (3, lambda: _soft_vi_is_the_soft_bellman_fixed_point(sub, grade)),
    ])


@graded(points=4, visibility="hidden")
def test_soft_vi_limits_and_gridworld(sub, grade):
    """soft_value_iteration: alpha -> 0 is hard VI, large alpha a uniform policy; the course gridworld"""
    grade.sections([
        (2, lambda: _soft_vi_limits_of_alpha(sub, grade)),
        (2, lambda: _soft_vi_gridworld(sub, grade)),
    ])
