"""Build the grading bundle: one zip that a Gradescope autograder (or any grading machine) runs.

Contents: ``autograder/`` (graded tests and the sandbox), ``rlcourse/``, ``assignments/`` (to recognize a
submission), ``requirements.txt``,
``setup.sh`` (installs the pinned requirements) and ``run_autograder`` (grades the submission in
``/autograder/submission`` and writes ``/autograder/results/results.json``). The assignment id is
read from the submission (the file names it contains) or from ``$RLCOURSE_HW``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once when the autograder image is built.
set -euo pipefail
cd /autograder/source
python3 -m pip install --quiet -r requirements.txt
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission.
set -uo pipefail
cd /autograder/source
HW="${RLCOURSE_HW:-$(python3 -m autograder.detect /autograder/submission)}"
python3 -m autograder grade "$HW" --target /autograder/submission --json /autograder/results/results.json
"""


def build(out: Path) -> Path:
    """Write the bundle zip to ``out`` and return its path."""
    out = Path(out)
    if not out.is_absolute():
        out = REPO / out
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for folder in ("autograder", "rlcourse", "assignments"):
            for p in sorted((REPO / folder).rglob("*")):
                if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
                    zf.write(p, p.relative_to(REPO).as_posix())
        zf.write(REPO / "requirements.txt", "requirements.txt")
        for name, text in (("setup.sh", SETUP_SH), ("run_autograder", RUN_AUTOGRADER)):
            info = zipfile.ZipInfo(name)
            info.external_attr = 0o755 << 16
            zf.writestr(info, text)
    return out
