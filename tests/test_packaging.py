"""`pip install -e .` works: the project builds as a package that holds the shared library only."""

from __future__ import annotations

import subprocess
import sys
import zipfile

from tests.gradelib import REPO


def test_the_library_builds_as_a_wheel(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--quiet", "-w", str(tmp_path),
         str(REPO)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    wheel = next(tmp_path.glob("rlcourse-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "rlcourse/__init__.py" in names and "rlcourse/agents/sac.py" in names and "rlcourse/skills.py" in names
    assert not [n for n in names if n.startswith(("solutions/", "autograder/", "tests/", "assignments/"))]
    meta = next(n for n in names if n.endswith("METADATA"))
    requires = [ln for ln in zipfile.ZipFile(wheel).read(meta).decode().splitlines() if ln.startswith("Requires-Dist")]
    assert any("torch==" in r for r in requires) and any("gymnasium" in r for r in requires)
