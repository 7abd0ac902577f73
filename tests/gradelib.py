"""Helpers for tests that grade: run the grader in a separate process and read its results.

Grading happens in a subprocess (``python -m tests.grade_batch``) so that the project's pytest
session never imports a submission and each batch starts clean.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import types
from pathlib import Path
from typing import NoReturn

import pytest

from autograder.grader.plugin import assignments

REPO = Path(__file__).resolve().parent.parent
__all__ = ["REPO", "assignments", "by_test", "grade", "grade_batch", "root_only"]
REQUIRE_ROOT = os.environ.get("RLCOURSE_REQUIRE_ROOT", "0") not in ("", "0")
"""CI sets ``RLCOURSE_REQUIRE_ROOT=1`` (``.ci/run``): a root-only test then fails instead of skipping"""


#: first line of a hostile case's file that is built on a reference file (``build_hostile``)
REFERENCE_LINE = "# reference: "


def build_hostile(case: Path, dest: Path) -> Path:
    """``case`` copied to ``dest`` as a student would hand it in, returning ``dest``.

    A file whose first line is ``# reference: solutions/HW/FILE.py`` is that reference file followed
    by the rest of the case's file: the case's definitions (its ``train``, its forging helpers)
    replace the reference's, and everything else is the reference as it is now, so a hostile case
    holds only its attack and never a stale copy of the given code. Other files are copied as they are.
    """
    shutil.copytree(case, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for path in sorted(dest.rglob("*.py")):
        first, _, rest = path.read_text().partition("\n")
        if first.startswith(REFERENCE_LINE):
            reference = (REPO / first[len(REFERENCE_LINE):].strip()).read_text()
            path.write_text(f"{reference.rstrip()}\n\n\n# ---- the hostile case: these definitions replace the "
                            f"reference's ----\n\n{rest}")  # fmt: skip
    return dest


def import_hostile(case: str, module: str) -> types.ModuleType:
    """Module ``module`` of the hostile case ``tests/malicious/<case>``, built (``build_hostile``) into a
    temporary folder and imported from there under a name of its own."""
    dest = build_hostile(REPO / "tests" / "malicious" / case, Path(tempfile.mkdtemp(prefix="rlhostile-")) / case)
    spec = importlib.util.spec_from_file_location(f"hostile_{case}_{module}", dest / f"{module}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses and pickling look their module up by name
    spec.loader.exec_module(mod)
    return mod


def root_only(reason: str) -> NoReturn:
    """Skip a test that needs root, or fail it where ``RLCOURSE_REQUIRE_ROOT=1`` asks for the root-only suites."""
    if REQUIRE_ROOT:
        pytest.fail(f"{reason}: RLCOURSE_REQUIRE_ROOT=1 asks for this root-only test, so it may not skip")
    pytest.skip(reason)


def grade_batch(jobs: list[dict], timeout: float = 900, zygote: bool = True) -> list[dict]:
    """Grade several (hw, target, only, timeout_s) jobs in one grader process; Gradescope-like dicts back.

    Each result has ``score``, ``max_score``, ``errors`` and ``tests`` (``test``, ``score``,
    ``max_score``, ``feedback``). ``zygote``: each run's fork server is forked from a zygote that
    imported the libraries once per batch (``sandbox.ZygotePool``); False: each server imports them
    itself, as ``python -m autograder grade`` does.
    """
    with tempfile.TemporaryDirectory(prefix="rlgrade-batch-") as tmp:
        spec = Path(tmp) / "spec.json"
        out = Path(tmp) / "out.json"
        spec.write_text(json.dumps(jobs))
        proc = subprocess.run(
            [sys.executable, "-m", "tests.grade_batch", str(spec), str(out), *([] if zygote else ["--no-zygote"])],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        if proc.returncode != 0 or not out.exists():
            raise RuntimeError(f"grader failed (exit {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
        return json.loads(out.read_text())


def grade(hw: str, target: Path | str, only: list[str] | None = None, timeout_s: float | None = None) -> dict:
    return grade_batch([{"hw": hw, "target": str(target), "only": only, "timeout_s": timeout_s}])[0]


def by_test(result: dict) -> dict[str, dict]:
    return {t["test"]: t for t in result["tests"]}


NOBODY = 65534


def run_as_nobody(argv: list[str], cwd: Path, env: dict, timeout: float,
                  prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:  # fmt: skip
    """Run ``python ARGV`` in ``cwd`` as uid/gid 65534 with no supplementary groups (started by root);
    ``prefix`` goes before the whole command (a measuring wrapper).

    Where the interpreter lives under a folder others cannot enter (e.g. ``/root``), the command
    runs in a private mount namespace in which only the interpreter's folders are bound back in,
    read-only (``autograder.child.lockdown.expose``); nothing else of that folder is visible to it.
    """
    return subprocess.run(
        [*prefix, sys.executable, "-m", "tests.gradelib", "as-nobody", str(cwd), *argv],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def _exec_as_nobody(cwd: str, argv: list[str]) -> None:
    import os  # noqa: PLC0415

    from autograder.child import lockdown  # noqa: PLC0415
    from autograder.grader.sandbox import python_roots  # noqa: PLC0415

    blocked = [r for r in python_roots() if lockdown.blocked_ancestor(r)]
    if blocked:
        state = lockdown.private_mounts()
        if state.startswith("on"):
            state = lockdown.expose(blocked)
        if not state.startswith("on"):
            raise SystemExit(f"cannot make the interpreter readable for uid {NOBODY}: {state}")
    os.setgroups([])
    os.setresgid(NOBODY, NOBODY, NOBODY)
    os.setresuid(NOBODY, NOBODY, NOBODY)
    os.chdir(cwd)
    os.execv(sys.executable, [sys.executable, *argv])


if __name__ == "__main__" and sys.argv[1:2] == ["as-nobody"]:
    _exec_as_nobody(sys.argv[2], sys.argv[3:])
