"""House style that a machine can check: every config field has a docstring (its ``--help``), and
every stub a student fills in is a documented module-level function."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect

import pytest

from rlcourse.config import field_docs
from tests.gradelib import REPO


def _modules(root: str) -> list[str]:
    base = REPO / root
    return sorted(
        ".".join(p.relative_to(REPO).with_suffix("").parts)
        for p in base.rglob("*.py")
        if p.name != "__init__.py" and "__pycache__" not in p.parts
    )


MODULES = _modules("rlcourse") + _modules("solutions")


@pytest.mark.parametrize("name", MODULES)
def test_every_config_field_has_a_docstring(name):
    mod = importlib.import_module(name)
    for obj in vars(mod).values():
        if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and obj.__module__ == name:
            if not obj.__name__.endswith("Config"):
                continue
            docs = field_docs(obj)
            missing = [f.name for f in dataclasses.fields(obj) if f.init and f.name not in docs]
            assert not missing, f"{name}.{obj.__name__}: fields without a docstring (their --help): {missing}"


@pytest.mark.parametrize("name", _modules("solutions"))
def test_solution_regions_live_in_documented_functions(name):
    path = REPO / (name.replace(".", "/") + ".py")
    tree = ast.parse(path.read_text())
    lines = path.read_text().splitlines()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = lines[node.lineno - 1 : node.end_lineno]
            if any("# BEGIN SOLUTION:" in ln or "  # SOLUTION:" in ln for ln in body):
                assert ast.get_docstring(node), f"{name}.{node.name} holds a solution region but has no docstring"


def test_the_docstring_check_can_fail():
    @dataclasses.dataclass
    class BadConfig:
        documented: int = 0
        """a documented field"""
        undocumented: float = 1.0

    docs = field_docs(BadConfig)
    assert "documented" in docs and "undocumented" not in docs
