"""The reference training loops run end to end on tiny budgets and are deterministic given the seed."""

from __future__ import annotations

from solutions.hw6_her.dqn import BitFlipDQNConfig
from solutions.hw6_her.dqn import train as train_bitflip
from solutions.hw6_her.sac_her import ReacherHERConfig
from solutions.hw6_her.sac_her import train as train_reacher


def test_bitflip_dqn_smoke_and_determinism():
    cfg = BitFlipDQNConfig(seed=0, bits=5, cycles=4, eval_every=2, eval_episodes=10, episodes_per_cycle=4,
                           updates_per_cycle=5, buffer_size=1_000)
    a, b = train_bitflip(cfg), train_bitflip(cfg)
    assert a["curve"]["cycle"] == [2, 4] and a["curve"]["success"] == b["curve"]["success"]
    assert a["curve"]["episodes_seen"] == [8, 16] and a["curve"]["step"][-1] <= 16 * 5
    assert 0.0 <= a["success_rate"] <= 1.0


def test_reacher_sac_her_smoke():
    cfg = ReacherHERConfig(seed=0, total_steps=120, learning_starts=60, batch_size=32, hidden=(32,), eval_every=60,
                           eval_episodes=2, buffer_size=5_000)
    out = train_reacher(cfg)
    assert out["curve"]["step"] == [60, 120] and len(out["train_success"]) == 2
    assert out["agent"].updates == 60
    assert 0.0 <= out["success_rate"] <= 1.0
