"""Trusted drivers that run inside the sandbox around the student's torch code.

They build tensors, networks and environments, call the submission, and return plain data.
No expected values live here: the graded tests compute those from independent references.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from probing import call_torch, submission, submission_function

from rlcourse.agents.sac import module_weights

__all__ = ["call_torch", "sample_boltzmann_counts", "soft_dqn_loss_case", "soft_dqn_two_arm", "tabular_run",
           "stein_loss_grad", "svgd_particles"]


def sample_boltzmann_counts(q: np.ndarray, alpha: float, n: int, seed: int = 0):
    """Counts of ``n`` Boltzmann samples for each row of ``q``: ``(rows, A)``."""
    torch.manual_seed(seed)
    fn = submission_function("soft_dqn.sample_boltzmann")
    rows = []
    qt = torch.as_tensor(q, dtype=torch.float32)
    for row in qt:
        a = fn(row[None].expand(n, -1).contiguous(), alpha)
        a = torch.as_tensor(a).long().reshape(-1)
        if a.numel() != n:
            raise ValueError(f"sample_boltzmann returned {a.numel()} actions for {n} rows")
        rows.append(torch.bincount(a, minlength=q.shape[1]).numpy()[: q.shape[1]])
    return np.stack(rows)


def soft_dqn_loss_case(seed: int, gamma: float, alpha: float, batch_size: int = 8):
    """Two different small networks and a batch; returns the loss, its gradient norm and both nets' outputs."""
    torch.manual_seed(seed)
    obs_dim, n_actions = 3, 4
    make = submission_function("soft_dqn.make_q_network")
    q_net = make(obs_dim, n_actions, (16,))
    target_net = make(obs_dim, n_actions, (16,))
    g = torch.Generator().manual_seed(seed + 1)
    batch = {
        "obs": torch.randn(batch_size, obs_dim, generator=g),
        "action": torch.randint(0, n_actions, (batch_size,), generator=g),
        "reward": torch.randn(batch_size, generator=g),
        "next_obs": torch.randn(batch_size, obs_dim, generator=g),
        "terminated": (torch.rand(batch_size, generator=g) < 0.3).float(),
    }
    loss = submission_function("soft_dqn.soft_dqn_loss")(q_net, target_net, batch, gamma, alpha)
    loss = torch.as_tensor(loss)
    if loss.numel() != 1:
        raise ValueError(f"soft_dqn_loss returned a tensor of shape {tuple(loss.shape)}; return a scalar")
    loss.backward()
    q_grad = sum(float((p.grad**2).sum()) for p in q_net.parameters() if p.grad is not None)
    t_grad = sum(float((p.grad**2).sum()) for p in target_net.parameters() if p.grad is not None)
    with torch.no_grad():
        out = {
            "loss": float(loss.detach()),
            "q_grad_sq": q_grad,
            "target_grad_sq": t_grad,
            "q_obs": q_net(batch["obs"]).double().numpy(),
            "q_next_online": q_net(batch["next_obs"]).double().numpy(),
            "q_next_target": target_net(batch["next_obs"]).double().numpy(),
        }
    out.update({k: v.double().numpy() for k, v in batch.items()})
    return out


class _TwoArmChain(gym.Env):
    """One state, two actions paying ``rewards``; never terminates (only the time limit ends episodes)."""

    def __init__(self, rewards=(1.0, 0.0)):
        self.rewards = np.asarray(rewards, dtype=np.float64)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(len(self.rewards))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(1, dtype=np.float32), float(self.rewards[int(action)]), False, False, {}


def soft_dqn_two_arm(seed: int, alpha: float, gamma: float, total_steps: int, time_limit: int):
    """Train the student's soft DQN on a one-state, time-limited chain; returns the Q-network's
    weights (the grader evaluates Q(s, .) itself)."""
    env_id = "hw2probe/TwoArmChain-v0"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point=_TwoArmChain, max_episode_steps=time_limit)
    mod = submission("soft_dqn")
    config = mod.SoftDQNConfig(
        env_id=env_id, seed=seed, total_steps=total_steps, alpha=alpha, gamma=gamma, lr=3e-3, final_lr=3e-4,
        batch_size=32, buffer_size=10_000, learning_starts=200, tau=0.05, hidden=(32,), eval_episodes=0,
    )
    out = mod.train(config)
    return {"q_net": module_weights(out["q_net"])}


def tabular_run(seed: int, total_steps: int):
    """Run the student's tabular soft Q-learning with the default config otherwise."""
    mod = submission("soft_q")
    out = mod.train_tabular(mod.TabularSoftQConfig(seed=seed, total_steps=total_steps))
    return {"q": np.asarray(out["q"], dtype=np.float64), "visits": np.asarray(out["visits"], dtype=np.float64)}


def stein_loss_grad(actions: np.ndarray, direction: np.ndarray):
    """The student's surrogate loss and its gradients in the actions and in the direction."""
    a = torch.as_tensor(actions, dtype=torch.float64).requires_grad_(True)
    d = torch.as_tensor(direction, dtype=torch.float64).requires_grad_(True)
    loss = torch.as_tensor(submission_function("sql_svgd.stein_sampler_loss")(a, d))
    if loss.numel() != 1:
        raise ValueError(f"stein_sampler_loss returned shape {tuple(loss.shape)}; return a scalar")
    loss.backward()
    return {
        "loss": float(loss.detach()),
        "grad_actions": a.grad.double().numpy() if a.grad is not None else np.zeros_like(actions),
        "grad_direction": d.grad.double().numpy() if d.grad is not None else np.zeros_like(direction),
    }


def svgd_particles(target: str, n_particles: int, steps: int, step_size: float, seed: int):
    """Plain SVGD on 2-D particles with the student's kernel and direction; returns the final particles.

    ``target`` is ``"gauss"`` (N((1, -2), I)) or ``"mixture"`` (equal mixture of N((±3, 0), 0.5^2 I)).
    Particles start at N(0, 0.1^2 I); each step moves them by ``step_size * direction``.
    """
    g = torch.Generator().manual_seed(seed)
    x = 0.1 * torch.randn(n_particles, 2, generator=g, dtype=torch.float64)
    bandwidth = submission_function("sql_svgd.median_bandwidth")
    kernel = submission_function("sql_svgd.rbf_kernel")
    direction = submission_function("sql_svgd.svgd_direction")
    mus = torch.tensor([[3.0, 0.0], [-3.0, 0.0]], dtype=torch.float64)
    for _ in range(steps):
        xr = x.clone().requires_grad_(True)
        if target == "gauss":
            log_p = -0.5 * ((xr - torch.tensor([1.0, -2.0], dtype=torch.float64)) ** 2).sum()
        else:
            comp = -0.5 * ((xr[:, None, :] - mus) ** 2).sum(-1) / 0.25
            log_p = torch.logsumexp(comp, dim=1).sum()
        score = torch.autograd.grad(log_p, xr)[0]
        h = bandwidth(x, x)
        k, kg = kernel(x, x, h)
        x = x + step_size * torch.as_tensor(direction(k, kg, score))
    return x.numpy()
