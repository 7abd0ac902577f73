"""DIAYN: Diversity is All You Need (Eysenbach, Gupta, Ibarz, Levine, ICLR 2019).

Skills are a policy pi(a | s, z) conditioned on a discrete latent z ~ p(z). A discriminator
q_phi(z | s) learns to tell the skill from the state it visits; SAC maximises the pseudo-reward

    r_z(s') = log q_phi(z | s') - log p(z)                                    (DIAYN Eq. 3)

whose expectation lower-bounds I(S; Z) (Sec. 3.1, via the Barber-Agakov bound), while SAC's
entropy bonus keeps H(A | S, Z) high. The reward is recomputed with the *current* discriminator
every time a batch is drawn from the replay buffer (Algorithm 1), and the discriminator is
trained on the same next states s' that the reward scores.

You implement: ``skill_prior``, ``sample_skill``, ``discriminator_input``, ``pseudo_reward``,
``discriminator_loss`` and ``diayn_update``. The rest (networks, the loop, evaluation) is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointMass-v0)
from rlcourse.agents.sac import SACAgent, SACConfig
from rlcourse.buffers import ReplayBuffer
from rlcourse.logger import progress
from rlcourse.nets import as_tensor, mlp
from rlcourse.seeding import seed_everything
from rlcourse.wrappers import SkillWrapper


@dataclass
class DIAYNConfig:
    """DIAYN on a Box-observation environment (PointMass-v0 by default)."""

    env_id: str = "rlcourse/PointMass-v0"
    """Gymnasium environment id (rlcourse/PointMass-v0, HalfCheetah-v5, Ant-v5, ...)"""
    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    skills: int = 8
    """number of discrete skills K"""
    total_steps: int = 15_000
    """environment steps of training"""
    episode_length: int = 50
    """time limit of one skill episode (steps)"""
    learning_starts: int = 1_000
    """uniformly random actions (and no updates) for this many first steps"""
    batch_size: int = 256
    """transitions per SAC and discriminator update"""
    buffer_size: int = 200_000
    """replay capacity"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer sizes of the actor, critics and discriminator"""
    lr: float = 1e-3
    """Adam learning rate of the actor and critics"""
    disc_lr: float = 1e-3
    """Adam learning rate of the discriminator"""
    alpha: float = 0.1
    """SAC entropy temperature (fixed, as in the DIAYN paper's experiments)"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.01
    """target critic Polyak step"""
    xy_prior: bool = False
    """let the discriminator see only the x-y (or x) position of the body (MuJoCo; Sec. 4.2.1 of DIAYN)"""
    eval_episodes: int = 10
    """evaluation rollouts per skill (half train the fresh classifier, half test it)"""


# ---------------------------------------------------------------------------------------------
# environment factory (given)

#: observation indices of the body's position when MuJoCo keeps it in the observation
XY_DIMS = {"HalfCheetah": (0,), "Ant": (0, 1), "Hopper": (0,), "Walker2d": (0,), "Humanoid": (0, 1)}


def make_env(config: DIAYNConfig) -> gym.Env:
    """The skill-conditioned environment: obs = (state, one_hot(z)), z resampled each episode."""
    kwargs = {}
    family = config.env_id.split("/")[-1].split("-")[0]
    if config.xy_prior and family in XY_DIMS:
        kwargs["exclude_current_positions_from_observation"] = False  # keep the x(-y) position
    env = gym.make(config.env_id, max_episode_steps=config.episode_length, **kwargs)
    return SkillWrapper(env, config.skills)


def disc_dims(config: DIAYNConfig) -> tuple[int, ...] | None:
    """State indices the discriminator sees: None (all) or the x-y position under ``xy_prior``."""
    family = config.env_id.split("/")[-1].split("-")[0]
    if config.xy_prior:
        return XY_DIMS.get(family, (0, 1))
    return None


# ---------------------------------------------------------------------------------------------
# networks (given)


class Discriminator(nn.Module):
    """q_phi(z | s): an MLP from discriminator features to K logits."""

    def __init__(self, in_dim: int, num_skills: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.net = mlp(in_dim, num_skills, hidden)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, in_dim) float32 features -> (B, K) unnormalised logits."""
        return self.net(features)


# ---------------------------------------------------------------------------------------------
# what you implement


def skill_prior(num_skills: int) -> np.ndarray:
    """p(z): DIAYN's fixed uniform categorical prior over K skills (Sec. 3.2).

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
        dims: state indices to keep (the "x-y prior" of DIAYN Sec. 4.2.1), or None for all.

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
    discriminator: nn.Module,
    disc_optimizer: torch.optim.Optimizer,
    batch: dict[str, np.ndarray],
    num_skills: int,
    log_p_z: torch.Tensor,
    dims: tuple[int, ...] | None = None,
) -> dict[str, float]:
    """One DIAYN step on a replay batch (Algorithm 1 of the paper, inner loop).

    ``batch`` holds ``obs``, ``action``, ``reward`` (whatever was stored at collection: ignore
    it), ``next_obs``, ``terminated`` and ``skill`` (B,) int64, as numpy arrays.

    1. Recompute the pseudo-reward of every transition with the *current* discriminator,
       scoring the next state s' (no gradient into the discriminator here).
    2. ``agent.update`` on the batch with that reward.
    3. One step of ``disc_optimizer`` on ``discriminator_loss`` of the same next states s'.

    Returns ``agent.update``'s dict plus ``disc_loss``, ``disc_accuracy`` (batch accuracy of
    q_phi) and ``pseudo_reward`` (batch mean), all floats.
    """
    # BEGIN SOLUTION: reward from the current discriminator on s', SAC update, then discriminator step on s'
    feats = discriminator_input(as_tensor(batch["next_obs"]), num_skills, dims)
    skill = torch.as_tensor(batch["skill"], dtype=torch.long)
    with torch.no_grad():
        reward = pseudo_reward(discriminator(feats), skill, log_p_z)
    info = agent.update({**batch, "reward": reward})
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
# ---- given: do not edit below ----


def rollout_skill(agent: SACAgent, env: gym.Env, skill: int, seed: int, deterministic: bool = False) -> dict:
    """One episode with a fixed skill: ``states`` (T + 1, state_dim), ``return`` (env reward)."""
    obs, _ = env.reset(seed=seed, options={"skill": skill})
    k = env.num_skills
    states, ret, done = [obs[:-k]], 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(agent.act(obs, deterministic=deterministic))
        states.append(obs[:-k])
        ret += float(r)
        done = term or trunc
    return {"states": np.stack(states), "return": ret}


def heldout_accuracy(
    features: np.ndarray, labels: np.ndarray, episode: np.ndarray, num_skills: int, seed: int, steps: int = 400
) -> float:
    """Accuracy of a *fresh* classifier on held-out episodes (the issue's discriminator_accuracy).

    Episodes with even ``episode`` index train an MLP classifier from scratch (full-batch Adam);
    the odd ones test it, state by state. It measures how well skills can be told apart from the
    states they visit, independently of the discriminator DIAYN trained.
    """
    train, test = episode % 2 == 0, episode % 2 == 1
    x, y = as_tensor(features), torch.as_tensor(labels, dtype=torch.long)
    mu, sd = x[train].mean(0), x[train].std(0) + 1e-6
    x = (x - mu) / sd
    with torch.random.fork_rng():  # a seeded classifier that leaves the caller's torch stream alone
        torch.manual_seed(seed)
        clf = mlp(x.shape[1], num_skills, (64, 64))
    opt = torch.optim.Adam(clf.parameters(), lr=1e-2)
    for _ in range(steps):
        loss = F.cross_entropy(clf(x[train]), y[train])
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return float((clf(x[test]).argmax(-1) == y[test]).float().mean())


def evaluate_skills(agent: SACAgent, config: DIAYNConfig, seed: int) -> dict:
    """Roll out every skill ``eval_episodes`` times (stochastic policy) on fresh seeds.

    Returns ``traces`` (per skill, a list of (T + 1, state_dim) arrays), ``final_positions``
    (K, 2) means (K, 1 for HalfCheetah's x), ``discriminator_accuracy`` (fresh classifier,
    held-out episodes, all visited states after the start) and ``mean_pairwise_final_distance``
    (between the skills' mean final positions: the x-y prior's dimensions when it is on, else the
    first two state entries, the x-y position on PointMass).
    """
    env = make_env(config)
    k = config.skills
    dims = disc_dims(config)
    traces, feats, labels, eps = [], [], [], []
    for z in range(k):
        tz = []
        for e in range(config.eval_episodes):
            states = rollout_skill(agent, env, z, seed=seed + 1000 * z + e)["states"]
            tz.append(states)
            f = states[1:] if dims is None else states[1:, list(dims)]
            feats.append(f)
            labels.append(np.full(len(f), z))
            eps.append(np.full(len(f), e))
        traces.append(tz)
    xy = list(dims) if dims is not None else [0, 1][: traces[0][0].shape[1]]
    finals = np.array([np.mean([t[-1, xy] for t in tz], axis=0) for tz in traces])
    dists = [np.linalg.norm(finals[i] - finals[j]) for i in range(k) for j in range(i + 1, k)]
    acc = heldout_accuracy(np.concatenate(feats), np.concatenate(labels), np.concatenate(eps), k, seed)
    return {
        "traces": traces,
        "final_positions": finals,
        "discriminator_accuracy": acc,
        "mean_pairwise_final_distance": float(np.mean(dists)) if dists else 0.0,
    }


def train(config: DIAYNConfig, callback=None) -> dict:
    """Train DIAYN; returns ``agent``, ``discriminator``, ``history`` (per 1000 steps) and
    ``log_p_z``. ``callback(step, agent, discriminator)`` (optional) runs every 1000 steps."""
    rng = seed_everything(config.seed, torch_threads=1)
    env = make_env(config)
    k = config.skills
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    state_dim = obs_dim - k
    dims = disc_dims(config)
    prior = skill_prior(k)
    log_p_z = torch.as_tensor(np.log(prior), dtype=torch.float32)
    sac_cfg = SACConfig(
        hidden=config.hidden, lr=config.lr, gamma=config.gamma, tau=config.tau, alpha=config.alpha, learn_alpha=False
    )
    agent = SACAgent(obs_dim, act_dim, sac_cfg, env.action_space.low, env.action_space.high)
    disc = Discriminator(state_dim if dims is None else len(dims), k, config.hidden)
    disc_opt = torch.optim.Adam(disc.parameters(), lr=config.disc_lr)
    buf = ReplayBuffer(
        config.buffer_size,
        {
            "obs": (obs_dim,),
            "action": (act_dim,),
            "reward": (),
            "next_obs": (obs_dim,),
            "terminated": (),
            "skill": ((), np.int64),
        },
    )
    env.action_space.seed(config.seed)
    obs, info = env.reset(seed=config.seed, options={"skill": sample_skill(rng, prior)})
    history: list[dict] = []
    window: list[dict] = []
    bar = progress(config.total_steps, f"DIAYN K={k}")
    for step in range(config.total_steps):
        action = env.action_space.sample() if step < config.learning_starts else agent.act(obs)
        next_obs, _, term, trunc, info = env.step(action)
        # the stored reward is the pseudo-reward at collection time, kept only for logging:
        # diayn_update recomputes it with the current discriminator
        with torch.no_grad():
            feats = discriminator_input(as_tensor(next_obs[None]), k, dims)
            r_collect = float(pseudo_reward(disc(feats), torch.tensor([info["skill"]]), log_p_z)[0])
        buf.add(
            obs=obs, action=action, reward=r_collect, next_obs=next_obs, terminated=float(term), skill=info["skill"]
        )
        obs = next_obs
        if term or trunc:
            obs, info = env.reset(options={"skill": sample_skill(rng, prior)})
        if step >= config.learning_starts:
            window.append(diayn_update(agent, disc, disc_opt, buf.sample(config.batch_size, rng), k, log_p_z, dims))
        if (step + 1) % 1000 == 0:
            recent = buf.data["reward"][(buf.pos - np.arange(1, 1001)) % buf.capacity]
            row = {"step": step + 1, "collected_reward": float(recent.mean())}
            if window:
                row.update({key: float(np.mean([w[key] for w in window])) for key in window[0]})
            history.append(row)
            window = []
            if callback is not None:
                callback(step + 1, agent, disc)
        bar.update(1)
    bar.close()
    return {"agent": agent, "discriminator": disc, "history": history, "log_p_z": log_p_z, "dims": dims}


def main(argv: list[str] | None = None) -> None:
    from rlcourse.config import parse_config

    config = parse_config(DIAYNConfig, argv)
    out = train(config)
    ev = evaluate_skills(out["agent"], config, seed=config.seed + 100_000)
    print(
        f"discriminator_accuracy {ev['discriminator_accuracy']:.3f}, "
        f"mean_pairwise_final_distance {ev['mean_pairwise_final_distance']:.3f}"
    )


if __name__ == "__main__":
    main()
