"""The grading bundle unpacks into a working grader that recognizes and grades a submission."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile

from autograder.bundle import build
from tests.gradelib import REPO


def test_bundle_grades_a_submission(tmp_path):
    zpath = build(tmp_path / "autograder.zip")
    with zipfile.ZipFile(zpath) as zf:
        names = set(zf.namelist())
        assert {"setup.sh", "run_autograder", "requirements.txt", "autograder/__main__.py"} <= names
        assert not any(n.startswith(("solutions/", "tests/")) for n in names), "the bundle must not ship the reference"
        zf.extractall(tmp_path / "source")
    sub = tmp_path / "submission"
    shutil.copytree(REPO / "solutions" / "hw1_info_theory", sub, ignore=shutil.ignore_patterns("__pycache__"))
    src = tmp_path / "source"
    detect = subprocess.run(
        [sys.executable, "-m", "autograder.detect", str(sub)], cwd=src, capture_output=True, text=True
    )
    assert detect.stdout.strip() == "hw1_info_theory", detect.stderr
    out = tmp_path / "results.json"
    proc = subprocess.run(
        [sys.executable, "-m", "autograder", "grade", "hw1_info_theory", "--target", str(sub),
         "--only", "test_entropy_matches_scipy", "--json", str(out)],
        cwd=src, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["score"] == data["max_score"] == 3
