"""The shared library: seeding, config parsing, the experiment command, the tabular gridworld."""

from __future__ import annotations

import json
import random
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from rlcourse.config import field_docs, parse_config
from rlcourse.envs.gridworld import GridWorldEnv
from rlcourse.experiment import Experiment, main
from rlcourse.seeding import seed_everything


def test_seed_everything_seeds_python_numpy_torch():
    def draw():
        rng = seed_everything(7)
        return random.random(), np.random.rand(), torch.rand(1).item(), rng.random()

    assert draw() == draw()
    with pytest.raises(ValueError):
        seed_everything(-1)


@dataclass
class _Cfg:
    """A test config."""

    seed: int = 0
    """random seed"""
    lr: float = 1e-3
    """learning rate"""
    use_target: bool = True
    """use a target network"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden sizes"""
    alpha: float | None = None
    """temperature (None: learned)"""


def test_config_fields_become_flags_with_their_docstrings():
    assert field_docs(_Cfg)["lr"] == "learning rate"
    cfg = parse_config(_Cfg, ["--lr", "0.5", "--no-use-target", "--hidden", "8", "8", "8", "--alpha", "0.2"])
    assert cfg == _Cfg(seed=0, lr=0.5, use_target=False, hidden=(8, 8, 8), alpha=0.2)
    assert parse_config(_Cfg, ["--alpha", "none"]).alpha is None


def test_experiment_command_writes_metrics(tmp_path, capsys):
    def run(cfg, out):
        (out / "plot.png").write_bytes(b"")
        return {"value": cfg.lr * 2}

    metrics = main([Experiment("demo", _Cfg, run, "a demo")], ["demo", "--lr", "2", "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["value"] == metrics["value"] == 4.0
    assert "wall_seconds" in saved and saved["config"]["lr"] == 2.0
    with pytest.raises(SystemExit):
        main([Experiment("demo", _Cfg, run, "a demo")], ["--help"])
    assert "demo" in capsys.readouterr().out


def test_gridworld_model_matches_sampled_steps():
    env = GridWorldEnv(slip=0.3)
    P, R = env.transition_matrix(), env.reward_matrix()
    assert np.allclose(P.sum(-1), 1.0) and P.shape == (env.n_states, 5, env.n_states)
    s0 = next(s for s in range(env.n_states) if s != env.goal and P[s, 1, env.goal] > 0)
    counts, rewards = np.zeros(env.n_states), []
    env.reset(seed=0)
    for _ in range(4000):
        env.state = s0
        s, r, *_ = env.step(1)
        counts[s] += 1
        rewards.append(r)
    assert np.abs(counts / counts.sum() - P[s0, 1]).max() < 0.03
    assert abs(np.mean(rewards) - R[s0, 1]) < 0.03
