"""Trusted drivers that run inside the sandbox around the student's torch code.

They build tensors, networks and environments, call the submission, and return plain data.
No expected values live here: the graded tests compute those from independent references.
"""

from __future__ import annotations

import contextlib

import gymnasium as gym
import numpy as np
import torch
import wire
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


class ServedTwoArmChainEnv(gym.Env):
    """The two-arm chain's interface (what the given soft DQN loop uses) over the grader's chain
    (``autograder/hw2_soft_q/environment.py``): the learning check's probe puts it where train() calls
    ``make_env``. One state, shown as zeros; ``reset`` and ``step`` are one round trip each to the
    grader, which pays each arm a reward of its own choosing and truncates every episode after the
    time limit (none terminates)."""

    metadata = {"render_modes": []}

    def __init__(self):
        self.n_actions, self.time_limit, self.total_steps = np.frombuffer(wire.exchange(b"H"), "<i4").tolist()
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(self.n_actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        wire.exchange(b"R")
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in [0, {self.n_actions}), got {action!r}")
        answer = wire.exchange(b"S" + bytes([int(action)]))
        reward = float(np.frombuffer(answer, "<f8", count=1)[0])
        return np.zeros(1, dtype=np.float32), reward, bool(answer[8] & 1), bool(answer[8] & 2), {}


class ServedGridWorldEnv(gym.Env):
    """The gridworld's interface (what the given ``train_tabular`` uses) over the grader's gridworld
    (``autograder/hw2_soft_q/environment.py``): the learning check's probe puts it where
    train_tabular() calls ``make_env``. States and actions are the ids the grader shows (a secret
    relabelling of the cells, the actions shuffled per cell); ``reset`` and ``step`` are one round
    trip each, and the grader steps the real gridworld with its own generator (the ``seed`` of
    ``reset`` is ignored). It has no model: ``unwrapped`` is the proxy itself, without
    ``transition_matrix`` or ``reward_matrix``."""

    metadata = {"render_modes": []}

    def __init__(self, config):
        answer = wire.exchange(b"H")
        n_states, n_actions, self.episode_length, self.total_steps = np.frombuffer(answer, "<i4", count=4).tolist()
        slip, step_reward = np.frombuffer(answer, "<f8", count=2, offset=16).tolist()
        if (float(config.slip), float(config.step_reward)) != (slip, step_reward):
            raise ValueError(f"the grader serves the gridworld with slip {slip} and step_reward {step_reward}, and "
                             f"train_tabular asked for {config.slip} and {config.step_reward}: build the "
                             "environment from the config train_tabular was given")
        self.observation_space = spaces.Discrete(n_states)
        self.action_space = spaces.Discrete(n_actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return int(np.frombuffer(wire.exchange(b"R"), "<i2")[0]), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in [0, {self.action_space.n}), got {action!r}")
        answer = wire.exchange(b"S" + bytes([int(action)]))
        state = int(np.frombuffer(answer, "<i2", count=1)[0])
        reward = float(np.frombuffer(answer, "<f8", count=1, offset=2)[0])
        return state, reward, bool(answer[10] & 1), bool(answer[10] & 2), {}


@contextlib.contextmanager
def _served(module, make_env):
    """``module.make_env`` replaced by ``make_env`` (the served environment's proxy) for the block."""
    real = module.__dict__.get("make_env", _MISSING)
    module.make_env = make_env
    try:
        yield
    finally:
        if real is _MISSING:
            del module.make_env
        else:
            module.make_env = real


_MISSING = object()


def soft_dqn_two_arm(seed: int, alpha: float, gamma: float, total_steps: int, time_limit: int):
    """Train the student's soft DQN on the grader's one-state, time-limited chain (``ServedTwoArmChainEnv``
    where train() calls ``make_env``); returns the Q-network's weights (the grader evaluates Q(s, .)
    itself, against Q* of the rewards it paid)."""
    mod = submission("soft_dqn")
    config = mod.SoftDQNConfig(
        env_id="hw2probe/TwoArmChain-v0", seed=seed, total_steps=total_steps, alpha=alpha, gamma=gamma, lr=3e-3,
        final_lr=3e-4, batch_size=32, buffer_size=10_000, learning_starts=200, tau=0.05, hidden=(32,),
        eval_episodes=0,
    )
    with _served(mod, lambda config: ServedTwoArmChainEnv()):
        out = mod.train(config)
    return {"q_net": module_weights(out["q_net"])}


def tabular_run(seed: int, total_steps: int):
    """Run the student's tabular soft Q-learning, the default config otherwise, in the grader's gridworld
    (``ServedGridWorldEnv`` where train_tabular() calls ``make_env``); returns ``q`` and ``visits`` in the
    ids the grader showed (it maps them back)."""
    mod = submission("soft_q")
    with _served(mod, ServedGridWorldEnv):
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
