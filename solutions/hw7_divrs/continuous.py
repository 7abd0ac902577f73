"""DIVRS phase 2 with SAC: skills on continuous bodies (PointMass for App. C, Ant for Sec. 4.1).

The objectives of ``skills.py`` (your ``discriminator_features``, ``reverse_mi_reward``,
``forward_mi_reward`` and ``forward_mi_mean_update``), learned with the course's SAC loop
(``rlcourse.agents.sac.train``) the way hw3's DIAYN is: the policy pi(a | s, z) sees the
observation with the one-hot skill appended (``rlcourse.skills.SkillWrapper``), the skill is drawn
once per episode, and every replay batch is relabelled with the reward of the *current*
discriminator before the SAC step, after which the discriminator takes one step on the same next
states (App. F.3).

- **reverse MI** (Eq. 3): a classifier ``q_phi(z | x)`` (``rlcourse.skills.Discriminator``) and one
  cross-entropy step per batch;
- **forward MI** (Eq. 4): ``q_phi(x | z) = N(x; mu_z, sigma^2 I)``, a table of K means with a fixed
  ``sigma`` (App. F.3: "a lookup table corresponding to a state in the relevant space for each
  skill"), one ``forward_mi_mean_update`` step per batch. The means start at K states of the first
  batch, so they start where the states are, at any scale of the features.

``x`` is the discriminator's view of the next state, :class:`FeatureMap`: the frozen distilled
encoder ``psi_bar(s)`` (DIVRS) or chosen dimensions of the state (DIAYN on the full state, or an
x-y prior), then a fixed affine standardisation. The encoder is computed by your
``discriminator_features``, so it is frozen and the raw state never reaches a DIVRS discriminator.

App. C trains skills from *random initial states*: ``SkillSACConfig``'s default environment is
PointMass-v0 with its start drawn uniformly over the whole arena (``start_noise = 1``). Reverse-MI
skills then split the arena into regions and a skill heads for whichever of its regions is near;
forward-MI skills go to one place from anywhere (experiment ``fwd_rev``).

Everything in this file is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointMass-v0 and rlcourse/Ant-v0)
from rlcourse.agents import sac
from rlcourse.agents.sac import Learner, SACAgent, SACTrainConfig, Step, make_agent
from rlcourse.nets import as_tensor
from rlcourse.seeding import torch_stream
from rlcourse.skills import Discriminator, SkillWrapper, evaluate_skills, make_skill_env, xy_dims

from .skills import discriminator_features, forward_mi_mean_update, forward_mi_reward, reverse_mi_reward

OBJECTIVES = ("reverse", "forward")


@dataclass
class SkillSACConfig(SACTrainConfig):
    """Skills by reverse or forward MI with SAC (default: PointMass-v0 with random starts, App. C)."""

    env_id: str = "rlcourse/PointMass-v0"
    """Gymnasium environment id with a flat Box observation (rlcourse/PointMass-v0, rlcourse/Ant-v0, ...)"""
    env_kwargs: dict[str, Any] = field(default_factory=lambda: {"start_noise": 1.0})
    """keyword arguments of the environment; PointMass's start_noise=1 draws the start uniformly over the
    arena (App. C trains from random initial states)"""
    num_skills: int = 8
    """number of discrete skills K (uniform prior p(z) = 1/K)"""
    objective: str = "forward"
    """reverse (a classifier q(z | x), DIAYN's Eq. 3) or forward (Gaussians q(x | z) with learned means, Eq. 4)"""
    total_steps: int = 15_000
    """environment steps of training"""
    episode_length: int | None = 50
    """time limit of one skill episode (PointMass crosses its arena in 20 steps at full speed)"""
    buffer_size: int = 200_000
    """replay capacity (the whole run)"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer sizes of the actor and the critics (PointMass needs little)"""
    lr: float = 1e-3
    """Adam learning rate of the actor and the critics"""
    alpha: float = 0.1
    """SAC entropy temperature (fixed, as in DIAYN)"""
    learn_alpha: bool = False
    """off, as in DIAYN: a learned alpha would trade entropy against a pseudo-reward whose scale moves"""
    tau: float = 0.01
    """target critic Polyak step"""
    disc_hidden: tuple[int, ...] = (64, 64)
    """reverse MI: hidden layers of the classifier q(z | x)"""
    disc_lr: float = 1e-3
    """reverse MI: Adam learning rate of the classifier"""
    sigma: float = 0.3
    """forward MI: the fixed standard deviation of q(x | z), in units of the features (PointMass: the arena
    is 2 wide)"""
    mean_lr: float = 0.01
    """forward MI: step of the means towards each skill's mean feature in the batch, per update"""
    eval_episodes: int = 10
    """evaluation rollouts per skill, from random starts (half train a fresh classifier, half test it)"""


# ---------------------------------------------------------------------------------------------
# environment factory


def make_env(config: SkillSACConfig) -> SkillWrapper:
    """The skill-conditioned environment: obs = (state, one_hot(z)), z uniform at every reset, drawn from
    the environment's generator (so ``reset(seed=s)`` fixes the start *and* the skill)."""
    return make_skill_env(config.env_id, config.num_skills, episode_length=config.episode_length,
                          env_kwargs=config.env_kwargs)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# networks


class FeatureMap(nn.Module):
    """The discriminator's view of a state: ``x = (g(s) - shift) / scale``, frozen.

    ``g(s) = psi_bar(s)`` with an ``encoder`` (DIVRS), else ``s[dims]`` (all of ``s`` when ``dims`` is
    None). ``shift`` and ``scale`` are fixed buffers (by default 0 and 1), set once from coverage
    states by :meth:`standardise`. No parameter of a feature map ever learns in phase 2.
    """

    def __init__(self, encoder: nn.Module | None = None, dims: tuple[int, ...] | None = None, dim: int | None = None):
        super().__init__()
        self.encoder = encoder
        self.dims = None if dims is None else tuple(int(i) for i in dims)
        if encoder is not None:
            encoder.requires_grad_(False)
        out = dim if encoder is None else None
        if out is None and encoder is not None:
            out = [m for m in encoder.modules() if isinstance(m, nn.Linear)][-1].out_features
        if self.dims is not None:
            out = len(self.dims)
        if out is None:
            raise ValueError("give the state's dimension (dim) for a feature map without encoder or dims")
        self.register_buffer("shift", torch.zeros(out))
        self.register_buffer("scale", torch.ones(out))

    @property
    def dim(self) -> int:
        """Width of the features."""
        return int(self.shift.shape[0])

    def raw(self, state: torch.Tensor) -> torch.Tensor:
        """``g(s)`` before the standardisation, ``(B, dim)``, with no graph."""
        s = state if self.dims is None else state[:, list(self.dims)]
        return discriminator_features(s, self.encoder)

    @torch.no_grad()
    def standardise(self, states: torch.Tensor, per_dimension: bool) -> FeatureMap:
        """Centre ``g`` on ``states`` and scale it: by each dimension's spread (``per_dimension``) or by
        one overall root-mean-square spread, as ``skills.normalise`` (a faint feature of a compressed
        code stays faint). Returns self."""
        g = self.raw(states).double()
        shift = g.mean(0)
        centred = g - shift
        if per_dimension:
            scale = centred.std(0).clamp_min(1e-6)
        else:
            scale = centred.pow(2).sum(-1).mean().sqrt().clamp_min(1e-12).expand(self.dim)
        self.shift.copy_(shift.float())
        self.scale.copy_(scale.float())
        return self

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """``(B, state_dim)`` states -> ``(B, dim)`` features, detached."""
        return (self.raw(state) - self.shift) / self.scale


class ForwardModel(nn.Module):
    """Forward MI's ``q_phi(x | z) = N(x; mu_z, sigma^2 I)``: the ``(K, d)`` means, a buffer of the module.

    ``ready`` is 0 until the first batch has placed the means (at K of its states)."""

    def __init__(self, num_skills: int, dim: int, sigma: float):
        super().__init__()
        if sigma <= 0:
            raise ValueError(f"sigma must be positive, got {sigma}")
        self.sigma = float(sigma)
        self.register_buffer("means", torch.zeros(num_skills, dim))
        self.register_buffer("ready", torch.zeros(()))


def make_discriminator(config: SkillSACConfig, dim: int) -> tuple[nn.Module, torch.optim.Optimizer | None]:
    """The reverse-MI classifier and its Adam optimizer, or the forward-MI means (no optimizer)."""
    if config.objective == "reverse":
        disc = Discriminator(dim, config.num_skills, tuple(config.disc_hidden))
        return disc, torch.optim.Adam(disc.parameters(), lr=config.disc_lr)
    if config.objective == "forward":
        return ForwardModel(config.num_skills, dim, config.sigma), None
    raise ValueError(f"objective must be one of {OBJECTIVES}, got {config.objective!r}")


# ---------------------------------------------------------------------------------------------
# the update and the loop


def mi_reward(model: nn.Module, x: torch.Tensor, skill: torch.Tensor, log_p_z: torch.Tensor) -> torch.Tensor:
    """The pseudo-reward of either objective at features ``x`` (B, d) for skills (B,), no gradient."""
    with torch.no_grad():
        if isinstance(model, ForwardModel):
            return forward_mi_reward(x, model.means, model.sigma, skill, log_p_z)
        return reverse_mi_reward(model(x), skill, log_p_z)


def skill_update(
    agent: SACAgent,
    batch: dict[str, torch.Tensor],
    features: FeatureMap,
    model: nn.Module,
    optimizer: torch.optim.Optimizer | None,
    num_skills: int,
    log_p_z: torch.Tensor,
    mean_lr: float,
) -> dict[str, float]:
    """One step on a replay batch: relabel, SAC, discriminator (DIAYN's Algorithm 1; App. F.3).

    1. ``x = features(s')`` of the next states (the observation without its one-hot skill), read from
       the batch's ``features`` when the replay stored them (an encoder's: ``train``);
    2. the reward of the current discriminator at ``x`` and one ``agent.update`` with it;
    3. one cross-entropy step of the classifier (reverse) or one ``forward_mi_mean_update`` of the
       means (forward) on the same ``x``. Before the first forward step the means are placed at the
       first K states of the batch (a uniformly drawn batch: K random visited states).
    """
    if "features" in batch:  # computed once per stored row (the replay of train(), for an encoder's features)
        x = as_tensor(batch["features"])
    else:
        x = features(as_tensor(batch["next_obs"])[:, :-num_skills])
    skill = torch.as_tensor(batch["skill"], dtype=torch.long)
    if isinstance(model, ForwardModel) and not model.ready:
        model.means.copy_(x[:num_skills])
        model.ready.fill_(1.0)
    reward = mi_reward(model, x, skill, log_p_z)
    info = agent.update({**batch, "reward": reward})
    if isinstance(model, ForwardModel):
        model.means.copy_(forward_mi_mean_update(model.means, x, skill, mean_lr))
    else:
        logits = model(x)
        loss = F.cross_entropy(logits, skill)
        optimizer.zero_grad(set_to_none=True)  # type: ignore[union-attr]
        loss.backward()
        optimizer.step()  # type: ignore[union-attr]
        info["disc_loss"] = loss.item()
        info["disc_accuracy"] = (logits.argmax(-1) == skill).float().mean().item()
    info["pseudo_reward"] = reward.mean().item()
    return info


def skill_of(step: Step) -> dict:
    """The replay's extra field of one step: the skill the wrapper reported."""
    return {"skill": step.info["skill"]}


def skill_and_placeholder(step: Step, dim: int) -> dict:
    """The skill, and the features' placeholder that the replay fills in (``next_state_features``)."""
    return {"skill": step.info["skill"], "features": np.full(dim, np.nan, dtype=np.float32)}


@torch.no_grad()
def next_state_features(features: FeatureMap, rows: dict[str, np.ndarray], num_skills: int) -> dict[str, np.ndarray]:
    """``features(s')`` of stored rows (the observation without its one-hot skill), for the replay."""
    return {"features": features(torch.as_tensor(rows["next_obs"])[:, :-num_skills]).numpy()}


def train(config: SkillSACConfig, features: FeatureMap | None = None, env: gym.Env | None = None) -> dict:
    """Learn ``config.num_skills`` skills with SAC; the discriminator sees ``features`` (default: the whole state).

    Returns the SAC loop's output (``agent``, ``history``, timings, ...) with ``discriminator`` (the
    classifier or the :class:`ForwardModel`) and ``features`` (the :class:`FeatureMap` it read).
    """
    if config.objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {config.objective!r}")

    def make_learner(config: SkillSACConfig, env: gym.Env) -> Learner:
        k = config.num_skills
        state_dim = env.observation_space.shape[0] - k
        fmap = FeatureMap(dim=state_dim) if features is None else features
        agent = make_agent(config, env)
        with torch_stream(config.seed):  # the discriminator's initial weights: a stream of their own, from the seed
            model, optimizer = make_discriminator(config, fmap.dim)
        log_p_z = torch.full((k,), -float(np.log(k)))
        update = partial(skill_update, agent, features=fmap, model=model, optimizer=optimizer, num_skills=k,
                         log_p_z=log_p_z, mean_lr=config.mean_lr)  # fmt: skip
        fields: dict[str, Any] = {"skill": ((), np.int64)}
        extras, replay = skill_of, None
        if fmap.encoder is not None:
            # a frozen encoder's features of s' never change: each stored row's are computed once, when
            # the next batch is sampled, not on every batch that draws it (a quarter of the Ant skill
            # phase's update cost; python -m benchmarks.ant_throughput)
            fields["features"] = (fmap.dim,)
            extras = partial(skill_and_placeholder, dim=fmap.dim)
            replay = sac.DeferredReplay(config.buffer_size, env.observation_space.shape[0],
                                        int(np.prod(env.action_space.shape)), fields, extras,
                                        fill=partial(next_state_features, fmap, num_skills=k))  # fmt: skip
        return Learner(agent, update=update, extra_fields=fields, extras=extras, replay=replay,
                       results=lambda: {"discriminator": model, "features": fmap},
                       desc=f"{config.objective} MI, K={k}")  # fmt: skip

    return sac.train(config, make_learner, env=make_env(config) if env is None else env)


def evaluate(agent: Any, config: SkillSACConfig, episodes: int, seed: int, deterministic: bool = True) -> dict:
    """Every skill ``episodes`` times from the environment's (random) starts: traces, held-out accuracy,
    final spreads (``rlcourse.skills.evaluate_skills``); the deterministic policy by default."""
    return evaluate_skills(agent, partial(make_env, config), config.num_skills, episodes, seed,
                           position=xy_dims(config.env_id), deterministic=deterministic)  # fmt: skip
