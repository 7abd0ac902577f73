"""The ``experiment`` command every assignment shares.

An assignment's ``experiment.py`` lists its experiments and hands them to :func:`main`::

    EXPERIMENTS = [Experiment("empowerment", EmpowermentConfig, run_empowerment, "empowerment map")]

    if __name__ == "__main__":
        main(EXPERIMENTS, prog="python -m solutions.hw1_info_theory.experiment")

``python -m solutions.HW.experiment NAME [--seed S] [--out DIR] [config flags]`` then runs one,
shows its progress bar, and writes ``DIR/metrics.json`` (with ``wall_seconds``) and its plots.
``--help`` lists the names; ``NAME --help`` lists that experiment's config flags.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rlcourse.config import add_config_arguments, config_from_namespace
from rlcourse.logger import write_metrics


@dataclass(frozen=True)
class Experiment:
    """One named experiment: a config dataclass (with a ``seed`` field) and ``run(config, out)``."""

    name: str
    config: type
    run: Callable[[Any, Path], dict[str, Any]]
    help: str
    lecture_args: tuple[str, ...] | None = None
    """flags used by ``python -m autograder figures`` for the lecture figures (None: not a lecture figure)"""
    extra: dict[str, Any] = field(default_factory=dict)


def build_parser(experiments: Sequence[Experiment], prog: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="Run one of this assignment's experiments.")
    sub = parser.add_subparsers(dest="experiment", required=True, metavar="NAME")
    for exp in experiments:
        p = sub.add_parser(exp.name, help=exp.help, description=exp.help)
        p.add_argument("--out", type=Path, default=None, help="output folder (default: runs/<NAME>-seed<S>)")
        add_config_arguments(p, exp.config)
    return parser


def run_experiment(exp: Experiment, config: Any, out: Path) -> dict[str, Any]:
    """Run ``exp`` with ``config``, write ``out/metrics.json``; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    metrics = dict(exp.run(config, out))
    metrics.setdefault("wall_seconds", time.perf_counter() - start)
    metrics["config"] = dataclasses.asdict(config)
    write_metrics(out, metrics)
    return metrics


def main(experiments: Sequence[Experiment], argv: list[str] | None = None, prog: str | None = None) -> dict:
    if prog is None:  # "python -m assignments.hwN.experiment", whichever package runs it
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        prog = f"python -m {spec.name}" if spec is not None else None
    args = build_parser(experiments, prog).parse_args(argv)
    exp = next(e for e in experiments if e.name == args.experiment)
    config = config_from_namespace(exp.config, args)
    out = args.out or Path("runs") / f"{exp.name}-seed{getattr(config, 'seed', 0)}"
    metrics = run_experiment(exp, config, out)
    shown = {k: v for k, v in metrics.items() if k != "config" and not isinstance(v, (list, dict))}
    print(f"{exp.name}: wrote {out / 'metrics.json'}")
    for k, v in shown.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return metrics
