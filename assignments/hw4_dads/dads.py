"""DADS: Dynamics-Aware Unsupervised Discovery of Skills (Sharma, Gu, Levine, Kumar, Hausman, ICLR 2020).

DIAYN (hw3) asks that a skill's *states* identify it. DADS asks that a skill's *transitions* be
predictable given the skill and diverse across skills, by maximising the conditional mutual
information between the next state and the skill,

    I(s'; z | s) = H(s' | s) - H(s' | s, z)

A learned *skill-dynamics* model q_phi(s' | s, z) bounds it from below,

    I(s'; z | s) >= E[ log q_phi(s' | s, z) - log p(s' | s) ],   p(s' | s) = E_{z~p(z)} p(s' | s, z)

and two players raise the bound (Algorithm 1):

- the model, by maximum likelihood: minimise -E[log q_phi(s' | s, z)]
- the skill policy pi(a | s, z), by SAC on the intrinsic reward that replaces the intractable
  marginal p(s' | s) by an average of the model over L other skills z_i ~ p(z). The paper writes

      r_z(s, a, s') = log q_phi(s' | s, z) - log (1/L) sum_i q_phi(s' | s, z_i)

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
``compute_dads_reward`` and ``dads_update``. Given: the config, the environment factory, the
network and the predictor, and the training loop (``train``: the course's SAC loop,
``rlcourse.agents.sac.train``, with ``dads_update`` as its update; ``DADSLearner`` holds what DADS
adds to it). Planning with the learned model is in ``planning.py``; the experiments are in
``experiment.py``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointMass-v0)
from rlcourse.agents import sac
from rlcourse.agents.sac import ColumnView, Learner, SACTrainConfig, Step, make_agent
from rlcourse.nets import as_tensor, mlp
from rlcourse.normalization import RunningNorm
from rlcourse.seeding import seed_everything, torch_stream
from rlcourse.skills import SkillWrapper, make_skill_env


@dataclass
class DADSConfig(SACTrainConfig):
    """DADS on a Box-observation environment (a 20-wide PointMass arena by default); the SAC fields
    are the skill policy's learner."""

    env_id: str = "rlcourse/PointMass-v0"
    """Gymnasium environment id (rlcourse/PointMass-v0, Ant-v5, ...)"""
    env_kwargs: dict[str, Any] = field(default_factory=lambda: {"size": 10.0})
    """keyword arguments of gymnasium.make. PointMass gets a 20-wide arena (size=10): the policy does
    not see x-y, and on the default +-1 arena DADS's skills run into the walls within one episode"""
    total_steps: int = 20_000
    """environment steps of training (continuous skills on PointMass plan well after 20k, measured
    on the mpc experiment; discrete ones need about half)"""
    episode_length: int | None = 50
    """time limit of one skill episode (steps); a skill is held for a whole episode, and 50 steps
    carry the point at most 5 from the start, well inside the 20-wide arena"""
    buffer_size: int = 10_000
    """replay capacity: the official off-policy configs keep only the last 10,000 steps, so the data
    stay close to the current skills"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer sizes of the actor and the critics (PointMass needs little; 512 in the official Ant runs)"""
    lr: float = 1e-3
    """Adam learning rate of the actor and the critics (3e-4 in the official runs, which are 100 times longer)"""
    updates_per_step: float = 0.25
    """DADS updates per environment step: each recomputes the reward of L x B (skill, transition) pairs,
    so DADS updates less often than plain SAC (the official schedule is 64 per 500 steps, 0.128)"""
    alpha: float = 0.1
    """SAC entropy temperature, fixed here; the official off-policy code (dads_off.py) instead scales the
    reward by 1 / agent_entropy = 1 / 0.1 and gives SAC an optimiser for a learned alpha"""
    learn_alpha: bool = False
    """off here (the official off-policy code learns alpha on its scaled reward): a tuned alpha would trade
    the skills' entropy against a reward whose scale moves as the skill-dynamics model learns"""
    skill_dim: int = 2
    """D: the dimension of continuous z, or the number K of discrete (one-hot) skills"""
    discrete: bool = False
    """discrete one-hot skills, uniform over K = skill_dim, instead of continuous z ~ U(-1, 1)^D"""
    prior_samples: int = 100
    """L: prior draws z_i per transition in the reward's denominator (continuous skills; discrete
    skills always use the K - 1 other skills)"""
    num_components: int = 4
    """C: Gaussian components of the skill-dynamics mixture (fixed unit variance)"""
    dynamics_hidden: tuple[int, ...] = (32, 32)
    """hidden layer sizes of the skill-dynamics network: the reward evaluates it on L x B rows per
    update, and under the x-y prior it maps only z to a mixture over Delta, which 32 units do as
    well as 64 (measured on the mpc experiment)"""
    dynamics_lr: float = 3e-4
    """Adam learning rate of the skill-dynamics network"""
    dynamics_every: int = 1
    """the model takes a step on one DADS update in this many (8: the official 8 model steps per 64
    agent steps); the reward is recomputed on every update"""
    norm_refresh_every: int = 100
    """add the collected (s~, Delta) to the model's standardisation and refresh it every this many
    environment steps"""
    obs_dims: tuple[int, ...] | None = (0, 1)
    """state indices of o(s), the part of the state whose change Delta the model predicts
    (the x-y prior by default; None: the whole state)"""
    coord_dims: tuple[int, ...] = (0, 1)
    """state indices of global coordinates, kept out of the model's input s~"""
    hide_coords: bool = True
    """keep coord_dims out of the policy's and the critics' input too (the official hide_coords):
    a skill then cannot depend on where the body is"""
    is_clip_eps: float | None = None
    """off-policy correction: weight the model's loss by clip(pi/pi_old, 1/eps, eps) when > 1
    (10 in the official off-policy configs); None: no weights"""
    shared_prior_draws: bool = False
    """continuous skills under the x-y prior (the model sees z alone): draw the reward's L prior skills
    once per update and share them across the batch (``shared_draw_reward``), so the model runs on L
    rows instead of L x B; each transition's estimate of the marginal stays unbiased (its z_i are
    still L independent prior draws), only the batch's estimates become correlated. Off: your
    ``compute_dads_reward`` with fresh draws per transition"""
    batched_log_prob: bool = False
    """with the off-policy correction: fill in the behaviour log pi_old(a | s) of the steps collected
    since the last update in one batched call when the next update samples (``BatchedLogProbReplay``);
    exact, as the policy does not change between updates, but float sums in another order. Off:
    one call per collected step"""
    reward_scale: float = 1.0
    """the DADS reward is multiplied by this before the SAC step (the official dads_off.py passes
    reward_scale_factor = 1 / agent_entropy to its SAC agent, 10 for agent_entropy 0.1)"""


@dataclass
class DADSAntConfig(DADSConfig):
    """DADS on the official Ant: Ant-v5 with its 29-d observation (x-y kept, no contact forces, no
    early termination; dt 0.05), the x-y prior, D = 2 and L = 100. Networks and the update schedule
    are scaled down from the official 512-unit networks so that a run fits a CPU (see the README)."""

    env_id: str = "Ant-v5"
    """Gymnasium environment id"""
    env_kwargs: dict[str, Any] = field(
        default_factory=lambda: {"include_cfrc_ext_in_observation": False, "terminate_when_unhealthy": False}
    )
    """the official Ant's observation and episodes: qpos and qvel only (29-d with x-y, kept by the skill
    wrapper), and no reset when the torso leaves the healthy height range"""
    total_steps: int = 2_000
    """environment steps (a smoke-sized default; the paper's Ant runs use millions)"""
    episode_length: int | None = 200
    """the official max_env_steps"""
    learning_starts: int = 1_000
    """uniformly random actions first (2,000 in the official config)"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of the actor and critics (512 in the official config)"""
    dynamics_hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of the skill-dynamics network (512 in the official config)"""
    update_every: int = 500
    """the official schedule: collect 500 steps, then an update phase"""
    updates_per_step: float = 0.128
    """64 agent updates per 500 collected steps, as in the official config"""
    dynamics_every: int = 8
    """8 model steps per 64 agent steps, as in the official config"""
    is_clip_eps: float | None = 10.0
    """the official off-policy correction, clip(pi / pi_old, 1/10, 10)"""


# ---------------------------------------------------------------------------------------------
# ---- given: environment factory ----


def make_env(config: DADSConfig) -> SkillWrapper:
    """The skill-conditioned environment: obs = (state, v(z)) with v(z) the one-hot of a discrete z
    or z itself, z drawn by your ``sample_skills`` at every reset (from the environment's generator,
    so ``reset(seed=s)`` fixes it). MuJoCo bodies keep their x-y position in the observation."""
    return make_skill_env(
        config.env_id, config.skill_dim if config.discrete else None,
        skill_dim=None if config.discrete else config.skill_dim, episode_length=config.episode_length,
        keep_xy=True, env_kwargs=config.env_kwargs,
        sampler=partial(draw_skill, skill_dim=config.skill_dim, discrete=config.discrete),
    )  # fmt: skip


def draw_skill(rng: np.random.Generator, skill_dim: int, discrete: bool) -> np.ndarray:
    """One episode's skill, ``sample_skills(rng, 1, skill_dim, discrete)[0]`` (the wrapper's sampler)."""
    return sample_skills(rng, 1, skill_dim, discrete)[0]


def policy_columns(state_dim: int, skill_dim: int, coord_dims: Sequence[int], hide_coords: bool) -> list[int]:
    """Columns of the observation (state, v(z)) that the policy and the critics see: everything, or
    everything but the global coordinates when ``hide_coords`` (the official ``hide_coords``)."""
    hidden = {int(i) for i in coord_dims} if hide_coords else set()
    return [i for i in range(state_dim) if i not in hidden] + list(range(state_dim, state_dim + skill_dim))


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


class _InplaceReLU(nn.ReLU):
    def __init__(self) -> None:
        super().__init__(inplace=True)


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
        # in-place ReLUs: the reward evaluates this network on L x B rows, and every saved copy counts
        self.net = mlp(input_dim + skill_dim, num_components * (1 + target_dim), hidden, activation=_InplaceReLU)

    def forward(self, s_tilde: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, input_dim) and (B, D) -> mixture ``logits`` (B, C) and ``means`` (B, C, target_dim),
        the means in standardised target units."""
        x = torch.cat([self.in_norm.normalize(s_tilde), z], dim=-1) if self.input_dim else z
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
    """The model's loss -E[w log q_phi(Delta | s~, z)] (the model's maximum-likelihood loss), a scalar.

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


# ---------------------------------------------------------------------------------------------
# ---- given: the reward with prior draws shared by the batch (DADSConfig.shared_prior_draws) ----


def mixture_log_prob_table(logits: torch.Tensor, means: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The reference ``mixture_log_prob`` of every target under every mixture: (L, C), (L, C, d),
    (B, d) -> (L, B).

    Entry (i, j) is log sum_c pi_ic N(y_j; mu_ic, I), row j against mixture i, by broadcasting
    instead of L x B copies of the mixtures and the targets: the same operations on the same
    numbers, so the same values bit for bit, at less than half the cost (the reward's share of an
    Ant step, ``python -m benchmarks.ant_throughput``).
    """
    d = target.shape[-1]
    log_w = F.log_softmax(logits, dim=-1)  # (L, C): once per mixture, not once per pair
    sq = (target[None, :, None, :] - means[:, None, :, :]).pow(2).sum(-1)  # (L, B, C)
    return torch.logsumexp(log_w[:, None, :] - 0.5 * sq, dim=-1) - 0.5 * d * LOG_2PI


@torch.no_grad()
def shared_draw_reward(
    model: SkillDynamics,
    s_tilde: torch.Tensor,
    z: torch.Tensor,
    delta: torch.Tensor,
    rng: np.random.Generator,
    num_samples: int,
) -> torch.Tensor:
    """The DADS reward (your ``dads_reward``) with one set of L prior draws for the whole batch: (B,).

    Only for a model that sees z alone (the x-y prior, ``model.input_dim == 0``): q(Delta | z_i)
    then does not depend on the transition's state, so the network runs on the L draws once and
    ``mixture_log_prob_table`` scores every transition's Delta under each of them (the table is the
    reference's density; the own skill's log q is your ``mixture_log_prob``, through
    ``model.log_prob``). For each transition the z_i are still L independent draws from p(z) (your
    ``sample_skills``), so its Monte-Carlo estimate of the marginal is as unbiased as with fresh
    draws; only the batch's estimates share their noise. The cost drops from L x B network rows to L.
    """
    if model.input_dim:
        raise ValueError("shared prior draws need a model of z alone (the x-y prior: s~ has no columns)")
    num = int(num_samples)
    alt = torch.as_tensor(sample_skills(rng, num, model.skill_dim, False), dtype=z.dtype)  # (L, D), shared
    logits, means = model(s_tilde.new_zeros((num, 0)), alt)  # (L, C), (L, C, d)
    log_q_alt = mixture_log_prob_table(logits, means, model.normalize_target(delta))  # (L, B)
    return dads_reward(model.log_prob(s_tilde, z, delta), log_q_alt)


# ---------------------------------------------------------------------------------------------
# ---- given: the training loop (the course's SAC loop with dads_update as its update) ----


PolicyView = ColumnView
"""The SAC agent (or a rebuilt ``ActorPolicy``) seen through the policy's input columns,
``PolicyView(agent, columns)`` (``rlcourse.agents.sac.ColumnView``).

The replay stores the full observation (the model needs the x-y position), while the policy and
critics see only ``columns`` of it (``policy_columns``). ``update`` and ``log_prob`` take full
observations, so ``dads_update`` handles one kind of batch; ``act`` takes full observations too,
so skill rollouts and the planner's executor need no special case."""


class RewardedStep:
    """The skill agent as ``dads_update`` sees it when the SAC step is to receive another reward than
    the one ``dads_update`` computes: ``update`` first replaces the batch's reward by
    ``reward_fn(batch)`` when given (the shared prior draws of ``DADSConfig.shared_prior_draws``;
    ``last_reward`` keeps it, unscaled), then multiplies it by ``reward_scale``
    (``DADSConfig.reward_scale``), then hands the batch to ``view.update``; ``log_prob`` is the view's.
    With neither, ``DADSLearner`` hands ``dads_update`` the view itself."""

    def __init__(
        self,
        view: SkillAgent,
        reward_scale: float = 1.0,
        reward_fn: Callable[[dict], torch.Tensor] | None = None,
    ):
        self.view = view
        self.reward_scale = float(reward_scale)
        self.reward_fn = reward_fn
        self.last_reward: torch.Tensor | None = None

    def update(self, batch: dict) -> dict[str, float]:
        """One SAC step on a batch of full observations, its reward replaced and scaled."""
        if self.reward_fn is not None:
            self.last_reward = self.reward_fn(batch)
            batch = {**batch, "reward": self.last_reward}
        if self.reward_scale != 1.0:
            batch = {**batch, "reward": self.reward_scale * as_tensor(batch["reward"])}
        return self.view.update(batch)

    def log_prob(self, obs: np.ndarray, action: np.ndarray) -> torch.Tensor:
        """log pi(a | s) (B,) of stored actions at full observations (the view's)."""
        return self.view.log_prob(obs, action)


class BatchedLogProbReplay(sac.TransitionReplay):
    """The default replay, whose ``log_prob`` column (the behaviour policy's log pi_old(a | s)) is
    filled in for the policy's steps in one batched ``log_prob(obs, action)`` call when the next
    update samples, instead of one call per step (``DADSConfig.batched_log_prob``).

    Exact: every update samples first, so the rows stored since the last sample were all collected
    by the policy as it is now. Steps stored with a ``log_prob`` already (the uniform warm-up's
    density) are kept; ``store`` counts only the rows whose extras leave it to be filled (NaN).
    """

    def __init__(self, *args: Any, log_prob: Callable[[np.ndarray, np.ndarray], torch.Tensor], **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.log_prob = log_prob
        self.unfilled = 0

    def store(self, step: Step) -> None:
        super().store(step)
        if np.isnan(self.buffer.data["log_prob"][(self.buffer.pos - 1) % self.buffer.capacity]):
            self.unfilled += 1

    def fill(self) -> None:
        """Write the log-probabilities of the rows stored since the last fill (the newest ones)."""
        n = min(self.unfilled, len(self.buffer))
        if n:
            data = self.buffer.data
            idx = (self.buffer.pos - n + np.arange(n)) % self.buffer.capacity
            data["log_prob"][idx] = np.asarray(self.log_prob(data["obs"][idx], data["action"][idx]), dtype=np.float32)
        self.unfilled = 0

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        self.fill()
        return super().sample(batch_size, rng)


class DADSLearner:
    """What DADS adds to the SAC loop (Algorithm 1, off-policy as in the official ``dads_off.py``),
    built by the loop after seeding (``DADSLearner(config, env).learner()`` is DADS's factory).

    - the skill policy's SAC agent, seen through ``PolicyView`` (it does not see the coordinates);
    - the skill-dynamics model q_phi and its Adam optimizer;
    - its standardisation, fed with the (s~, Delta) of every collected step and refreshed every
      ``norm_refresh_every`` steps;
    - the behaviour policy's log pi_old(a | s) stored with each step when the off-policy
      correction is on (the uniform density for the first, random, steps);
    - ``dads_update`` as the loop's update, the model stepping on one update in ``dynamics_every``;
    - the options of ``DADSConfig`` that change what the SAC step receives (``reward_scale``, the
      ``shared_prior_draws`` reward: ``RewardedStep``) and when the behaviour log-probabilities are
      computed (``batched_log_prob``: ``BatchedLogProbReplay`` as the loop's replay);
    - the x-y displacement of every finished training episode (``displacements``).
    """

    def __init__(self, config: DADSConfig, env: SkillWrapper):
        self.config = config
        d = config.skill_dim
        self.state_dim = int(env.observation_space.shape[0]) - d
        self.obs_dims = tuple(range(self.state_dim)) if config.obs_dims is None else tuple(config.obs_dims)
        coords = {int(i) for i in config.coord_dims}
        #: positions within o(s) that form s~ (empty under the x-y prior): what the planner passes on
        self.input_positions = [j for j, i in enumerate(self.obs_dims) if i not in coords]
        self.columns = policy_columns(self.state_dim, d, config.coord_dims, config.hide_coords)
        self.obs_dim = int(env.observation_space.shape[0])
        self.agent = make_agent(config, env, len(self.columns))
        self.view = PolicyView(self.agent, self.columns)
        #: the reward's prior draws shared by the batch (continuous skills; a model of z alone)
        self.shared = config.shared_prior_draws and not config.discrete
        #: what dads_update's SAC step goes through: the view, or the view with its reward replaced / scaled
        self.sac_step: SkillAgent = self.view
        if self.shared or config.reward_scale != 1.0:
            self.sac_step = RewardedStep(self.view, config.reward_scale, self.shared_reward if self.shared else None)
        with torch_stream(config.seed):  # the model's initial weights: a stream of their own, from the seed
            self.model = SkillDynamics(len(self.input_positions), d, len(self.obs_dims), config.num_components,
                                       tuple(config.dynamics_hidden), refresh_every=1)  # fmt: skip
        self.model_opt = torch.optim.Adam(self.model.parameters(), lr=config.dynamics_lr)
        self.rng = np.random.default_rng([config.seed, 4])  # the reward's prior draws
        self.correction = config.is_clip_eps is not None and config.is_clip_eps > 1.0
        self.act_dim = int(np.prod(env.action_space.shape))
        self.pending: list[tuple[np.ndarray, np.ndarray]] = []
        self.updates = 0
        self.update_seconds = 0.0  # wall-clock inside dads_update: what a longer run's cost is made of
        self.last_dynamics_loss = float("nan")  # the model's loss at its latest step (for the log)
        #: (step, x-y displacement) of every finished training episode: how far the skills carry the body
        self.displacements: list[tuple[int, float]] = []
        self._episode_start: np.ndarray | None = None
        self._episode_steps = 0

    def io_kwargs(self) -> dict[str, Any]:
        return {"obs_dims": self.obs_dims, "coord_dims": tuple(self.config.coord_dims)}

    def observe_pending(self) -> None:
        """Add the steps collected since the last refresh to the model's standardisation."""
        if self.pending:
            obs, next_obs = (np.stack(x).astype(np.float32) for x in zip(*self.pending))
            s_tilde, _, delta = dynamics_io(obs, next_obs, self.config.skill_dim, **self.io_kwargs())
            self.model.observe(s_tilde, delta)
            self.pending = []

    def extras(self, step: Step) -> dict[str, float]:
        """Per collected step: feed the standardisation; the behaviour log-probability if needed."""
        self.pending.append((np.asarray(step.obs, dtype=np.float32), np.asarray(step.next_obs, dtype=np.float32)))
        self._track_displacement(step)
        if len(self.pending) >= self.config.norm_refresh_every:
            self.observe_pending()
        if not self.correction:
            return {}
        if step.step <= self.config.learning_starts and self.config.random_warmup:  # uniform: 2^-act_dim in [-1, 1]
            return {"log_prob": -self.act_dim * math.log(2.0)}
        if self.config.batched_log_prob:  # filled in when the next update samples (BatchedLogProbReplay)
            return {"log_prob": float("nan")}
        obs = np.asarray(step.obs, dtype=np.float32)[None]
        return {"log_prob": float(self.view.log_prob(obs, step.action[None])[0])}

    def _track_displacement(self, step: Step) -> None:
        """The x-y distance from each episode's start to its end (the loop resets after a terminal
        step or after episode_length steps, when the time limit truncates)."""
        dims = list(self.config.coord_dims)
        if self._episode_start is None:
            self._episode_start, self._episode_steps = np.asarray(step.obs, dtype=np.float64)[dims], 0
        self._episode_steps += 1
        if step.terminated or self._episode_steps == self.config.episode_length:
            end = np.asarray(step.next_obs, dtype=np.float64)[dims]
            self.displacements.append((step.step, float(np.linalg.norm(end - self._episode_start))))
            self._episode_start = None

    def shared_reward(self, batch: dict) -> torch.Tensor:
        """The reward of a batch with shared prior draws (``shared_draw_reward``), from the model as
        it is when the SAC step comes (after this update's model step, as in ``dads_update``)."""
        s_tilde, z, delta = dynamics_io(batch["obs"], batch["next_obs"], self.config.skill_dim, **self.io_kwargs())
        return shared_draw_reward(self.model, s_tilde, z, delta, self.rng, self.config.prior_samples)

    def update(self, batch: dict) -> dict[str, float]:
        """One DADS step (your ``dads_update``) on a replay batch."""
        if float(self.model.out_norm.count) == 0:  # updates before the first refresh: standardise first
            self.observe_pending()
        start = time.perf_counter()
        step_model = self.updates % self.config.dynamics_every == 0
        # with shared prior draws the SAC step's reward is replaced (RewardedStep), so dads_update's own
        # reward is made cheap (L = 1) and its logged mean is the shared one
        info = dads_update(
            self.sac_step, self.model, self.model_opt, batch, self.rng, skill_dim=self.config.skill_dim,
            discrete=self.config.discrete, num_samples=1 if self.shared else self.config.prior_samples,
            is_clip_eps=self.config.is_clip_eps, update_model=step_model, **self.io_kwargs(),
        )  # fmt: skip
        if isinstance(self.sac_step, RewardedStep) and self.sac_step.last_reward is not None:
            info = {**info, "dads_reward": self.sac_step.last_reward.mean().item()}
        self.updates += 1
        self.update_seconds += time.perf_counter() - start
        # the loop averages each logged key over its window: an update without a model step logs the
        # model's loss of its latest step, not NaN (with dynamics_every > 1 most updates have none)
        if step_model:
            self.last_dynamics_loss = info.get("dynamics_loss", float("nan"))
        elif "dynamics_loss" in info:
            info = {**info, "dynamics_loss": self.last_dynamics_loss}
        return info

    def results(self) -> dict[str, Any]:
        """What DADS adds to the loop's output (see ``train``)."""
        return {"model": self.model, "policy": self.view, "obs_dims": self.obs_dims,
                "input_positions": self.input_positions, "update_seconds": self.update_seconds,
                "displacements": self.displacements}  # fmt: skip

    def learner(self) -> Learner:
        """DADS as the SAC loop's learner: the policy acts through its view, the replay keeps the
        full observation (the model needs the coordinates); with ``batched_log_prob`` (and the
        off-policy correction) the replay is a ``BatchedLogProbReplay``."""
        kind = f"K={self.config.skill_dim}" if self.config.discrete else f"D={self.config.skill_dim}"
        fields = {"log_prob": ()} if self.correction else {}
        replay = None
        if self.correction and self.config.batched_log_prob:
            replay = BatchedLogProbReplay(self.config.buffer_size, self.obs_dim, self.act_dim, fields, self.extras,
                                          log_prob=self.view.log_prob)  # fmt: skip
        return Learner(
            self.agent, policy=self.view, update=self.update, extra_fields=fields, extras=self.extras, replay=replay,
            results=self.results, desc=f"DADS {kind}",
        )  # fmt: skip


def dads_learner(config: DADSConfig, env: SkillWrapper) -> Learner:
    """DADS's factory for the SAC loop (called after seeding)."""
    return DADSLearner(config, env).learner()


def train(config: DADSConfig) -> dict:
    """Train DADS; returns the SAC loop's dict (``agent``, ``history`` with dynamics_loss, log_q,
    dads_reward, critic_loss, ..., the timings) plus ``model`` (the skill dynamics), ``policy``
    (the agent as a ``PolicyView``: acts on full observations), ``obs_dims`` and ``input_positions``
    (what ``make_predictor`` needs), ``update_seconds`` (wall-clock spent in ``dads_update``) and
    ``displacements`` ((step, x-y displacement) of every finished training episode)."""
    if config.dynamics_every < 1 or config.norm_refresh_every < 1:
        raise ValueError("dynamics_every and norm_refresh_every must be >= 1")
    return sac.train(config, dads_learner, env=make_env(config))


# ---------------------------------------------------------------------------------------------
# ---- given: a skill-dynamics model for skills learned otherwise, from their rollouts ----


def transitions(
    traces: Sequence[Sequence[np.ndarray]], skills: Sequence[np.ndarray]
) -> dict[str, np.ndarray]:
    """Skill-conditioned (obs, next_obs) pairs from state traces: ``traces[i]`` holds the (T + 1,
    state_dim) traces of the skill vector ``skills[i]`` (``rlcourse.skills.rollout_skills``)."""
    obs, next_obs = [], []
    for z, tz in zip(skills, traces):
        z = np.asarray(z, dtype=np.float32)
        for t in tz:
            t = np.asarray(t, dtype=np.float32)
            zs = np.repeat(z[None], len(t) - 1, axis=0)
            obs.append(np.concatenate([t[:-1], zs], axis=1))
            next_obs.append(np.concatenate([t[1:], zs], axis=1))
    return {"obs": np.concatenate(obs), "next_obs": np.concatenate(next_obs)}


def fit_skill_dynamics(
    data: dict[str, np.ndarray],
    skill_dim: int,
    *,
    obs_dims: Sequence[int] | None,
    coord_dims: Sequence[int],
    num_components: int = 4,
    hidden: tuple[int, ...] = (64, 64),
    lr: float = 1e-3,
    steps: int = 2_000,
    batch_size: int = 256,
    seed: int = 0,
) -> SkillDynamics:
    """Fit a skill-dynamics model after the fact to transitions of fixed skills (e.g. DIAYN's): the
    same model and loss as DADS (``dynamics_io``, ``skill_dynamics_loss``), standardised on all the
    data, ``steps`` Adam steps on uniform minibatches. The skills are not changed."""
    s_tilde, z, delta = dynamics_io(data["obs"], data["next_obs"], skill_dim, obs_dims, coord_dims)
    seed_everything(seed)  # the fit's initial weights
    model = SkillDynamics(s_tilde.shape[1], skill_dim, delta.shape[1], num_components, hidden)
    model.observe(s_tilde, delta)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(z), size=batch_size))
        loss = skill_dynamics_loss(model.log_prob(s_tilde[idx], z[idx], delta[idx]))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return model
