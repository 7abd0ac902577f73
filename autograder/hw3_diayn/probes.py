"""Trusted drivers that run inside the sandbox around the student's hw3 code.

They build tensors, networks, fake agents and configs, call the submission, and return plain
data. No expected values live here: the graded tests compute those from independent references.
"""

from __future__ import annotations

import numpy as np
import torch
from pointmass_proxy import serving
from probing import call_torch, submission, submission_function, to_numpy
from torch import nn

from rlcourse.agents.sac import actor_weights, module_weights

__all__ = ["call_torch", "sample_skills", "diayn_update_case", "diayn_learning_run"]


def sample_skills(prior: list[float], n: int, seed: int) -> list[int]:
    """``n`` successive ``sample_skill`` draws from one Generator seeded with ``seed``."""
    fn = submission_function("diayn.sample_skill")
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
        self.batches.append({k: to_numpy(torch.as_tensor(v)) for k, v in batch.items()})
        return {"critic_loss": 0.0}


def _affine_hook(batch: dict, reward: torch.Tensor) -> torch.Tensor:
    """A reward hook whose output is recognisable: 2 r + 1 (SMERL hands its own reward this way)."""
    return 2.0 * reward + 1.0


def diayn_update_case(seed: int, num_skills: int = 4, batch_size: int = 16, dims=None, lr: float = 0.5,
                      hook: bool = False):  # fmt: skip
    """One ``diayn_update`` with a recording agent, a seeded 2-layer discriminator and SGD.

    The batch's ``obs`` and ``next_obs`` states differ, ``reward`` holds a stale 100.0, and the
    one-hot in the observations matches ``skill``; the batch is made of tensors, as the SAC loop
    samples them. With ``hook`` the reward hook ``2 r + 1`` is passed. Returns the batch, the
    discriminator's weights before and after, what the agent received and the returned info.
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
        "obs": torch.cat([s, onehot], 1),
        "action": torch.rand(batch_size, 2, generator=g) * 2 - 1,
        "reward": torch.full((batch_size,), 100.0),
        "next_obs": torch.cat([s2, onehot], 1),
        "terminated": torch.zeros(batch_size),
        "skill": skill.to(torch.int64),
    }
    agent = _RecordingAgent()
    info = submission_function("diayn.diayn_update")(
        agent, dict(batch), disc, opt, num_skills, log_p_z, dims, reward_hook=_affine_hook if hook else None
    )
    after = [p.detach().double().numpy().copy() for p in disc.parameters()]
    received = agent.batches[0] if agent.batches else {}
    return {
        "batch": {k: to_numpy(v) for k, v in batch.items()},
        "before": before,
        "after": after,
        "updates": len(agent.batches),
        "received": received,
        "info": {k: float(v) for k, v in dict(info or {}).items()},
    }


def diayn_learning_run(seed: int, num_skills: int, total_steps: int, batch_size: int = 64,
                       hidden: tuple[int, ...] = (32, 32)) -> dict:  # fmt: skip
    """The student's ``train`` on the grader's PointMass (``pointmass_proxy.serving``: the proxy where
    the given ``make_env`` calls ``make_skill_env``), small and seeded; returns the learned policy's
    and discriminator's weights (plain arrays). The grader evaluates both with its own rollouts, in
    the environment it served."""
    d = submission("diayn")
    cfg = d.DIAYNConfig(seed=seed, num_skills=num_skills, total_steps=total_steps, learning_starts=100,
                        episode_length=30, batch_size=batch_size, hidden=tuple(hidden))  # fmt: skip
    with serving(d):
        out = d.train(cfg)
    return {"actor": actor_weights(out["agent"]), "discriminator": module_weights(out["discriminator"])}
