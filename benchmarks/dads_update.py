"""Time per DADS update (hw4) and what the experiments' schedules make of it.

One DADS update is one ``dads_update`` of the reference solution on a full batch: the model's
step, the reward of every transition under the model (L x B (skill, transition) pairs for
continuous skills, the K - 1 other skills for discrete ones), and one SAC step. Cases run
interleaved (A, B, C, A, B, C, ...) so that a load on the machine hits them alike; the figure is
the median over rounds of the mean time per update within a round, on one CPU thread.

    python -m benchmarks.dads_update [--rounds 7] [--batch 256]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from rlcourse.agents.sac import SACAgent, SACConfig
from rlcourse.seeding import seed_everything
from solutions.hw4_dads import dads

#: (label, model hidden, discrete, skill_dim, L)
CASES = [
    ("continuous D=2, L=100, model (128, 128)", (128, 128), False, 2, 100),
    ("continuous D=2, L=100, model (32, 32) [course default]", (32, 32), False, 2, 100),
    ("discrete K=8, model (32, 32)", (32, 32), True, 8, 0),
    ("discrete K=4, model (32, 32) [learning check]", (32, 32), True, 4, 0),
]


def make_case(hidden: tuple[int, ...], discrete: bool, skill_dim: int, num_samples: int, batch: int, seed: int = 0):
    """A ``dads_update`` call on a PointMass-like batch (x-y prior: the model sees z only)."""
    rng = seed_everything(seed, torch_threads=1)
    agent = SACAgent(skill_dim, 2, SACConfig(hidden=(64, 64)))
    view = dads.PolicyView(agent, list(range(2, 2 + skill_dim)))
    model = dads.SkillDynamics(0, skill_dim, 2, 4, hidden)
    opt = torch.optim.Adam(model.parameters(), lr=3e-4)
    s = rng.uniform(-5, 5, size=(batch, 2))
    s2 = s + rng.normal(size=(batch, 2)) * 0.05
    z = dads.sample_skills(rng, batch, skill_dim, discrete)
    arrays = {
        "obs": np.concatenate([s, z], 1), "action": rng.uniform(-1, 1, (batch, 2)), "reward": np.zeros(batch),
        "next_obs": np.concatenate([s2, z], 1), "terminated": np.zeros(batch),
    }  # fmt: skip
    batch_t = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in arrays.items()}
    model.observe(np.zeros((batch, 0)), s2 - s)
    kw = {"skill_dim": skill_dim, "discrete": discrete, "num_samples": num_samples, "obs_dims": (0, 1),
          "coord_dims": (0, 1)}  # fmt: skip

    def run(n: int) -> None:
        for _ in range(n):
            dads.dads_update(view, model, opt, batch_t, rng, **kw)

    def sac_only(n: int) -> None:
        for _ in range(n):
            agent.update({**batch_t, "obs": batch_t["obs"][:, 2:], "next_obs": batch_t["next_obs"][:, 2:]})

    return run, sac_only


def measure(batch: int = 256, rounds: int = 7, per_round: int = 10) -> dict:
    runs = [make_case(h, d, k, n, batch) for _, h, d, k, n in CASES]
    times: list[list[float]] = [[] for _ in CASES]
    sac: list[float] = []
    for run, _ in runs:
        run(3)  # warm-up
    for _ in range(rounds):
        for i, (run, _) in enumerate(runs):
            start = time.perf_counter()
            run(per_round)
            times[i].append((time.perf_counter() - start) / per_round)
        start = time.perf_counter()
        runs[0][1](per_round)
        sac.append((time.perf_counter() - start) / per_round)
    out = {label: f"{1e3 * statistics.median(t):.1f} ms" for (label, *_), t in zip(CASES, times)}
    out["SAC step alone (actor/critics (64, 64))"] = f"{1e3 * statistics.median(sac):.1f} ms"
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.dads_update", description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--batch", type=int, default=256)
    args = p.parse_args(argv or [])
    figures = measure(args.batch, args.rounds)
    for k, v in figures.items():
        print(f"{k}: {v} per update", flush=True)
    return figures


if __name__ == "__main__":
    main()
