"""Part 5: the variational MI estimators of DIAYN and DADS, and input validation."""

import math

import numpy as np
from scipy.special import logsumexp

from autograder.api import graded

T = "info_theory."


def _exact_setup(seed=0, K=4, S=6):
    """An exact joint p(z, s) with its true posterior, for bounds that must sit below I(S; Z)."""
    rng = np.random.default_rng(seed)
    p_z = np.full(K, 1.0 / K)
    p_s_given_z = rng.dirichlet(np.full(S, 0.5), size=K)
    joint = p_z[:, None] * p_s_given_z
    posterior = joint / joint.sum(0, keepdims=True)  # p(z | s), shape (K, S)
    true_mi = sum(
        joint[z, s] * math.log(joint[z, s] / (p_z[z] * joint[:, s].sum())) for z in range(K) for s in range(S)
    )
    return rng, p_z, p_s_given_z, posterior, true_mi


@graded(points=3, visibility="visible")
def test_diayn_lower_bound(sub, grade):
    """diayn_mi_lower_bound: matches its definition, 0 at chance, below the true I(S; Z)"""
    rng, p_z, p_s_given_z, posterior, true_mi = _exact_setup()
    K, S = posterior.shape
    N = 4000
    z = rng.integers(0, K, size=N)
    s = np.array([rng.choice(S, p=p_s_given_z[k]) for k in z])
    log_q = np.log(0.7 * posterior.T[s] + 0.3 / K)  # an imperfect discriminator q(z | s), rows (N, K)
    log_p = np.log(p_z)
    got = grade.scalar(sub.call(T + "diayn_mi_lower_bound", log_q, z, log_p), name="diayn_mi_lower_bound")
    want = float(np.mean([log_q[i, z[i]] - log_p[z[i]] for i in range(N)]))
    if math.isclose(got, float(np.mean([log_q[i, z[i]] for i in range(N)])), abs_tol=1e-9):
        grade.fail("the bound is E[log q(z|s) - log p(z)]: you did not subtract the prior log p(z)")
    grade.part(
        1.5,
        math.isclose(got, want, abs_tol=1e-9),
        f"the bound should be mean_i log q(z_i|s_i) - log p(z_i) = {want:.6f}",
    )
    chance = grade.scalar(
        sub.call(T + "diayn_mi_lower_bound", np.full((N, K), -math.log(K)), z, log_p), name="the bound at chance"
    )
    skewed_p = np.array([0.4, 0.3, 0.2, 0.1])
    skewed = grade.scalar(
        sub.call(T + "diayn_mi_lower_bound", np.tile(np.log(skewed_p), (N, 1)), z, np.log(skewed_p)),
        name="the bound with q(z|s) = p(z)",
    )
    grade.part(
        1.5,
        abs(chance) < 1e-9 and abs(skewed) < 1e-9 and got <= true_mi + 0.05,
        "a discriminator at chance (q(z|s) = p(z)) must give exactly 0, and the bound must not exceed I(S;Z) "
        "(index log q by each sample's own skill z_i)",
    )


@graded(points=3, visibility="visible")
def test_dads_estimate(sub, grade):
    """dads_mi_estimate: matches its definition, stable for tiny q, at most log L"""
    rng = np.random.default_rng(9)
    N, L = 50, 8
    lt = rng.normal(-2.0, 1.0, size=N)
    ls = rng.normal(-3.0, 1.5, size=(N, L))
    got = grade.scalar(sub.call(T + "dads_mi_estimate", lt, ls), name="dads_mi_estimate")
    want = float(np.mean(lt - logsumexp(ls, axis=1) + math.log(L)))
    if math.isclose(got, float(np.mean(lt - logsumexp(ls, axis=1))), abs_tol=1e-9):
        grade.fail("off by log L: the denominator is the MEAN over L prior samples, (1/L) sum_l q(s'|s,z_l)")
    grade.part(1.5, math.isclose(got, want, abs_tol=1e-9), f"the estimate should be {want:.6f}, got {got:.6f}")
    tiny = grade.scalar(
        sub.call(T + "dads_mi_estimate", lt - 1000.0, ls - 1000.0),
        name="dads_mi_estimate with log q around -1000 (NaN/inf here means exp underflowed: use logsumexp)",
    )
    top = grade.scalar(
        sub.call(
            T + "dads_mi_estimate", np.zeros(N), np.concatenate([np.zeros((N, 1)), np.full((N, L - 1), -50.0)], 1)
        ),
        name="dads_mi_estimate with one matching sample",
    )
    spread_ls = np.where(np.arange(L) == 0, 0.0, -800.0) + np.zeros((N, 1))  # log q of 0 and -800 in each row
    spread = grade.scalar(
        sub.call(T + "dads_mi_estimate", np.zeros(N), spread_ls),
        name="dads_mi_estimate with log q spread from 0 to -800 (inf/NaN: shift by the row MAXIMUM, not the minimum)",
    )
    want_spread = float(np.mean(-logsumexp(spread_ls, axis=1) + math.log(L)))
    grade.part(
        1.5,
        math.isclose(tiny, want, abs_tol=1e-6) and top <= math.log(L) + 1e-9 and top > math.log(L) - 1e-6
        and math.isclose(spread, want_spread, abs_tol=1e-6),
        "the estimate must be shift-invariant (logsumexp shifted by the row maximum) and approach log L when only "
        f"one sample matches (spread-out case: expected {want_spread:.6f}, got {spread:.6f})",
    )


@graded(points=1, visibility="visible")
def test_input_validation_kept(sub, grade):
    """input checks: invalid distributions raise ValueError, valid ones still work"""
    ok = True
    good = grade.scalar(sub.call(T + "entropy", np.array([0.5, 0.5])), name="entropy([.5, .5])")
    ok &= math.isclose(good, math.log(2), abs_tol=1e-9)
    for bad in ([0.5, -0.1, 0.6], [0.5, float("nan"), 0.5], [0.3, 0.3]):
        err = sub.raises(T + "entropy", np.array(bad))
        ok &= err is not None and err.kind == "ValueError"
    err = sub.raises(T + "kl_divergence", np.array([0.5, 0.5]), np.array([0.2, 0.3, 0.5]))
    ok &= err is not None and err.kind == "ValueError"
    grade.check(
        ok,
        "negative, NaN or unnormalized inputs and mismatched shapes must raise ValueError "
        "(keep the given _check_* calls at the top of each function)",
    )
