"""Independent references for the hw7 graded tests (grader side only; never sent to the sandbox).

The shadow grid is rebuilt here from its rules, state by state, with its own enumeration of
states (``itertools.product``) and its own step function; the coverage values come from an exact
linear solve on the (position, direction) chain (the shadows never change a value); soft value
iteration uses scipy's ``logsumexp``; mutual informations are ``H(X) + H(Y) - H(X, Y)`` with
``scipy.stats.entropy``. Learned networks are evaluated by numpy forward passes of the returned
weights. Only the one-hot input encoding (``rlcourse.envs.shadow_grid.observation_features``,
given code) is shared with the submission.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from scipy import stats
from scipy.special import logsumexp, softmax

from rlcourse.envs.shadow_grid import observation_features

MOVES = {0: (1, 0), 1: (0, 1), 2: (-1, 0), 3: (0, -1)}  # east, south, west, north; y grows south


def step(obs: tuple, action: int, levels: int) -> tuple:
    """The shadow grid's rule, written out: turn, move (walls stop), or change the shadow faced."""
    x, y, d, *shadows = obs
    if action == 0:
        d = (d - 1) % 4
    elif action == 1:
        d = (d + 1) % 4
    elif action == 2:
        dx, dy = MOVES[d]
        if 1 <= x + dx <= 5 and 1 <= y + dy <= 5:
            x, y = x + dx, y + dy
    elif action == 3:
        shadows[d] = min(shadows[d] + 1, levels - 1)
    elif action == 4:
        shadows[d] = max(shadows[d] - 1, 0)
    else:
        raise ValueError(action)
    return (x, y, d, *shadows)


@lru_cache(maxsize=4)
def model(levels: int = 3):
    """``(states (S, 7), next (S, 5), start)`` in this module's own state order."""
    states = list(itertools.product(range(1, 6), range(1, 6), range(4), *[range(levels)] * 4))
    index = {s: i for i, s in enumerate(states)}
    nxt = np.array([[index[step(s, a, levels)] for a in range(5)] for s in states], dtype=np.int64)
    start = index[(3, 3, 0) + (levels // 2,) * 4]
    return np.array(states, dtype=np.int64), nxt, start


def features(levels: int = 3) -> np.ndarray:
    """``(S, D)`` float64 one-hot inputs of every state (the given encoding), in this module's order."""
    return observation_features(model(levels)[0], levels).astype(np.float64)


def coverage_values(goal: tuple[int, int], gamma: float, levels: int = 3) -> np.ndarray:
    """``(S,)`` exact values of the uniform random policy for "reach ``goal``" (1 on entering it, then the end).

    Solved on the 100 (x, y, direction) states: actions 3 and 4 only change shadows, so they keep
    the chain where it is, and the value cannot depend on the shadows.
    """
    cells = list(itertools.product(range(1, 6), range(1, 6), range(4)))
    idx = {c: i for i, c in enumerate(cells)}
    n = len(cells)
    A, b = np.eye(n), np.zeros(n)
    for c in cells:
        if c[:2] == tuple(goal):
            continue  # the episode has ended: value 0
        i = idx[c]
        for a in range(5):
            nx = step(c + (0, 0, 0, 0), a, 2)[:3] if a < 3 else c
            if nx[:2] == tuple(goal):
                b[i] += 1.0 / 5
            else:
                A[i, idx[nx]] -= gamma / 5
    v = np.linalg.solve(A, b)
    states = model(levels)[0]
    return np.array([v[idx[tuple(s[:3])]] for s in states])


def mlp_forward(weights: dict, prefix: str, x: np.ndarray) -> np.ndarray:
    """Forward pass of an ``nn.Sequential`` of Linear layers with ReLU between them, from its state dict."""
    layers = sorted({int(k[len(prefix) + 1 :].split(".")[0]) for k in weights if k.startswith(prefix + ".")})
    if not layers:
        raise KeyError(f"no weights named {prefix}.<i>.weight")
    for j, i in enumerate(layers):
        w, b = np.asarray(weights[f"{prefix}.{i}.weight"]), np.asarray(weights[f"{prefix}.{i}.bias"])
        if w.ndim != 2 or b.shape != (w.shape[0],) or x.shape[-1] != w.shape[1]:
            raise ValueError(f"layer {prefix}.{i} has weight {w.shape} for inputs of width {x.shape[-1]}")
        x = x @ w.T + b
        if j < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return x


def normalise(x: np.ndarray) -> np.ndarray:
    """Centre over states, divide by the overall root-mean-square spread (the given rule of the handout)."""
    x = x - x.mean(axis=0, keepdims=True)
    return x / max(np.sqrt((x**2).sum(axis=1).mean()), 1e-12)


def soft_policies(nxt: np.ndarray, reward: np.ndarray, horizon: int, alpha: float) -> np.ndarray:
    """``(K, T, S, A)`` finite-horizon soft-optimal policies for rewards ``(K, S)`` of entering a state."""
    k = reward.shape[0]
    out = np.zeros((k, horizon, *nxt.shape))
    for z in range(k):
        v = np.zeros(len(nxt))
        for t in range(horizon - 1, -1, -1):
            q = reward[z][nxt] + v[nxt]
            out[z, t] = softmax(q / alpha, axis=1)
            v = alpha * logsumexp(q / alpha, axis=1)
    return out


def visitation(nxt: np.ndarray, policy: np.ndarray, start: int) -> np.ndarray:
    """``(K, S)`` state distribution at a uniformly random step 1..T."""
    k, horizon = policy.shape[:2]
    out = np.zeros((k, len(nxt)))
    for z in range(k):
        rho = np.zeros(len(nxt))
        rho[start] = 1.0
        for t in range(horizon):
            new = np.zeros(len(nxt))
            np.add.at(new, nxt.ravel(), (rho[:, None] * policy[z, t]).ravel())
            rho = new
            out[z] += rho / horizon
    return out


def mutual_information(joint: np.ndarray) -> float:
    """``H(X) + H(Y) - H(X, Y)`` in nats."""
    joint = np.asarray(joint, dtype=np.float64)
    return float(stats.entropy(joint.sum(1)) + stats.entropy(joint.sum(0)) - stats.entropy(joint.ravel()))


def mi_with_position(visit: np.ndarray, levels: int = 3) -> float:
    """``I(Z; position)`` for skills with a uniform prior and visitations ``(K, S)`` in this module's order."""
    states = model(levels)[0]
    cell = (states[:, 1] - 1) * 5 + (states[:, 0] - 1)
    k = visit.shape[0]
    joint = np.stack([np.bincount(cell, weights=visit[z], minlength=25) for z in range(k)]) / k
    return mutual_information(joint)


def shadow_share(values: np.ndarray, levels: int = 3) -> float:
    """Fraction of the variance of ``values`` ``(S, d)`` (this module's state order) that the shadows explain:
    the mean over (x, y, direction) groups of the within-group variance over the total variance."""
    states = model(levels)[0]
    key = ((states[:, 0] * 6 + states[:, 1]) * 4 + states[:, 2])
    total = values.var(axis=0).sum()
    within = 0.0
    groups = np.unique(key)
    for g in groups:
        within += values[key == g].var(axis=0).sum()
    return float(within / len(groups) / total)
