"""Build the Gradescope bundle of one assignment: ``build/autograder-HW.zip``.

Contents: the grader (``autograder/*.py``, ``grader/``, ``child/``, ``course/``) with only this
assignment's graded tests (``autograder/HW/``), ``rlcourse/``, the handout ``assignments/HW/`` (to find the submission's
files in an uploaded folder), ``requirements.txt``, ``bundle.json`` (the assignment id),
``setup.sh`` (installs the pinned requirements; ``RLCOURSE_SKIP_PIP=1`` skips that; then checks
that the grader imports) and ``run_autograder``, which grades ``$ROOT/submission`` in secure mode
from ``$ROOT/source`` and writes ``$ROOT/results/results.json`` (a results file that says so if the
grader itself cannot run), where ``ROOT`` is ``$RLCOURSE_GRADESCOPE_ROOT`` or ``/autograder``.
The assignment id is fixed when the bundle is built; the student's file names never choose it.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once when the autograder image is built (RLCOURSE_SKIP_PIP=1: the
# requirements are already installed, as in the project's own test of this bundle).
set -euo pipefail
cd "$(dirname "$0")"
if [ "${RLCOURSE_SKIP_PIP:-0}" != "1" ]; then
  python3 -m pip install --quiet -r requirements.txt
fi
python3 -c "import autograder.grader.plugin, autograder.{hw}"  # the grader and its tests import here
# this image's grading key (autograder/grader/keyed.py): a regrade in the same image meets the same
# secrets, so it gives the same grade; the key is made here, never shipped in the bundle
python3 -c "from autograder.grader import keyed; keyed.key()"
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission of {hw} (fixed when the bundle was built). It copies
# this script to $ROOT/run_autograder, so the grader is found in $ROOT/source, not beside it.
set -uo pipefail
ROOT="${{RLCOURSE_GRADESCOPE_ROOT:-/autograder}}"
cd "$ROOT/source" 2>/dev/null || cd "$(dirname "$0")"
mkdir -p "$ROOT/results"
rm -f "$ROOT/results/results.json"
python3 -m autograder grade {hw} --secure --target "$ROOT/submission" --json "$ROOT/results/results.json"
status=$?
if [ ! -s "$ROOT/results/results.json" ]; then  # the grader itself failed: still a results file
  printf '{{"score": 0, "output": "The autograder could not run (exit %s); please tell the course staff.", '\\
'"visibility": "visible", "stdout_visibility": "hidden", "tests": []}}\\n' "$status" > "$ROOT/results/results.json"
fi
exit 0
"""


def _files(hw: str) -> list[Path]:
    keep = [*(REPO / "autograder").glob("*.py"), REPO / "autograder" / "pytest.ini"]
    roles = [REPO / "autograder" / role for role in ("grader", "child", "course")]
    for folder in (*roles, REPO / "autograder" / hw, REPO / "rlcourse", REPO / "assignments" / hw):
        keep += [p for p in folder.rglob("*") if p.is_file()]
    return sorted(p for p in keep if "__pycache__" not in p.parts and p.suffix != ".pyc")


def build(hw: str, out: Path) -> Path:
    """Write ``out/autograder-HW.zip`` for assignment ``hw`` and return its path."""
    out = Path(out)
    if not out.is_absolute():
        out = REPO / out
    if not (REPO / "autograder" / hw).is_dir():
        raise ValueError(f"no graded tests for {hw}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"autograder-{hw}.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in _files(hw):
            zf.write(p, p.relative_to(REPO).as_posix())
        zf.write(REPO / "requirements.txt", "requirements.txt")
        zf.writestr("bundle.json", json.dumps({"hw": hw}) + "\n")
        scripts = (("setup.sh", SETUP_SH.replace("{hw}", hw)), ("run_autograder", RUN_AUTOGRADER.format(hw=hw)))
        for name, text in scripts:
            info = zipfile.ZipInfo(name)
            info.external_attr = 0o755 << 16
            zf.writestr(info, text)
    return path
