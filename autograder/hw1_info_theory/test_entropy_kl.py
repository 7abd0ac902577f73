"""Part 1: entropy, cross-entropy and KL, against scipy and direct sums written here."""

import math

import numpy as np
from scipy import stats

from autograder.api import graded

T = "info_theory."


def _ref_entropy(p):
    """-sum p ln p with 0 ln 0 = 0, by an explicit loop (independent of any vectorized trick)."""
    return -sum(x * math.log(x) for x in np.ravel(p) if x > 0)


@graded(points=3, visibility="visible")
def test_entropy_matches_scipy(sub, grade):
    """entropy: matches scipy.stats.entropy (nats and bits)"""
    p = np.random.default_rng(0).dirichlet(np.ones(5), size=4)
    got = grade.array(sub.call(T + "entropy", p), shape=(4,), name="entropy(p) for p of shape (4, 5)")
    grade.part(
        2,
        np.allclose(got, stats.entropy(p, axis=-1), atol=1e-9),
        "entropy(p) differs from -sum p ln p: check the sign, the natural log, and that you sum over the last axis",
    )
    got2 = grade.array(sub.call(T + "entropy", p, base=2), shape=(4,), name="entropy(p, base=2)")
    grade.part(
        1,
        np.allclose(got2, stats.entropy(p, axis=-1, base=2), atol=1e-9),
        "entropy(p, base=2) is off: bits are nats / ln 2 (use the given _to_base)",
    )


@graded(points=2, visibility="visible")
def test_entropy_zero_probabilities(sub, grade):
    """entropy: 0 log 0 = 0, point masses and uniform distributions"""
    p = np.array([[0.5, 0.0, 0.5, 0.0], [1.0, 0.0, 0.0, 0.0], [0.25, 0.25, 0.25, 0.25]])
    got = grade.array(
        sub.call(T + "entropy", p),
        shape=(3,),
        name="entropy of rows with zeros (NaN here means 0 * log 0 was not treated as 0)",
    )
    want = np.array([math.log(2), 0.0, math.log(4)])
    grade.check(
        np.allclose(got, want, atol=1e-9),
        f"entropy([.5, 0, .5, 0]), entropy([1, 0, 0, 0]), entropy(uniform 4) should be ln 2, 0, ln 4 = "
        f"{np.round(want, 4).tolist()}, got {np.round(got, 4).tolist()}",
    )


@graded(points=2, visibility="hidden")
def test_entropy_batched_shapes(sub, grade):
    """entropy: any leading batch shape, other bases"""
    rng = np.random.default_rng(11)
    p = rng.dirichlet(np.full(6, 0.3), size=(2, 3))
    p[0, 1, :3] = 0.0
    p /= p.sum(-1, keepdims=True)
    got = grade.array(sub.call(T + "entropy", p, base=10), shape=(2, 3), name="entropy of a (2, 3, 6) batch")
    want = np.array([[_ref_entropy(p[i, j]) / math.log(10) for j in range(3)] for i in range(2)])
    grade.check(np.allclose(got, want, atol=1e-9), "entropy over the last axis of a 3-D batch (base 10) is off")
    one = grade.scalar(sub.call(T + "entropy", p[1, 2]), name="entropy of one distribution")
    grade.check(math.isclose(one, _ref_entropy(p[1, 2]), abs_tol=1e-9), "entropy of a single 1-D distribution is off")


@graded(points=2, visibility="visible")
def test_cross_entropy(sub, grade):
    """cross_entropy: -sum p log q, H(p, p) = H(p), +inf when q misses p's support"""
    rng = np.random.default_rng(1)
    p, q = rng.dirichlet(np.ones(4), size=3), rng.dirichlet(np.ones(4), size=3)
    got = grade.array(sub.call(T + "cross_entropy", p, q), shape=(3,), name="cross_entropy(p, q)")
    want = np.array([-sum(a * math.log(b) for a, b in zip(pi, qi)) for pi, qi in zip(p, q)])
    grade.part(
        1,
        np.allclose(got, want, atol=1e-9),
        "cross_entropy(p, q) should be -sum p ln q (expectation under p, log of q)",
    )
    pz = np.array([0.5, 0.5, 0.0])
    inf_case = grade.array(
        sub.call(T + "cross_entropy", pz, np.array([1.0, 0.0, 0.0])), name="cross_entropy with q = 0 < p", finite=False
    )
    zero_ok = grade.array(
        sub.call(T + "cross_entropy", pz, np.array([0.5, 0.25, 0.25])), name="cross_entropy with p = 0 < q"
    )
    grade.part(
        1,
        bool(np.isposinf(inf_case).all()) and math.isclose(float(zero_ok), 1.5 * math.log(2), abs_tol=1e-9),
        "cross_entropy should be +inf where q(x) = 0 < p(x), and terms with p(x) = 0 should contribute 0 (not NaN)",
    )


@graded(points=3, visibility="visible")
def test_kl_divergence(sub, grade):
    """kl_divergence: matches scipy, is asymmetric in the right way, +inf off support"""
    p = np.array([0.7, 0.2, 0.1])
    q = np.array([0.2, 0.3, 0.5])
    got = grade.scalar(sub.call(T + "kl_divergence", p, q), name="kl_divergence(p, q)")
    want, swapped = stats.entropy(p, q), stats.entropy(q, p)
    if math.isclose(got, swapped, rel_tol=1e-6):
        grade.fail("kl_divergence(p, q) returned KL(q || p): the expectation is under the first argument p")
    grade.part(1, math.isclose(got, want, rel_tol=1e-9), f"KL(p || q) should be {want:.6f}, got {got:.6f}")
    rng = np.random.default_rng(2)
    P, Q = rng.dirichlet(np.ones(5), size=6), rng.dirichlet(np.ones(5), size=6)
    batch = grade.array(sub.call(T + "kl_divergence", P, Q, base=2), shape=(6,), name="kl_divergence of a batch")
    grade.part(
        1,
        np.allclose(batch, stats.entropy(P, Q, base=2, axis=-1), atol=1e-9),
        "batched KL in bits is off: sum over the last axis, divide nats by ln 2",
    )
    same = grade.array(sub.call(T + "kl_divergence", P, P), shape=(6,), name="kl_divergence(p, p)")
    off = grade.array(
        sub.call(T + "kl_divergence", np.array([0.5, 0.5]), np.array([1.0, 0.0])), name="KL off support", finite=False
    )
    grade.part(
        1,
        np.allclose(same, 0.0, atol=1e-12) and bool(np.isposinf(off).all()),
        "KL(p || p) must be 0, and KL(p || q) must be +inf where q(x) = 0 < p(x)",
    )
