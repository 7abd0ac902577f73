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


# ---------------------------------------------------------------------------------------------
# one set of conventions across the course (autograder/README.md, "Conventions")

SOLUTION_MODULES = _modules("solutions")
SINGLE_MEANING = {
    "k": "a letter with many meanings: name the quantity (relabel_ratio, skill_steps, ...)",
    "polyak": "the course calls the Polyak step tau",
    "steps": "the step budget is total_steps",
    "n_steps": "the step budget is total_steps",
    "num_steps": "the step budget is total_steps",
    "show_progress": "progress has one setting, RLCOURSE_PROGRESS (rlcourse.logger.progress)",
    "eval_rollouts": "evaluation budgets are eval_episodes",
    "n_eval": "evaluation budgets are eval_episodes",
}
LR_EXCEPTIONS = {"lr_decay"}  # an exponent of a step-size schedule, not a learning rate


def _configs(names: list[str]):
    for name in names:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and obj.__name__.endswith("Config"):
                yield name, obj


@pytest.mark.parametrize("name", MODULES)
def test_config_fields_follow_the_naming_conventions(name):
    for _, cls in _configs([name]):
        for f in dataclasses.fields(cls):
            assert f.name not in SINGLE_MEANING, f"{cls.__name__}.{f.name}: {SINGLE_MEANING[f.name]}"
            if "lr" in f.name.split("_") and f.name not in LR_EXCEPTIONS:
                assert f.name == "lr" or f.name.endswith("_lr"), (
                    f"{cls.__name__}.{f.name}: learning rates are `lr` or `<part>_lr`")


@pytest.mark.parametrize("name", SOLUTION_MODULES)
def test_only_experiment_modules_are_command_lines(name):
    src = (REPO / (name.replace(".", "/") + ".py")).read_text()
    tree = ast.parse(src)
    has_main = any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)
    has_guard = '__name__ == "__main__"' in src
    if name.endswith(".experiment"):
        assert has_guard and "main(EXPERIMENTS)" in src, f"{name}: end with `main(EXPERIMENTS)` (no prog=)"
        assert "prog=" not in src, f"{name}: the program name comes from the package that runs it"
    else:
        assert not has_main and not has_guard, (
            f"{name}: algorithm modules hold the config, the math and train(config); experiment.py is the "
            "only command line")


BYPASSES = {
    r"\bnp\.random\.seed\(": "seed through rlcourse.seeding.seed_everything",
    r"(?<![\w.])random\.seed\(": "seed through rlcourse.seeding.seed_everything",
    r"torch\.manual_seed\(": "seed through rlcourse.seeding.seed_everything",
    r"\.action_space\.seed\(": "seed environments through rlcourse.seeding.seed_env",
    r"\btqdm\b": "progress through rlcourse.logger.progress",
    r"\.savefig\(": "save plots through rlcourse.plotting.savefig",
}


@pytest.mark.parametrize("name", SOLUTION_MODULES)
def test_shared_helpers_are_not_bypassed(name):
    import re

    src = (REPO / (name.replace(".", "/") + ".py")).read_text()
    for pattern, why in BYPASSES.items():
        hits = [i + 1 for i, line in enumerate(src.splitlines()) if re.search(pattern, line)]
        assert not hits, f"{name}, line {hits[0]}: {why}"


def test_handouts_never_send_students_to_the_reference():
    import re

    hits = []
    for path in sorted((REPO / "assignments").rglob("*")):
        if path.is_file() and path.suffix in (".py", ".md", ".txt") and "__pycache__" not in path.parts:
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"\bsolutions\b", line, re.IGNORECASE):
                    hits.append(f"{path.relative_to(REPO)}:{i}: {line.strip()[:80]}")
    assert not hits, "handout files mention the reference solutions:\n" + "\n".join(hits)


def test_the_convention_checks_can_fail():
    @dataclasses.dataclass
    class BadConfig:
        steps: int = 0
        """a budget with the wrong name"""
        lr_actor: float = 1e-3
        """a learning rate with the wrong name"""

    names = {f.name for f in dataclasses.fields(BadConfig)}
    assert "steps" in SINGLE_MEANING and "lr_actor" in names and not "lr_actor".endswith("_lr")


def test_grid_worlds_document_their_action_order():
    """Every env module with a ``MOVES`` table gives it in its docstring, and MOVES means one thing:
    the (row, column) displacement of each action."""
    import numpy as np

    from rlcourse.envs import ENVIRONMENTS

    for env_id, (entry, _, _) in ENVIRONMENTS.items():
        module_name, cls_name = entry.split(":")
        module = importlib.import_module(module_name)
        if not hasattr(module, "MOVES"):
            continue
        moves = np.asarray(module.MOVES)
        assert moves.ndim == 2 and moves.shape[1] == 2 and np.abs(moves).max() <= 1, (
            f"{module_name}.MOVES must be the (row, column) displacement of each action")
        doc = getattr(module, cls_name).__doc__
        assert "MOVES[a]" in doc, f"{env_id}: the Action Space section needs the table of MOVES[a]"
