"""Trusted drivers that run inside the sandbox around the student's hw3 code.

They build tensors, networks, fake agents and configs, call the submission, and return plain
data. No expected values live here: the graded tests compute those from independent references.
"""

from __future__ import annotations

import importlib

import numpy as np
import torch
from torch import nn


def _module(name: str):
    return importlib.import_module(f"submission.{name}")


def _fn(target: str):
    module, name = target.rsplit(".", 1)
    return getattr(_module(module), name)


def _np(x):
    if isinstance(x, torch.Tensor):
        return x.detach().double().numpy() if x.is_floating_point() else x.detach().numpy()
    if isinstance(x, (tuple, list)):
        return [_np(v) for v in x]
    return x


def call_torch(target: str, *args, int_args: tuple[int, ...] = (), **kwargs):
    """Call ``submission.<target>`` with numpy arrays as tensors (float64, or int64 for the
    positions in ``int_args``); the result comes back as numpy."""
    conv = []
    for i, a in enumerate(args):
        if isinstance(a, np.ndarray):
            a = torch.as_tensor(a, dtype=torch.int64 if i in int_args else torch.float64)
        conv.append(a)
    return _np(_fn(target)(*conv, **kwargs))


def sample_skills(prior: list[float], n: int, seed: int) -> list[int]:
    """``n`` successive ``sample_skill`` draws from one Generator seeded with ``seed``."""
    fn = _fn("diayn.sample_skill")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        z = fn(rng, np.asarray(prior, dtype=np.float64))
        out.append(int(z))
    return out


class _RecordingAgent:
    """Stands in for SACAgent: remembers the batch it was asked to learn from."""

    def __init__(self):
        self.batches: list[dict] = []

    def update(self, batch: dict) -> dict:
        self.batches.append({k: _np(torch.as_tensor(v)) for k, v in batch.items()})
        return {"critic_loss": 0.0}


def diayn_update_case(seed: int, num_skills: int = 4, batch_size: int = 16, dims=None, lr: float = 0.5):
    """One ``diayn_update`` with a recording agent, a seeded 2-layer discriminator and SGD.

    The batch's ``obs`` and ``next_obs`` states differ, ``reward`` holds a stale 100.0, and the
    one-hot in the observations matches ``skill``. Returns the batch, the discriminator's weights
    before and after, what the agent received and the returned info.
    """
    g = torch.Generator().manual_seed(seed)
    state_dim = 3
    in_dim = state_dim if dims is None else len(dims)
    torch.manual_seed(seed)
    disc = nn.Sequential(nn.Linear(in_dim, 8), nn.Tanh(), nn.Linear(8, num_skills))
    before = [p.detach().double().numpy().copy() for p in disc.parameters()]
    opt = torch.optim.SGD(disc.parameters(), lr=lr)
    skill = torch.randint(num_skills, (batch_size,), generator=g)
    onehot = torch.eye(num_skills)[skill]
    s = torch.randn(batch_size, state_dim, generator=g)
    s2 = s + torch.randn(batch_size, state_dim, generator=g)
    prior = np.full(num_skills, 1.0 / num_skills)
    log_p_z = torch.as_tensor(np.log(prior), dtype=torch.float32)
    batch = {
        "obs": torch.cat([s, onehot], 1).numpy(),
        "action": torch.rand(batch_size, 2, generator=g).numpy() * 2 - 1,
        "reward": np.full(batch_size, 100.0, dtype=np.float32),
        "next_obs": torch.cat([s2, onehot], 1).numpy(),
        "terminated": np.zeros(batch_size, dtype=np.float32),
        "skill": skill.numpy().astype(np.int64),
    }
    agent = _RecordingAgent()
    info = _fn("diayn.diayn_update")(agent, disc, opt, dict(batch), num_skills, log_p_z, dims)
    after = [p.detach().double().numpy().copy() for p in disc.parameters()]
    received = agent.batches[0] if agent.batches else {}
    return {
        "batch": {k: np.asarray(v) for k, v in batch.items()},
        "before": before,
        "after": after,
        "updates": len(agent.batches),
        "received": received,
        "info": {k: float(v) for k, v in dict(info or {}).items()},
    }


def diayn_learning_run(seed: int, skills: int, steps: int, batch_size: int = 64) -> dict:
    """The student's ``train`` + the given evaluation on PointMass, small and seeded."""
    d = _module("diayn")
    cfg = d.DIAYNConfig(
        seed=seed,
        skills=skills,
        total_steps=steps,
        learning_starts=500,
        episode_length=30,
        batch_size=batch_size,
        hidden=(32, 32),
        eval_episodes=4,
    )
    out = d.train(cfg)
    ev = d.evaluate_skills(out["agent"], cfg, seed=seed + 100_000)
    return {
        "discriminator_accuracy": ev["discriminator_accuracy"],
        "mean_pairwise_final_distance": ev["mean_pairwise_final_distance"],
    }
