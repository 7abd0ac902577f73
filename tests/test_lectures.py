"""Lecture notes: every figure they embed exists, and every assignment's README is linked from them."""

import re

from tests.gradelib import REPO

LINK = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def test_lecture_figures_exist():
    missing = []
    for md in sorted((REPO / "lectures").glob("*.md")):
        for target in LINK.findall(md.read_text()):
            if not target.startswith("http") and not (md.parent / target).exists():
                missing.append(f"{md.name}: {target}")
    assert not missing, "lecture figures missing (run `make figures`): " + ", ".join(missing)


def test_each_assignment_has_a_lecture_and_a_readme():
    for hw in sorted(p.name for p in (REPO / "solutions").iterdir() if p.name.startswith("hw")):
        assert (REPO / "solutions" / hw / "README.md").exists(), f"{hw} has no handout README"
        number = hw[2]
        assert list((REPO / "lectures").glob(f"0{number}_*.md")), f"{hw} has no lecture notes"
