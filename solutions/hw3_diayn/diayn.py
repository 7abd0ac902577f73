"""DIAYN: Diversity is All You Need (Eysenbach, Gupta, Ibarz, Levine, ICLR 2019).

Skills are a policy pi(a | s, z) conditioned on a discrete latent z ~ p(z). A discriminator
q_phi(z | s) learns to tell the skill from the state it visits; SAC maximises the pseudo-reward

    r_z(s') = log q_phi(z | s') - log p(z)                                    (DIAYN Eq. 3)

whose expectation lower-bounds I(S; Z) (Sec. 3.1, via the Barber-Agakov bound), while SAC's
entropy bonus keeps H(A | S, Z) high. The reward is recomputed with the *current* discriminator
every time a batch is drawn from the replay buffer (Algorithm 1), and the discriminator is
trained on the same next states s' that the reward scores.

You implement: ``skill_prior``, ``sample_skill``, ``discriminator_input``, ``pseudo_reward``,
``discriminator_loss`` and ``diayn_update``. The rest is given: the skill wrapper, discriminator
network, rollouts and held-out skill accuracy come from ``rlcourse.skills``, and the loop is the
course's SAC loop (``rlcourse.agents.sac.train``) with ``diayn_update`` as its update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
import torch
import torch.nn.functional as F  # noqa: F401  (what your functions need)
from torch import nn

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointMass-v0)
from rlcourse.agents import sac
from rlcourse.agents.sac import Learner, SACAgent, SACTrainConfig, Step, make_agent
from rlcourse.nets import as_tensor  # noqa: F401  (what your functions need)
from rlcourse.seeding import torch_stream
from rlcourse.skills import Discriminator, SkillWrapper, make_skill_env, xy_dims


@dataclass
class DIAYNConfig(SACTrainConfig):
    """DIAYN on a Box-observation environment (PointMass-v0 by default); the SAC fields are the agent's."""

    env_id: str = "rlcourse/PointMass-v0"
    """Gymnasium environment id (rlcourse/PointMass-v0, HalfCheetah-v5, Ant-v5, ...)"""
    num_skills: int = 8
    """number of discrete skills K"""
    total_steps: int = 15_000
    """environment steps of training"""
    episode_length: int | None = 50
    """time limit of one skill episode (steps)"""
    buffer_size: int = 200_000
    """replay capacity (larger than SAC's default: it holds every skill's episodes)"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer sizes of the actor, critics and discriminator (PointMass needs little)"""
    lr: float = 1e-3
    """Adam learning rate of the actor and critics"""
    disc_lr: float = 1e-3
    """Adam learning rate of the discriminator"""
    disc_noise: float = 0.0
    """standard deviation of Gaussian noise added to the discriminator's inputs when it is trained, never
    when it scores the reward (0: none, as in the paper; on the Ant's x-y, in metres: the reward then pays
    for skills ending several disc_noise apart, where it would saturate once they are barely separable)"""
    alpha: float = 0.1
    """SAC entropy temperature (fixed: the DIAYN paper fixes it at 0.1, Sec. 3.2; learn_alpha is off)"""
    learn_alpha: bool = False
    """off, as in the DIAYN paper: a learned alpha would trade the skills' entropy against a pseudo-reward
    whose scale changes as the discriminator learns"""
    tau: float = 0.01
    """target critic Polyak step"""
    xy_prior: bool = False
    """let the discriminator see only the x-y (or x) position of the body (MuJoCo; Sec. 4.2.2 of DIAYN)"""
    eval_episodes: int = 10
    """evaluation rollouts per skill (half train the fresh classifier, half test it)"""


# ---------------------------------------------------------------------------------------------
# ---- given: environment factory ----


def make_env(config: DIAYNConfig) -> SkillWrapper:
    """The skill-conditioned environment: obs = (state, one_hot(z)), z ~ p(z) by ``sample_skill`` at
    every reset (on the environment's generator, so ``reset(seed=s)`` fixes the skill)."""
    return make_skill_env(
        config.env_id, config.num_skills, episode_length=config.episode_length, keep_xy=config.xy_prior,
        env_kwargs=config.env_kwargs, sampler=partial(sample_skill, prior=skill_prior(config.num_skills)),
    )  # fmt: skip


def disc_dims(config: DIAYNConfig) -> tuple[int, ...] | None:
    """State indices the discriminator sees: None (all) or the x-y position under ``xy_prior``."""
    return xy_dims(config.env_id) if config.xy_prior else None


# ---------------------------------------------------------------------------------------------
# what you implement


def skill_prior(num_skills: int) -> np.ndarray:
    """p(z): DIAYN's fixed uniform categorical prior over K skills (Sec. 3.1-3.2).

    Returns a (K,) float64 array of probabilities. A uniform p(z) maximises H(Z), the first
    term of I(S; Z) = H(Z) - H(Z | S), and DIAYN keeps it fixed rather than learning it.
    """
    if num_skills < 1:
        raise ValueError(f"num_skills must be >= 1, got {num_skills}")
    return np.full(num_skills, 1.0 / num_skills)  # SOLUTION: the uniform distribution over num_skills skills


def sample_skill(rng: np.random.Generator, prior: np.ndarray) -> int:
    """Draw one skill index z ~ prior (an int in [0, K)) using only ``rng``.

    Called at the start of every episode: the skill is fixed for a whole episode.
    """
    prior = np.asarray(prior, dtype=np.float64)
    return int(rng.choice(len(prior), p=prior))  # SOLUTION: one draw from the categorical prior with rng


def discriminator_input(
    obs: torch.Tensor, num_skills: int, dims: tuple[int, ...] | list[int] | None = None
) -> torch.Tensor:
    """The features q_phi(z | s) sees, from skill-conditioned observations.

    Args:
        obs: (B, state_dim + K) float tensor, the state followed by the one-hot of z (what
            ``SkillWrapper`` returns).
        num_skills: K.
        dims: state indices to keep (the "x-y prior" of DIAYN Sec. 4.2.2), or None for all.

    Returns (B, len(dims) or state_dim). The one-hot of z must never reach the discriminator:
    it would classify the skill from its own label and the reward would carry no information.
    """
    if obs.ndim != 2 or obs.shape[1] <= num_skills:
        raise ValueError(f"obs must be (B, state_dim + {num_skills}), got {tuple(obs.shape)}")
    # BEGIN SOLUTION: drop the last num_skills columns (the one-hot z), then keep only `dims` if given
    state = obs[:, :-num_skills]
    if dims is not None:
        state = state[:, list(dims)]
    return state
    # END SOLUTION


def pseudo_reward(logits: torch.Tensor, skill: torch.Tensor, log_p_z: torch.Tensor) -> torch.Tensor:
    """DIAYN's reward r = log q_phi(z | s') - log p(z) (Eq. 3) for each transition.

    Args:
        logits: (B, K) discriminator logits at the next states s'.
        skill: (B,) int64 skill of each transition.
        log_p_z: (K,) log prior probabilities.

    Returns (B,) float. At chance (q_phi = p) the reward is 0; it is at most -log p(z) = log K
    with a uniform prior. Use a numerically stable log-softmax.
    """
    # BEGIN SOLUTION: log_softmax of the logits at the skill taken, minus log p(z) of that skill
    log_q = F.log_softmax(logits, dim=-1).gather(-1, skill.long().unsqueeze(-1)).squeeze(-1)
    return log_q - log_p_z[skill.long()]
    # END SOLUTION


def discriminator_loss(logits: torch.Tensor, skill: torch.Tensor) -> torch.Tensor:
    """Cross-entropy -E[log q_phi(z | s')] of the true skills (maximum likelihood, Sec. 3.2).

    Args: logits (B, K), skill (B,) int64. Returns a scalar tensor (mean over the batch).
    """
    return F.cross_entropy(logits, skill.long())  # SOLUTION: the mean negative log-likelihood of the skill


def diayn_update(
    agent: SACAgent,
    batch: dict[str, torch.Tensor],
    discriminator: nn.Module,
    disc_optimizer: torch.optim.Optimizer,
    num_skills: int,
    log_p_z: torch.Tensor,
    dims: tuple[int, ...] | None = None,
    reward_hook: Callable[[dict, torch.Tensor], torch.Tensor] | None = None,
) -> dict[str, float]:
    """One DIAYN step on a replay batch (Algorithm 1 of the paper, inner loop).

    ``batch`` holds ``obs``, ``action``, ``reward`` (the environment's, stored at collection:
    DIAYN ignores it), ``next_obs``, ``terminated`` and ``skill`` (B,) int64, as tensors.

    1. Recompute the pseudo-reward of every transition with the *current* discriminator,
       scoring the next state s' (no gradient into the discriminator here).
    2. ``agent.update`` on the batch with that reward, or with ``reward_hook(batch, reward)``
       when a hook is given (SMERL combines the pseudo-reward with the task reward this way).
    3. One step of ``disc_optimizer`` on ``discriminator_loss`` of the same next states s'.

    Returns ``agent.update``'s dict plus ``disc_loss``, ``disc_accuracy`` (batch accuracy of
    q_phi) and ``pseudo_reward`` (batch mean of the DIAYN reward), all floats.
    """
    # BEGIN SOLUTION: reward from the current discriminator on s' (or the hook's), SAC update, discriminator step on s'
    feats = discriminator_input(as_tensor(batch["next_obs"]), num_skills, dims)
    skill = torch.as_tensor(batch["skill"], dtype=torch.long)
    with torch.no_grad():
        reward = pseudo_reward(discriminator(feats), skill, log_p_z)
    sac_reward = reward if reward_hook is None else reward_hook(batch, reward)
    info = agent.update({**batch, "reward": sac_reward})
    logits = discriminator(feats)
    loss = discriminator_loss(logits, skill)
    disc_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    disc_optimizer.step()
    info["disc_loss"] = loss.item()
    info["disc_accuracy"] = (logits.argmax(-1) == skill).float().mean().item()
    info["pseudo_reward"] = reward.mean().item()
    return info
    # END SOLUTION


# ---------------------------------------------------------------------------------------------
# ---- given: the training loop (the course's SAC loop with diayn_update as its update) ----


def diayn_learner(config: DIAYNConfig, env: SkillWrapper, reward_hook: Callable | None = None) -> Learner:
    """DIAYN as the SAC loop's learner (its factory, called after seeding): the agent, the
    discriminator, ``diayn_update`` as the update and the skill stored with every transition.
    ``reward_hook`` is handed to ``diayn_update`` (SMERL's reward)."""
    k = config.num_skills
    dims = disc_dims(config)
    log_p_z = torch.as_tensor(np.log(skill_prior(k)), dtype=torch.float32)
    state_dim = env.observation_space.shape[0] - k
    agent = make_agent(config, env)
    with torch_stream(config.seed):  # the discriminator's initial weights: a stream of their own, from the seed
        disc = Discriminator(state_dim if dims is None else len(dims), k, tuple(config.hidden), config.disc_noise)
    disc_opt = torch.optim.Adam(disc.parameters(), lr=config.disc_lr)
    update = partial(diayn_update, agent, discriminator=disc, disc_optimizer=disc_opt, num_skills=k, log_p_z=log_p_z,
                     dims=dims, reward_hook=reward_hook)  # fmt: skip
    return Learner(agent, update=update, extra_fields={"skill": ((), np.int64)}, extras=skill_of,
                   results=lambda: {"discriminator": disc, "dims": dims}, desc=f"DIAYN K={k}")  # fmt: skip


def skill_of(step: Step) -> dict:
    """The replay's extra field of one step: the skill the wrapper reported."""
    return {"skill": step.info["skill"]}


def train(config: DIAYNConfig) -> dict:
    """Train DIAYN; returns ``agent``, ``discriminator``, ``history`` (mean update diagnostics every
    ``log_every`` steps: disc_loss, disc_accuracy, pseudo_reward, critic_loss, ...), ``dims`` and
    the loop's timings."""
    return sac.train(config, diayn_learner, env=make_env(config))
