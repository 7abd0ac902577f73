"""Time per SAC update: the course's SAC against Stable-Baselines3's SAC and a CleanRL-style
single-file SAC, in the same process, with the same network sizes, batch size and work per update.

One "update" is what one environment step costs a learner after its warm-up: sample a batch from
a full replay buffer, one critic step (both critics), one actor step, one temperature step, one
Polyak step of the target critics. Each learner runs interleaved rounds (A, B, C, A, B, C, ...) so
a load on the machine hits all three alike; the figure is the median over rounds of the mean time
per update within a round. Everything runs on one CPU thread.

A fourth column is a lower bound rather than a learner: the update's hidden-to-hidden matrix
products alone, the float32 work that every one of these SACs has to do, timed on operands that
stay in cache. The distance from it to a learner's time is that learner's overhead.

    python -m benchmarks.sac_update [--hidden 256 256] [--obs-dim 16] [--act-dim 2] [--batch 256]
    pip install -r benchmarks/requirements-sb3.txt   # for the Stable-Baselines3 column

Without Stable-Baselines3 installed the SB3 column is skipped (and said so).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.agents.sac import SACAgent, SACConfig
from rlcourse.buffers import ReplayBuffer

# ---------------------------------------------------------------------------------------------
# a CleanRL-style SAC (one file, as in cleanrl/sac_continuous_action.py), for comparison

LOG_STD_MAX, LOG_STD_MIN = 2.0, -5.0


class _SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        dims = [obs_dim + act_dim, *hidden]
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out = nn.Linear(dims[-1], 1)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        x = torch.cat([x, a], 1)
        for layer in self.hidden:
            x = F.relu(layer(x))
        return self.out(x)


class _Actor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        dims = [obs_dim, *hidden]
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.fc_mean = nn.Linear(dims[-1], act_dim)
        self.fc_logstd = nn.Linear(dims[-1], act_dim)

    def get_action(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        for layer in self.hidden:
            x = F.relu(layer(x))
        mean = self.fc_mean(x)
        log_std = torch.tanh(self.fc_logstd(x))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        normal = torch.distributions.Normal(mean, log_std.exp())
        x_t = normal.rsample()
        y_t = torch.tanh(x_t)
        log_prob = normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)
        return y_t, log_prob.sum(1, keepdim=True)


class CleanRLStyleSAC:
    """The update of CleanRL's ``sac_continuous_action.py`` (policy_frequency = 1, autotune)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], lr: float = 3e-4, tau: float = 0.005):
        self.actor = _Actor(obs_dim, act_dim, hidden)
        self.qf1, self.qf2 = _SoftQNetwork(obs_dim, act_dim, hidden), _SoftQNetwork(obs_dim, act_dim, hidden)
        self.qf1_target = _SoftQNetwork(obs_dim, act_dim, hidden)
        self.qf2_target = _SoftQNetwork(obs_dim, act_dim, hidden)
        self.qf1_target.load_state_dict(self.qf1.state_dict())
        self.qf2_target.load_state_dict(self.qf2.state_dict())
        self.q_optimizer = torch.optim.Adam(list(self.qf1.parameters()) + list(self.qf2.parameters()), lr=lr)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.target_entropy = -float(act_dim)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.a_optimizer = torch.optim.Adam([self.log_alpha], lr=lr)
        self.gamma, self.tau = 0.99, tau

    def update(self, data: dict[str, np.ndarray]) -> None:
        obs, act = torch.as_tensor(data["obs"]), torch.as_tensor(data["action"])
        nxt, rew = torch.as_tensor(data["next_obs"]), torch.as_tensor(data["reward"])
        done = torch.as_tensor(data["terminated"])
        alpha = self.log_alpha.exp().item()
        with torch.no_grad():
            next_actions, next_log_pi = self.actor.get_action(nxt)
            q1t, q2t = self.qf1_target(nxt, next_actions), self.qf2_target(nxt, next_actions)
            min_q = torch.min(q1t, q2t) - alpha * next_log_pi
            next_q = rew.flatten() + (1 - done.flatten()) * self.gamma * min_q.view(-1)
        qf1_loss = F.mse_loss(self.qf1(obs, act).view(-1), next_q)
        qf2_loss = F.mse_loss(self.qf2(obs, act).view(-1), next_q)
        qf_loss = qf1_loss + qf2_loss
        self.q_optimizer.zero_grad()
        qf_loss.backward()
        self.q_optimizer.step()
        pi, log_pi = self.actor.get_action(obs)
        min_qf_pi = torch.min(self.qf1(obs, pi), self.qf2(obs, pi))
        actor_loss = ((alpha * log_pi) - min_qf_pi).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()
        with torch.no_grad():
            _, log_pi = self.actor.get_action(obs)
        alpha_loss = (-self.log_alpha.exp() * (log_pi + self.target_entropy)).mean()
        self.a_optimizer.zero_grad()
        alpha_loss.backward()
        self.a_optimizer.step()
        for net, target in ((self.qf1, self.qf1_target), (self.qf2, self.qf2_target)):
            for param, target_param in zip(net.parameters(), target.parameters()):
                target_param.data.copy_(self.tau * param.data + (1 - self.tau) * target_param.data)


# ---------------------------------------------------------------------------------------------
# the three learners behind one interface: make(), then run(n) does n updates


class _BoxEnv(gym.Env):
    """A stand-in environment that only fixes the spaces (SB3 builds its networks from them)."""

    def __init__(self, obs_dim: int, act_dim: int):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


def _random_transitions(n: int, obs_dim: int, act_dim: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
        "reward": rng.normal(size=n).astype(np.float32),
        "next_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "terminated": (rng.random(n) < 0.01).astype(np.float32),
    }


def make_course(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int, capacity: int):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    agent = SACAgent(obs_dim, act_dim, SACConfig(hidden=hidden))
    buf = ReplayBuffer.for_transitions(capacity, obs_dim, act_dim)
    buf.add_batch(**_random_transitions(capacity, obs_dim, act_dim, rng))

    def run(n: int) -> None:
        for _ in range(n):
            agent.update(buf.sample_tensors(batch, rng))

    return run


def make_cleanrl(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int, capacity: int):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    sac = CleanRLStyleSAC(obs_dim, act_dim, hidden)
    buf = ReplayBuffer.for_transitions(capacity, obs_dim, act_dim)
    buf.add_batch(**_random_transitions(capacity, obs_dim, act_dim, rng))

    def run(n: int) -> None:
        for _ in range(n):
            sac.update(buf.sample(batch, rng))

    return run


def make_sb3(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int, capacity: int):
    from stable_baselines3 import SAC  # noqa: PLC0415  (benchmark-only dependency)
    from stable_baselines3.common.logger import Logger  # noqa: PLC0415

    rng = np.random.default_rng(0)
    model = SAC("MlpPolicy", _BoxEnv(obs_dim, act_dim), policy_kwargs={"net_arch": list(hidden)},
                batch_size=batch, buffer_size=capacity, learning_starts=0, device="cpu", seed=0)  # fmt: skip
    model.set_logger(Logger(folder=None, output_formats=[]))  # no log files
    data = _random_transitions(capacity, obs_dim, act_dim, rng)
    for i in range(capacity):
        model.replay_buffer.add(data["obs"][i:i + 1], data["next_obs"][i:i + 1], data["action"][i:i + 1],
                                data["reward"][i:i + 1], data["terminated"][i:i + 1], [{}])  # fmt: skip

    def run(n: int) -> None:
        model.train(gradient_steps=n, batch_size=batch)

    return run


def hidden_products(hidden: tuple[int, ...], batch: int, ensemble: int = 2) -> list[tuple[tuple[int, ...], ...]]:
    """Operand shapes of the hidden-to-hidden matrix products in one update of the course's SAC.

    For each pair of consecutive hidden layers (a, b): the critic ensemble multiplies
    (ensemble, batch, a) by (ensemble, a, b) three times forward (target, critic step, actor step),
    once for its weight gradient and twice for its input gradient (critic step, and the actor step's
    gradient through the critics to the action); the actor multiplies (batch, a) by (a, b) twice
    forward (next and current observations), once for its weight gradient and once for its input
    gradient. Every SAC learner here does these products (SB3 and the CleanRL style with one critic
    at a time); the input and output layers, with an inner or outer size of the observation, the
    action or 1, are left out.
    """
    e, n = ensemble, batch
    shapes: list[tuple[tuple[int, ...], ...]] = []
    for a, b in zip(hidden[:-1], hidden[1:]):
        shapes += [((e, n, a), (e, a, b))] * 3 + [((e, a, n), (e, n, b))] + [((e, n, b), (e, b, a))] * 2
        shapes += [((n, a), (a, b))] * 2 + [((a, n), (n, b)), ((n, b), (b, a))]
    return shapes


def make_hidden_products(obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch: int, capacity: int):
    """A lower bound, not a learner: one "update" is only :func:`hidden_products`, on contiguous
    operands that stay in cache, into preallocated outputs. No SAC on these networks, in any
    framework, can cost less per update on this machine with this BLAS at float32 on one thread."""
    gen = torch.Generator().manual_seed(0)
    ops = []
    for sa, sb in hidden_products(hidden, batch):
        x, y = torch.randn(sa, generator=gen), torch.randn(sb, generator=gen)
        out = torch.empty(*sa[:-1], sb[-1])
        ops.append((torch.bmm if len(sa) == 3 else torch.mm, x, y, out))

    def run(n: int) -> None:
        for _ in range(n):
            for mm, x, y, out in ops:
                mm(x, y, out=out)

    return run


def measure(hidden: tuple[int, ...], obs_dim: int, act_dim: int, batch: int, rounds: int = 7,
            per_round: int = 100, capacity: int = 20_000) -> dict:  # fmt: skip
    """Median milliseconds per update of each learner, interleaved rounds, one thread."""
    torch.set_num_threads(1)
    makers = {"course": make_course, "cleanrl_style": make_cleanrl, "sb3": make_sb3,
              "hidden_products": make_hidden_products}  # fmt: skip
    runs, skipped = {}, {}
    for name, make in makers.items():
        try:
            runs[name] = make(obs_dim, act_dim, hidden, batch, capacity)
        except ModuleNotFoundError as exc:
            skipped[name] = f"{exc} (pip install -r benchmarks/requirements-sb3.txt)"
    for run in runs.values():
        run(20)  # warm-up: allocations, Adam state
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            t = time.perf_counter()
            run(per_round)
            times[name].append((time.perf_counter() - t) / per_round * 1e3)
    ms = {name: statistics.median(v) for name, v in times.items()}
    floor = ms.pop("hidden_products")
    out = {"hidden": list(hidden), "obs_dim": obs_dim, "act_dim": act_dim, "batch": batch,
           "ms_per_update": ms, "hidden_products_ms": floor, "skipped": skipped}  # fmt: skip
    if "sb3" in ms:
        out["course_vs_sb3"] = ms["course"] / ms["sb3"]
        out["hidden_products_vs_sb3"] = floor / ms["sb3"]
    if "cleanrl_style" in ms:
        out["course_vs_cleanrl_style"] = ms["course"] / ms["cleanrl_style"]
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.sac_update", description=__doc__.splitlines()[0])
    p.add_argument("--hidden", type=int, nargs="+", default=None, help="hidden sizes (default: 256 256 and 64 64)")
    p.add_argument("--obs-dim", type=int, default=16)
    p.add_argument("--act-dim", type=int, default=2)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args(argv or [])
    sizes = [tuple(args.hidden)] if args.hidden else [(256, 256), (64, 64)]
    results = [measure(h, args.obs_dim, args.act_dim, args.batch, rounds=args.rounds) for h in sizes]
    for r in results:
        ms = r["ms_per_update"]
        cols = ", ".join(f"{k} {v:.2f} ms" for k, v in ms.items())
        ratio = f"; course/SB3 = {r['course_vs_sb3']:.2f}" if "course_vs_sb3" in r else ""
        print(f"hidden {tuple(r['hidden'])}, batch {r['batch']}: {cols}{ratio}", flush=True)
        floor = f" ({r['hidden_products_vs_sb3']:.2f} of SB3's update)" if "hidden_products_vs_sb3" in r else ""
        print(f"  its hidden-to-hidden matrix products alone, in cache: {r['hidden_products_ms']:.2f} ms{floor}",
              flush=True)  # fmt: skip
    return {"results": results}


if __name__ == "__main__":
    import sys

    print(json.dumps(main(sys.argv[1:]), indent=2))

