"""A checkpointed run that stops and resumes is the run that did not stop, step for step."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from rlcourse.agents import sac
from solutions.hw3_diayn import diayn


def _diayn(tmp_path, total: int, **kw) -> dict:
    kw = {"checkpoint": str(tmp_path / "ckpt.pkl"), "checkpoint_every": 400, **kw}
    config = diayn.DIAYNConfig(num_skills=4, total_steps=total, learning_starts=300, episode_length=50,
                               hidden=(32, 32), batch_size=64, log_every=100, updates_per_step=0.5,
                               update_every=10, **kw)
    return diayn.train(config)


def _weights(result: dict) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in result["agent"].actor.parameters()]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    return _diayn(tmp_path_factory.mktemp("straight"), 1200)


def test_a_resumed_run_is_the_run_that_did_not_stop(tmp_path, straight):
    """DIAYN on PointMass, 1,200 steps, checkpoints after 400 and 800: stopped at 900 (last
    checkpoint at the episode end at 800) and resumed to 1,200, it has the same curve, returns and
    actor weights as the straight run, bit for bit."""
    _diayn(tmp_path, 900)
    resumed = _diayn(tmp_path, 1200)
    assert resumed["returns"] == straight["returns"]
    assert resumed["episode_steps"] == straight["episode_steps"]
    assert resumed["history"] == straight["history"]
    for a, b in zip(_weights(resumed), _weights(straight), strict=True):
        np.testing.assert_array_equal(a, b)
    assert resumed["train_cpu_seconds"] > 0


def test_a_moved_checkpoint_resumes_to_the_same_run(tmp_path, straight):
    """Where a checkpoint lives and how often it is written are not part of the run: a checkpoint
    copied to another file resumes there, with another interval, to the straight run's weights."""
    _diayn(tmp_path, 900)
    (tmp_path / "ckpt.pkl").rename(tmp_path / "moved.pkl")
    resumed = _diayn(tmp_path, 1200, checkpoint=str(tmp_path / "moved.pkl"), checkpoint_every=300)
    assert resumed["returns"] == straight["returns"]
    for a, b in zip(_weights(resumed), _weights(straight), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_checkpoint_of_another_config_is_refused(tmp_path):
    _diayn(tmp_path, 500)
    with pytest.raises(ValueError, match="another run.*gamma"):
        _diayn(tmp_path, 900, gamma=0.9)


def test_plain_sac_resumes_too(tmp_path):
    config = sac.SACTrainConfig(env_id="Pendulum-v1", total_steps=800, learning_starts=200, hidden=(16, 16),
                                batch_size=32, log_every=100, checkpoint=str(tmp_path / "c.pkl"),
                                checkpoint_every=400)  # fmt: skip
    straight = sac.train(replace(config, checkpoint=None))
    sac.train(replace(config, total_steps=600))
    resumed = sac.train(config)
    assert resumed["returns"] == straight["returns"] and resumed["history"] == straight["history"]
    assert torch.equal(next(resumed["agent"].actor.parameters()), next(straight["agent"].actor.parameters()))
