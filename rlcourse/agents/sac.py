"""Soft actor-critic (Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and Applications"): the
course's one implementation for continuous actions.

API in one screen::

    from rlcourse.agents.sac import SACAgent, SACConfig
    from rlcourse.buffers import ReplayBuffer

    agent = SACAgent(obs_dim, act_dim, SACConfig(hidden=(256, 256)), action_low=env.action_space.low,
                     action_high=env.action_space.high)
    a = agent.act(obs)                           # numpy in, numpy out; obs (obs_dim,) or (n, obs_dim)
    a = agent.act(obs, deterministic=True)       # tanh(mean): for evaluation
    buf = ReplayBuffer.for_transitions(100_000, obs_dim, act_dim)
    buf.add(obs=obs, action=a, reward=r, next_obs=obs2, terminated=term)   # terminated, not truncated
    info = agent.update(buf.sample(256, rng))    # dict[str, float]: losses, alpha, q, entropy

- ``update(batch)`` takes a dict of numpy arrays or tensors with keys ``obs`` (B, obs_dim),
  ``action`` (B, act_dim) in the *environment's* action units, ``reward`` (B,), ``next_obs``
  (B, obs_dim), ``terminated`` (B,) in {0, 1}; other keys are ignored. A caller that relabels
  rewards (DIAYN's pseudo-reward, HER's relabelled goals) just overwrites ``reward`` (and ``obs``,
  ``next_obs``) in the dict before calling ``update``.
- One ``update`` call does one critic step, one actor step (every ``actor_every`` calls), one
  temperature step (when ``learn_alpha``) and one Polyak step of the target critics with ``tau``.
- Internally the policy lives in [-1, 1]^act_dim (a tanh-squashed Gaussian); ``act`` rescales to
  ``[action_low, action_high]`` and ``update`` maps stored actions back, so the critics always see
  actions in [-1, 1] and ``log_prob`` is the density of the squashed action (Eq. 21 of the paper).
- ``alpha`` is the entropy temperature (``learn_alpha=False``: fixed at ``SACConfig.alpha``;
  otherwise tuned towards ``target_entropy``, default ``-act_dim``, Eq. 18).
- Pure math lives in module-level functions (``tanh_gaussian_log_prob``, ``soft_q_target``,
  ``critic_loss``, ``actor_loss``, ``temperature_loss``) so they can be tested and reused alone.
- ``train(SACTrainConfig)`` is a plain loop for a Gymnasium env id with a Box observation
  (``python -m rlcourse.agents.sac --env-id Pendulum-v1 --total-steps 10000``).
- Call ``rlcourse.seeding.seed_everything(seed, torch_threads=1)`` first: small networks are
  fastest on one CPU thread.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.buffers import ReplayBuffer
from rlcourse.logger import progress
from rlcourse.nets import as_tensor, mlp, soft_update
from rlcourse.seeding import seed_everything


@dataclass
class SACConfig:
    """Soft actor-critic hyperparameters (the agent only; see ``SACTrainConfig`` for a run)."""

    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of the actor and of each critic"""
    lr: float = 3e-4
    """Adam learning rate of the actor and the critics"""
    alpha_lr: float = 3e-4
    """Adam learning rate of log(alpha) when learn_alpha"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.005
    """target critic Polyak step: target <- (1 - tau) target + tau critic"""
    alpha: float = 0.2
    """entropy temperature (its initial value when learn_alpha)"""
    learn_alpha: bool = True
    """tune alpha so that the policy's entropy tracks target_entropy (Haarnoja et al. 2018b, Eq. 18)"""
    target_entropy: float | None = None
    """entropy target in nats for learned alpha (None: -act_dim)"""
    actor_every: int = 1
    """update the actor (and alpha) once every this many critic updates"""
    log_std_min: float = -5.0
    """lower bound of the Gaussian's log standard deviation (before tanh)"""
    log_std_max: float = 2.0
    """upper bound of the Gaussian's log standard deviation (before tanh)"""


# ---------------------------------------------------------------------------------------------
# networks


class TanhGaussianActor(nn.Module):
    """pi(a|s): a = tanh(u), u ~ N(mean(s), std(s)^2) per action dimension."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], log_std_min: float, log_std_max: float):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim, hidden)
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, log_std), each (B, act_dim); log_std squashed smoothly into [min, max]."""
        mean, raw = self.net(obs).chunk(2, dim=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (torch.tanh(raw) + 1)
        return mean, log_std


class TwinQ(nn.Module):
    """Two independent critics Q_1(s, a), Q_2(s, a) (clipped double Q, Fujimoto et al. 2018)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, 1, hidden)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q_1, Q_2), each (B,), for obs (B, obs_dim) and action (B, act_dim) in [-1, 1]."""
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


# ---------------------------------------------------------------------------------------------
# pure math (SAC paper, Haarnoja et al. 2018b; equation numbers refer to it)

_LOG2 = math.log(2.0)


def tanh_log_det_jacobian(pre_tanh: torch.Tensor) -> torch.Tensor:
    """log(1 - tanh(u)^2) per element, computed stably as 2 (log 2 - u - softplus(-2u))."""
    return 2.0 * (_LOG2 - pre_tanh - F.softplus(-2.0 * pre_tanh))


def tanh_gaussian_log_prob(pre_tanh: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(a|s) of a = tanh(u), u ~ N(mean, exp(log_std)^2), summed over action dimensions.

    Eq. 21: log pi(a|s) = log N(u; mean, std) - sum_i log(1 - tanh(u_i)^2).
    Args are (B, act_dim) float tensors; returns (B,).
    """
    var_term = ((pre_tanh - mean) / log_std.exp()).pow(2)
    gauss = -0.5 * var_term - log_std - 0.5 * math.log(2 * math.pi)
    return (gauss - tanh_log_det_jacobian(pre_tanh)).sum(-1)


def sample_tanh_gaussian(mean: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised sample a = tanh(mean + std * eps) and its log-probability (B,)."""
    u = mean + log_std.exp() * torch.randn_like(mean)
    return torch.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


def soft_q_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q1: torch.Tensor,
    next_q2: torch.Tensor,
    next_log_prob: torch.Tensor,
    gamma: float,
    alpha: float,
) -> torch.Tensor:
    """y = r + gamma (1 - terminated) (min(Q1', Q2') - alpha log pi(a'|s')), a' ~ pi(.|s') (Eq. 3, 5).

    All (B,) tensors; bootstraps through truncation (only ``terminated`` stops it).
    """
    soft_value = torch.minimum(next_q1, next_q2) - alpha * next_log_prob
    return reward + gamma * (1.0 - terminated) * soft_value


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum of the two critics' mean squared soft Bellman errors (Eq. 5, with 1/2 dropped)."""
    target = target.detach()
    return F.mse_loss(q1, target) + F.mse_loss(q2, target)


def actor_loss(log_prob: torch.Tensor, q1: torch.Tensor, q2: torch.Tensor, alpha: float) -> torch.Tensor:
    """E[alpha log pi(a|s) - min(Q1, Q2)(s, a)] with a reparameterised a ~ pi(.|s) (Eq. 7)."""
    return (alpha * log_prob - torch.minimum(q1, q2)).mean()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """-E[log_alpha (log pi(a|s) + target_entropy)] (Eq. 18, parameterised by log alpha).

    Its gradient raises alpha when the entropy -E[log pi] is below ``target_entropy``.
    """
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


# ---------------------------------------------------------------------------------------------
# agent


class SACAgent:
    """Actor, twin critics with targets, temperature and their optimizers.

    Args:
        obs_dim, act_dim: flat observation and action sizes.
        config: hyperparameters.
        action_low, action_high: the environment's action bounds (scalars or (act_dim,) arrays).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        action_low: float | np.ndarray = -1.0,
        action_high: float | np.ndarray = 1.0,
    ):
        self.config = config = config or SACConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        low = np.broadcast_to(np.asarray(action_low, dtype=np.float32), (act_dim,))
        high = np.broadcast_to(np.asarray(action_high, dtype=np.float32), (act_dim,))
        if not np.all(np.isfinite(low) & np.isfinite(high) & (high > low)):
            raise ValueError("action bounds must be finite with high > low")
        self._scale, self._bias = (high - low) / 2, (high + low) / 2
        self._scale_t, self._bias_t = as_tensor(self._scale), as_tensor(self._bias)
        hidden = tuple(config.hidden)
        self.actor = TanhGaussianActor(obs_dim, act_dim, hidden, config.log_std_min, config.log_std_max)
        self.critic = TwinQ(obs_dim, act_dim, hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, foreach=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr, foreach=True)
        self.log_alpha = torch.tensor(math.log(config.alpha), requires_grad=config.learn_alpha)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr) if config.learn_alpha else None
        self.target_entropy = float(-act_dim if config.target_entropy is None else config.target_entropy)
        self.updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions in the environment's units for ``obs`` (obs_dim,) or (n, obs_dim); numpy float32."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        mean, log_std = self.actor(torch.from_numpy(obs[None] if single else obs))
        u = mean if deterministic else mean + log_std.exp() * torch.randn_like(mean)
        a = torch.tanh(u).numpy() * self._scale + self._bias
        return a[0] if single else a

    def _to_unit(self, action: torch.Tensor) -> torch.Tensor:
        return ((action - self._bias_t) / self._scale_t).clamp(-1.0, 1.0)

    def update(self, batch: dict) -> dict[str, float]:
        """One SAC step on a batch (see the module docstring for the keys); returns diagnostics."""
        cfg = self.config
        obs, next_obs = as_tensor(batch["obs"]), as_tensor(batch["next_obs"])
        action = self._to_unit(as_tensor(batch["action"]))
        reward = as_tensor(batch["reward"]).reshape(-1)
        terminated = as_tensor(batch["terminated"]).reshape(-1)
        alpha = self.alpha

        with torch.no_grad():
            next_a, next_logp = sample_tanh_gaussian(*self.actor(next_obs))
            tq1, tq2 = self.critic_target(next_obs, next_a)
            target = soft_q_target(reward, terminated, tq1, tq2, next_logp, cfg.gamma, alpha)
        q1, q2 = self.critic(obs, action)
        loss_q = critic_loss(q1, q2, target)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()
        info = {"critic_loss": loss_q.item(), "q_mean": q1.detach().mean().item(), "alpha": alpha}

        if self.updates % cfg.actor_every == 0:
            self.critic.requires_grad_(False)  # the actor step must not move the critics
            a, logp = sample_tanh_gaussian(*self.actor(obs))
            pq1, pq2 = self.critic(obs, a)
            loss_pi = actor_loss(logp, pq1, pq2, alpha)
            self.actor_opt.zero_grad(set_to_none=True)
            loss_pi.backward()
            self.actor_opt.step()
            self.critic.requires_grad_(True)
            info.update(actor_loss=loss_pi.item(), entropy=-logp.detach().mean().item())
            if self.alpha_opt is not None:
                loss_a = temperature_loss(self.log_alpha, logp, self.target_entropy)
                self.alpha_opt.zero_grad(set_to_none=True)
                loss_a.backward()
                self.alpha_opt.step()
                info["alpha_loss"] = loss_a.item()

        soft_update(self.critic_target, self.critic, cfg.tau)
        self.updates += 1
        return info

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])


# ---------------------------------------------------------------------------------------------
# a plain training loop for Gymnasium envs with Box observations and actions


@dataclass
class SACTrainConfig(SACConfig):
    """SAC on a Gymnasium environment with flat Box observations."""

    env_id: str = "Pendulum-v1"
    """Gymnasium environment id"""
    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    total_steps: int = 10_000
    """environment steps"""
    learning_starts: int = 1_000
    """uniformly random actions (and no updates) for this many first steps"""
    batch_size: int = 256
    """transitions per update"""
    buffer_size: int = 100_000
    """replay capacity"""
    updates_per_step: int = 1
    """gradient updates per environment step after learning_starts"""


def evaluate(agent: SACAgent, env: gym.Env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the deterministic policy over ``episodes``."""
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(agent.act(obs, deterministic=True))
            ret += float(r)
            done = term or trunc
        returns.append(ret)
    return float(np.mean(returns))


def train(config: SACTrainConfig) -> dict:
    """Run SAC; returns ``returns`` (per finished episode), ``eval_return`` and the agent."""
    rng = seed_everything(config.seed, torch_threads=1)
    env = gym.make(config.env_id)
    obs, _ = env.reset(seed=config.seed)
    env.action_space.seed(config.seed)
    obs_dim, act_dim = int(np.prod(env.observation_space.shape)), int(np.prod(env.action_space.shape))
    agent = SACAgent(obs_dim, act_dim, config, env.action_space.low, env.action_space.high)
    buf = ReplayBuffer.for_transitions(config.buffer_size, obs_dim, act_dim)
    returns, ep_ret = [], 0.0
    bar = progress(config.total_steps, f"SAC {config.env_id}")
    for step in range(config.total_steps):
        if step < config.learning_starts:
            action = env.action_space.sample()
        else:
            action = agent.act(obs)
        next_obs, r, term, trunc, _ = env.step(action)
        buf.add(obs=obs, action=action, reward=r, next_obs=next_obs, terminated=float(term))
        ep_ret += float(r)
        obs = next_obs
        if term or trunc:
            returns.append(ep_ret)
            ep_ret = 0.0
            obs, _ = env.reset()
        if step >= config.learning_starts:
            for _ in range(config.updates_per_step):
                agent.update(buf.sample(config.batch_size, rng))
        bar.update(1)
    bar.close()
    eval_env = gym.make(config.env_id)
    return {
        "returns": returns,
        "eval_return": evaluate(agent, eval_env, 5, config.seed + 10_000),
        "agent": agent,
    }


def main(argv: list[str] | None = None) -> None:
    from rlcourse.config import parse_config

    config = parse_config(SACTrainConfig, argv)
    out = train(config)
    print(f"{config.env_id}: eval return {out['eval_return']:.1f} after {config.total_steps} steps")


if __name__ == "__main__":
    main()
