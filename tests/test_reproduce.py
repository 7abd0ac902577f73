"""``python -m benchmarks.reproduce``: a quick row runs, becomes a table row with its figure, and a
second run resumes from the first instead of training again."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import reproduce

pytestmark = pytest.mark.integration  # runs reproduce rows end to end: `make test`, not `make test-fast`

ROW = "hw6_her:bitflip_compare"  # the cheapest quick row (a few seconds)


def test_quick_row_writes_the_table_and_resumes(tmp_path: Path) -> None:
    args = ["--quick", "--only", ROW, "--runs", str(tmp_path / "runs"), "--out", str(tmp_path)]
    first = reproduce.main(args)
    assert not first[ROW]["ours"].startswith("failed"), first[ROW]["ours"]
    doc = (tmp_path / "REPRODUCTION.md").read_text()
    row = next(line for line in doc.splitlines() if line.startswith("| hw6_her | `bitflip_compare"))
    assert "[her_vs_dqn.png](runs/hw6_her/bitflip_compare/her_vs_dqn.png)" in row, row
    assert "Quick mode" in doc
    metrics = tmp_path / "runs" / "hw6_her" / "bitflip_compare" / "metrics.json"
    stamp = metrics.stat().st_mtime_ns
    second = reproduce.main(args)
    assert metrics.stat().st_mtime_ns == stamp, "a row already run with the same flags was run again"
    assert second[ROW]["ours"] == first[ROW]["ours"]
    assert second[ROW]["read_back"] and not first[ROW]["read_back"]
    assert "(earlier run)" in (tmp_path / "REPRODUCTION.md").read_text(), "a read-back row must say so"
    reproduce.main([*args, "--force"])
    assert metrics.stat().st_mtime_ns != stamp, "--force did not run the row again"


def test_rows_in_parallel_keep_the_table_order(tmp_path: Path) -> None:
    rows = ["hw3_diayn:pointmass", ROW]  # both quick; run in two processes, the slower one first
    out = reproduce.main(["--quick", "--only", ",".join(rows), "--runs", str(tmp_path / "runs"),
                          "--out", str(tmp_path), "--workers", "2"])  # fmt: skip
    assert all(not out[k]["ours"].startswith("failed") for k in rows), out
    lines = [line for line in (tmp_path / "REPRODUCTION.md").read_text().splitlines() if line.startswith("| hw")]
    firsts = [line.split(" | ")[1].split()[0] for line in lines]
    assert firsts == ["`pointmass", "`bitflip_compare"], "the table must keep the order of ROWS"
    assert "2 row(s) at a time" in (tmp_path / "REPRODUCTION.md").read_text()
    # one row asked for again: the other row, whose run is in --runs with its flags, stays in the table
    again = reproduce.main(["--quick", "--only", ROW, "--runs", str(tmp_path / "runs"), "--out", str(tmp_path)])
    assert again[ROW]["read_back"]
    lines = [line for line in (tmp_path / "REPRODUCTION.md").read_text().splitlines() if line.startswith("| hw")]
    assert [line.split(" | ")[1].split()[0] for line in lines] == firsts, "--only dropped a row that had a run"


def test_every_row_names_an_experiment_and_parses() -> None:
    import importlib

    from rlcourse.experiment import build_parser

    for row in reproduce.ROWS:
        exps = {e.name: e for e in importlib.import_module(f"solutions.{row.hw}.experiment").EXPERIMENTS}
        assert row.experiment in exps, row.key
        for argv in (row.args, row.quick_args):
            build_parser([exps[row.experiment]]).parse_args([row.experiment, *argv])


def test_rows_start_longest_first_by_their_last_run(tmp_path: Path) -> None:
    row = next(r for r in reproduce.ROWS if r.key == "hw6_her:reacher")
    assert reproduce.last_seconds(row, tmp_path) == 0.0  # never ran here
    out = tmp_path / "hw6_her" / "reacher"
    out.mkdir(parents=True)
    (out / "metrics.json").write_text('{"wall_seconds": 12.5}')
    assert reproduce.last_seconds(row, tmp_path) == 12.5


def test_a_field_added_at_its_default_keeps_a_run_read_back(tmp_path: Path) -> None:
    """A config field added after a run (with the default that keeps the old behaviour) does not make
    the committed run another run; the same field set to something else does, as does a changed field."""
    import dataclasses
    import json

    @dataclasses.dataclass
    class Config:
        seed: int = 0
        noise: float = 0.0

    (tmp_path / "metrics.json").write_text(json.dumps({"config": {"seed": 0}, "wall_seconds": 1.0}))
    assert reproduce.previous_run(tmp_path, Config()) is not None
    assert reproduce.previous_run(tmp_path, Config(noise=0.5)) is None, "a new field off its default is a new run"
    assert reproduce.previous_run(tmp_path, Config(seed=1)) is None
