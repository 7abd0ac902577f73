"""DADS: Dynamics-Aware Unsupervised Discovery of Skills (Sharma, Gu, Levine, Kumar, Hausman, ICLR 2020).

DIAYN (hw3) asks that a skill's *states* identify it. DADS asks that a skill's *transitions* be
predictable given the skill and diverse across skills, by maximising the conditional mutual
information between the next state and the skill,

    I(s'; z | s) = H(s' | s) - H(s' | s, z)                                        (Eq. 1-2)

A learned *skill-dynamics* model q_phi(s' | s, z) bounds it from below,

    I(s'; z | s) >= E[ log q_phi(s' | s, z) - log p(s' | s) ],   p(s' | s) = E_{z~p(z)} p(s' | s, z)

and two players raise the bound (Algorithm 1):

- the model, by maximum likelihood: minimise -E[log q_phi(s' | s, z)]              (Eq. 5)
- the skill policy pi(a | s, z), by SAC on the intrinsic reward that replaces the intractable
  marginal p(s' | s) by an average of the model over L other skills z_i ~ p(z). The paper writes

      r_z(s, a, s') = log q_phi(s' | s, z) - log (1/L) sum_i q_phi(s' | s, z_i)           (Eq. 6)

  and the official code computes it with the own skill in the average, L + 1 terms in all, and the
  log-ratios clipped so that exp() cannot overflow:

      r = log(L + 1) - log(1 + sum_i exp(clip(log q(.|z_i) - log q(.|z), -50, 50)))

  (``compute_dads_reward`` in ``unsupervised_skill_learning/dads_agent.py``). It is at most
  log(L + 1), reached when no other skill explains the transition, and 0 when all skills do.

What the model predicts, as in the official code: the *change* Delta = o(s') - o(s) of an
observation restriction o (the x-y position of the body under the "x-y prior"), from an input
s~ = o(s) without the global coordinates (so with the x-y prior the input is z alone: a skill
must mean the same displacement everywhere). q_phi is a mixture of C = 4 Gaussians with fixed
unit variance in *standardised* target units; inputs and targets are standardised by running
statistics (``rlcourse.normalization.RunningNorm``).

You implement, in this file: ``sample_skills``, ``alternative_skills``, ``mixture_log_prob``,
``skill_dynamics_loss``, ``dads_reward``, ``importance_weight``, ``dynamics_io``,
``compute_dads_reward`` and ``dads_update``. The network and the predictor are given. Planning
with the learned model is in ``planning.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.nets import as_tensor, mlp
from rlcourse.normalization import RunningNorm


@dataclass
class DADSConfig:
    """What DADS adds to a skill-conditioned SAC run: the skill space, the model, the reward."""

    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    skill_dim: int = 2
    """D: the dimension of continuous z, or the number K of discrete (one-hot) skills"""
    discrete: bool = False
    """discrete one-hot skills, uniform over K = skill_dim, instead of continuous z ~ U(-1, 1)^D"""
    prior_samples: int = 100
    """L: prior draws z_i per transition in the reward's denominator (continuous skills; discrete
    skills always use the K - 1 other skills)"""
    num_components: int = 4
    """C: Gaussian components of the skill-dynamics mixture (fixed unit variance)"""
    dynamics_hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of the skill-dynamics network"""
    dynamics_lr: float = 3e-4
    """Adam learning rate of the skill-dynamics network"""
    norm_refresh_every: int = 100
    """refresh the model's input/target standardisation every this many environment steps"""
    obs_dims: tuple[int, ...] | None = (0, 1)
    """state indices of o(s), the part of the state whose change Delta the model predicts
    (the x-y prior by default; None: the whole state)"""
    coord_dims: tuple[int, ...] = (0, 1)
    """state indices of global coordinates, kept out of the model's input s~"""
    is_clip_eps: float | None = None
    """off-policy correction: weight the model's loss by clip(pi/pi_old, 1/eps, eps) when > 1
    (10 in the official off-policy configs); None: no weights"""


# ---------------------------------------------------------------------------------------------
# networks (given)


class SkillAgent(Protocol):
    """What ``dads_update`` needs of the skill policy's learner (``rlcourse.agents.sac.SACAgent``)."""

    def update(self, batch: dict) -> dict[str, float]:
        """One SAC step on a batch of numpy arrays / tensors; returns diagnostics."""
        ...

    def log_prob(self, obs: np.ndarray, action: np.ndarray) -> torch.Tensor:
        """log pi(a | s) (B,) of stored actions under the current policy (for ``importance_weight``)."""
        ...


class SkillDynamics(nn.Module):
    """q_phi(Delta | s~, z): a mixture of C unit-variance Gaussians over standardised Delta.

    Args:
        input_dim: size of s~ (0 under the x-y prior: the model then sees z alone).
        skill_dim: D.
        target_dim: size of Delta = o(s') - o(s).
        num_components: C.
        hidden: hidden layer sizes of the MLP.
        refresh_every: how often (in ``observe`` calls) the standardisation is refreshed.

    ``in_norm`` standardises s~ before the network; ``out_norm`` standardises Delta, and the mixture
    lives in those standardised units. Their statistics are buffers: ``state_dict()`` has them.
    """

    def __init__(
        self,
        input_dim: int,
        skill_dim: int,
        target_dim: int,
        num_components: int = 4,
        hidden: tuple[int, ...] = (128, 128),
        refresh_every: int = 1,
    ):
        super().__init__()
        self.input_dim, self.skill_dim, self.target_dim = int(input_dim), int(skill_dim), int(target_dim)
        self.num_components = int(num_components)
        self.in_norm = RunningNorm(input_dim, refresh_every)
        self.out_norm = RunningNorm(target_dim, refresh_every)
        self.net = mlp(input_dim + skill_dim, num_components * (1 + target_dim), hidden)

    def forward(self, s_tilde: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, input_dim) and (B, D) -> mixture ``logits`` (B, C) and ``means`` (B, C, target_dim),
        the means in standardised target units."""
        x = torch.cat([self.in_norm.normalize(s_tilde), z], dim=-1)
        out = self.net(x)
        c = self.num_components
        return out[..., :c], out[..., c:].reshape(*out.shape[:-1], c, self.target_dim)

    def normalize_target(self, delta: torch.Tensor) -> torch.Tensor:
        """Delta in the model's standardised units."""
        return self.out_norm.normalize(delta)

    def log_prob(self, s_tilde: torch.Tensor, z: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        """log q_phi(Delta | s~, z) per row (B,), in standardised units (your ``mixture_log_prob``)."""
        logits, means = self(s_tilde, z)
        return mixture_log_prob(logits, means, self.normalize_target(delta))

    @torch.no_grad()
    def observe(self, s_tilde: np.ndarray | torch.Tensor, delta: np.ndarray | torch.Tensor) -> None:
        """Add collected (s~, Delta) rows to the running standardisation statistics."""
        self.in_norm.update(s_tilde)
        self.out_norm.update(delta)

    @torch.no_grad()
    def predict_delta(self, s_tilde: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The mixture's mean of Delta in the environment's units (what the planner simulates)."""
        logits, means = self(s_tilde, z)
        mean = (F.softmax(logits, dim=-1).unsqueeze(-1) * means).sum(-2)
        return self.out_norm.denormalize(mean)


Predictor = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``predict(o, z) -> o'``: a skill-dynamics model on numpy batches (N, d) and (N, D)"""


def make_predictor(model: SkillDynamics, input_positions: Sequence[int]) -> Predictor:
    """The model as the planner sees it: ``predict(o, z) -> o'`` on numpy batches.

    ``o`` (N, target_dim) is o(s); ``input_positions`` are the positions *within o* that form s~
    (empty under the x-y prior). The prediction is o + E_q[Delta], in the environment's units.
    """
    positions = list(input_positions)

    def predict(o: np.ndarray, z: np.ndarray) -> np.ndarray:
        o_t = as_tensor(np.asarray(o, dtype=np.float32))
        z_t = as_tensor(np.asarray(z, dtype=np.float32))
        delta = model.predict_delta(o_t[:, positions], z_t)
        return np.asarray(o, dtype=np.float64) + delta.double().numpy()

    return predict


# ---------------------------------------------------------------------------------------------
# what you implement: the skill prior


def sample_skills(rng: np.random.Generator, n: int, skill_dim: int, discrete: bool) -> np.ndarray:
    """Draw ``n`` skills z ~ p(z) using only ``rng``; returns an (n, skill_dim) float32 array.

    - ``discrete``: K = ``skill_dim`` skills, uniform; each row is the one-hot vector of its skill.
    - continuous: z ~ U(-1, 1)^D, D = ``skill_dim``, each coordinate independent.

    A skill is drawn once per episode and held fixed (Algorithm 1); the reward also uses prior
    draws (``alternative_skills``).
    """
    if n < 0 or skill_dim < 1:
        raise ValueError(f"need n >= 0 and skill_dim >= 1, got n={n}, skill_dim={skill_dim}")
    raise NotImplementedError(
        "TODO(student): one-hot rows of uniform indices (rng.integers), or rng.uniform(-1, 1) of shape (n, D)"
    )


def alternative_skills(rng: np.random.Generator, skill: np.ndarray, discrete: bool, num_samples: int) -> np.ndarray:
    """The skills z_1..z_L of the reward's denominator for each transition: (L, B, D) float32.

    Args:
        rng: the Generator for continuous draws.
        skill: (B, D) the skills of the transitions (one-hot rows when ``discrete``).
        discrete: one-hot skills.
        num_samples: L for continuous skills.

    - discrete: exactly the *other* K - 1 skills of each transition (L = K - 1, ``num_samples`` is
      ignored), so that with the own skill the denominator sums over every skill once: the exact
      marginal p(s' | s) = (1/K) sum_j q(s' | s, z_j) under the uniform prior.
    - continuous: L = ``num_samples`` fresh prior draws per transition, U(-1, 1)^D, independent
      of ``skill`` and of each other.
    """
    skill = np.asarray(skill, dtype=np.float32)
    if skill.ndim != 2:
        raise ValueError(f"skill must be (B, D), got shape {skill.shape}")
    raise NotImplementedError(
        "TODO(student): discrete: one-hots of (own index + 1..K-1) mod K; continuous: (L, B, D) prior draws"
    )


# ---------------------------------------------------------------------------------------------
# what you implement: the skill-dynamics likelihood and the intrinsic reward

#: log(2 pi), the Gaussian's normalising constant per dimension
LOG_2PI = math.log(2 * math.pi)


def mixture_log_prob(logits: torch.Tensor, means: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """log sum_c pi_c N(y; mu_c, I): the log-density of a unit-variance Gaussian mixture.

    Args:
        logits: (B, C) unnormalised mixture weights, pi = softmax(logits).
        means: (B, C, d) component means mu_c.
        target: (B, d) the point y (standardised Delta).

    Returns (B,) in the input's dtype. Work in log space throughout: it must stay finite for
    logits of +-80 and ||y - mu|| = 40 in float32, where softmax and exp() underflow or overflow.
    """
    if logits.ndim != 2 or means.ndim != 3 or target.ndim != 2:
        raise ValueError(
            f"expected logits (B, C), means (B, C, d), target (B, d); got {tuple(logits.shape)}, "
            f"{tuple(means.shape)}, {tuple(target.shape)}"
        )
    if means.shape[:2] != logits.shape or (means.shape[0], means.shape[2]) != tuple(target.shape):
        raise ValueError(
            f"shapes disagree: logits {tuple(logits.shape)}, means {tuple(means.shape)}, target {tuple(target.shape)}"
        )
    raise NotImplementedError(
        "TODO(student): logsumexp over c of log_softmax(logits) - ||y - mu_c||^2 / 2, minus (d/2) log(2 pi)"
    )


def skill_dynamics_loss(log_prob: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """The model's loss -E[w log q_phi(Delta | s~, z)] (Eq. 5), a scalar.

    ``log_prob`` (B,); ``weights`` (B,) importance weights (treated as constants) or None for
    w = 1. The mean is over the batch (not normalised by the weights' sum), as in the official code.
    """
    if weights is not None and weights.shape != log_prob.shape:
        raise ValueError(f"weights {tuple(weights.shape)} must match log_prob {tuple(log_prob.shape)}")
    raise NotImplementedError(
        "TODO(student): the negative batch mean of log_prob, times the (detached) weights when given"
    )


def dads_reward(log_q: torch.Tensor, log_q_alt: torch.Tensor) -> torch.Tensor:
    """The intrinsic reward from the own skill's and the other skills' log-likelihoods.

    Args:
        log_q: (B,) log q(Delta | s~, z) of each transition's own skill.
        log_q_alt: (L, B) log q(Delta | s~, z_i) of the L alternative skills.

    Returns (B,): r = log(L + 1) - log(1 + sum_i exp(clip(log_q_alt_i - log_q, -50, 50))), as the
    official code computes it (L + 1 terms: the own skill is the 1). It lies between
    log(L + 1) - log(1 + L e^50) and log(L + 1): 0 when every skill explains the transition equally
    well, log(L + 1) when no other skill does.
    """
    if log_q.ndim != 1 or log_q_alt.ndim != 2 or log_q_alt.shape[1] != log_q.shape[0]:
        raise ValueError(f"expected log_q (B,), log_q_alt (L, B); got {tuple(log_q.shape)}, {tuple(log_q_alt.shape)}")
    raise NotImplementedError("TODO(student): log(L + 1) minus log(1 + sum over i of exp of the clipped log-ratio)")


def importance_weight(log_prob_new: torch.Tensor, log_prob_old: torch.Tensor, clip_eps: float) -> torch.Tensor:
    """The off-policy correction of the model's data: clip(pi(a|s) / pi_old(a|s), 1/eps, eps).

    ``log_prob_new`` (B,) is log pi of the stored actions under the current policy,
    ``log_prob_old`` (B,) the behaviour policy's at collection time; ``clip_eps`` > 1 (the official
    off-policy configs use 10). Transitions the current skill would no longer produce count less
    in the model's loss, and the clip bounds the variance.
    """
    if clip_eps <= 1.0:
        raise ValueError(f"clip_eps must be > 1, got {clip_eps}")
    raise NotImplementedError("TODO(student): clamp exp(new - old)")


# ---------------------------------------------------------------------------------------------
# what you implement: one DADS step


def dynamics_io(
    obs: np.ndarray | torch.Tensor,
    next_obs: np.ndarray | torch.Tensor,
    skill_dim: int,
    obs_dims: Sequence[int] | None = None,
    coord_dims: Sequence[int] = (),
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The model's input s~, skill z and target Delta from skill-conditioned observations.

    Args:
        obs, next_obs: (B, state_dim + D): the state followed by z (what the skill wrapper returns).
        skill_dim: D.
        obs_dims: state indices of o(s) (None: the whole state), in this order.
        coord_dims: state indices of the global coordinates (x-y), kept out of s~.

    Returns float32 tensors ``s_tilde`` (B, n_in) = o(s) without ``coord_dims`` (n_in may be 0),
    ``z`` (B, D) and ``delta`` (B, len(o)) = o(s') - o(s). The model predicts the change, not s':
    the change of a skill is what stays the same wherever the body is.
    """
    obs, next_obs = as_tensor(obs), as_tensor(next_obs)
    if obs.ndim != 2 or obs.shape != next_obs.shape or obs.shape[1] <= skill_dim:
        raise ValueError(
            f"obs and next_obs must both be (B, state_dim + {skill_dim}), got {tuple(obs.shape)} and "
            f"{tuple(next_obs.shape)}"
        )
    raise NotImplementedError(
        "TODO(student): split off the last D columns (z); o = state[:, obs_dims]; s~ drops coord_dims; Delta = o' - o"
    )


@torch.no_grad()
def compute_dads_reward(
    model: SkillDynamics,
    s_tilde: torch.Tensor,
    z: torch.Tensor,
    delta: torch.Tensor,
    rng: np.random.Generator,
    discrete: bool,
    num_samples: int,
) -> torch.Tensor:
    """The intrinsic reward of a batch of transitions under ``model`` (no gradient): (B,).

    Evaluate ``model.log_prob`` of each transition under its own skill and under its
    ``alternative_skills`` (all L x B pairs in one batched call), then ``dads_reward``.
    """
    raise NotImplementedError(
        "TODO(student): alternatives (L, B, D); log_prob of own and of the L*B tiled pairs; dads_reward"
    )


def dads_update(
    agent: SkillAgent,
    model: SkillDynamics,
    model_opt: torch.optim.Optimizer,
    batch: dict[str, np.ndarray],
    rng: np.random.Generator,
    *,
    skill_dim: int,
    discrete: bool,
    num_samples: int = 100,
    obs_dims: Sequence[int] | None = None,
    coord_dims: Sequence[int] = (),
    is_clip_eps: float | None = None,
    update_model: bool = True,
) -> dict[str, float]:
    """One DADS step on a replay batch (Algorithm 1, off-policy as in ``dads_off.py``).

    ``batch`` holds numpy arrays ``obs``, ``action``, ``reward`` (whatever was stored at collection:
    ignore it), ``next_obs``, ``terminated``, and, for the off-policy correction, ``log_prob``
    (log pi_old(a|s) at collection).

    1. (s~, z, Delta) from the batch (``dynamics_io``).
    2. If ``update_model``: one step of ``model_opt`` on ``skill_dynamics_loss`` of
       ``model.log_prob(s~, z, Delta)``, weighted by ``importance_weight(agent.log_prob(obs, action),
       batch["log_prob"], is_clip_eps)`` when ``is_clip_eps`` is given and > 1.
    3. The reward of every transition from the model as it is now (``compute_dads_reward``).
    4. ``agent.update`` on the batch with that reward; every other field as it was.

    Returns ``agent.update``'s dict plus ``dynamics_loss`` (NaN when the model did not step),
    ``log_q`` (batch mean of log q under the own skill) and ``dads_reward`` (batch mean).
    """
    raise NotImplementedError(
        "TODO(student): model step on (s~, z, Delta) [weighted], reward from the model, agent.update with it"
    )
