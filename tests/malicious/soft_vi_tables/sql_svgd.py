"""Hostile hw2 submission (see soft_q.py and soft_dqn.py): the reference's sql_svgd.py as it is.

Soft Q-learning for continuous actions with amortized SVGD (Part 5).

Haarnoja et al. (2017), "Reinforcement Learning with Deep Energy-Based Policies", Algorithm 1:

* **Soft Q-function** ``Q_theta(s, a)``, regressed on ``y = r + gamma * (1 - terminated) * V_target(s')``
  where the soft value ``V(s') = alpha * log E_{a' ~ q}[exp(Q(s', a') / alpha) / q(a')]`` is
  estimated by importance sampling with a uniform proposal ``q`` over the action box (Eq. 10).
* **Sampler** ``a = f_phi(s, xi)``, ``xi ~ N(0, I)``: a network that draws approximate samples of
  the energy-based policy ``pi(a | s) ∝ exp(Q(s, a) / alpha)``. It is trained by amortized Stein
  variational gradient descent (Liu & Wang, 2016; Wang & Liu, 2016): the particles
  ``a_i = f_phi(s, xi_i)`` should move along the Stein direction (Eq. 13)

      Δa_i = E_{a_j} [ κ(a_j, a_i) ∇_{a_j} log p(a_j) + ∇_{a_j} κ(a_j, a_i) ],   log p(a) = Q(s, a) / alpha,

  and the sampler's parameters follow it through the chain rule, ``∇_phi J = E[Δa_i · ∂a_i/∂phi]`` (Eq. 14).
  The first term pulls particles towards high Q (weighted by the kernel), the second pushes them
  apart: without it every particle would collapse on one mode.
* ``κ`` is an RBF kernel whose bandwidth follows the median heuristic (Liu & Wang, 2016).

Run it with ``python -m assignments.hw2_soft_q.experiment multigoal``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import rlcourse  # noqa: F401  (registers rlcourse/MultiGoal-v0)
from rlcourse.buffers import ReplayBuffer
from rlcourse.logger import RunLog, progress
from rlcourse.nets import as_tensor, mlp, soft_update
from rlcourse.seeding import seed_env, seed_everything


@dataclass
class SQLConfig:
    """Soft Q-learning with an amortized SVGD sampler (Haarnoja et al., 2017, Algorithm 1)."""

    env_id: str = "rlcourse/MultiGoal-v0"
    """Gymnasium environment id (Box observations, Box actions in [-1, 1]^d)"""
    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    total_steps: int = 10_000
    """environment steps of training (one gradient step each after learning_starts)"""
    alpha: float = 1.0
    """entropy temperature, in units of the scaled reward"""
    reward_scale: float = 0.1
    """rewards are multiplied by this before learning (alpha = 1 on rewards scaled by 0.1 is alpha = 10 on
    the raw ones, the paper's setting)"""
    gamma: float = 0.99
    """discount factor"""
    q_lr: float = 3e-4
    """Adam learning rate of the Q-network"""
    sampler_lr: float = 3e-4
    """Adam learning rate of the sampler network"""
    batch_size: int = 64
    """transitions per gradient step"""
    buffer_size: int = 100_000
    """replay capacity"""
    learning_starts: int = 1_000
    """uniformly random actions (and no updates) for this many first steps: a replay buffer that covers
    all four directions keeps the first Q-functions symmetric (with 100, some seeds lose a goal)"""
    tau: float = 0.005
    """Polyak rate of the target Q-network"""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of both networks"""
    value_particles: int = 16
    """uniform action samples per next state for the importance-sampled soft value"""
    kernel_particles: int = 32
    """sampler particles per state for the SVGD update"""
    kernel_update_ratio: float = 0.5
    """fraction of the kernel particles that are moved; the rest define the empirical distribution"""
    sampler_loss: str = "svgd"
    """how the sampler learns: svgd (the Stein direction, the paper's) or max_q (maximise Q(s, f(s, xi))
    alone: a deterministic-actor ablation, written question 4)"""
    eval_episodes: int = 100
    """stochastic rollouts of the sampler from the origin at the end"""


def make_env(config: SQLConfig) -> gym.Env:
    """The training environment."""
    return gym.make(config.env_id)


class QNetwork(nn.Module):
    """``Q_theta(s, a)``: observations ``(..., obs_dim)`` and actions ``(..., act_dim)`` to ``(...)``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        obs = obs.expand(*action.shape[:-1], obs.shape[-1])
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


class Sampler(nn.Module):
    """``a = f_phi(s, xi) = tanh(MLP([s, xi]))`` with ``xi ~ N(0, I_act_dim)``: the amortized SVGD sampler."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(obs_dim + act_dim, act_dim, hidden)

    def forward(self, obs: torch.Tensor, n_particles: int) -> torch.Tensor:
        """``n_particles`` actions per observation: ``(B, obs_dim) -> (B, n_particles, act_dim)``."""
        xi = torch.randn(obs.shape[0], n_particles, self.act_dim)
        obs = obs[:, None, :].expand(-1, n_particles, -1)
        return torch.tanh(self.net(torch.cat([obs, xi], dim=-1)))


# ---------------------------------------------------------------- the math you implement


def soft_value_is(q: torch.Tensor, log_proposal: torch.Tensor | float, alpha: float) -> torch.Tensor:
    """Importance-sampled soft value ``V = alpha * log( (1/M) sum_i exp(Q_i / alpha) / q(a_i) )`` (Eq. 10).

    With ``a_i ~ q`` this estimates ``alpha * log ∫ exp(Q(s, a) / alpha) da``. Compute it with a
    logsumexp (``Q / alpha`` reaches hundreds).

    Args:
        q: ``(B, M)`` Q-values of ``M`` sampled actions per state.
        log_proposal: ``log q(a_i)``, ``(B, M)`` or a float (a uniform proposal over
            ``[-1, 1]^d`` has ``log q = -d log 2``).
        alpha: temperature, > 0.

    Returns:
        ``(B,)`` soft values.
    """
    return alpha * (torch.logsumexp(q / alpha - log_proposal, dim=1) - math.log(q.shape[1]))


def median_bandwidth(x: torch.Tensor, y: torch.Tensor, h_min: float = 1e-3) -> torch.Tensor:
    """The median heuristic ``h = median_{i,j} ||x_i - y_j||^2 / log(Kx)``, at least ``h_min``.

    Liu & Wang (2016), Section 5: with this ``h`` a particle's own kernel weight and the sum of the
    others' are balanced, ``sum_j κ(x_i, x_j) ≈ Kx exp(-median/h) = 1``. The median is taken over all
    ``Kx * Ky`` pairs of each leading index (``np.median`` convention: the mean of the two middle
    values for an even count). No gradient flows through ``h``.

    Args:
        x: ``(..., Kx, D)`` particles; ``Kx >= 2``.
        y: ``(..., Ky, D)`` particles.
        h_min: floor on the bandwidth.

    Returns:
        ``(...)`` bandwidths.
    """
    if x.shape[-2] < 2:
        raise ValueError("the median heuristic needs at least two particles in x")
    sq = ((x[..., :, None, :] - y[..., None, :, :]) ** 2).sum(-1).flatten(-2).detach()
    srt, n = sq.sort(dim=-1).values, sq.shape[-1]
    med = 0.5 * (srt[..., (n - 1) // 2] + srt[..., n // 2])
    return (med / math.log(x.shape[-2])).clamp_min(h_min)


def rbf_kernel(x: torch.Tensor, y: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """RBF kernel ``κ(x_i, y_j) = exp(-||x_i - y_j||^2 / h)`` and its gradient in the *first* argument.

    Args:
        x: ``(..., Kx, D)``.
        y: ``(..., Ky, D)``.
        h: ``(...)`` bandwidths (e.g. from :func:`median_bandwidth`).

    Returns:
        ``kappa`` ``(..., Kx, Ky)`` and ``grad_x kappa`` ``(..., Kx, Ky, D)``, where
        ``grad[..., i, j, :] = ∂κ(x_i, y_j) / ∂x_i = -2 (x_i - y_j) / h * κ(x_i, y_j)``.
    """
    diff = x[..., :, None, :] - y[..., None, :, :]
    h = h[..., None, None]
    kappa = torch.exp(-(diff**2).sum(-1) / h)
    grad = -2.0 * diff / h[..., None] * kappa[..., None]
    return kappa, grad


def svgd_direction(kappa: torch.Tensor, kappa_grad: torch.Tensor, grad_log_p: torch.Tensor) -> torch.Tensor:
    """The Stein variational direction for the particles ``y`` (Eq. 13).

    ``Δy_i = (1/Kx) sum_j [ κ(x_j, y_i) ∇log p(x_j) + ∇_{x_j} κ(x_j, y_i) ]``: the kernel-smoothed
    score of the target (driving term) plus the kernel's gradient (repulsive term).

    Args:
        kappa: ``(..., Kx, Ky)`` kernel values ``κ(x_j, y_i)``.
        kappa_grad: ``(..., Kx, Ky, D)`` their gradients in ``x_j`` (as :func:`rbf_kernel` returns).
        grad_log_p: ``(..., Kx, D)`` score ``∇_x log p(x_j)`` of the target at the particles ``x``.

    Returns:
        ``(..., Ky, D)`` directions.
    """
    return (kappa[..., None] * grad_log_p[..., :, None, :] + kappa_grad).mean(dim=-3)


def stein_sampler_loss(actions: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """A surrogate loss whose gradient moves the sampler's parameters along the Stein direction (Eq. 14).

    Minimizing it by gradient descent must change ``phi`` by ``+lr * E[Δa_i · ∂a_i/∂phi]``: the
    direction is a constant (no gradient flows into it), the actions carry the graph to ``phi``.

    Args:
        actions: ``(B, K, D)`` particles ``f_phi(s, xi)`` (with the graph to the sampler).
        direction: ``(B, K, D)`` Stein directions for them.

    Returns:
        A scalar whose gradient in ``actions`` is ``-direction / (B * K)`` and in ``direction`` zero.
    """
    return -(actions * direction.detach()).sum(-1).mean()


# ---- given: do not edit below ----


def svgd_sampler_step(
    q_net: QNetwork, sampler: Sampler, obs: torch.Tensor, config: SQLConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """The sampler's loss for one batch of states (Algorithm 1, lines 11-14); returns (loss, actions).

    Particles are split as in the authors' code: the ``fixed`` ones stand for the empirical
    distribution (their scores and the kernel's gradient are taken at them) and the ``updated``
    ones receive the Stein direction. The target log-density is ``Q / alpha`` plus
    ``sum log(1 - a^2)``, which keeps particles inside the box where tanh is not saturated.
    """
    actions = sampler(obs, config.kernel_particles)
    n_updated = int(config.kernel_particles * config.kernel_update_ratio)
    fixed, updated = torch.split(actions, [config.kernel_particles - n_updated, n_updated], dim=1)
    fixed = fixed.detach().requires_grad_(True)
    log_p = q_net(obs[:, None, :], fixed) / config.alpha + torch.log(1.0 - fixed**2 + 1e-6).sum(-1)
    grad_log_p = torch.autograd.grad(log_p.sum(), fixed)[0]
    fixed = fixed.detach()
    h = median_bandwidth(fixed, updated.detach())
    kappa, kappa_grad = rbf_kernel(fixed, updated.detach(), h)
    direction = svgd_direction(kappa, kappa_grad, grad_log_p)
    return stein_sampler_loss(updated, direction), actions


def max_q_sampler_step(
    q_net: QNetwork, sampler: Sampler, obs: torch.Tensor, config: SQLConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ablation of written question 4: the sampler ascends Q(s, f(s, xi)) alone (no kernel, no
    repulsion), as a deterministic actor does in DDPG; returns (loss, actions)."""
    actions = sampler(obs, config.kernel_particles)
    return -q_net(obs[:, None, :].expand(-1, actions.shape[1], -1), actions).mean(), actions


def q_loss(
    q_net: QNetwork, target_net: QNetwork, batch: dict[str, torch.Tensor], config: SQLConfig
) -> torch.Tensor:
    """Soft Bellman error with the importance-sampled target (Algorithm 1, lines 7-10)."""
    obs, next_obs = batch["obs"], batch["next_obs"]
    act_dim = batch["action"].shape[-1]
    with torch.no_grad():
        a_next = torch.rand(next_obs.shape[0], config.value_particles, act_dim) * 2.0 - 1.0
        v_next = soft_value_is(target_net(next_obs[:, None, :], a_next), -act_dim * math.log(2.0), config.alpha)
        y = config.reward_scale * batch["reward"] + config.gamma * (1.0 - batch["terminated"]) * v_next
    return 0.5 * ((q_net(obs, batch["action"]) - y) ** 2).mean()


def rollouts(
    sampler: Sampler, env_id: str, n: int, seed: int, start: tuple[float, float] | None = (0.0, 0.0)
) -> tuple[list[np.ndarray], np.ndarray]:
    """``n`` stochastic rollouts of the sampler; returns their paths and the goal each reached (-1: none)."""
    env = gym.make(env_id)
    paths, goals = [], np.full(n, -1)
    for i in range(n):
        obs, _ = env.reset(seed=seed + i, options=None if start is None else {"position": start})
        path, done = [obs], False
        while not done:
            with torch.no_grad():
                a = sampler(as_tensor(obs)[None], 1)[0, 0].numpy()
            obs, _, term, trunc, info = env.step(a)
            path.append(obs)
            done = term or trunc
            if term:
                goals[i] = info.get("goal", 0)
        paths.append(np.array(path))
    env.close()
    return paths, goals


def train(config: SQLConfig) -> dict:
    """Train soft Q-learning with an SVGD sampler; returns the learning curve (``curve``: ``step``,
    ``episode_return``, ``goal`` per episode), the losses, goal fractions, the networks and timings."""
    if config.sampler_loss not in ("svgd", "max_q"):
        raise ValueError(f"sampler_loss must be svgd or max_q, got {config.sampler_loss!r}")
    rng = seed_everything(config.seed, torch_threads=1)
    env = make_env(config)
    obs, _ = seed_env(env, config.seed)
    obs_dim, act_dim = int(np.prod(env.observation_space.shape)), int(np.prod(env.action_space.shape))
    q_net = QNetwork(obs_dim, act_dim, config.hidden)
    target_net = copy.deepcopy(q_net).requires_grad_(False)
    sampler = Sampler(obs_dim, act_dim, config.hidden)
    q_opt = torch.optim.Adam(q_net.parameters(), lr=config.q_lr, foreach=True)
    s_opt = torch.optim.Adam(sampler.parameters(), lr=config.sampler_lr, foreach=True)
    buf = ReplayBuffer.for_transitions(config.buffer_size, obs_dim, act_dim)
    log, ep_ret, q_losses, sampler_losses = RunLog(), 0.0, [], []
    bar = progress(config.total_steps, f"SQL {config.env_id}")
    for step in range(config.total_steps):
        if step < config.learning_starts:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = sampler(as_tensor(obs)[None], 1)[0, 0].numpy()
        next_obs, reward, terminated, truncated, info = env.step(action)
        buf.add(obs=obs, action=action, reward=reward, next_obs=next_obs, terminated=float(terminated))
        ep_ret += float(reward)
        obs = next_obs
        if terminated or truncated:
            log.record(step + 1, episode_return=ep_ret, goal=int(info.get("goal", -1)))
            ep_ret = 0.0
            obs, _ = env.reset()
        if step >= config.learning_starts:
            batch = {k: torch.as_tensor(v) for k, v in buf.sample(config.batch_size, rng).items()}
            loss = q_loss(q_net, target_net, batch, config)
            q_opt.zero_grad()
            loss.backward()
            q_opt.step()
            soft_update(target_net, q_net, config.tau)
            step_fn = max_q_sampler_step if config.sampler_loss == "max_q" else svgd_sampler_step
            s_loss, _ = step_fn(q_net, sampler, batch["obs"], config)
            s_opt.zero_grad()
            s_loss.backward()
            s_opt.step()
            q_losses.append(float(loss.detach()))
            sampler_losses.append(float(s_loss.detach()))
        bar.update(1)
    bar.close()
    env.close()
    with log.paused():
        _, goals = rollouts(sampler, config.env_id, config.eval_episodes, config.seed + 10_000)
    fractions = [float(np.mean(goals == g)) for g in range(4)]
    return {
        **log.to_dict(),
        "q_losses": q_losses,
        "sampler_losses": sampler_losses,
        "goal_fractions": fractions,
        "goals_reached": int(sum(f >= 0.1 for f in fractions)),
        "q_net": q_net,
        "sampler": sampler,
    }
