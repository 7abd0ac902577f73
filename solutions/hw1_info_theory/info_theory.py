"""hw1: information theory for RL — entropy, KL, mutual information, variational bounds, empowerment.

Everything is numpy, in nats (natural log) unless ``base`` is given: ``base=2`` gives bits.
Conventions used throughout (lecture 1):

- a distribution is a non-negative array that sums to 1 (within 1e-6) over the axes it is defined on;
- ``0 log 0 = 0`` (the limit of ``p log p`` as ``p -> 0``), and ``p log(p / 0) = +inf`` for ``p > 0``;
- a joint ``p_xy[x, y]`` has X on axis 0 and Y on axis 1; ``p_xyz[x, y, z]`` likewise.

Input checking is given (``_check_*`` below): it raises ``ValueError`` naming what is wrong.
Fill in each ``TODO(student)``; run ``python -m autograder check hw1_info_theory`` to test.
"""

from __future__ import annotations

import numpy as np

# ---- given: input checks and unit conversion (do not edit) -----------------------------------------

ATOL = 1e-6


def _as_array(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {type(x).__name__}") from None
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    return arr


def _check_distribution(p, name: str = "p", axes: int | tuple[int, ...] = -1) -> np.ndarray:
    """Return ``p`` as float64 after checking it is a distribution over ``axes``."""
    arr = _as_array(p, name)
    if arr.ndim == 0:
        raise ValueError(f"{name} must have at least one axis")
    if (arr < 0).any():
        raise ValueError(f"{name} has negative entries")
    if np.isinf(arr).any():
        raise ValueError(f"{name} has infinite entries")
    total = arr.sum(axis=axes)
    if not np.allclose(total, 1.0, atol=ATOL, rtol=0):
        sums = np.round(total, 8)
        raise ValueError(f"{name} must sum to 1 over axis {axes} (within {ATOL}); sums are {sums}")
    return arr


def _check_same_shape(a: np.ndarray, b: np.ndarray, names: str) -> None:
    if a.shape != b.shape:
        raise ValueError(f"{names} must have the same shape, got {a.shape} and {b.shape}")


def _to_base(nats, base: float | None):
    """Convert a quantity in nats to ``base`` (None: keep nats)."""
    if base is None:
        return nats
    if not base > 0 or base == 1:
        raise ValueError(f"base must be positive and not 1, got {base}")
    return nats / np.log(base)


def _check_covariance(cov, name: str) -> np.ndarray:
    c = _as_array(cov, name)
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        raise ValueError(f"{name} must be a square (d, d) matrix, got shape {c.shape}")
    if not np.allclose(c, c.T, atol=1e-9):
        raise ValueError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(c).min() <= 0:
        raise ValueError(f"{name} must be positive definite")
    return c


# ---- Part 1: entropy, cross-entropy, KL (lecture 1, slides "Entropy", "KL-divergence") --------------


def entropy(p, base: float | None = None) -> np.ndarray:
    """Shannon entropy H(p) = -sum_x p(x) log p(x) over the last axis.

    Args:
        p: array (..., K), each row a distribution.
        base: log base of the result (None: nats).
    Returns:
        float64 array of shape ``p.shape[:-1]`` (a 0-d array for one distribution).
    Note: 0 log 0 = 0, so zero-probability outcomes contribute nothing (and must not give NaN).
    """
    p = _check_distribution(p, "p")
    # BEGIN SOLUTION: sum -p log p over the last axis, treating 0 log 0 as 0 (np.where or a mask)
    plogp = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    return _to_base(-plogp.sum(axis=-1), base)
    # END SOLUTION


def cross_entropy(p, q, base: float | None = None) -> np.ndarray:
    """Cross-entropy H(p, q) = -sum_x p(x) log q(x) over the last axis.

    Args:
        p, q: arrays (..., K) of the same shape, rows are distributions.
    Returns:
        float64 array of shape ``p.shape[:-1]``; +inf where some q(x) = 0 < p(x).
    """
    p, q = _check_distribution(p, "p"), _check_distribution(q, "q")
    _check_same_shape(p, q, "p and q")
    # BEGIN SOLUTION: -sum p log q; terms with p = 0 are 0; a term with q = 0 < p gives +inf
    with np.errstate(divide="ignore"):
        logq = np.log(q)
    terms = np.where(p > 0, -p * logq, 0.0)
    return _to_base(terms.sum(axis=-1), base)
    # END SOLUTION


def kl_divergence(p, q, base: float | None = None) -> np.ndarray:
    """KL(p || q) = sum_x p(x) log(p(x) / q(x)) over the last axis.

    Args:
        p, q: arrays (..., K) of the same shape, rows are distributions.
    Returns:
        float64 array of shape ``p.shape[:-1]``, >= 0; +inf where some q(x) = 0 < p(x).
    Note: KL is not symmetric: the expectation is under the FIRST argument, p.
    """
    p, q = _check_distribution(p, "p"), _check_distribution(q, "q")
    _check_same_shape(p, q, "p and q")
    # BEGIN SOLUTION: sum p (log p - log q) where p > 0; inf where q = 0 < p; clip round-off below 0
    with np.errstate(divide="ignore"):
        logq = np.log(q)
    safe_p = np.where(p > 0, p, 1.0)
    terms = np.where(p > 0, p * (np.log(safe_p) - logq), 0.0)
    return _to_base(np.maximum(terms.sum(axis=-1), 0.0), base)
    # END SOLUTION


# ---- Part 2: joint, conditional and mutual information (slides "Mutual information") ----------------


def joint_entropy(p_xy, base: float | None = None) -> float:
    """H(X, Y) = -sum_{x,y} p(x, y) log p(x, y) for a joint table of any number of axes.

    Args:
        p_xy: array (|X|, |Y|, ...) summing to 1 over all entries.
    Returns:
        a float.
    """
    p_xy = _check_distribution(p_xy, "p_xy", axes=None)
    # BEGIN SOLUTION: the entropy of the flattened table
    return float(entropy(p_xy.reshape(-1), base))
    # END SOLUTION


def conditional_entropy(p_xy, base: float | None = None) -> float:
    """H(Y | X) = H(X, Y) - H(X), with X on axis 0 of the joint ``p_xy[x, y]``.

    Args:
        p_xy: array (|X|, |Y|) summing to 1.
    Returns:
        a float, >= 0.
    """
    p = _check_distribution(p_xy, "p_xy", axes=None)
    if p.ndim != 2:
        raise ValueError(f"p_xy must be 2-D (x, y), got shape {p.shape}")
    # BEGIN SOLUTION: chain rule; the marginal p(x) sums out axis 1
    h = joint_entropy(p, base) - float(entropy(p.sum(axis=1), base))
    return max(h, 0.0)
    # END SOLUTION


def mutual_information(p_xy, base: float | None = None) -> float:
    """I(X; Y) = KL(p(x, y) || p(x) p(y)) = H(X) + H(Y) - H(X, Y).

    Args:
        p_xy: array (|X|, |Y|) summing to 1.
    Returns:
        a float, >= 0 (0 exactly when X and Y are independent).
    """
    p = _check_distribution(p_xy, "p_xy", axes=None)
    if p.ndim != 2:
        raise ValueError(f"p_xy must be 2-D (x, y), got shape {p.shape}")
    # BEGIN SOLUTION: both marginals, then H(X) + H(Y) - H(X, Y) (clip tiny negative round-off)
    hx = float(entropy(p.sum(axis=1), base))
    hy = float(entropy(p.sum(axis=0), base))
    return max(hx + hy - joint_entropy(p, base), 0.0)
    # END SOLUTION


def conditional_mutual_information(p_xyz, base: float | None = None) -> float:
    """I(X; Y | Z) = H(X, Z) + H(Y, Z) - H(X, Y, Z) - H(Z), axes (x, y, z).

    Args:
        p_xyz: array (|X|, |Y|, |Z|) summing to 1.
    Returns:
        a float, >= 0.
    """
    p = _check_distribution(p_xyz, "p_xyz", axes=None)
    if p.ndim != 3:
        raise ValueError(f"p_xyz must be 3-D (x, y, z), got shape {p.shape}")
    # BEGIN SOLUTION: marginalize the right axes: p(x,z) sums y (axis 1), p(y,z) sums x (axis 0)
    h_xz = joint_entropy(p.sum(axis=1), base)
    h_yz = joint_entropy(p.sum(axis=0), base)
    h_z = float(entropy(p.sum(axis=(0, 1)), base))
    return max(h_xz + h_yz - joint_entropy(p, base) - h_z, 0.0)
    # END SOLUTION


def mutual_information_from_samples(x, y, base: float | None = None) -> float:
    """Plug-in estimate of I(X; Y) from paired discrete samples.

    Args:
        x, y: 1-D arrays of N >= 1 hashable values (ints, say), paired by index.
    Returns:
        the mutual information of the empirical joint distribution, a float >= 0.
    """
    x, y = np.asarray(x), np.asarray(y)
    if x.ndim != 1 or y.ndim != 1 or x.shape != y.shape or x.size == 0:
        raise ValueError(f"x and y must be 1-D of the same non-zero length, got {x.shape} and {y.shape}")
    # BEGIN SOLUTION: relabel values to 0..n-1 (np.unique return_inverse), count pairs, normalize
    _, xi = np.unique(x, return_inverse=True)
    _, yi = np.unique(y, return_inverse=True)
    counts = np.zeros((xi.max() + 1, yi.max() + 1))
    np.add.at(counts, (xi, yi), 1.0)
    return mutual_information(counts / counts.sum(), base)
    # END SOLUTION


# ---- Part 3: Gaussians (closed forms) ----------------------------------------------------------------


def gaussian_entropy(cov) -> float:
    """Differential entropy of N(mu, cov) in nats: 0.5 * log det(2 pi e cov).

    Args:
        cov: (d, d) symmetric positive-definite covariance.
    Returns:
        a float (can be negative: differential entropy is not bounded below).
    """
    cov = _check_covariance(cov, "cov")
    # BEGIN SOLUTION: use slogdet (det overflows/underflows in high dimension)
    d = cov.shape[0]
    return float(0.5 * (d * np.log(2 * np.pi * np.e) + np.linalg.slogdet(cov)[1]))
    # END SOLUTION


def gaussian_kl(mu0, cov0, mu1, cov1) -> float:
    """KL(N0 || N1) for N0 = N(mu0, cov0), N1 = N(mu1, cov1), in nats.

    0.5 * [ tr(S1^-1 S0) + (mu1 - mu0)^T S1^-1 (mu1 - mu0) - d + log det S1 - log det S0 ].

    Args:
        mu0, mu1: (d,) means; cov0, cov1: (d, d) covariances.
    Returns:
        a float >= 0.
    """
    c0, c1 = _check_covariance(cov0, "cov0"), _check_covariance(cov1, "cov1")
    m0, m1 = _as_array(mu0, "mu0"), _as_array(mu1, "mu1")
    d = c0.shape[0]
    if c1.shape != c0.shape or m0.shape != (d,) or m1.shape != (d,):
        shapes = f"mu0 {m0.shape}, cov0 {c0.shape}, mu1 {m1.shape}, cov1 {c1.shape}"
        raise ValueError(f"shapes do not match: {shapes}")
    # BEGIN SOLUTION: solve with cov1 rather than inverting it; slogdet for the log-determinants
    diff = m1 - m0
    trace = np.trace(np.linalg.solve(c1, c0))
    maha = diff @ np.linalg.solve(c1, diff)
    logdet = np.linalg.slogdet(c1)[1] - np.linalg.slogdet(c0)[1]
    return float(max(0.5 * (trace + maha - d + logdet), 0.0))
    # END SOLUTION


# ---- Part 4: channel capacity and empowerment (slides "empowerment", Polani et al.) ------------------


def blahut_arimoto(p_y_given_x, tol: float = 1e-10, max_iter: int = 10000) -> tuple[float, np.ndarray]:
    """Capacity C = max_{p(x)} I(X; Y) of a discrete channel, by the Blahut-Arimoto algorithm.

    Args:
        p_y_given_x: (|X|, |Y|) array; row x is the distribution p(y | x).
        tol: stop when the upper and lower bounds on C differ by less than ``tol`` (nats).
        max_iter: at most this many updates.
    Returns:
        ``(capacity, r)``: the capacity in nats (float) and the maximizing input distribution r(x),
        shape (|X|,).
    Algorithm: start from uniform r; repeat  c(x) = exp(KL(p(.|x) || sum_x' r(x') p(.|x')));
    r(x) <- r(x) c(x) / sum_x' r(x') c(x'). Then log sum_x r c <= C <= log max_x c.
    """
    W = _check_distribution(p_y_given_x, "p_y_given_x", axes=1)
    if W.ndim != 2:
        raise ValueError(f"p_y_given_x must be 2-D (x, y), got shape {W.shape}")
    if tol <= 0 or max_iter < 1:
        raise ValueError("tol must be positive and max_iter at least 1")
    # BEGIN SOLUTION: iterate the update in the docstring; exp of a KL per row; stop on the bound gap
    n_x = W.shape[0]
    r = np.full(n_x, 1.0 / n_x)
    logW = np.log(np.where(W > 0, W, 1.0))
    for _ in range(max_iter):
        q_y = r @ W
        logq = np.log(np.where(q_y > 0, q_y, 1.0))
        d = np.where(W > 0, W * (logW - logq), 0.0).sum(axis=1)  # KL(p(.|x) || q) per x
        c = np.exp(d)
        lower, upper = np.log(r @ c), d.max()
        r = r * c / (r @ c)
        if upper - lower < tol:
            break
    return mutual_information(r[:, None] * W), r
    # END SOLUTION


def empowerment(P, state: int, horizon: int = 1) -> float:
    """Empowerment of ``state``: the capacity (nats) of the channel from action sequences to the state
    reached after ``horizon`` steps, E(s) = max_{p(a_1..a_h)} I(A_1..A_h; S_h | s_0 = s).

    Args:
        P: (S, A, S) transition tensor P[s, a, s'] (rows sum to 1).
        state: the start state index.
        horizon: the number of actions h >= 1; the channel has A**h inputs.
    Returns:
        a float in [0, h log A].
    """
    P = _check_distribution(P, "P", axes=2)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P must have shape (S, A, S), got {P.shape}")
    if not 0 <= int(state) < P.shape[0] or horizon < 1:
        raise ValueError(f"state must be in [0, {P.shape[0]}) and horizon >= 1")
    # BEGIN SOLUTION: the rows of the channel are the h-step state distributions of every action sequence
    dist = np.zeros((1, P.shape[0]))
    dist[0, int(state)] = 1.0
    for _ in range(horizon):
        dist = np.einsum("ns,sat->nat", dist, P).reshape(-1, P.shape[0])
    return blahut_arimoto(dist)[0]
    # END SOLUTION


# ---- Part 5: variational MI estimators used by skill discovery (DIAYN, DADS) ------------------------


def diayn_mi_lower_bound(log_q_z_given_s, z, log_p_z) -> float:
    """DIAYN's variational lower bound on I(S; Z) (Eysenbach et al. 2019, Eq. 2-3):

        I(S; Z) >= E_{z ~ p(z), s ~ pi_z}[ log q(z | s) - log p(z) ],

    estimated by the sample mean over N pairs (s_i, z_i).

    Args:
        log_q_z_given_s: (N, K) discriminator log-probabilities, row i is log q(. | s_i).
        z: (N,) integer skills in [0, K), the skill that produced s_i.
        log_p_z: (K,) log prior over skills.
    Returns:
        a float (the bound; at most log K for a uniform prior).
    """
    lq = _as_array(log_q_z_given_s, "log_q_z_given_s")
    lp = _as_array(log_p_z, "log_p_z")
    z = np.asarray(z)
    if lq.ndim != 2 or z.shape != (lq.shape[0],) or lp.shape != (lq.shape[1],):
        raise ValueError(f"shapes must be (N, K), (N,), (K,); got {lq.shape}, {z.shape}, {lp.shape}")
    if z.dtype.kind not in "iu" or (z < 0).any() or (z >= lq.shape[1]).any():
        raise ValueError(f"z must hold integer skills in [0, {lq.shape[1]})")
    # BEGIN SOLUTION: pick log q(z_i | s_i) for each row (fancy indexing), subtract log p(z_i), average
    rows = np.arange(lq.shape[0])
    return float(np.mean(lq[rows, z] - lp[z]))
    # END SOLUTION


def dads_mi_estimate(log_q_true, log_q_samples) -> float:
    """DADS's estimate of I(S'; Z | S) (Sharma et al. 2020), with L skills z_1..z_L ~ p(z):

        mean_i [ log q(s'_i | s_i, z_i) - log( (1/L) sum_l q(s'_i | s_i, z_l) ) ].

    Args:
        log_q_true: (N,) log q(s' | s, z) under the skill that generated the transition.
        log_q_samples: (N, L) log q(s' | s, z_l) under L skills sampled from the prior.
    Returns:
        a float. It is at most log L when the true skill is among the L samples (then the mean in the
        log is at least q(s' | s, z) / L); with samples that miss it, it can exceed log L.
    Note: compute the log of the mean with a stable logsumexp; q values can be tiny.
    """
    lt = _as_array(log_q_true, "log_q_true")
    ls = _as_array(log_q_samples, "log_q_samples")
    if lt.ndim != 1 or ls.ndim != 2 or ls.shape[0] != lt.shape[0] or ls.shape[1] < 1:
        raise ValueError(f"shapes must be (N,) and (N, L); got {lt.shape} and {ls.shape}")
    # BEGIN SOLUTION: stable logsumexp over axis 1 (subtract the row max), minus log L
    m = ls.max(axis=1)
    lse = m + np.log(np.exp(ls - m[:, None]).sum(axis=1))
    return float(np.mean(lt - (lse - np.log(ls.shape[1]))))
    # END SOLUTION
