"""Part 5: importance-sampled soft values, the RBF kernel, the Stein direction and its surrogate loss."""

import numpy as np
from scipy.special import logsumexp

from autograder.api import graded


def _kernel(x: np.ndarray, y: np.ndarray, h: float) -> np.ndarray:
    return np.exp(-((x[:, None, :] - y[None, :, :]) ** 2).sum(-1) / h)


def _soft_value_importance_sampled(sub, grade):
    """soft_value_is: alpha * (logsumexp(Q / alpha - log q) - log M)"""
    rng = np.random.default_rng(8)
    q = rng.normal(size=(5, 16)) * 20
    log_q = rng.normal(size=(5, 16))
    alpha = 2.0
    expected = alpha * (logsumexp(q / alpha - log_q, axis=1) - np.log(16))
    got = grade.array(sub.probe("call_torch", "sql_svgd.soft_value_is", q, log_q, alpha), shape=(5,),
                      name="soft_value_is")
    hint = ""
    if np.allclose(got, expected + alpha * np.log(16)):
        hint = " (the 1/M of the sample mean is missing: subtract log M)"
    elif np.allclose(got, alpha * (logsumexp(q / alpha + log_q, axis=1) - np.log(16))):
        hint = " (importance weights divide by q(a): subtract log q)"
    grade.part(1, np.allclose(got, expected, atol=1e-8),
               f"soft_value_is is off{hint}: expected {np.round(expected, 4).tolist()}, "
               f"got {np.round(got, 4).tolist()}")
    uni = grade.array(sub.probe("call_torch", "sql_svgd.soft_value_is", q, -2 * np.log(2.0), alpha), shape=(5,),
                      name="soft_value_is with a float log_proposal")
    grade.part(0.5, np.allclose(uni, alpha * (logsumexp(q / alpha, axis=1) + 2 * np.log(2.0) - np.log(16)), atol=1e-8),
               "a float log_proposal (the uniform proposal over [-1, 1]^2, log q = -2 log 2) must broadcast")
    big_q = q + 1800.0  # Q / alpha around 900: exp overflows float64 unless the sum is a logsumexp
    big = grade.array(sub.probe("call_torch", "sql_svgd.soft_value_is", big_q, log_q, alpha), shape=(5,),
                      name="soft_value_is at Q / alpha = 900 (inf here means exp overflowed: use torch.logsumexp)")
    want_big = alpha * (logsumexp(big_q / alpha - log_q, axis=1) - np.log(16))
    grade.part(0.5, np.allclose(big, want_big, rtol=1e-10),
               f"at Q / alpha = 900 expected {np.round(want_big, 3).tolist()}, got {np.round(big, 3).tolist()}")


def _median_bandwidth(sub, grade):
    """median_bandwidth: median of squared pairwise distances / log(Kx), floored at h_min"""
    rng = np.random.default_rng(9)
    x = rng.normal(size=(3, 8, 2))
    y = rng.normal(size=(3, 5, 2))
    sq = ((x[:, :, None, :] - y[:, None, :, :]) ** 2).sum(-1).reshape(3, -1)
    expected = np.maximum(np.median(sq, axis=1) / np.log(8), 1e-3)
    got = grade.array(sub.probe("call_torch", "sql_svgd.median_bandwidth", x, y), shape=(3,), name="median_bandwidth")
    hint = ""
    if np.allclose(got, np.median(sq, axis=1)):
        hint = " (divide the median by log Kx)"
    elif np.allclose(got, np.median(np.sqrt(sq), axis=1) / np.log(8)):
        hint = " (the median is of *squared* distances)"
    grade.part(1.5, np.allclose(got, expected, rtol=1e-8),
               f"median_bandwidth is off{hint}: expected {np.round(expected, 5).tolist()}, "
               f"got {np.round(got, 5).tolist()}")
    same = np.zeros((1, 4, 2))
    floor = grade.array(sub.probe("call_torch", "sql_svgd.median_bandwidth", same, same, h_min=0.01), shape=(1,),
                        name="median_bandwidth of coincident particles")
    grade.part(0.5, np.allclose(floor, 0.01), "the bandwidth must be at least h_min (coincident particles)")


def _rbf_kernel_and_gradient(sub, grade):
    """rbf_kernel: exp(-|x - y|^2 / h) and its gradient in x (central finite differences)"""
    rng = np.random.default_rng(10)
    x = rng.normal(size=(2, 4, 3))
    y = rng.normal(size=(2, 5, 3))
    h = np.array([0.7, 2.0])
    out = sub.probe("call_torch", "sql_svgd.rbf_kernel", x, y, h)
    grade.check(isinstance(out, list) and len(out) == 2, "rbf_kernel must return (kappa, grad)")
    kappa = grade.array(out[0], shape=(2, 4, 5), name="kappa")
    grad = grade.array(out[1], shape=(2, 4, 5, 3), name="grad_x kappa")
    expected = np.stack([_kernel(x[b], y[b], h[b]) for b in range(2)])
    grade.part(1, np.allclose(kappa, expected, atol=1e-10), "kappa should be exp(-||x_i - y_j||^2 / h) per batch index")
    eps = 1e-6
    fd = np.zeros_like(grad)
    for b in range(2):
        for i in range(4):
            for d in range(3):
                xp, xm = x[b].copy(), x[b].copy()
                xp[i, d] += eps
                xm[i, d] -= eps
                fd[b, i, :, d] = (_kernel(xp, y[b], h[b])[i] - _kernel(xm, y[b], h[b])[i]) / (2 * eps)
    hint = " (the sign is flipped: d/dx exp(-|x - y|^2 / h) = -2 (x - y) / h * kappa)" if np.allclose(
        grad, -fd, atol=1e-6) else ""
    grade.part(2, np.allclose(grad, fd, atol=1e-6), f"grad_x kappa differs from finite differences{hint}")


def _svgd_direction(sub, grade):
    """svgd_direction: (1/Kx) sum_j kappa(x_j, y_i) score(x_j) + grad_{x_j} kappa(x_j, y_i)"""
    rng = np.random.default_rng(11)
    B, Kx, Ky, D = 2, 6, 4, 2
    kappa = rng.uniform(size=(B, Kx, Ky))
    kgrad = rng.normal(size=(B, Kx, Ky, D))
    score = rng.normal(size=(B, Kx, D))
    expected = np.zeros((B, Ky, D))
    for b in range(B):
        for i in range(Ky):
            for j in range(Kx):
                expected[b, i] += (kappa[b, j, i] * score[b, j] + kgrad[b, j, i]) / Kx
    got = grade.array(sub.probe("call_torch", "sql_svgd.svgd_direction", kappa, kgrad, score), shape=(B, Ky, D),
                      name="svgd_direction")
    hint = ""
    if np.allclose(got, expected - 2 * kgrad.mean(1)):
        hint = " (the repulsive term enters with a + sign)"
    elif np.allclose(got, expected * Kx):
        hint = " (average over the Kx particles, do not sum)"
    grade.part(2, np.allclose(got, expected, atol=1e-10), f"svgd_direction is off{hint}")


def _stein_sampler_loss(sub, grade):
    """stein_sampler_loss: its gradient in the actions is -direction / (B K); none flows into the direction"""
    rng = np.random.default_rng(12)
    a = rng.normal(size=(3, 4, 2))
    d = rng.normal(size=(3, 4, 2))
    out = sub.probe("stein_loss_grad", a, d)
    ga = np.asarray(out["grad_actions"])
    gd = np.asarray(out["grad_direction"])
    ok = np.allclose(ga, -d / 12, atol=1e-10) and np.allclose(gd, 0)
    hint = ""
    if np.allclose(ga, d / 12):
        hint = " (the sign is flipped: descending the loss must move the actions *along* the direction)"
    elif not np.allclose(gd, 0):
        hint = " (detach the direction)"
    grade.part(3, ok, f"the surrogate's gradient is wrong{hint}; with it the sampler does not learn at all")


@graded(points=12, visibility="visible")
def test_svgd_math(sub, grade):
    """amortized SVGD: importance-sampled soft value, median bandwidth, RBF kernel gradient, Stein direction"""
    grade.sections([
        (2, lambda: _soft_value_importance_sampled(sub, grade)),
        (2, lambda: _median_bandwidth(sub, grade)),
        (3, lambda: _rbf_kernel_and_gradient(sub, grade)),
        (2, lambda: _svgd_direction(sub, grade)),
        (3, lambda: _stein_sampler_loss(sub, grade)),
    ])


@graded(points=2, visibility="hidden", timeout=60)
def test_svgd_particles_match_targets(sub, grade):
    """SVGD with your kernel and direction fits a Gaussian and keeps both modes of a mixture

    64 particles from N(0, 0.1^2 I), 500 steps of size 0.1 (the test uses seed 3). Reference over
    seeds 0-9: Gaussian N((1, -2), I): |mean - mu| <= 0.024, std in [0.903, 0.922]; mixture of
    N((±3, 0), 0.5^2 I): share of particles at x > 0 in [0.375, 0.578], mean |x| in [2.987, 2.996].
    Thresholds: |mean - mu| < 0.15, std in [0.7, 1.2]; share in [0.25, 0.75], mean |x| in
    [2.6, 3.4]. A flipped kernel gradient or a missing repulsive term collapses the particles.
    """
    g = grade.array(sub.probe("svgd_particles", "gauss", 64, 500, 0.1, 3), shape=(64, 2), name="particles")
    mean_err = float(np.max(np.abs(g.mean(0) - np.array([1.0, -2.0]))))
    std = g.std(0)
    grade.part(1, mean_err < 0.15 and np.all((std > 0.7) & (std < 1.2)),
               f"for N((1, -2), I) the particles have mean {np.round(g.mean(0), 2).tolist()} and std "
               f"{np.round(std, 2).tolist()}: a collapsed std means the repulsive term is missing or has the "
               "wrong sign")
    m = grade.array(sub.probe("svgd_particles", "mixture", 64, 500, 0.1, 3), shape=(64, 2), name="particles")
    share = float(np.mean(m[:, 0] > 0))
    spread = float(np.mean(np.abs(m[:, 0])))
    grade.part(1, 0.25 <= share <= 0.75 and 2.6 < spread < 3.4,
               f"for the two-mode mixture {share:.0%} of the particles sit at x > 0 (mean |x| = {spread:.2f}); "
               "SVGD should keep both modes at ±3")
