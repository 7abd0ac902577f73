"""Part 2: joint, conditional and mutual information, against brute-force sums over the table."""

import itertools
import math
from collections import Counter

import numpy as np

from autograder.api import graded

T = "info_theory."


def _joint(shape, seed, alpha=0.7):
    return np.random.default_rng(seed).dirichlet(np.full(math.prod(shape), alpha)).reshape(shape)


def _h(p):
    return -sum(x * math.log(x) for x in np.ravel(p) if x > 0)


def _mi_by_definition(pxy):
    """sum_{x,y} p(x,y) log p(x,y) / (p(x) p(y)), by loops."""
    px, py = pxy.sum(1), pxy.sum(0)
    return sum(
        pxy[x, y] * math.log(pxy[x, y] / (px[x] * py[y]))
        for x in range(pxy.shape[0])
        for y in range(pxy.shape[1])
        if pxy[x, y] > 0
    )


def _cmi_by_definition(p):
    """sum p(x,y,z) log p(z) p(x,y,z) / (p(x,z) p(y,z)), by loops."""
    pz, pxz, pyz = p.sum((0, 1)), p.sum(1), p.sum(0)
    total = 0.0
    for x, y, z in itertools.product(*map(range, p.shape)):
        if p[x, y, z] > 0:
            total += p[x, y, z] * math.log(pz[z] * p[x, y, z] / (pxz[x, z] * pyz[y, z]))
    return total


@graded(points=4, visibility="visible")
def test_joint_and_conditional_entropy(sub, grade):
    """joint_entropy and conditional_entropy H(Y|X) on random joints, in nats and bits"""
    pxy = _joint((3, 4), seed=3)
    hj = grade.scalar(sub.call(T + "joint_entropy", pxy), name="joint_entropy(p_xy)")
    grade.part(1, math.isclose(hj, _h(pxy), abs_tol=1e-9), "joint_entropy should be -sum over every cell of p log p")
    h3 = grade.scalar(sub.call(T + "joint_entropy", _joint((2, 2, 3), seed=4)), name="joint_entropy of a 3-D table")
    grade.part(0.5, math.isclose(h3, _h(_joint((2, 2, 3), seed=4)), abs_tol=1e-9), "joint_entropy of 3-D tables is off")
    px = pxy.sum(1)
    want = -sum(
        pxy[x, y] * math.log(pxy[x, y] / px[x]) for x in range(3) for y in range(4) if pxy[x, y] > 0
    )  # H(Y|X) = -sum p(x,y) log p(y|x)
    hc = grade.scalar(sub.call(T + "conditional_entropy", pxy), name="conditional_entropy(p_xy)")
    h_x_given_y = _h(pxy) - _h(pxy.sum(0))
    if math.isclose(hc, h_x_given_y, abs_tol=1e-9) and not math.isclose(want, h_x_given_y, abs_tol=1e-9):
        grade.fail("conditional_entropy returned H(X|Y); it should be H(Y|X) with X on axis 0 (subtract H(X))")
    grade.part(1.5, math.isclose(hc, want, abs_tol=1e-9), f"H(Y|X) should be {want:.6f}, got {hc:.6f}")
    hj2 = grade.scalar(sub.call(T + "joint_entropy", pxy, base=2), name="joint_entropy(p_xy, base=2)")
    hc2 = grade.scalar(sub.call(T + "conditional_entropy", pxy, base=2), name="conditional_entropy(p_xy, base=2)")
    grade.part(0.5, math.isclose(hj2, _h(pxy) / math.log(2), abs_tol=1e-9),
               f"joint_entropy(base=2) should be {_h(pxy) / math.log(2):.6f} bits, got {hj2:.6f}: pass base on")
    grade.part(0.5, math.isclose(hc2, want / math.log(2), abs_tol=1e-9),
               f"conditional_entropy(base=2) should be {want / math.log(2):.6f} bits, got {hc2:.6f}: pass base on "
               "to both entropies")


@graded(points=3, visibility="visible")
def test_mutual_information(sub, grade):
    """mutual_information: independence, determinism, random joints, bits"""
    px, py = np.array([0.2, 0.8]), np.array([0.1, 0.3, 0.6])
    indep = grade.scalar(sub.call(T + "mutual_information", np.outer(px, py)), name="MI of a product distribution")
    grade.part(1, abs(indep) < 1e-9, "independent X and Y (p_xy = p_x p_y) must have I(X;Y) = 0")
    diag = np.diag([0.1, 0.2, 0.3, 0.4])
    det = grade.scalar(sub.call(T + "mutual_information", diag), name="MI with Y = X")
    rand = _joint((4, 3), seed=5)
    got = grade.scalar(sub.call(T + "mutual_information", rand, base=2), name="mutual_information(p, base=2)")
    grade.part(
        2,
        math.isclose(det, _h(np.diag(diag)), abs_tol=1e-9)
        and math.isclose(got, _mi_by_definition(rand) / math.log(2), abs_tol=1e-9),
        "I(X;Y) should be H(X) + H(Y) - H(X,Y) (did you forget a marginal?); with Y = X it equals H(X)",
    )


@graded(points=2, visibility="visible")
def test_conditional_mutual_information_basics(sub, grade):
    """conditional_mutual_information: with one value of Z it is I(X;Y); in bits"""
    pxy = _joint((3, 2), seed=11)
    got = grade.scalar(sub.call(T + "conditional_mutual_information", pxy[:, :, None]), name="I(X;Y|Z), |Z| = 1")
    want = _mi_by_definition(pxy)
    grade.part(1, math.isclose(got, want, abs_tol=1e-9),
               f"with a single value of Z, I(X;Y|Z) = I(X;Y) = {want:.6f}, got {got:.6f}: check which axes you sum "
               "out for each marginal (axes are x, y, z)")
    p = _joint((2, 2, 3), seed=12)
    bits = grade.scalar(sub.call(T + "conditional_mutual_information", p, base=2), name="I(X;Y|Z) in bits")
    want2 = _cmi_by_definition(p) / math.log(2)
    grade.part(1, math.isclose(bits, want2, abs_tol=1e-9),
               f"I(X;Y|Z) in bits should be {want2:.6f}, got {bits:.6f}: pass base on to every entropy")


@graded(points=3, visibility="hidden")
def test_conditional_mutual_information(sub, grade):
    """conditional_mutual_information I(X;Y|Z) against its definition"""
    p = _joint((2, 3, 2), seed=6)
    got = grade.scalar(sub.call(T + "conditional_mutual_information", p), name="I(X;Y|Z)")
    grade.part(
        2,
        math.isclose(got, _cmi_by_definition(p), abs_tol=1e-9),
        "I(X;Y|Z) should be H(X,Z) + H(Y,Z) - H(X,Y,Z) - H(Z): check which axes you sum out for each marginal",
    )
    # X and Y independent given Z: p(x,y,z) = p(z) p(x|z) p(y|z)
    rng = np.random.default_rng(7)
    pz = rng.dirichlet(np.ones(3))
    pxz = rng.dirichlet(np.ones(2), size=3)
    pyz = rng.dirichlet(np.ones(4), size=3)
    ci = np.einsum("z,zx,zy->xyz", pz, pxz, pyz)
    got_ci = grade.scalar(sub.call(T + "conditional_mutual_information", ci), name="I(X;Y|Z) under independence")
    grade.part(1, abs(got_ci) < 1e-9, "conditionally independent X, Y given Z must give I(X;Y|Z) = 0")


@graded(points=3, visibility="visible")
def test_mutual_information_from_samples(sub, grade):
    """mutual_information_from_samples: the plug-in estimate from counts"""
    rng = np.random.default_rng(8)
    x = rng.integers(0, 4, size=500)
    y = (x + rng.integers(0, 2, size=500)) % 5 * 10  # arbitrary labels, not 0..n-1
    counts = Counter(zip(x.tolist(), y.tolist()))
    xs, ys = sorted(set(x.tolist())), sorted(set(y.tolist()))
    table = np.array([[counts[(a, b)] for b in ys] for a in xs], dtype=float) / len(x)
    got = grade.scalar(sub.call(T + "mutual_information_from_samples", x, y), name="MI from samples")
    grade.part(
        1.5,
        math.isclose(got, _mi_by_definition(table), abs_tol=1e-9),
        "the plug-in MI should be the MI of the empirical joint (counts / N); labels need not be 0..n-1",
    )
    bits = grade.scalar(sub.call(T + "mutual_information_from_samples", x, y, base=2), name="MI from samples, bits")
    grade.part(1, math.isclose(bits, _mi_by_definition(table) / math.log(2), abs_tol=1e-9),
               f"in bits the plug-in MI should be {_mi_by_definition(table) / math.log(2):.6f}, got {bits:.6f}: "
               "pass base on")
    err = sub.raises(T + "mutual_information_from_samples", x, y[:-1])
    grade.part(
        0.5, err is not None and err.kind == "ValueError", "samples of different lengths should raise ValueError"
    )
