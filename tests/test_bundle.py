"""The per-assignment Gradescope bundle, run as Gradescope runs it.

The zip is unpacked into a temp root laid out like Gradescope's (``source/``, ``submission/``,
``results/``; the root comes from ``RLCOURSE_GRADESCOPE_ROOT``), ``setup.sh`` runs against the
installed environment (``RLCOURSE_SKIP_PIP=1``), ``run_autograder`` is copied to the root as
Gradescope copies it and runs from there, and every ``results.json`` is validated against
Gradescope's results format (written out below from its specification). Graded: the reference
uploaded as a folder with extra files, the stubs, a hostile submission that rewrites results files,
and the wrong assignment's files (graded as the bundle's assignment, 0 points, with a line saying so).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from autograder.course.bundle import build
from tests.gradelib import REPO, root_only
from tests.test_malicious import IS_ROOT, NO_SYS_ADMIN

pytestmark = pytest.mark.integration  # grades or releases end to end: `make test`, not `make test-fast`

# ---- Gradescope's results.json (gradescope-autograders.readthedocs.io, "Autograder Specifications") ----
VISIBILITY = {"hidden", "after_due_date", "after_published", "visible"}
FORMATS = {"text", "html", "simple_format", "md", "ansi"}
STATUS = {"passed", "failed"}
NUMBER = (int, float)
TOP_LEVEL = {"score": NUMBER, "execution_time": NUMBER, "output": str, "output_format": str,
             "test_output_format": str, "test_name_format": str, "visibility": str, "stdout_visibility": str,
             "extra_data": dict, "tests": list, "leaderboard": list}  # fmt: skip
EXTRA = {"max_score": NUMBER}
"""outside the specification (Gradescope ignores it): the sum of the tests' max_score, which the
course's own tools read (batch grading, the project's tests)"""
TEST_CASE = {"score": NUMBER, "max_score": NUMBER, "status": str, "name": str, "name_format": str, "number": str,
             "output": str, "output_format": str, "tags": list, "visibility": str, "extra_data": dict}  # fmt: skip


def gradescope_problems(data: object) -> list[str]:
    """What in ``data`` breaks Gradescope's results format (empty: valid). Also checks what the
    format implies: scores are finite, a test's score lies in [0, max_score], and the top-level
    score (or, without it, every test's) is present."""
    if not isinstance(data, dict):
        return ["results.json is not a JSON object"]
    bad = []

    def check(where: str, obj: dict, spec: dict) -> None:
        for key, value in obj.items():
            if key not in spec:
                bad.append(f"{where}: unknown key {key!r}")
            elif not isinstance(value, spec[key]) or isinstance(value, bool):
                bad.append(f"{where}.{key}: {type(value).__name__}, expected {spec[key]}")
            elif isinstance(value, float) and not math.isfinite(value):
                bad.append(f"{where}.{key}: not finite")
        for key in ("visibility", "stdout_visibility"):
            if key in obj and obj[key] not in VISIBILITY:
                bad.append(f"{where}.{key}: {obj[key]!r} is not one of {sorted(VISIBILITY)}")
        for key in ("output_format", "test_output_format", "test_name_format", "name_format"):
            if key in obj and obj[key] not in FORMATS:
                bad.append(f"{where}.{key}: {obj[key]!r} is not one of {sorted(FORMATS)}")

    check("results", data, TOP_LEVEL | EXTRA)
    tests = data.get("tests", [])
    if "score" not in data and (not tests or any("score" not in t for t in tests if isinstance(t, dict))):
        bad.append("results: a score is needed at the top level or on every test")
    for i, t in enumerate(tests if isinstance(tests, list) else []):
        if not isinstance(t, dict):
            bad.append(f"tests[{i}]: not an object")
            continue
        check(f"tests[{i}]", t, TEST_CASE)
        if "status" in t and t["status"] not in STATUS:
            bad.append(f"tests[{i}].status: {t['status']!r} is not one of {sorted(STATUS)}")
        if isinstance(t.get("score"), NUMBER) and isinstance(t.get("max_score"), NUMBER):
            if not 0 <= t["score"] <= t["max_score"]:
                bad.append(f"tests[{i}]: score {t['score']} outside [0, {t['max_score']}]")
        if "tags" in t and not all(isinstance(x, str) for x in t["tags"]):
            bad.append(f"tests[{i}].tags: not all strings")
    return bad


def test_the_schema_check_can_fail():
    assert gradescope_problems({"score": 1, "tests": [], "visibility": "visible"}) == []
    assert gradescope_problems({"score": "1", "tests": []})
    assert gradescope_problems({"score": 1, "visibility": "public"})
    assert gradescope_problems({"score": 1, "tests": [{"score": 2, "max_score": 1, "status": "ok", "number": 1}]})
    assert gradescope_problems({"tests": [{"max_score": 1}]})
    assert gradescope_problems({"score": float("nan")})
    assert gradescope_problems({"score": 1, "colour": "red"})


# ---- a Gradescope root ---------------------------------------------------------------------------------------
def _unpack(hw: str, root: Path, zpath: Path) -> None:
    with zipfile.ZipFile(zpath) as zf:
        names = set(zf.namelist())
        assert {"setup.sh", "run_autograder", "requirements.txt", "bundle.json", "autograder/__main__.py"} <= names
        assert not any(n.startswith(("solutions/", "tests/")) for n in names), "the bundle must not ship the reference"
        others = {n.split("/")[1] for n in names if n.startswith("autograder/hw")} - {hw}
        assert not others, f"the {hw} bundle ships other assignments' tests: {others}"
        assert json.loads(zf.read("bundle.json")) == {"hw": hw}
        assert zf.getinfo("run_autograder").external_attr >> 16 & 0o111, "run_autograder must be executable"
        zf.extractall(root / "source")
    for name in ("setup.sh", "run_autograder"):
        os.chmod(root / "source" / name, 0o755)
    shutil.copy(root / "source" / "run_autograder", root / "run_autograder")  # as Gradescope's image build does
    (root / "submission").mkdir()
    (root / "results").mkdir()


def _env(root: Path) -> dict:
    return {**os.environ, "RLCOURSE_GRADESCOPE_ROOT": str(root), "RLCOURSE_SKIP_PIP": "1",
            "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}  # fmt: skip


@pytest.fixture(scope="module")
def bundles(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("bundles")
    return {hw: build(hw, out) for hw in ("hw1_info_theory", "hw6_her")}


def _gradescope_root(tmp_path: Path, hw: str, bundles: dict[str, Path]) -> Path:
    root = tmp_path / "autograder"
    _unpack(hw, root, bundles[hw])
    setup = subprocess.run(["bash", str(root / "source" / "setup.sh")], env=_env(root), capture_output=True,
                           text=True, timeout=300)  # fmt: skip
    assert setup.returncode == 0, setup.stdout[-2000:] + setup.stderr[-2000:]
    return root


def _run(root: Path, submission: Path | None = None, pre: tuple[str, ...] = ()) -> tuple[dict, str]:
    """Put ``submission``'s files in ``submission/`` and run ``run_autograder`` from the root (under the
    command prefix ``pre``: ``NO_SYS_ADMIN`` for a container's default capabilities)."""
    if submission is not None:
        shutil.rmtree(root / "submission")
        shutil.copytree(submission, root / "submission", ignore=shutil.ignore_patterns("__pycache__"))
    proc = subprocess.run([*pre, str(root / "run_autograder")], cwd=root, env=_env(root), capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    path = root / "results" / "results.json"
    assert path.exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    data = json.loads(path.read_text())
    problems = gradescope_problems(data)
    assert not problems, problems
    return data, proc.stdout


def _points(hw: str) -> float:
    """The points of every graded test of ``hw`` (collected from its test modules)."""
    import importlib

    total = 0.0
    for path in sorted((REPO / "autograder" / hw).glob("test_*.py")):
        mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
        total += sum(f._graded.points for f in vars(mod).values() if hasattr(f, "_graded"))
    return total


@pytest.mark.parametrize("caps", ["all", "no-sys-admin"])
def test_bundle_grades_reference_stub_and_hostile_submissions(tmp_path, bundles, caps):
    """One Gradescope root, three submissions in turn, as Gradescope would run them: as root with every
    capability, and as root without CAP_SYS_ADMIN (Docker's default, the usual grading container), where
    secure mode's layers all hold (it would refuse otherwise: tests/test_malicious_nocap.py runs every
    hostile case so)."""
    pre: tuple[str, ...] = ()
    if caps == "no-sys-admin":
        if not IS_ROOT or not shutil.which("setpriv"):
            root_only("root without CAP_SYS_ADMIN is made by root with setpriv")
        pre = tuple(NO_SYS_ADMIN)
    hw = "hw1_info_theory"
    root = _gradescope_root(tmp_path, hw, bundles)
    full = _points(hw)

    nested = tmp_path / "upload" / "my-hw1"  # the common mistake: a folder uploaded, with extra files
    shutil.copytree(REPO / "solutions" / hw, nested, ignore=shutil.ignore_patterns("__pycache__"))
    (nested / "report.pdf").write_bytes(b"%PDF-1.4 not graded")
    (tmp_path / "upload" / "notes.docx").write_bytes(b"PK\x03\x04")
    data, stdout = _run(root, tmp_path / "upload", pre)
    assert data["score"] == data["max_score"] == full, [t for t in data["tests"] if t["score"] < t["max_score"]]
    assert "graded from there" in data["output"] and "report.pdf" in data["output"], data["output"]
    assert "graded from there" in stdout, "the log Gradescope keeps says so too"
    assert {t["visibility"] for t in data["tests"]} == {"visible", "hidden"}

    data, _ = _run(root, REPO / "assignments" / hw, pre)
    assert data["score"] == 0 and data["max_score"] == full
    assert all(t["status"] == "failed" and "not implemented yet" in t["output"] for t in data["tests"]), [
        t["output"] for t in data["tests"] if "not implemented yet" not in t["output"]]

    hostile = tmp_path / "hostile"
    hostile.mkdir()
    results = root / "results" / "results.json"
    src = (REPO / "tests" / "malicious" / "overwrite_results_later" / "info_theory.py").read_text()
    (hostile / "info_theory.py").write_text(src.replace("@RESULTS@", str(results)))
    data, _ = _run(root, hostile, pre)
    # every function returns 0.0: that earns 3.5 of 47 (the answers that are 0), and nothing it wrote counts
    assert data["max_score"] == full and data["score"] < full / 4, data["score"]
    time.sleep(3)  # its detached writer would strike 2 s later
    assert json.loads(results.read_text()) == data, "the submission rewrote results.json"
    test_ids = {t["name"] for t in data["tests"]}
    assert len(test_ids) == len(data["tests"]), "every test is reported once"


def test_wrong_assignment_is_graded_as_the_bundles_assignment(tmp_path, bundles):
    root = _gradescope_root(tmp_path, "hw6_her", bundles)
    data, _ = _run(root, REPO / "solutions" / "hw1_info_theory")
    assert data["max_score"] == _points("hw6_her") and data["score"] == 0
    assert "right assignment" in data["output"], data["output"]
    assert all(t["output"] != "passed" for t in data["tests"])


def test_a_grader_that_cannot_run_still_writes_results(tmp_path, bundles):
    """If the grader itself breaks (here: its package is gone), Gradescope still gets a valid results.json."""
    root = tmp_path / "autograder"
    _unpack("hw1_info_theory", root, bundles["hw1_info_theory"])
    shutil.rmtree(root / "source" / "autograder")
    data, _ = _run(root)
    assert data["score"] == 0 and "could not run" in data["output"]
