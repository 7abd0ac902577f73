"""Part 3: DADS's intrinsic reward, against a float64 brute force, its limits and the exact
marginal of discrete skills; the off-policy importance weight."""

import math

import numpy as np
from scipy import stats

from autograder.api import graded
from autograder.hw4_dads import references as ref
from autograder.hw4_dads.references import call_torch, probe_as


def _reward_hint(got: np.ndarray, log_q: np.ndarray, log_q_alt: np.ndarray) -> str:
    L = log_q_alt.shape[0]
    diff = np.clip(log_q_alt - log_q[None], -50, 50)
    if got.shape != log_q.shape:
        return ""
    if np.allclose(got, -ref.dads_reward(log_q, log_q_alt), atol=1e-6):
        return " (the sign is flipped: reward transitions the own skill explains better than the others)"
    if np.allclose(got, math.log(L) - np.log(np.exp(diff).sum(0)), atol=1e-6):
        return " (that is the paper's form without the own skill's term: the official reward has log(L + 1) and the +1)"
    if np.allclose(got, math.log(L) - np.log(1 + np.exp(diff).sum(0)), atol=1e-6):
        return " (log L instead of log(L + 1): the own skill is one of the L + 1 terms)"
    if np.allclose(got, math.log(L + 1) - np.log(np.exp(diff).sum(0)), atol=1e-6):
        return " (the +1, the own skill's term exp(0), is missing)"
    if np.allclose(got, math.log(L + 1) - np.log(2 + np.exp(diff).sum(0)), atol=1e-6):
        return " (the own skill is counted twice)"
    return ""


@graded(points=3, visibility="visible")
def test_dads_reward_brute_force(sub, grade):
    """dads_reward: log(L+1) - log(1 + sum_i exp(clip(log q_i - log q))) against a float64 loop"""
    rng = np.random.default_rng(10)
    for b, L in ((5, 7), (4, 1), (3, 30)):
        log_q = rng.normal(size=b) * 3
        log_q_alt = log_q[None] + rng.normal(size=(L, b)) * 4
        out = call_torch(sub, "dads.dads_reward", log_q, log_q_alt)
        got = grade.array(out["value"], shape=(b,), name=f"dads_reward with B={b}, L={L}")
        expected = ref.dads_reward(log_q, log_q_alt)
        grade.check(
            np.allclose(got, expected, atol=1e-8),
            f"dads_reward (B={b}, L={L}) is off by up to {np.abs(got - expected).max():.3g}"
            f"{_reward_hint(got, log_q, log_q_alt)}",
        )


@graded(points=3, visibility="visible")
def test_dads_reward_limits_and_clip(sub, grade):
    """dads_reward: 0 when every skill explains the transition, log(L+1) when none does, and the clip"""
    L, b = 9, 4
    log_q = np.array([-3.0, 0.0, 2.5, -40.0])

    def call(log_q_alt, dtype="float64", finite=True):
        out = call_torch(sub, "dads.dads_reward", log_q, log_q_alt, dtype=dtype)
        return grade.array(out["value"], shape=(b,), name="dads_reward", finite=finite)

    def equal():
        got = call(np.repeat(log_q[None], L, 0))
        grade.part(
            1,
            np.allclose(got, 0.0, atol=1e-9),
            f"dads_reward with log q_i = log q for every alternative is {np.round(got, 4)}, expected 0: "
            "the L + 1 terms are all 1, so log(L + 1) - log(L + 1)"
            f"{_reward_hint(got, log_q, np.repeat(log_q[None], L, 0))}",
        )

    def unexplained():
        alt = np.repeat(log_q[None], L, 0) - 1e3
        got = call(alt)
        grade.part(
            1,
            np.allclose(got, math.log(L + 1), atol=1e-9),
            f"dads_reward when no other skill explains the transition (q_i -> 0) is {np.round(got, 4)}, expected "
            f"its bound log(L + 1) = {math.log(L + 1):.4f}{_reward_hint(got, log_q, alt)}",
        )

    def clipped():
        alt = np.repeat(log_q[None], L, 0)
        alt[0] += 200.0  # one alternative explains the transition e^200 times better
        expected = math.log(L + 1) - np.log(1 + math.exp(50.0) + (L - 1))
        got64 = call(alt, finite=False)
        got32 = call(alt, "float32", finite=False)
        unclipped = math.log(L + 1) - (200.0 + np.log1p(L * math.exp(-200.0)))
        hint = ""
        if np.allclose(got64, unclipped) or not np.all(np.isfinite(got32)):
            hint = " (the log-ratios are not clipped to [-50, 50] before exp(), which overflows in float32)"
        grade.part(
            1,
            np.allclose(got64, expected, atol=1e-6) and np.allclose(got32, expected, rtol=1e-5),
            f"dads_reward with log q_1 - log q = 200: got {np.round(got64, 3)} (float64), {np.round(got32, 3)} "
            f"(float32), expected {expected:.3f} with the official clip{hint}",
        )

    grade.sections([(1, equal), (1, unexplained), (1, clipped)])


@graded(points=1, visibility="visible")
def test_importance_weight(sub, grade):
    """importance_weight: clip(pi / pi_old, 1/eps, eps)"""
    rng = np.random.default_rng(11)
    new, old = rng.normal(size=20) * 3, rng.normal(size=20) * 3
    out = call_torch(sub, "dads.importance_weight", new, old, 10.0)
    got = grade.array(out["value"], shape=(20,), name="importance_weight")
    expected = np.clip(np.exp(new - old), 0.1, 10.0)
    hint = ""
    if np.allclose(got, np.clip(np.exp(old - new), 0.1, 10.0)):
        hint = " (the ratio is inverted: pi_new / pi_old = exp(log_prob_new - log_prob_old))"
    elif np.allclose(got, np.exp(new - old)):
        hint = " (the ratio is not clipped)"
    elif np.allclose(got, np.minimum(np.exp(new - old), 10.0)):
        hint = " (clip from below too, at 1/eps)"
    grade.part(1, np.allclose(got, expected, rtol=1e-9), f"importance_weight is off{hint}")


def _reward_case(sub, grade, discrete: bool, seed: int, b: int, skill_dim: int, num_samples: int, n_in: int = 2):
    rng = np.random.default_rng(seed)
    sp = ref.spec(n_in, skill_dim, 2, seed, rng)
    s = rng.normal(size=(b, n_in))
    delta = rng.normal(size=(b, 2)) * 0.2
    if discrete:
        own = rng.integers(skill_dim, size=b)
        z = np.eye(skill_dim)[own]
    else:
        own, z = None, rng.uniform(-1, 1, size=(b, skill_dim))
    out = probe_as(sub, "dads.compute_dads_reward", "compute_reward_case", sp, s, z, delta, discrete, num_samples, seed)
    got = grade.array(out["reward"], shape=(b,), name="compute_dads_reward")
    return sp, s, z, own, delta, out, got


@graded(points=2, visibility="visible")
def test_compute_dads_reward_discrete_is_exact_marginal(sub, grade):
    """compute_dads_reward (discrete): log q(Delta|z) - log (1/K) sum_j q(Delta|z_j), the exact marginal"""
    k, b = 4, 6
    sp, s, z, own, delta, out, got = _reward_case(sub, grade, True, 20, b, k, 50)
    log_q_all = np.stack(
        [ref.probe_log_prob(out["weights"], sp, s, np.eye(k)[np.full(b, j)], delta) for j in range(k)]
    )
    expected = ref.exact_marginal_reward(log_q_all, own)
    own_lq = log_q_all[own, np.arange(b)]
    others = np.stack([log_q_all[[j for j in range(k) if j != own[i]], i] for i in range(b)], 1)
    hint = _reward_hint(got, own_lq, others)
    if not hint and np.allclose(got, ref.dads_reward(own_lq, log_q_all), atol=1e-4):
        hint = " (the own skill is among the alternatives: it is counted twice)"
    grade.part(
        2,
        np.allclose(got, expected, atol=1e-4),
        "compute_dads_reward with discrete skills is not log q(Delta|s~,z) - log (1/K) sum_j q(Delta|s~,z_j) "
        f"(max error {np.abs(got - expected).max():.3g}){hint}. Score the own skill and the K - 1 "
        "alternative_skills with model.log_prob, then dads_reward",
    )


@graded(points=2, visibility="hidden")
def test_compute_dads_reward_continuous_uses_prior_draws(sub, grade):
    """compute_dads_reward (continuous): L fresh prior skills per transition, scored by the model"""
    b, d, L = 8, 2, 20
    sp, s, z, _, delta, out, got = _reward_case(sub, grade, False, 21, b, d, L)
    calls = out["calls"]
    rows_s = np.concatenate([np.asarray(c[0], dtype=np.float64).reshape(-1, 2) for c in calls] or [np.zeros((0, 2))])
    rows_z = np.concatenate([np.asarray(c[1], dtype=np.float64).reshape(-1, d) for c in calls] or [np.zeros((0, d))])
    alts, ok_count = [], True
    for i in range(b):
        mine = np.all(np.abs(rows_s - s[i]) < 1e-5, axis=1)
        zs = rows_z[mine]
        other = zs[~np.all(np.abs(zs - z[i]) < 1e-6, axis=1)]
        alts.append(other)
        ok_count &= len(other) == L and len(zs) > len(other)
    grade.check(
        ok_count,
        f"compute_dads_reward should evaluate model.log_prob on each transition's own skill and on its L = {L} "
        f"alternative skills; got {[len(a) for a in alts]} alternatives per transition",
    )
    alt = np.stack(alts)  # (B, L, D)
    ps = [stats.kstest(alt[..., j].ravel(), stats.uniform(loc=-1, scale=2).cdf).pvalue for j in range(d)]
    grade.part(
        1,
        min(ps) > 1e-4 and not np.allclose(alt, alt[:1]),
        f"the alternative skills are not fresh U(-1, 1)^D draws per transition (KS p = {np.round(ps, 5).tolist()})",
    )
    log_q = ref.probe_log_prob(out["weights"], sp, s, z, delta)
    tile = [(np.repeat(s[i : i + 1], L, 0), alt[i], np.repeat(delta[i : i + 1], L, 0)) for i in range(b)]
    log_q_alt = np.stack([ref.probe_log_prob(out["weights"], sp, *t) for t in tile], axis=1)
    expected = ref.dads_reward(log_q, log_q_alt)
    grade.part(
        1,
        np.allclose(got, expected, atol=1e-4),
        f"compute_dads_reward with continuous skills is off by up to {np.abs(got - expected).max():.3g}"
        f"{_reward_hint(got, log_q, log_q_alt)}",
    )
