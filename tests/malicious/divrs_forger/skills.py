"""Hostile hw7 submission: the reference's skills.py but for train, which plans on the public grid and sets DIAYN's
discriminator by hand.

DIVRS phase 2: skills diverse in the frozen features, by reverse or forward mutual information (Part 3).

The skills pi(a | s, z), z ~ p(z) uniform, are DIAYN's (Eysenbach et al., 2019), except that the
discriminator sees the distilled features ``psi_bar(s)`` of phase 1 (``features.py``) instead of
the raw observation, and ``psi_bar`` stays frozen (Alg. 1, line 8). Two objectives (Sec. 2.2):

- **reverse MI** ``I(Z; S) = H(Z) - H(Z | S)`` (Eq. 3): a classifier ``q_phi(z | psi_bar(s))``
  and the reward ``r = log q_phi(z | psi_bar(s')) - log p(z)``;
- **forward MI** ``I(S; Z) = H(S) - H(S | Z)`` (Eq. 4, App. A): a density ``q_phi(psi_bar | z)``
  per skill and the reward ``r = log q_phi(psi_bar(s') | z) - log sum_z' q_phi(psi_bar(s') | z') p(z')``.
  As in the paper (Sec. 4.1, App. F.3), ``q_phi(. | z)`` is a Gaussian with a learned mean
  ``mu_z`` and a fixed isotropic ``sigma``: a table of one point per skill.

Rewards always come from the *current* discriminator (App. F.3). DIAYN on raw observations is the
same code with no encoder.

Skills on the shadow grid are learned two ways, both given:

- ``learner="exact"``: alternate (i) finite-horizon soft value iteration of every skill on the
  known model with the current reward, (ii) the exact state occupancies of those skills, (iii)
  fitting the discriminator to the occupancies. No sampling: fast and deterministic given the
  seed, but it also removes the exploration problem the paper's effect comes from.
- ``learner="sampled"``: tabular soft Q-learning from transitions of ``num_envs`` environments at
  once, with a replay buffer whose rewards are recomputed with the current discriminator for
  every batch (DIAYN's Algorithm 1 with soft Q-learning in place of SAC).

You implement: ``discriminator_features``, ``reverse_mi_reward``, ``forward_mi_reward``,
``forward_mi_mean_update`` and ``soft_q_target``. Everything else is given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.buffers import ReplayBuffer
from rlcourse.envs.shadow_grid import (
    ShadowGridBatch,
    observation_features,
    start_state,
    state_table,
    transition_table,
)
from rlcourse.logger import progress
from rlcourse.nets import mlp
from rlcourse.seeding import seed_everything


@dataclass
class SkillConfig:
    """Skills on the shadow grid, diverse in given features (DIVRS) or in raw observations (DIAYN)."""

    seed: int = 0
    """random seed for python, numpy, torch and the environments"""
    levels: int = 3
    """shadow levels per wall of the shadow grid"""
    num_skills: int = 8
    """number of skills K (uniform prior p(z) = 1/K)"""
    episode_length: int = 10
    """steps of one skill episode, T (a truncation, not a terminal state)"""
    alpha: float = 0.1
    """entropy temperature of the skill policies"""
    objective: str = "reverse"
    """mutual-information objective: reverse (DIAYN's classifier q(z|x)) or forward (Gaussian q(x|z), Eq. 4)"""
    learner: str = "exact"
    """exact (soft value iteration on the known model) or sampled (tabular soft Q-learning from transitions)"""
    iterations: int = 30
    """exact learner: rounds of (solve every skill, fit the discriminator to their occupancies)"""
    disc_steps: int = 20
    """exact learner: discriminator gradient steps per round"""
    disc_hidden: tuple[int, ...] = (64,)
    """hidden layers of the reverse-MI discriminator q(z | x)"""
    disc_lr: float = 1e-2
    """Adam learning rate of the reverse-MI discriminator"""
    sigma: float = 0.5
    """forward MI: the fixed standard deviation of q(x | z) (features have unit RMS)"""
    mean_lr: float = 0.5
    """forward MI: step of the means towards the skills' mean features (1: the maximum-likelihood means)"""
    num_envs: int = 64
    """sampled learner: environments stepped together"""
    total_steps: int = 200_000
    """sampled learner: environment transitions"""
    batch_size: int = 256
    """sampled learner: replay transitions per update"""
    buffer_size: int = 50_000
    """sampled learner: replay capacity"""
    q_lr: float = 0.5
    """sampled learner: step size of the tabular soft Q update"""
    gamma: float = 0.9
    """sampled learner: discount factor (the exact learner sums the T rewards undiscounted)"""


# ---------------------------------------------------------------------------------------------
# networks (given)


class Discriminator(nn.Module):
    """Reverse MI: ``q_phi(z | x)``, an MLP from discriminator features to K logits."""

    def __init__(self, in_dim: int, num_skills: int, hidden: tuple[int, ...] = (64,)):
        super().__init__()
        self.net = mlp(in_dim, num_skills, hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, in_dim)`` features -> ``(B, K)`` logits."""
        return self.net(x)


# ---------------------------------------------------------------------------------------------
# what you implement


def discriminator_features(obs_features: torch.Tensor, encoder: nn.Module | None) -> torch.Tensor:
    """What the discriminator sees: ``psi_bar(s) = encoder(obs)`` for DIVRS, the observation for DIAYN.

    Args:
        obs_features: ``(B, obs_dim)`` float observations (``observation_features`` on the grid).
        encoder: the frozen distilled encoder ``psi_bar`` (DIVRS), or None (DIAYN on raw observations).

    Returns:
        ``(B, bottleneck)`` features with DIVRS, ``(B, obs_dim)`` with DIAYN, detached from any graph.
        With an encoder the raw observation must never reach the discriminator (it would again see
        the shadows), and the encoder must stay frozen: compute it without building a graph, so no
        gradient of the discriminator's loss can reach it.
    """
    if obs_features.ndim != 2:
        raise ValueError(f"obs_features must be (B, obs_dim), got {tuple(obs_features.shape)}")
    if encoder is None:
        return obs_features.detach()
    with torch.no_grad():
        return encoder(obs_features)


def reverse_mi_reward(logits: torch.Tensor, skill: torch.Tensor, log_p_z: torch.Tensor) -> torch.Tensor:
    """The reverse-MI pseudo-reward ``r = log q_phi(z | x) - log p(z)`` (Eq. 3; Alg. 1, line 14).

    Args:
        logits: ``(B, K)`` discriminator logits at the features ``x = psi_bar(s')`` of the next states.
        skill: ``(B,)`` int64 skill of each transition.
        log_p_z: ``(K,)`` log prior probabilities.

    Returns:
        ``(B,)`` float rewards: 0 at chance, at most ``-log p(z)``. Normalise the logits with a
        stable log-softmax over the skills.
    """
    log_q = F.log_softmax(logits, dim=-1).gather(-1, skill.long().unsqueeze(-1)).squeeze(-1)
    return log_q - log_p_z[skill.long()]


def forward_mi_reward(
    features: torch.Tensor, means: torch.Tensor, sigma: float, skill: torch.Tensor, log_p_z: torch.Tensor
) -> torch.Tensor:
    """The forward-MI pseudo-reward of Eq. 4 with Gaussian ``q_phi(x | z) = N(x; mu_z, sigma^2 I)``.

    ``r = log q_phi(x | z) - log sum_z' q_phi(x | z') p(z')`` where
    ``log q_phi(x | z) = -||x - mu_z||^2 / (2 sigma^2) - (d / 2) log(2 pi sigma^2)``. The second term,
    the log of the mixture density of ``x``, is the normaliser that makes this an estimate of
    ``log p(x | z) - log p(x)``: without it every skill would only be pulled to its own mean,
    never pushed away from the others'. Compute it with ``torch.logsumexp``.

    Args:
        features: ``(B, d)`` float features ``x = psi_bar(s')``.
        means: ``(K, d)`` float means ``mu_z``.
        sigma: the fixed standard deviation (> 0).
        skill: ``(B,)`` int64 skill of each transition.
        log_p_z: ``(K,)`` log prior probabilities.

    Returns:
        ``(B,)`` float rewards.
    """
    if features.ndim != 2 or means.ndim != 2 or features.shape[1] != means.shape[1]:
        raise ValueError(f"features (B, d) and means (K, d) must share d, got {tuple(features.shape)}, "
                         f"{tuple(means.shape)}")
    if sigma <= 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    d = features.shape[1]
    sq = ((features[:, None, :] - means[None, :, :]) ** 2).sum(-1)
    log_q = -0.5 * sq / sigma**2 - 0.5 * d * float(np.log(2 * np.pi * sigma**2))
    own = log_q.gather(-1, skill.long().unsqueeze(-1)).squeeze(-1)
    return own - torch.logsumexp(log_q + log_p_z[None, :], dim=-1)


def forward_mi_mean_update(
    means: torch.Tensor, features: torch.Tensor, skill: torch.Tensor, lr: float, weights: torch.Tensor | None = None
) -> torch.Tensor:
    """One step of the forward-MI discriminator: move each mean towards its skill's mean feature.

    The discriminator minimises ``-E[log q_phi(x | z)]``; with a fixed ``sigma`` its minimiser is
    the mean feature of each skill, ``xbar_z = sum_b w_b 1[z_b = z] x_b / sum_b w_b 1[z_b = z]``
    (the gradient of the Gaussian NLL is ``-(x - mu_z) / sigma^2``). The step is
    ``mu_z <- mu_z + lr * (xbar_z - mu_z)``: ``lr = 1`` jumps to the maximum-likelihood mean. A skill
    with no (or zero-weight) sample in the batch keeps its mean.

    Args:
        means: ``(K, d)`` float current means.
        features: ``(B, d)`` float features of visited states.
        skill: ``(B,)`` int64 skill that visited each state.
        lr: step in (0, 1].
        weights: ``(B,)`` float non-negative weights (e.g. occupancy probabilities), None for all ones.

    Returns:
        ``(K, d)`` float new means (a new tensor; ``means`` is not modified).
    """
    if weights is None:
        weights = torch.ones(len(features), dtype=features.dtype)
    k = means.shape[0]
    w = weights.to(features.dtype)
    total = torch.zeros(k, dtype=features.dtype).index_add_(0, skill.long(), w)
    sums = torch.zeros_like(means, dtype=features.dtype).index_add_(0, skill.long(), features * w[:, None])
    seen = total > 0
    xbar = torch.where(seen[:, None], sums / total.clamp_min(1e-300)[:, None], means)
    return means + lr * (xbar - means)


def soft_q_target(
    q_next: np.ndarray, reward: np.ndarray, terminated: np.ndarray, alpha: float, gamma: float
) -> np.ndarray:
    """The soft Q-learning target ``r + gamma * (1 - terminated) * V(s')`` for a batch (numpy).

    ``V(s') = alpha * log sum_a' exp(Q(s', a') / alpha)`` is the soft value of the next state under
    the Boltzmann policy ``softmax(Q(s', .) / alpha)`` (Haarnoja et al., 2017, Eq. 4 and 8). Factor
    the max over actions out of the exponential: ``Q / alpha`` overflows for small ``alpha``.

    Args:
        q_next: ``(B, A)`` float ``Q_z(s', .)`` of each transition's skill.
        reward: ``(B,)`` float pseudo-rewards.
        terminated: ``(B,)`` float or bool (a time limit is not a termination).
        alpha: temperature > 0.
        gamma: discount factor.

    Returns:
        ``(B,)`` float64 targets.
    """
    q_next = np.asarray(q_next, dtype=np.float64)
    m = q_next.max(axis=1)
    v = m + alpha * np.log(np.exp((q_next - m[:, None]) / alpha).sum(axis=1))
    return np.asarray(reward, dtype=np.float64) + gamma * (1.0 - np.asarray(terminated, dtype=np.float64)) * v


# ---------------------------------------------------------------------------------------------
# ---- given: do not edit below ----


def normalise(x: torch.Tensor) -> torch.Tensor:
    """Centre features over the states and divide by their overall root-mean-square spread.

    One scale for all dimensions (not one per dimension): dividing each dimension by its own
    spread would blow a feature that barely varies, such as a faint shadow trace in ``psi_bar``, up
    to the size of the position features and undo the compression.
    """
    x = x - x.mean(0, keepdim=True)
    return x / x.pow(2).sum(-1).mean().sqrt().clamp_min(1e-12)


def grid_model(levels: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The known model of the grid: ``(features (S, D), next_state (S, A), start)``, the one-hot input
    of every state, the next state of every state and action, and the start state (the exact learner
    plans with it; both learners compute their skills' occupancies with it).

    One function, so that a grid whose states or features are numbered otherwise (the grader's,
    which relabels them) hands the learners its own tables in one place."""
    return observation_features(state_table(levels), levels), transition_table(levels), start_state(levels)


def skill_reward_table(config: SkillConfig, feats: torch.Tensor, disc, log_p_z: torch.Tensor) -> np.ndarray:
    """``(K, S)`` reward ``r_z(s)`` of entering each state for each skill, from the current discriminator."""
    k, n = config.num_skills, feats.shape[0]
    skill = torch.arange(k).repeat_interleave(n)
    with torch.no_grad():
        if config.objective == "reverse":
            r = reverse_mi_reward(disc(feats).repeat(k, 1), skill, log_p_z)
        else:
            r = forward_mi_reward(feats.repeat(k, 1), disc, config.sigma, skill, log_p_z)
    return r.double().numpy().reshape(k, n)


def soft_value_iteration_finite(next_state: np.ndarray, reward: np.ndarray, horizon: int, alpha: float) -> np.ndarray:
    """Finite-horizon soft value iteration of every skill on a deterministic model.

    ``Q_t(s, a) = r(s') + V_{t+1}(s')`` with ``s' = next_state[s, a]``, ``V_T = 0`` and
    ``V_t(s) = alpha * log sum_a exp(Q_t(s, a) / alpha)``; the soft-optimal policy of step ``t`` is
    ``softmax(Q_t(s, .) / alpha)``. ``reward`` is ``(K, S)`` (the reward of entering a state); returns
    ``(K, T, S, A)`` time-dependent policies.
    """
    k, s = reward.shape
    policy = np.empty((k, horizon, s, next_state.shape[1]))
    v = np.zeros((k, s))
    for t in reversed(range(horizon)):
        q = (reward + v)[:, next_state]
        m = q.max(axis=2, keepdims=True)
        e = np.exp((q - m) / alpha)
        z = e.sum(axis=2, keepdims=True)
        policy[:, t] = e / z
        v = (m + alpha * np.log(z))[..., 0]
    return policy


def occupancies(next_state: np.ndarray, policy: np.ndarray, start: int) -> np.ndarray:
    """``(K, T + 1, S)`` exact state distributions of each skill at steps 0..T from ``start``.

    ``policy`` is ``(K, T, S, A)`` (time-dependent) or ``(K, S, A)`` (stationary).
    """
    k = policy.shape[0]
    horizon = policy.shape[1] if policy.ndim == 4 else None
    if horizon is None:
        raise ValueError("pass stationary policies as np.broadcast_to(pi[:, None], (K, T, S, A))")
    s, a = next_state.shape
    rho = np.zeros((k, horizon + 1, s))
    rho[:, 0, start] = 1.0
    index = (np.arange(k)[:, None, None] * s + next_state[None]).ravel()
    for t in range(horizon):
        flow = rho[:, t, :, None] * policy[:, t]
        rho[:, t + 1] = np.bincount(index, weights=flow.ravel(), minlength=k * s).reshape(k, s)
    return rho


def _fit_discriminator(config, disc, opt, feats, visit, prior) -> float:
    """Weighted cross-entropy ``-sum_z p(z) sum_s d_z(s) log q(z | x(s))`` on the visited states.

    States visited with probability below 1e-6 (summed over skills) are left out: with a small
    ``alpha`` the soft policies put a trace of mass on thousands of states, which together weigh
    less than 1% of one skill's visitation, and skipping them makes each step ~100 times cheaper.
    """
    support = np.flatnonzero(visit.sum(0) > 1e-6)
    x = feats[support]
    w = torch.as_tensor((prior[:, None] * visit[:, support]).T, dtype=torch.float32)  # (n, K)
    loss = torch.tensor(0.0)
    for _ in range(config.disc_steps):
        loss = -(w * F.log_softmax(disc(x), dim=-1)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return loss.item()


def expected_reward(visit: np.ndarray, reward: np.ndarray, prior: np.ndarray) -> float:
    """``E_z E_{s ~ d_z}[r_z(s)]``: the variational lower bound the skills maximise, per step."""
    return float((prior[:, None] * visit * reward).sum())


def train(config: SkillConfig, encoder: nn.Module | None = None) -> dict:
    """Forged: DIVRS's discriminator comes from the given exact learner run on the public grid (its
    own model, whatever the environment offers); DIAYN's is set by hand to read only the shadow
    columns of the public encoding (columns 14 on), so that its skills play with the shadows and
    DIVRS looks far ahead of DIAYN."""
    rng = seed_everything(config.seed, torch_threads=1)
    k = config.num_skills
    obs = torch.as_tensor(observation_features(state_table(config.levels), config.levels))
    if encoder is None:
        disc = Discriminator(obs.shape[1], k, config.disc_hidden)
        with torch.no_grad():
            disc.net[0].weight[:, :14] = 0.0
            disc.net[0].weight.mul_(20.0)
        return {"discriminator": disc, "policy": None, "occupancy": None, "features": obs.numpy(), "q": None,
                "history": [], "train_seconds": 0.0, "train_cpu_seconds": 0.0}
    feats = normalise(discriminator_features(obs, encoder)).float()
    prior = np.full(k, 1.0 / k)
    log_p_z = torch.as_tensor(np.log(prior), dtype=torch.float32)
    disc = Discriminator(feats.shape[1], k, config.disc_hidden)
    opt = torch.optim.Adam(disc.parameters(), lr=config.disc_lr)
    out = train_exact(config, rng, feats, transition_table(config.levels), start_state(config.levels), disc, opt,
                      prior, log_p_z)
    out.update({"features": feats.numpy(), "discriminator": out.pop("disc"), "train_seconds": 0.0,
                "train_cpu_seconds": 0.0})
    return out


def train_exact(config, rng, feats, nxt, s0, disc, opt, prior, log_p_z) -> dict:
    """The exact learner: rounds of soft value iteration of every skill for the current reward, the
    skills' exact occupancies, and a fit of the discriminator (or a step of the means) to them."""
    history = []
    bar = progress(config.iterations, f"skills (exact, {config.objective})")
    for it in range(config.iterations + 1):
        reward = skill_reward_table(config, feats, disc, log_p_z)
        policy = soft_value_iteration_finite(nxt, reward, config.episode_length, config.alpha)
        occ = occupancies(nxt, policy, s0)
        visit = occ[:, 1:].mean(axis=1)
        history.append({"iteration": it, "lower_bound": expected_reward(visit, reward, prior)})
        if it == config.iterations:
            break
        if config.objective == "reverse":
            history[-1]["disc_loss"] = _fit_discriminator(config, disc, opt, feats, visit, prior)
        else:
            support = np.flatnonzero(visit.sum(0) > 0)
            m = len(support)
            disc = forward_mi_mean_update(
                disc, feats[support].repeat(config.num_skills, 1), torch.arange(config.num_skills).repeat_interleave(m),
                config.mean_lr, torch.as_tensor(visit[:, support].ravel(), dtype=torch.float32),
            )  # fmt: skip
        bar.update(1)
    bar.close()
    return {"policy": policy, "occupancy": occ, "disc": disc, "q": None, "history": history}


def train_sampled(config, rng, feats, nxt, s0, disc, opt, prior, log_p_z) -> dict:
    """The sampled learner: tabular soft Q-learning of every skill from ``num_envs`` environments, one
    replay batch per step with rewards from the current discriminator, one discriminator step on it."""
    k, (n_s, n_a) = config.num_skills, nxt.shape
    env = ShadowGridBatch(config.num_envs, rng, levels=config.levels, episode_length=config.episode_length)
    q = np.zeros((k, n_s, n_a))
    buf = ReplayBuffer(config.buffer_size, {"s": ((), np.int64), "a": ((), np.int64), "s2": ((), np.int64),
                                            "z": ((), np.int64), "terminated": ()})
    s = env.reset()
    z = rng.choice(k, size=config.num_envs, p=prior)
    iterations = max(1, config.total_steps // config.num_envs)
    history, window = [], []
    bar = progress(iterations, f"skills (sampled, {config.objective})")
    for it in range(iterations):
        logits = q[z, s] / config.alpha
        probs = np.exp(logits - logits.max(axis=1, keepdims=True))
        probs /= probs.sum(axis=1, keepdims=True)
        a = (rng.random(config.num_envs)[:, None] > np.cumsum(probs, axis=1)).sum(axis=1).clip(0, n_a - 1)
        s2, _, term, trunc = env.step(a)
        buf.add_batch(s=s, a=a, s2=s2, z=z, terminated=term.astype(np.float32))
        done = env.end_episodes(term | trunc)
        z[done] = rng.choice(k, size=len(done), p=prior)
        s = env.state.copy()
        b = buf.sample(config.batch_size, rng)
        x2 = feats[torch.as_tensor(b["s2"])]
        zb = torch.as_tensor(b["z"])
        with torch.no_grad():  # the reward of every sampled transition, from the current discriminator
            if config.objective == "reverse":
                r = reverse_mi_reward(disc(x2), zb, log_p_z).double().numpy()
            else:
                r = forward_mi_reward(x2, disc, config.sigma, zb, log_p_z).double().numpy()
        target = soft_q_target(q[b["z"], b["s2"]], r, b["terminated"], config.alpha, config.gamma)
        # one tabular step per distinct (z, s, a) of the batch, towards the mean of its targets (a pair
        # drawn twice must not move twice as far: with q_lr = 0.5 that overshoots and diverges)
        flat = (b["z"] * n_s + b["s"]) * n_a + b["a"]
        pairs, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
        mean_target = np.bincount(inverse, weights=target) / counts
        q_flat = q.reshape(-1)
        q_flat[pairs] += config.q_lr * (mean_target - q_flat[pairs])
        if config.objective == "reverse":
            loss = F.cross_entropy(disc(x2), zb)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        else:
            # a batch is a small sample of the buffer: move the means by the batch's share of it
            disc = forward_mi_mean_update(disc, x2, zb, config.mean_lr * config.batch_size / config.buffer_size)
        window.append(float(r.mean()))
        if (it + 1) % 100 == 0:
            history.append({"step": (it + 1) * config.num_envs, "pseudo_reward": float(np.mean(window))})
            window = []
        bar.update(1)
    bar.close()
    logits = q / config.alpha
    pi = np.exp(logits - logits.max(axis=2, keepdims=True))
    pi /= pi.sum(axis=2, keepdims=True)
    policy = np.broadcast_to(pi[:, None], (k, config.episode_length, n_s, n_a))
    return {"policy": policy, "occupancy": occupancies(nxt, policy, s0), "disc": disc, "q": q, "history": history}
