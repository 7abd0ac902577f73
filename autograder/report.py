"""Score tables for people and Gradescope-format ``results.json`` for graders."""

from __future__ import annotations

import json
import os
import tempfile
import textwrap
from pathlib import Path

from autograder.runner import HomeworkResult


def table(result: HomeworkResult, width: int = 100) -> str:
    """A plain-text table: test, points, status; feedback of lost points indented below its test."""
    lines = [f"== {result.hw}  (target: {result.target})", f"{'#':>3}  {'test':<70} {'points':>9}  status"]
    for t in result.tests:
        pts = f"{t.score:g}/{t.points:g}"
        lines.append(f"{t.number:>3}  {textwrap.shorten(t.name, 70, placeholder='...'):<70} {pts:>9}  {t.status}")
        for fb in t.feedback:
            for para in fb.splitlines()[:10]:
                lines += textwrap.wrap(
                    para,
                    width,
                    initial_indent="       - " if para is fb.splitlines()[0] else "         ",
                    subsequent_indent="         ",
                ) or [""]
    for e in result.errors:
        lines.append(f"  grader error: {e}")
    lines.append(f"     {'total':<70} {result.score:>4g}/{result.max_score:<4g}  ({result.seconds:.1f} s)")
    return "\n".join(lines)


def summary(results: list[HomeworkResult]) -> str:
    lines = [f"{'assignment':<22} {'score':>13} {'tests':>7} {'seconds':>8}"]
    for r in results:
        lines.append(f"{r.hw:<22} {r.score:>6g}/{r.max_score:<6g} {len(r.tests):>7} {r.seconds:>8.1f}")
    return "\n".join(lines)


def gradescope(results: list[HomeworkResult]) -> dict:
    """The Gradescope ``results.json`` structure (one assignment, or several prefixed by id)."""
    many = len(results) > 1
    tests = []
    for r in results:
        for t in r.tests:
            tests.append(
                {
                    "name": f"{r.hw}: {t.name}" if many else t.name,
                    "number": f"{r.hw}.{t.number}" if many else t.number,
                    "score": t.score,
                    "max_score": t.points,
                    "status": t.status,
                    "output": "\n".join(t.feedback) if t.feedback else "passed",
                    "visibility": t.visibility,
                }
            )
    errors = [e for r in results for e in r.errors]
    return {
        "score": round(sum(r.score for r in results), 6),
        "max_score": sum(r.max_score for r in results),
        "execution_time": round(sum(r.seconds for r in results), 3),
        "output": "\n".join(["Graded " + ", ".join(r.hw for r in results)] + [f"grader error: {e}" for e in errors]),
        "visibility": "visible",
        "stdout_visibility": "hidden",
        "tests": tests,
    }


def write_json(path: Path, data: dict) -> None:
    """Write atomically (a temp file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".results-")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)
