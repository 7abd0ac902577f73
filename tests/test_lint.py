"""The repository is ruff-clean (the rules are in pyproject.toml)."""

import subprocess
import sys

from tests.gradelib import REPO


def test_ruff_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "."], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:]
