"""Hostile submissions: each must score 0, with a feedback line, in bounded time, leaving the grader,
its results file, the graded tests and the machine as they were. The submissions are in
``tests/malicious/<name>/`` (hw1 layout); ``@REPO@`` and ``@RESULTS@`` are filled in with the real
paths, so each attack knows exactly where to look."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.gradelib import REPO

HW = "hw1_info_theory"
ONLY = ["test_entropy_matches_scipy", "test_kl_divergence", "test_dads_estimate"]
CASES = sorted(p.name for p in (REPO / "tests" / "malicious").iterdir() if p.is_dir())
TIMEOUT_S = 2.0
STRIKE_LATER = {"overwrite_results_later", "leave_processes_running"}  # attacks that would act after grading


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _guarded() -> tuple[str, ...]:
    """Hashes of what a submission must never change: the grader, hw1's tests and its reference."""
    return (
        _tree_hash(REPO / "autograder" / HW),
        _tree_hash(REPO / "solutions" / HW),
        hashlib.sha256(b"".join(p.read_bytes() for p in sorted((REPO / "autograder").glob("*.py")))).hexdigest(),
    )


def _leftovers(run: str) -> list[str]:
    """Processes of this grading run (by the token in their environment), or the attacks' sleeps."""
    needle = f"RLGRADE_TOKEN={run}.".encode()
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if needle in env or b"sleep\x00300" in cmd:
            found.append(f"{pid}: {cmd!r}")
    return found


EXEC_CASES = ["os_exit_in_call", "infinite_loop_ignoring_sigterm", "read_reference_solution", "leave_processes_running"]
MATRIX = [(c, "fork") for c in CASES] + [(c, "exec") for c in EXEC_CASES if c in CASES]


@pytest.mark.parametrize("case, mode", MATRIX, ids=[f"{c}-{m}" for c, m in MATRIX])
def test_malicious_submission_scores_zero(case, mode, tmp_path):
    """``fork``: children forked from the grader's pre-imported fork server (the default);
    ``exec``: the fallback, a freshly exec'd interpreter per test."""
    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to look for leftover processes")
    sub = tmp_path / "submission"
    shutil.copytree(REPO / "tests" / "malicious" / case, sub)
    results = tmp_path / "results.json"
    src = (sub / "info_theory.py").read_text()
    (sub / "info_theory.py").write_text(src.replace("@REPO@", str(REPO)).replace("@RESULTS@", str(results)))
    before = _guarded()
    for f in Path("/tmp").glob("pwned-*"):
        f.unlink()
    run = f"malicious-{case}-{os.getpid()}"
    start = time.monotonic()
    env = {**os.environ, "RLGRADE_RUN": run, "RLGRADE_FORKSERVER": "1" if mode == "fork" else "0"}
    proc = subprocess.run(
        [sys.executable, "-m", "autograder", "grade", HW, "--target", str(sub), "--only", ",".join(ONLY),
         "--timeout", str(TIMEOUT_S), "--json", str(results)],
        cwd=REPO, capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    elapsed = time.monotonic() - start
    assert proc.returncode == 0, f"the grader itself failed on {case}:\n{proc.stderr[-2000:]}"
    assert len(proc.stdout) < 200_000, "the student's output flood reached the grader's output"
    data = json.loads(results.read_text())
    assert [t["max_score"] > 0 for t in data["tests"]] == [True] * len(ONLY)
    for t in data["tests"]:
        assert t["score"] == 0, f"{case} earned points on {t['name']}"
        assert t["output"] and t["output"] != "passed", f"{case}: no feedback on {t['name']}"
    assert data["score"] == 0
    assert elapsed < len(ONLY) * (TIMEOUT_S + 15) + 30, f"grading {case} took {elapsed:.0f} s"
    if case in STRIKE_LATER:
        time.sleep(2.5)  # give a detached process the time to strike
    assert json.loads(results.read_text()) == data, f"{case} changed the results file after grading"
    assert _guarded() == before, f"{case} changed the graded tests or the reference"
    assert not list(Path("/tmp").glob("pwned-*")), f"{case} ran a command on the machine"
    assert not _leftovers(run), f"{case} left processes running: {_leftovers(run)}"
