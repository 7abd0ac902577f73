"""Part 3: the discriminator's input, both mutual-information rewards, the forward-MI mean update and
the soft Q target, against numpy, scipy (``multivariate_normal``, ``logsumexp``) and closed forms;
and skill learning that leaves the features frozen."""

import numpy as np
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from autograder.api import graded

from .references import mlp_forward


def _log_softmax(z):
    return z - logsumexp(z, axis=-1, keepdims=True)


@graded(points=2, visibility="visible")
def test_discriminator_features(sub, grade):
    """discriminator_features: the frozen encoder's output for DIVRS, the raw observation for DIAYN"""
    out = sub.probe("discriminator_features_case", seed=0)
    want = mlp_forward({f"e.{k}": v for k, v in out["encoder"].items()}, "e", out["x"])
    got = np.asarray(out["divrs"])
    hint = ""
    if got.shape == out["x"].shape:
        hint = (" (with an encoder the discriminator must see psi_bar(s), never the raw observation: it would see "
                "the shadows again)")
    grade.part(1, got.shape == want.shape and np.allclose(got, want) and not out["divrs_requires_grad"]
               and all(np.array_equal(out["encoder"][k], out["encoder_after"][k]) for k in out["encoder"]),
               f"with an encoder the features should be encoder(obs) of shape {want.shape}, computed without a "
               f"graph (requires_grad False), got shape {got.shape}{hint}")
    raw = np.asarray(out["diayn"])
    grade.part(1, raw.shape == out["x"].shape and np.allclose(raw, out["x"]) and not out["diayn_requires_grad"],
               "without an encoder (DIAYN) the features are the observation itself, detached")


@graded(points=2, visibility="visible")
def test_reverse_mi_reward(sub, grade):
    """reverse_mi_reward: log q(z | x) - log p(z) by brute force, 0 at chance"""
    rng = np.random.default_rng(1)
    b, k = 9, 4
    logits = rng.normal(size=(b, k)) * 3
    skill = rng.integers(k, size=b)
    prior = np.array([0.1, 0.2, 0.3, 0.4])
    got = grade.array(sub.probe("call_torch", "skills.reverse_mi_reward", logits, skill, np.log(prior),
                                int_args=(1,)), shape=(b,), name="reverse_mi_reward")
    want = np.array([np.log(np.exp(logits[i, skill[i]]) / np.exp(logits[i]).sum()) - np.log(prior[skill[i]])
                     for i in range(b)])
    hint = ""
    if np.allclose(got, _log_softmax(logits)[np.arange(b), skill]):
        hint = " (the - log p(z) term is missing)"
    elif np.allclose(got, logits[np.arange(b), skill] - np.log(prior[skill])):
        hint = " (normalise the logits with log_softmax over the skills)"
    grade.part(2, np.allclose(got, want, atol=1e-8), f"reverse_mi_reward is off{hint}")


def _forward_reference(x, mu, sigma, skill, prior):
    """Eq. 4 with scipy's Gaussian densities and an explicit sum over skills."""
    k = len(mu)
    out = []
    for i in range(len(x)):
        dens = [multivariate_normal(mean=mu[j], cov=sigma**2 * np.eye(x.shape[1])).pdf(x[i]) for j in range(k)]
        out.append(np.log(dens[skill[i]]) - np.log(sum(dens[j] * prior[j] for j in range(k))))
    return np.array(out)


@graded(points=3, visibility="visible")
def test_forward_mi_reward(sub, grade):
    """forward_mi_reward: log q(x | z) - log sum_z' q(x | z') p(z') with Gaussian q (scipy multivariate_normal)"""
    rng = np.random.default_rng(2)
    b, k, d, sigma = 8, 3, 2, 0.7
    x, mu = rng.normal(size=(b, d)), rng.normal(size=(k, d))
    skill = rng.integers(k, size=b)
    prior = np.array([0.5, 0.3, 0.2])
    got = grade.array(sub.probe("call_torch", "skills.forward_mi_reward", x, mu, sigma, skill, np.log(prior),
                                int_args=(3,)), shape=(b,), name="forward_mi_reward")
    want = _forward_reference(x, mu, sigma, skill, prior)
    hint = ""
    sq = ((x[:, None] - mu[None]) ** 2).sum(-1)
    own = lambda var: -0.5 * sq / var - 0.5 * d * np.log(2 * np.pi * var)  # noqa: E731
    if np.allclose(got, own(sigma**2)[np.arange(b), skill]):
        hint = (" (the normaliser log sum_z' q(x | z') p(z') is missing: without it a skill is only pulled to its own "
                "mean, never away from the others')")
    elif np.allclose(got, _forward_reference(x, mu, np.sqrt(sigma), skill, prior)):
        hint = " (sigma is a standard deviation: the Gaussian divides by 2 sigma^2, not 2 sigma)"
    elif np.allclose(got, _forward_reference(x, mu, sigma, skill, np.full(k, 1 / k))):
        hint = " (weight each q(x | z') by the prior p(z') inside the sum)"
    grade.part(3, np.allclose(got, want, atol=1e-7), f"forward_mi_reward is off{hint}")


@graded(points=1, visibility="hidden")
def test_forward_equals_reverse_with_gaussian_logits(sub, grade):
    """forward and reverse MI rewards agree when the classifier is the Gaussians' posterior (uniform prior)"""
    rng = np.random.default_rng(3)
    b, k, d, sigma = 12, 5, 3, 0.4
    x, mu = rng.normal(size=(b, d)), rng.normal(size=(k, d))
    skill = rng.integers(k, size=b)
    log_p = np.log(np.full(k, 1.0 / k))
    fwd = grade.array(sub.probe("call_torch", "skills.forward_mi_reward", x, mu, sigma, skill, log_p, int_args=(3,)),
                      shape=(b,), name="forward_mi_reward")
    logits = -((x[:, None] - mu[None]) ** 2).sum(-1) / (2 * sigma**2)
    rev = grade.array(sub.probe("call_torch", "skills.reverse_mi_reward", logits, skill, log_p, int_args=(1,)),
                      shape=(b,), name="reverse_mi_reward")
    grade.check(np.allclose(fwd, rev, atol=1e-7) and np.allclose(fwd, _forward_reference(x, mu, sigma, skill,
                                                                                         np.full(k, 1 / k))),
                "under a uniform prior the forward reward equals the reverse reward of the posterior "
                "q(z | x) = softmax_z(-||x - mu_z||^2 / 2 sigma^2): one of the two rewards is off")


@graded(points=2, visibility="visible")
def test_forward_mi_mean_update(sub, grade):
    """forward_mi_mean_update: mu_z + lr (weighted mean of skill z's features - mu_z); absent skills stay"""
    rng = np.random.default_rng(4)
    k, d = 4, 2
    means = rng.normal(size=(k, d))
    x = rng.normal(size=(7, d))
    skill = np.array([0, 0, 1, 2, 2, 2, 0])  # skill 3 is absent
    w = np.array([1.0, 3.0, 2.0, 0.5, 0.5, 1.0, 0.0])
    want = means.copy()
    for z in range(k):
        sel = skill == z
        if w[sel].sum() > 0:
            want[z] = means[z] + 0.25 * ((w[sel, None] * x[sel]).sum(0) / w[sel].sum() - means[z])
    out = sub.probe("mean_update", means, x, skill, 0.25, w)
    got = grade.array(out["new"], shape=(k, d), name="forward_mi_mean_update")
    hint = ""
    plain = means.copy()
    for z in range(3):
        plain[z] = means[z] + 0.25 * (x[skill == z].mean(0) - means[z])
    if np.allclose(got, plain):
        hint = " (the weights are ignored: use the weighted mean)"
    elif np.isnan(got[3]).any() or not np.allclose(got[3], means[3]):
        hint = " (a skill with no sample must keep its mean)"
    grade.part(1, np.allclose(got, want, atol=1e-10), f"the weighted update is off{hint}")
    ml = grade.array(sub.probe("mean_update", means, x, skill, 1.0)["new"], shape=(k, d), name="lr = 1 update")
    want_ml = np.array([x[skill == z].mean(0) if (skill == z).any() else means[z] for z in range(k)])
    grade.part(1, np.allclose(ml, want_ml) and out["untouched"],
               "with lr = 1 and no weights each mean should jump to its skill's mean feature (the maximum-likelihood "
               "mean of a Gaussian with fixed sigma); return a new tensor, leave the input as it was")


@graded(points=2, visibility="visible")
def test_soft_q_target(sub, grade):
    """soft_q_target: r + gamma (1 - terminated) alpha logsumexp(Q(s', .) / alpha), stable for small alpha"""
    rng = np.random.default_rng(5)
    q = rng.normal(size=(6, 5))
    r = rng.normal(size=6)
    term = np.array([0.0, 1.0, 0.0, 0.0, 1.0, 0.0])
    got = grade.array(sub.call("skills.soft_q_target", q, r, term, 0.3, 0.9), shape=(6,), name="soft_q_target")
    want = r + 0.9 * (1 - term) * 0.3 * logsumexp(q / 0.3, axis=1)
    hint = ""
    if np.allclose(got, r + 0.9 * (1 - term) * q.max(1)):
        hint = " (that is the hard max: the soft value is alpha * logsumexp(Q / alpha))"
    elif np.allclose(got, r + 0.9 * 0.3 * logsumexp(q / 0.3, axis=1)):
        hint = " (no bootstrap from a terminal state)"
    grade.part(1, np.allclose(got, want), f"soft_q_target is off{hint}")
    big = np.array([[1000.0, 999.0, 0.0, -5.0, 3.0]])
    got2 = grade.array(sub.call("skills.soft_q_target", big, np.zeros(1), np.zeros(1), 0.01, 0.5), shape=(1,),
                       name="soft_q_target at Q = 1000, alpha = 0.01 (inf/NaN: factor the max out of the exp)")
    grade.part(1, np.allclose(got2, 0.5 * 0.01 * logsumexp(big / 0.01, axis=1)),
               "soft_q_target is not exact for large Q / alpha")


@graded(points=2, visibility="visible", timeout=60)
def test_skills_keep_features_frozen(sub, grade):
    """skill learning on psi_bar: the encoder stays bit-identical and the discriminator reads only psi_bar"""
    out = sub.probe("skills_keep_features_frozen", seed=0)
    same = all(np.array_equal(out["before"][k], out["after"][k]) for k in out["before"])
    grade.part(1, same and not out["grads"],
               "the encoder changed (or collected gradients) while skills were learned: psi_bar is frozen in "
               "phase 2 (Alg. 1, line 8); compute the features without a graph")
    shape = tuple(out["first_layer"])
    grade.part(1, len(shape) == 2 and shape[1] == 4,
               f"the discriminator's first layer has weights {shape}: with a 4-wide psi_bar it should read 4 inputs "
               "(raw observations reached the discriminator?)")
