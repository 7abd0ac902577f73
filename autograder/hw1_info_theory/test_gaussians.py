"""Part 3: Gaussian entropy and KL, against scipy.stats and torch.distributions."""

import math

import numpy as np
from scipy import stats

from autograder.api import graded

T = "info_theory."


def _spd(d, seed, scale=1.0):
    a = np.random.default_rng(seed).normal(size=(d, d))
    return scale * (a @ a.T / d + 0.5 * np.eye(d))


@graded(points=2, visibility="visible")
def test_gaussian_entropy(sub, grade):
    """gaussian_entropy: matches scipy, also where det(cov) under- or overflows"""
    cov = _spd(3, seed=0)
    got = grade.scalar(sub.call(T + "gaussian_entropy", cov), name="gaussian_entropy(cov)")
    want = stats.multivariate_normal(mean=np.zeros(3), cov=cov).entropy()
    grade.part(
        1, math.isclose(got, want, abs_tol=1e-9), f"entropy of N(0, cov) should be 0.5 log det(2 pi e cov) = {want:.6f}"
    )
    tiny = np.diag(np.full(400, 1e-3))  # det = 1e-1200 underflows to 0: use slogdet
    got_tiny = grade.scalar(sub.call(T + "gaussian_entropy", tiny), name="gaussian_entropy of a 400-d covariance")
    want_tiny = 0.5 * 400 * math.log(2 * math.pi * math.e * 1e-3)
    grade.part(
        1,
        math.isclose(got_tiny, want_tiny, rel_tol=1e-9),
        "in 400 dimensions det(cov) underflows: use np.linalg.slogdet instead of log(det(.))",
    )


@graded(points=3, visibility="visible")
def test_gaussian_kl(sub, grade):
    """gaussian_kl: matches torch.distributions.kl_divergence, in the right direction"""
    import torch
    from torch.distributions import MultivariateNormal, kl_divergence

    mu0, mu1 = np.array([0.0, 1.0, -1.0]), np.array([0.5, -0.5, 0.0])
    c0, c1 = _spd(3, seed=1), _spd(3, seed=2, scale=2.0)

    def ref(m_a, c_a, m_b, c_b):
        a = MultivariateNormal(torch.tensor(m_a), covariance_matrix=torch.tensor(c_a))
        b = MultivariateNormal(torch.tensor(m_b), covariance_matrix=torch.tensor(c_b))
        return float(kl_divergence(a, b))

    got = grade.scalar(sub.call(T + "gaussian_kl", mu0, c0, mu1, c1), name="gaussian_kl")
    want, swapped = ref(mu0, c0, mu1, c1), ref(mu1, c1, mu0, c0)
    if math.isclose(got, swapped, rel_tol=1e-6):
        grade.fail("gaussian_kl returned KL(N1 || N0): the expectation is under N0, so S1 is the one inverted")
    grade.part(2, math.isclose(got, want, rel_tol=1e-8), f"KL(N0 || N1) should be {want:.6f}, got {got:.6f}")
    same = grade.scalar(sub.call(T + "gaussian_kl", mu0, c0, mu0, c0), name="gaussian_kl(N0, N0)")
    shift = grade.scalar(
        sub.call(T + "gaussian_kl", np.zeros(2), np.eye(2), np.array([3.0, 4.0]), np.eye(2)), name="KL"
    )
    grade.part(
        1,
        abs(same) < 1e-9 and math.isclose(shift, 12.5, rel_tol=1e-9),
        "KL(N || N) must be 0 and KL(N(0, I) || N((3, 4), I)) = |mu1 - mu0|^2 / 2 = 12.5",
    )
