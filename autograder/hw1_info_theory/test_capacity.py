"""Part 4: channel capacity by Blahut-Arimoto and empowerment, against closed forms and an
independent optimizer (scipy, over a softmax-parameterized input distribution)."""

import itertools
import math

import numpy as np
from scipy import optimize

from autograder.api import graded

T = "info_theory."


def _h2(e):
    return 0.0 if e in (0.0, 1.0) else -(e * math.log(e) + (1 - e) * math.log(1 - e))


def _mutual_info(r, W):
    q = r @ W
    return sum(
        r[x] * W[x, y] * math.log(W[x, y] / q[y])
        for x in range(W.shape[0])
        for y in range(W.shape[1])
        if r[x] > 0 and W[x, y] > 0
    )


def _capacity_by_optimizer(W, restarts=3, seed=0):
    """max_r I(r, W) by SLSQP over the simplex (I is concave in r), from a few random starts."""
    rng = np.random.default_rng(seed)
    logW = np.log(np.where(W > 0, W, 1.0))

    def neg(r):
        r = np.clip(r, 0.0, None)
        q = r @ W
        logq = np.log(np.where(q > 0, q, 1.0))
        return -float(np.sum(r[:, None] * W * (logW - logq[None, :])))

    n = W.shape[0]
    cons = ({"type": "eq", "fun": lambda r: r.sum() - 1.0},)
    best = -np.inf
    for k in range(restarts):
        r0 = np.full(n, 1.0 / n) if k == 0 else rng.dirichlet(np.ones(n))
        res = optimize.minimize(neg, r0, method="SLSQP", bounds=[(0.0, 1.0)] * n, constraints=cons,
                                options={"ftol": 1e-14, "maxiter": 1000})  # fmt: skip
        best = max(best, -res.fun)
    return best


@graded(points=3, visibility="visible")
def test_blahut_arimoto_closed_forms(sub, grade):
    """blahut_arimoto: binary symmetric, erasure and noiseless channels"""
    e = 0.11
    bsc = np.array([[1 - e, e], [e, 1 - e]])
    cap, r = sub.call(T + "blahut_arimoto", bsc)
    cap = grade.scalar(cap, name="capacity")
    r = grade.array(r, shape=(2,), name="the optimal input distribution")
    want = math.log(2) - _h2(e)
    grade.part(
        1.5,
        math.isclose(cap, want, abs_tol=1e-7) and np.allclose(r, [0.5, 0.5], atol=1e-4),
        f"BSC(0.11) capacity is ln 2 - H(0.11) = {want:.6f} nats with uniform input; got {cap:.6f} "
        "(return nats, not bits; normalize r each iteration)",
    )
    er = 0.3
    bec = np.array([[1 - er, er, 0.0], [0.0, er, 1 - er]])
    cap_bec = grade.scalar(sub.call(T + "blahut_arimoto", bec)[0], name="erasure-channel capacity")
    noiseless = grade.scalar(sub.call(T + "blahut_arimoto", np.eye(4))[0], name="noiseless capacity")
    grade.part(
        1.5,
        math.isclose(cap_bec, (1 - er) * math.log(2), abs_tol=1e-7)
        and math.isclose(noiseless, math.log(4), abs_tol=1e-7),
        "erasure channel: C = (1 - e) ln 2; noiseless 4-ary channel: C = ln 4 "
        "(zero entries of p(y|x) must not give NaN)",
    )


@graded(points=2, visibility="hidden")
def test_blahut_arimoto_random_channels(sub, grade):
    """blahut_arimoto: random channels, against a numerical optimizer; r attains the capacity"""
    rng = np.random.default_rng(21)
    ok = True
    for nx, ny in [(2, 3), (3, 3), (4, 2)]:
        W = rng.dirichlet(np.full(ny, 0.6), size=nx)
        cap, r = sub.call(T + "blahut_arimoto", W)
        cap, r = grade.scalar(cap, name="capacity"), grade.array(r, shape=(nx,), name="r")
        best = _capacity_by_optimizer(W)
        ok &= cap >= best - 1e-6 and cap <= math.log(min(nx, ny)) + 1e-9
        ok &= math.isclose(_mutual_info(np.clip(r, 0, None) / r.sum(), W), cap, abs_tol=1e-6)
    grade.check(
        ok, "the capacity should match max_r I(X;Y) found by a numerical optimizer, and I(r, W) should equal it"
    )


def _grid_P(slip):
    """A 3x3 open grid with 5 actions (up, right, down, left, stay), built here independently."""
    cells = [(r, c) for r in range(3) for c in range(3)]
    idx = {rc: i for i, rc in enumerate(cells)}
    moves = [(-1, 0), (0, 1), (1, 0), (0, -1), (0, 0)]
    P = np.zeros((9, 5, 9))
    for s, (r, c) in enumerate(cells):
        for a, (dr, dc) in enumerate(moves):
            nxt = idx.get((r + dr, c + dc), s)
            P[s, a, nxt] += 1 - slip
            for er, ec in moves:
                P[s, a, idx.get((r + er, c + ec), s)] += slip / 5
    return P


@graded(points=3, visibility="visible")
def test_empowerment(sub, grade):
    """empowerment: log of reachable states when deterministic; optimizer-checked when noisy"""
    P = _grid_P(0.0)
    centre = grade.scalar(sub.call(T + "empowerment", P, 4, horizon=1), name="empowerment of the centre, h=1")
    corner = grade.scalar(sub.call(T + "empowerment", P, 0, horizon=1), name="empowerment of a corner, h=1")
    corner2 = grade.scalar(sub.call(T + "empowerment", P, 0, horizon=2), name="empowerment of a corner, h=2")
    # deterministic dynamics: capacity = log(number of distinct reachable states)
    reach2 = {int(np.argmax(P[int(np.argmax(P[0, a])), b])) for a, b in itertools.product(range(5), repeat=2)}
    grade.part(
        1.5,
        math.isclose(centre, math.log(5), abs_tol=1e-6)
        and math.isclose(corner, math.log(3), abs_tol=1e-6)
        and math.isclose(corner2, math.log(len(reach2)), abs_tol=1e-6),
        f"with deterministic moves, empowerment is ln(#reachable states): centre h=1 ln 5, corner h=1 ln 3, "
        f"corner h=2 ln {len(reach2)}; got {centre:.4f}, {corner:.4f}, {corner2:.4f} (is the horizon off by one?)",
    )
    Ps = _grid_P(0.3)
    got = grade.scalar(sub.call(T + "empowerment", Ps, 1, horizon=2), name="empowerment with slip 0.3, h=2")
    rows = []
    for a, b in itertools.product(range(5), repeat=2):
        d = Ps[1, a] @ Ps[:, b, :]
        rows.append(d)
    want = _capacity_by_optimizer(np.array(rows), restarts=3)
    grade.part(
        1.5,
        got >= want - 1e-5 and got <= want + 1e-3,
        f"noisy empowerment (h=2) should be the capacity of the 25-input channel a1 a2 -> s2: about {want:.5f}, "
        f"got {got:.5f}",
    )
