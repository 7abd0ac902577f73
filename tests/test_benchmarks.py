"""The speed benchmarks' own logic: the SAC per-update timer runs, and the HER table states bounds."""

from __future__ import annotations

import torch

from benchmarks import her_vs_sb3, sac_update


def test_sac_update_times_every_learner_it_has() -> None:
    threads = torch.get_num_threads()
    try:
        out = sac_update.measure((8,), obs_dim=3, act_dim=1, batch=16, rounds=1, per_round=2, capacity=64)
    finally:
        torch.set_num_threads(threads)  # measure() runs on one thread; the rest of the suite keeps its own
    assert {"course", "cleanrl_style"} <= set(out["ms_per_update"])
    assert all(ms > 0 for ms in out["ms_per_update"].values())
    assert ("sb3" in out["ms_per_update"]) != ("sb3" in out["skipped"]), "SB3 is either timed or said skipped"
    assert "hidden_products" not in out["ms_per_update"], "the lower bound is not a learner"


def test_hidden_products_are_the_updates_hidden_to_hidden_flops() -> None:
    # per pair of hidden layers: the critic ensemble's 3 forward, 1 weight-gradient and 2 input-gradient
    # products, the actor's 2 forward, 1 weight-gradient and 1 input-gradient product
    shapes = sac_update.hidden_products((256, 128), batch=64)
    assert len(shapes) == 10
    flops = sum(2 * torch.empty(a).numel() * b[-1] for a, b in shapes)
    assert flops == 2 * 64 * 256 * 128 * (6 * 2 + 4)  # each product is 2 * batch * a * b per network
    assert sac_update.hidden_products((64,), batch=64) == []  # one hidden layer: no hidden-to-hidden product
    threads = torch.get_num_threads()
    try:
        out = sac_update.measure((8, 8), obs_dim=3, act_dim=1, batch=16, rounds=1, per_round=2, capacity=64)
    finally:
        torch.set_num_threads(threads)
    assert out["hidden_products_ms"] > 0


def _row(seed: int, sb3_steps: float | None) -> dict:
    row = {"seed": seed, "course_steps_to_0.9": 3000.0, "course_seconds_to_0.9": 30.0, "course_cpu_to_0.9": 30.0,
           "sb3_steps_to_0.9": sb3_steps, "sb3_seconds_to_0.9": None if sb3_steps is None else 150.0,
           "sb3_cpu_to_0.9": None if sb3_steps is None else 150.0, "sb3_steps_total": 10_000,
           "sb3_seconds_total": 200.0, "sb3_cpu_total": 200.0, "course_final_success": 1.0,
           "course_min_success_after_0.9": 0.95}  # fmt: skip
    for what in ("steps", "seconds", "cpu"):
        a, b = row[f"course_{what}_to_0.9"], row[f"sb3_{what}_to_0.9"]
        row[f"{what}_ratio"] = a / b if b else None
        row[f"{what}_ratio_below"] = a / row[f"sb3_{what}_total"] if b is None else None
    return row


def test_her_table_gives_a_bound_where_sb3_never_reaches_the_level() -> None:
    lines = her_vs_sb3.table([_row(0, 6000.0), _row(1, None)], eval_episodes=200).splitlines()
    assert "| 0 | 3000 / 6000 | 0.50 | 30 / 150 | 0.20 | 0.20 |" in lines[2]
    assert "| 1 | 3000 / > 10000 | < 0.30 | 30 / > 200 | < 0.15 | < 0.15 |" in lines[3]
