"""``python -m autograder.detect FOLDER``: print the assignment id a submission folder belongs to.

The id is the assignment whose handout files overlap most with the submission's file names.
"""

from __future__ import annotations

import sys
from pathlib import Path

from autograder.runner import assignments

REPO = Path(__file__).resolve().parent.parent


def detect(folder: Path) -> str:
    names = {p.name for p in Path(folder).rglob("*.py")}
    best, overlap = "", 0
    for hw in assignments():
        handout = REPO / "assignments" / hw
        ref = {p.name for p in handout.rglob("*.py")} - {"__init__.py", "experiment.py"} if handout.is_dir() else set()
        n = len(names & ref)
        if n > overlap:
            best, overlap = hw, n
    if not best:
        raise SystemExit(f"autograder: cannot tell which assignment {folder} is; set RLCOURSE_HW")
    return best


if __name__ == "__main__":
    print(detect(Path(sys.argv[1])))
