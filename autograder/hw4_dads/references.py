"""Independent references for the graded tests of hw4 (grader side only; never sent to the sandbox).

The probe's skill-dynamics model (``probes.ProbeDynamics``: Linear -> tanh -> Linear, fixed
standardisation) is re-implemented here in float64 numpy; its log-density uses scipy's logsumexp,
the reward a plain loop over the alternatives, the model's gradient step torch autograd in float64
on fresh tensors, and planning a brute-force grid search. ``probe_as`` and ``call_torch`` call the
student's code through a probe and name the student's function when it raises.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from scipy.special import logsumexp, softmax

from autograder.api import StudentError, Submission


def spec(n_in: int, skill_dim: int, d: int, seed: int, rng: np.random.Generator, components: int = 4) -> dict:
    """A ``ProbeDynamics`` description with random standardisation constants (plain data)."""
    norms = {
        "in_mean": rng.normal(size=n_in),
        "in_std": rng.uniform(0.5, 2.0, size=n_in),
        "out_mean": rng.normal(size=d) * 0.1,
        "out_std": rng.uniform(0.05, 0.5, size=d),
    }
    return dict(n_in=n_in, skill_dim=skill_dim, d=d, components=components, hidden=8, norms=norms, seed=seed)


def probe_log_prob(weights, spec: dict, s: np.ndarray, z: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """log q(Delta | s~, z) of ``ProbeDynamics`` with ``weights``, in standardised units: (B,)."""
    w1, b1, w2, b2 = (np.asarray(w, dtype=np.float64) for w in weights)
    nm = spec["norms"]
    c, d = spec["components"], spec["d"]
    x = np.concatenate([(np.asarray(s) - nm["in_mean"]) / nm["in_std"], np.asarray(z)], axis=1)
    out = np.tanh(x @ w1.T + b1) @ w2.T + b2
    logits, means = out[:, :c], out[:, c:].reshape(-1, c, d)
    y = (np.asarray(delta) - nm["out_mean"]) / nm["out_std"]
    log_w = logits - logsumexp(logits, axis=1, keepdims=True)
    sq = ((y[:, None, :] - means) ** 2).sum(-1)
    return logsumexp(log_w - 0.5 * sq, axis=1) - 0.5 * d * math.log(2 * math.pi)


def dads_reward(log_q: np.ndarray, log_q_alt: np.ndarray) -> np.ndarray:
    """log(L + 1) - log(1 + sum_i exp(clip(log q_i - log q, -50, 50))), one transition at a time."""
    log_q, log_q_alt = np.asarray(log_q, dtype=np.float64), np.asarray(log_q_alt, dtype=np.float64)
    L = log_q_alt.shape[0]
    out = []
    for b in range(log_q.shape[0]):
        total = 1.0
        for i in range(L):
            total += math.exp(min(max(log_q_alt[i, b] - log_q[b], -50.0), 50.0))
        out.append(math.log(L + 1) - math.log(total))
    return np.array(out)


def exact_marginal_reward(log_q_all: np.ndarray, own: np.ndarray) -> np.ndarray:
    """log q(Delta | z) - log (1/K) sum_j q(Delta | z_j), from (K, B) log-likelihoods of every skill."""
    k = log_q_all.shape[0]
    return log_q_all[own, np.arange(log_q_all.shape[1])] - logsumexp(log_q_all, axis=0) + math.log(k)


def sgd_step(weights, spec: dict, s, z, delta, lr: float, sample_weights=None) -> list[np.ndarray]:
    """One SGD step of -mean(w log q) on ``ProbeDynamics``, by torch autograd in float64."""
    ps = [torch.tensor(np.asarray(w), dtype=torch.float64, requires_grad=True) for w in weights]
    nm = {k: torch.as_tensor(np.asarray(v), dtype=torch.float64) for k, v in spec["norms"].items()}
    c, d = spec["components"], spec["d"]
    s, z, delta = (torch.as_tensor(np.asarray(x), dtype=torch.float64) for x in (s, z, delta))
    x = torch.cat([(s - nm["in_mean"]) / nm["in_std"], z], dim=1)
    out = torch.tanh(x @ ps[0].T + ps[1]) @ ps[2].T + ps[3]
    logits, means = out[:, :c], out[:, c:].reshape(-1, c, d)
    y = (delta - nm["out_mean"]) / nm["out_std"]
    log_q = torch.logsumexp(torch.log_softmax(logits, 1) - 0.5 * ((y[:, None] - means) ** 2).sum(-1), 1)
    log_q = log_q - 0.5 * d * math.log(2 * math.pi)
    w = torch.ones_like(log_q) if sample_weights is None else torch.as_tensor(sample_weights, dtype=torch.float64)
    loss = -(w * log_q).mean()
    loss.backward()
    return [(p - lr * p.grad).detach().numpy() for p in ps]


def mppi_weights(returns: np.ndarray, gamma: float) -> np.ndarray:
    """MPPI's weights exp(gamma R_k) / sum_p exp(gamma R_p) (scipy's softmax)."""
    return softmax(gamma * np.asarray(returns, dtype=np.float64))


def known_model(name: str):
    """The probes' known dynamics, see ``probes._known_model``."""
    if name == "linear":
        return lambda o, z: o + 0.1 * np.clip(z, -1, 1)
    return lambda o, z: o + 0.1 * np.clip(z, -1, 1) + 0.05 * np.sin(3 * o)


def rollout_returns(model: str, start, sequences, primitive_horizon: int, goal) -> np.ndarray:
    """Summed -||o'[:2] - g|| of each plan, one plan and one step at a time."""
    f = known_model(model)
    goal = np.asarray(goal, dtype=np.float64)
    out = []
    for seq in np.asarray(sequences, dtype=np.float64):
        o, ret = np.asarray(start, dtype=np.float64), 0.0
        for z in seq:
            for _ in range(primitive_horizon):
                o = f(o, z)
                ret -= float(np.linalg.norm(o[:2] - goal))
        out.append(ret)
    return np.array(out)


def grid_optimum(goal, primitive_horizon: int, n: int = 401) -> tuple[np.ndarray, float]:
    """The best constant z in [-1, 1]^2 for one primitive under o' = o + 0.1 z from the origin."""
    grid = np.linspace(-1, 1, n)
    zs = np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 2)
    o, ret = np.zeros_like(zs), np.zeros(len(zs))
    for _ in range(primitive_horizon):
        o = o + 0.1 * zs
        ret -= np.linalg.norm(o - np.asarray(goal), axis=1)
    i = int(ret.argmax())
    return zs[i], float(ret[i])


def mixture_log_density(logits: np.ndarray, means: np.ndarray, y: np.ndarray) -> np.ndarray:
    """log q(y | z_k) for every skill k and row of y: logits (K, C), means (K, C, d), y (N, d) -> (K, N),
    a unit-variance Gaussian mixture by scipy's logsumexp in float64."""
    log_w = logits - logsumexp(logits, axis=1, keepdims=True)  # (K, C)
    sq = ((y[None, :, None, :] - means[:, None, :, :]) ** 2).sum(-1)  # (K, N, C)
    d = y.shape[1]
    return logsumexp(log_w[:, None, :] - 0.5 * sq, axis=2) - 0.5 * d * math.log(2 * math.pi)


def discrete_mpc(policy, make_env, mean_delta: np.ndarray, goals: int, primitive: int, length: int,
                 seed: int) -> list[float]:  # fmt: skip
    """The grader's own planner for discrete skills whose model sees z alone: skill k moves the x-y
    position by ``mean_delta[k]`` per step in the model. Every ``primitive`` steps it simulates each
    skill for ``primitive`` steps, executes the one with the highest summed -||u - g|| with the
    policy's mean action, and returns each goal's normalised distance (1/H) sum_t ||g - u_t|| / ||g - u_0||."""
    rng = np.random.default_rng(seed)
    k = len(mean_delta)
    steps = np.arange(1, primitive + 1)[:, None, None] * mean_delta[None]  # (H_Z, K, 2)
    out = []
    for j in range(goals):
        env = make_env()
        obs, _ = env.reset(seed=seed + 1 + j)
        u0 = np.asarray(obs[:2], dtype=np.float64)
        goal = u0
        while np.linalg.norm(goal - u0) < 1.0:
            goal = rng.uniform(-3.0, 3.0, size=2)
        path = [u0]
        for _ in range(length // primitive):
            u = np.asarray(obs[:2], dtype=np.float64)
            returns = -np.linalg.norm(u[None, None] + steps - goal, axis=-1).sum(0)  # (K,)
            best = int(np.argmax(returns))
            env.skill = best
            obs = np.concatenate([np.asarray(obs[:2], dtype=np.float32), np.eye(k, dtype=np.float32)[best]])
            for _ in range(primitive):
                obs, _, _, _, _ = env.step(policy.act(obs, deterministic=True))
                path.append(np.asarray(obs[:2], dtype=np.float64))
        dist = np.linalg.norm(np.array(path) - goal, axis=1)
        out.append(float(dist[1:].mean() / dist[0]))
    return out


# ---- the student's code through a probe ------------------------------------------------------------------
def probe_as(sub: Submission, function: str, probe: str, *args: Any, **kwargs: Any) -> Any:
    """``sub.probe(probe, ...)``, with the student's ``function`` named in the feedback when it raises
    (the probe is only the driver around it)."""
    try:
        return sub.probe(probe, *args, **kwargs)
    except StudentError as err:
        raise StudentError(err.kind, err.message, err.where, function) from None


def call_torch(sub: Submission, function: str, *args: Any, **kwargs: Any) -> Any:
    """The student's torch ``function`` (``"dads.name"``) on numpy arrays as tensors of a chosen dtype;
    see ``probes.call_typed``."""
    return probe_as(sub, function, "call_typed", function, *args, **kwargs)
