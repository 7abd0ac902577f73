"""The reference's spread of every learning check, measured by the code that grades.

    python -m benchmarks.thresholds HW [--check NAME] [--seeds 0-19] [--secret-draws 20] [--workers 2]

For each :class:`autograder.grader.learning.LearningCheck` in ``autograder/HW/test_*.py`` (the ``CHECKS``
dict of a test module), this runs the check's probe on the *reference* solution (in this process,
``submission`` standing for ``solutions.HW``) for every seed, passes what the probe returns through
the sandbox's wire format, and applies the check's grader-side ``metrics``: the numbers a graded
test compares with its thresholds. A check's served environment (``LearningCheck.environment``)
answers the probe's frames in this process, byte for byte as the sandbox passes them. It prints
min / max / mean per metric and the graded seed's value; write the spread into the threshold's
docstring and keep a margin.

A served environment draws a secret (a map of the actions, a layout, a goal) per grading, keyed to
the grader's key and the submission's bytes, so one graded seed meets a different secret in every
installation: the grade of a correct submission is a draw from the graded seed's spread *over
secrets*. ``--secret-draws N`` reruns the graded seed N times, each under a fresh secret (an
environment measured here is never bound to a submission, so it draws from the operating system),
and reports that spread as ``graded_seed_secrets``; a threshold needs its margin against this
spread's minimum as much as against the seeds'.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import parse_seeds

REPO = Path(__file__).resolve().parent.parent
RUN_BY_DEFAULT = False  # minutes per assignment: `python -m benchmarks thresholds` or the module itself


def learning_checks(hw: str) -> dict[str, Any]:
    """``{name: LearningCheck}`` of every test module of ``hw``."""
    checks = {}
    for path in sorted((REPO / "autograder" / hw).glob("test_*.py")):
        mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
        checks.update(getattr(mod, "CHECKS", {}))
    return checks


def _reference_probes(hw: str):
    """The assignment's probes module with ``submission`` standing for the reference solution."""
    os.environ.setdefault("RLCOURSE_PROGRESS", "off")
    sys.path.insert(0, str(REPO / "autograder" / "child"))  # probes import the shared helpers as `probing`
    sys.modules["submission"] = importlib.import_module(f"solutions.{hw}")
    spec = importlib.util.spec_from_file_location("_probes", REPO / "autograder" / hw / "probes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def _one(hw: str, name: str, seed: int) -> tuple[int, dict[str, float], float]:
    import torch

    from autograder.api import Grade
    from autograder.child import wire

    torch.set_num_threads(1)
    check = learning_checks(hw)[name]
    probes = _reference_probes(hw)
    start = time.perf_counter()
    env = check.environment(seed) if check.environment is not None else None
    if env is not None:  # the grader's environment, its frames answered in this process
        sys.modules["wire"].set_transport(env.answer)
    try:
        out = getattr(probes, check.probe)(seed=seed, **check.kwargs)
    finally:
        if env is not None:
            sys.modules["wire"].set_transport(None)
    out = wire.loads(wire.dumps(wire.encode(out)))  # exactly what crosses the sandbox boundary
    grade = Grade(1.0)
    if env is not None:
        out = check.served(grade, env, out)
    metrics = check.metrics(grade, out)
    return seed, {k: float(v) for k, v in metrics.items()}, time.perf_counter() - start


def summarize(seeded: list[tuple], redrawn: list[tuple], graded_seed: int) -> dict[str, dict[str, Any]]:
    """Per metric: min / max / mean over the ``(seed, metrics, seconds)`` rows of ``seeded``, the graded
    seed's value, and (with ``redrawn``, the graded seed's reruns under fresh secrets) the spread over
    those reruns and the graded seed's seeded run together, as ``graded_seed_secrets`` (with every value,
    sorted: how many secrets land beyond a threshold, which a check of several draws compounds)."""
    out: dict[str, dict[str, Any]] = {}
    for key in seeded[0][1]:
        values = np.array([m[key] for _, m, _ in seeded])
        out[key] = {"min": float(values.min()), "max": float(values.max()), "mean": float(values.mean()),
                    "graded_seed": next(m[key] for s, m, _ in seeded if s == graded_seed)}  # fmt: skip
        if redrawn:
            again = np.array([m[key] for s, m, _ in [*redrawn, *seeded] if s == graded_seed])
            out[key]["graded_seed_secrets"] = {"min": float(again.min()), "max": float(again.max()),
                                               "mean": float(again.mean()), "n": len(again),
                                               "values": sorted(float(v) for v in again)}  # fmt: skip
    return out


def measure(hw: str, name: str, seeds: list[int], workers: int, secret_draws: int = 0) -> dict[str, Any]:
    """Run one check on the reference for ``seeds`` (and its graded seed), and the graded seed again under
    ``secret_draws`` fresh secrets where the check serves its environment; summary per metric."""
    check = learning_checks(hw)[name]
    todo = sorted(set(seeds) | {check.seed})
    draws = secret_draws if check.environment is not None else 0
    runs = todo + [check.seed] * draws
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one, [hw] * len(runs), [name] * len(runs), runs))
    summary = {"check": name, "seeds": todo, "graded_seed": check.seed, "secret_draws": draws,
               "metrics": summarize(rows[: len(todo)], rows[len(todo) :], check.seed)}  # fmt: skip
    summary["seconds_per_run"] = float(np.mean([t for _, _, t in rows]))
    return summary


def _over_secrets(v: dict[str, Any]) -> str:
    g = v.get("graded_seed_secrets")
    return "" if g is None else f"; over {g['n']} secrets [{g['min']:.4g}, {g['max']:.4g}] mean {g['mean']:.4g}"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.thresholds", description=__doc__.splitlines()[0])
    p.add_argument("hw", nargs="?", default=None, help="assignment id (default: every assignment with checks)")
    p.add_argument("--check", default=None, help="one check by name (default: all of the assignment's)")
    p.add_argument("--seeds", default="0-19", help="seeds, e.g. 0-19 or 0,5,7-9")
    p.add_argument("--secret-draws", type=int, default=20,
                   help="reruns of the graded seed, each under a fresh secret (checks with a served environment)")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv or [])
    hws = [args.hw] if args.hw else sorted(
        d.name for d in (REPO / "autograder").iterdir() if d.is_dir() and d.name.startswith("hw"))
    results = {}
    for hw in hws:
        names = [args.check] if args.check else list(learning_checks(hw))
        for name in names:
            res = measure(hw, name, parse_seeds(args.seeds), args.workers, args.secret_draws)
            results[f"{hw}:{name}"] = res
            cols = "; ".join(
                f"{k} in [{v['min']:.4g}, {v['max']:.4g}] mean {v['mean']:.4g} "
                f"(graded seed {v['graded_seed']:.4g}{_over_secrets(v)})"
                for k, v in res["metrics"].items()
            )
            print(f"{hw} {name} over {len(res['seeds'])} seeds: {cols}; {res['seconds_per_run']:.1f} s per run",
                  flush=True)
    return results


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:]), indent=2))
