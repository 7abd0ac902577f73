"""The benchmarks' own logic: the SAC per-update timer runs, the HER table states bounds, the thresholds'
summary keeps the graded seed's spread over secrets."""

from __future__ import annotations

import torch

from benchmarks import her_vs_sb3, pointmass_forgers, sac_update, thresholds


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


def test_ant_throughput_clock_times_the_window_after_its_update_phases() -> None:
    import gymnasium as gym

    from benchmarks import ant_throughput

    calls: list[int] = []

    def run(steps: int, wrap) -> None:  # a stand-in loop: the environment, then the "updates" of the step
        env = wrap(gym.make("rlcourse/PointMass-v0"))
        env.reset(seed=0)
        for _ in range(steps):
            env.step(env.action_space.sample())
            calls.append(1)

    cpu = ant_throughput.measure_case(run, update_every=4, warmup=3, window=5, learning_starts=2)
    assert cpu >= 0 and len(calls) == 8 + 8 + 1, "warm-up and window round up to whole update phases (8, 8), +1"


def test_ant_throughput_reads_each_figure_in_ant_steps_of_its_own_run() -> None:
    from benchmarks import ant_throughput

    results = {"env": {"ant_step": 0.25}, "before": {"diayn": 3.0, "dads": 4.0, "divrs": 12.0},
               "after": {"diayn": 1.0, "dads": 1.25, "divrs": 1.5}}  # fmt: skip
    ratios = ant_throughput.in_ant_steps(results)
    assert ratios == {"before": {"diayn": 12.0, "dads": 16.0, "divrs": 48.0},
                      "after": {"diayn": 4.0, "dads": 5.0, "divrs": 6.0}}  # fmt: skip
    slower = {**results, "env": {"ant_step": 0.5}, "after": {m: 2 * v for m, v in results["after"].items()}}
    assert ant_throughput.in_ant_steps(slower)["after"] == ratios["after"], "a machine twice as slow reads the same"


def test_ant_throughput_cases_parse_and_a_tiny_real_case_runs() -> None:
    from benchmarks import ant_throughput

    threads = torch.get_num_threads()
    try:
        groups = ant_throughput.cases(levers=True)
        assert set(groups) == {"env", "before", "after", "levers"}
        assert set(groups["before"]) == set(groups["after"]) == set(ant_throughput.METHODS)
        for name, (_, _flags, every, _) in groups["levers"].items():
            method = name.split(":")[0]
            assert method in ant_throughput.METHODS and every >= 1, name
        # a real DIAYN case on PointMass (tiny networks), through the same clock
        run = ant_throughput._diayn(("--hidden", "8", "--batch-size", "8"))
        cpu = ant_throughput.measure_case(run, update_every=1, warmup=5, window=10, learning_starts=20)
        assert cpu > 0
    finally:
        torch.set_num_threads(threads)


def test_thresholds_report_the_graded_seeds_spread_over_secrets() -> None:
    """A served check's grade is a draw over secrets at one seed: the summary keeps that spread apart."""
    seeded = [(0, {"acc": 0.9}, 1.0), (7, {"acc": 0.8}, 1.0), (123, {"acc": 0.7}, 1.0)]
    redrawn = [(123, {"acc": 0.5}, 1.0), (123, {"acc": 0.95}, 1.0)]
    out = thresholds.summarize(seeded, redrawn, 123)["acc"]
    assert (out["min"], out["max"], out["graded_seed"]) == (0.7, 0.9, 0.7)
    assert out["graded_seed_secrets"] == {"min": 0.5, "max": 0.95, "mean": (0.5 + 0.95 + 0.7) / 3, "n": 3,
                                          "values": [0.5, 0.7, 0.95]}  # fmt: skip
    assert "graded_seed_secrets" not in thresholds.summarize(seeded, [], 123)["acc"]


def test_the_map_monte_carlo_meets_the_closed_form_for_maps_of_the_plane() -> None:
    """For a rotation drawn uniformly, all 4 skills stay within 45 degrees of their guessed directions iff the
    rotation is within 45 degrees of the guess (chance 1/4); for a reflection across the line at phi never (it
    sends the direction a to 2 phi - a, within 45 degrees of a for a = 0 and a = 90 degrees only if 2 phi is
    within 45 degrees of both 0 and 180). At even odds: 1/8."""
    chances = pointmass_forgers.map_chances(draws=20_000)
    assert abs(chances["plane_best_guess"] - 0.125) < 0.01
    assert 0.0 < chances["wide_any_guess"] < chances["plane_best_guess"]
