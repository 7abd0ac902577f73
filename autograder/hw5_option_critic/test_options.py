"""Part 1: the four-rooms model, option models and SMDP value iteration, against references built here
(the layout parsed cell by cell, k-step sums, enumeration of all policies, value iteration in primitive time)."""

import itertools

import numpy as np

from autograder.api import graded
from rlcourse.envs.four_rooms import LAYOUT

T = "options."
GOAL = 62  # the east hallway


def _kernel(fail_prob):
    """P[a, s, s'] from the layout string, cell by cell (up, down, left, right)."""
    grid = LAYOUT.splitlines()
    cells = [(r, c) for r in range(len(grid)) for c in range(len(grid[0])) if grid[r][c] != "w"]
    index = {cell: i for i, cell in enumerate(cells)}
    offsets = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    P = np.zeros((4, len(cells), len(cells)))
    for a in range(4):
        for i, (r, c) in enumerate(cells):
            for d, (dr, dc) in enumerate(offsets):
                p = 1.0 - fail_prob if d == a else fail_prob / 3.0
                P[a, i, index.get((r + dr, c + dc), i)] += p
    return P


def _random_mdp(rng, n_s=5, n_a=2):
    P = rng.dirichlet(np.full(n_s, 0.5), size=(n_a, n_s))
    r = rng.normal(size=(n_a, n_s))
    pi = rng.dirichlet(np.ones(n_a), size=n_s)
    beta = rng.uniform(0.1, 0.9, size=n_s)
    return P, r, pi, beta


def _model_by_sums(P, r, pi, beta, gamma, horizon=600):
    """R_o and M_o by adding up the k-step distributions of a still-running option."""
    n_s = P.shape[1]
    p_pi = np.einsum("sa,ast->st", pi, P)
    r_pi = np.einsum("sa,as->s", pi, r)
    R, M = np.zeros(n_s), np.zeros((n_s, n_s))
    running = np.eye(n_s)  # running[s0, s]: Pr(still running in s after k steps | s0)
    for k in range(horizon):
        R += gamma**k * running @ r_pi
        arrive = running @ p_pi
        M += gamma ** (k + 1) * arrive * beta[None, :]
        running = arrive * (1.0 - beta)[None, :]
    return R, M


@graded(points=3, visibility="visible")
def test_transition_kernel(sub, grade):
    """transition_kernel: the four-rooms dynamics, failures to the other three directions"""
    for p, pts in ((1.0 / 3.0, 2), (0.6, 1)):
        got = grade.array(sub.call(T + "transition_kernel", p), shape=(4, 104, 104), name=f"transition_kernel({p:.3g})")
        want = _kernel(p)
        if not np.allclose(got.sum(axis=2), 1.0):
            grade.part(pts, False, f"fail_prob={p:.3g}: rows P[a, s, :] must sum to 1 (a move into a wall stays put)")
            continue
        wrong = np.argwhere(~np.isclose(got, want, atol=1e-12).all(axis=2))
        hint = ""
        if len(wrong):
            a, s = wrong[0]
            expected = np.flatnonzero(want[a, s])
            hint = (f" e.g. action {a} from state {s}: expected mass on states {expected.tolist()} "
                    f"({np.round(want[a, s][expected], 3).tolist()}), got {np.flatnonzero(got[a, s] > 1e-12).tolist()}")
        grade.part(pts, not len(wrong), f"fail_prob={p:.3g}: the intended direction has probability 1 - p and each "
                   "OTHER direction p / 3 (the intended one is not among the failures; walls keep the agent in place)."
                   + hint)


@graded(points=4, visibility="visible")
def test_option_model(sub, grade):
    """option_model: R_o and M_o equal the sums over k-step distributions"""
    rng = np.random.default_rng(5)
    P, r, pi, beta = _random_mdp(rng)
    gamma = 0.9
    R, M = sub.call(T + "option_model", P, r, pi, beta, gamma)
    R = grade.array(R, shape=(5,), name="R_o")
    M = grade.array(M, shape=(5, 5), name="M_o")
    R_ref, M_ref = _model_by_sums(P, r, pi, beta, gamma)
    grade.part(2, np.allclose(R, R_ref, atol=1e-8),
               "R_o is off: it is r_pi + gamma P_pi diag(1 - beta) R_o, with beta of the state ENTERED (s'), "
               "not of the state left")
    grade.part(2, np.allclose(M, M_ref, atol=1e-8),
               "M_o is off: M_o = gamma P_pi [diag(beta) + diag(1 - beta) M_o] (beta at s'; discount every step)")


@graded(points=1, visibility="hidden")
def test_option_model_primitive_action(sub, grade):
    """option_model: a primitive action (beta = 1) has R = r(., a) and M = gamma P_a"""
    rng = np.random.default_rng(9)
    P, r, _, _ = _random_mdp(rng, n_s=4, n_a=3)
    pi = np.zeros((4, 3))
    pi[:, 2] = 1.0
    R, M = sub.call(T + "option_model", P, r, pi, np.ones(4), 0.95)
    R, M = grade.array(R, shape=(4,)), grade.array(M, shape=(4, 4))
    grade.check(np.allclose(R, r[2]) and np.allclose(M, 0.95 * P[2]),
                "with beta = 1 everywhere the option is the primitive action: R = r(., a), M = gamma P(. | ., a)")


@graded(points=4, visibility="visible")
def test_smdp_value_iteration(sub, grade):
    """smdp_value_iteration: optimal SMDP values equal the best of all option policies, enumerated"""
    rng = np.random.default_rng(3)
    n_s, n_o, gamma = 5, 3, 0.9
    models = [_model_by_sums(*_random_mdp(rng, n_s), gamma) for _ in range(n_o)]
    R = np.stack([m[0] for m in models])
    M = np.stack([m[1] for m in models])
    available = np.ones((n_o, n_s), dtype=bool)
    available[0, 1] = available[2, 3] = False  # not every option may start everywhere
    terminal = np.zeros(n_s, dtype=bool)
    terminal[4] = True
    # brute force: every deterministic choice of an available option per non-terminal state
    best = np.full(n_s, -np.inf)
    live = np.flatnonzero(~terminal)
    for choice in itertools.product(*[np.flatnonzero(available[:, s]) for s in live]):
        Rp, Mp = np.zeros(n_s), np.zeros((n_s, n_s))
        for s, o in zip(live, choice):
            Rp[s], Mp[s] = R[o, s], M[o, s]
        Mp[:, terminal] = 0.0  # a terminal state is worth 0
        best = np.maximum(best, np.linalg.solve(np.eye(n_s) - Mp, Rp))
    best[terminal] = 0.0
    V, sweeps, history = sub.call(T + "smdp_value_iteration", R, M, available, terminal, 1e-10, 5000)
    V = grade.array(V, shape=(n_s,), name="V")
    history = grade.array(history, name="history")
    grade.part(2, np.allclose(V, best, atol=1e-7),
               f"V differs from the best option policy's values {np.round(best, 4).tolist()}: take the max only over "
               "AVAILABLE options of R_o(s) + sum_x M_o(s, x) V(x), and keep V = 0 at terminal states")
    ok_hist = history.shape == (int(sweeps) + 1, n_s) and np.allclose(history[0], 0.0)
    first = np.where(terminal, 0.0, np.where(available, R, -np.inf).max(axis=0))
    grade.part(1, ok_hist and np.allclose(history[1], first),
               "history should be (sweeps + 1, S): V_0 = 0, then V_1(s) = max over available o of R_o(s), ...")
    changes = np.abs(np.diff(history, axis=0)).max(axis=1) if ok_hist else np.array([np.inf])
    grade.part(1, ok_hist and changes[-1] <= 1e-10 and (len(changes) < 2 or changes[-2] > 1e-10),
               "stop right after the first sweep whose largest change is <= tol and count that sweep")


def _augmented_values(P, options, gamma, goal, sweeps=4000):
    """Optimal values over the options by value iteration in primitive time on (state, running option)."""
    pol, init, term = options["policy"], options["initiation"], options["termination"]
    n_o, n_s = init.shape
    beta = np.maximum(term, np.eye(n_s)[goal][None, :])
    p_pi = np.einsum("osa,ast->ost", pol, P)
    reward = p_pi[:, :, goal]
    cont = np.ones(n_s)
    cont[goal] = 0.0
    Q = np.zeros((n_o, n_s))
    V = np.zeros(n_s)
    for _ in range(sweeps):
        nxt = cont[None, :] * ((1.0 - beta) * Q + beta * V[None, :])
        Q = reward + gamma * np.einsum("ost,ot->os", p_pi, nxt)
        V = np.where(init, Q, -np.inf).max(axis=0)
        V[goal] = 0.0
    return V


@graded(points=3, visibility="visible", timeout=30)
def test_four_rooms_planning(sub, grade):
    """planning: hallway options and primitive actions reach the right values; options need fewer sweeps"""
    P = _kernel(1.0 / 3.0)
    out = sub.probe("plan", gamma=0.99, tol=1e-8)
    options = sub.call(T + "hallway_options")
    v_opt = grade.array(out["options"]["values"], shape=(104,), name="values with options")
    v_prim = grade.array(out["primitive"]["values"], shape=(104,), name="values with primitive actions")
    v_ref = _augmented_values(P, options, 0.99, GOAL)
    V = np.zeros(104)
    for _ in range(4000):
        V = (P[:, :, GOAL] + 0.99 * np.einsum("ast,t->as", P, V)).max(axis=0)
        V[GOAL] = 0.0
    grade.part(1, np.allclose(v_prim, V, atol=1e-6), "primitive-action values differ from value iteration on the "
               "four-rooms MDP: check transition_kernel and smdp_value_iteration with R_a = r(., a), M_a = gamma P_a")
    grade.part(1, np.allclose(v_opt, v_ref, atol=1e-6), "values with the hallway options differ from value "
               "iteration on (state, running option): check option_model (beta at s', discount per step)")
    n_prim, n_opt = out["primitive"]["iterations"], out["options"]["iterations"]
    first = np.asarray(out["options"]["first"])
    grade.part(1, n_opt * 3 < n_prim and len(first) > 1 and (first[1] > 0).sum() > 40,
               f"with options value iteration should spread room by room (two rooms after one sweep) and converge "
               f"in far fewer sweeps than with primitive actions; got {n_opt} vs {n_prim} sweeps")
