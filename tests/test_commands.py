"""Every experiment command written in a handout (READMEs, docstrings) and in the top-level README
parses with that experiment's own command line, as written: flags exist, values have their types."""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from rlcourse.experiment import build_parser
from tests.gradelib import REPO

COMMAND = re.compile(r"python -m assignments\.(?P<hw>hw\d+_\w+)\.experiment(?P<args>(?:[^`\n\\]|\\\n)*)")


def _commands() -> list[tuple[str, str, str]]:
    found = []
    handouts = REPO / "assignments"
    files = [REPO / "README.md", *sorted(handouts.rglob("*.md")), *sorted(handouts.rglob("*.py"))]
    for path in files:
        text = path.read_text()
        for m in COMMAND.finditer(text):
            args = m.group("args").replace("\\\n", " ")
            args = args.split("#")[0]  # a trailing comment
            args = re.sub(r"\[[^\]]*\]", " ", args)  # optional parts written as [--flag] or [flags]
            args = args.replace("...", " ").strip().rstrip(".,;:)`\"'")
            where = f"{path.relative_to(REPO)}"
            found.append((where, m.group("hw"), args))
    return found


CASES = _commands()


def test_commands_were_found():
    assert len(CASES) > 20 and {hw for _, hw, _ in CASES} >= {"hw1_info_theory", "hw3_diayn", "hw6_her"}


@pytest.mark.parametrize("where, hw, args", CASES, ids=[f"{w}:{a[:40]}" for w, _, a in CASES])
def test_documented_command_parses(where, hw, args):
    argv = shlex.split(args)
    if not argv or argv[0] in ("NAME", "--help") or argv[0].startswith("-"):
        pytest.skip(f"a usage line, not a command: {args!r}")
    experiments = importlib.import_module(f"assignments.{hw}.experiment").EXPERIMENTS
    try:
        build_parser(experiments, prog=f"python -m assignments.{hw}.experiment").parse_args(argv)
    except SystemExit:
        pytest.fail(f"{where}: `python -m assignments.{hw}.experiment {args}` does not parse (a renamed flag?)")


def test_the_command_check_can_fail():
    experiments = importlib.import_module("assignments.hw6_her.experiment").EXPERIMENTS
    with pytest.raises(SystemExit):
        build_parser(experiments).parse_args(["reacher", "--steps", "10000"])
    assert Path(REPO / "README.md").exists()
