"""The student release (``python -m autograder release OUT``) leaks nothing and works on its own.

The release is built into a temp folder once. Leaks are looked for in every file of it, with a
list of secrets made here independently of the release code: the lines of every solution region
(Python and Markdown markers, solution-only regions and files), the names and code lines of every
hidden test, and the code of every helper that only hidden tests reach (by a plain text search of
the test modules). Then the release runs on its own: from its folder, with a ``PYTHONPATH`` that
holds only an audit hook recording every file opened in the instructors' tree (the interpreter's
virtual environment excepted), ``make check`` on the stubs gives 0 points with the stubs' hints,
``make test`` passes, and a copy filled with the reference gets every visible point.
"""

from __future__ import annotations

import ast
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from autograder.course import handouts
from autograder.course import release as release_mod
from autograder.course.release import ReleaseError, build, lecture_of
from tests.gradelib import REPO, assignments

pytestmark = pytest.mark.integration  # grades or releases end to end: `make test`, not `make test-fast`

RELEASED = [hw for hw in assignments() if (REPO / "solutions" / hw).is_dir()]
CHECKED = ["hw1_info_theory", "hw2_soft_q"]
"""assignments whose reference and stubs are graded inside the release (numpy only; torch, probes and
a pruned helper module); the others are checked by collecting their released tests"""
MIN_LINE = 16
VENV = Path(sys.prefix)
SHARED_IDIOMS = {
    "logW = np.log(np.where(W > 0, W, 1.0))": "hw1's visible optimizer reference of the channel capacity",
    "return e / e.sum(axis=-1, keepdims=True)": "hw5's rollout helper (a stable softmax) for its learning checks",
}
"""solution-region lines that also occur, independently written, in the visible tests' own code
(which ships as source so that ``check`` can run): idioms, not the student functions' logic. Any
other overlap fails the leak test."""

GUARD = '''
import os, sys
_TREE, _ALLOW, _LOG = os.environ["GUARD_TREE"], os.environ["GUARD_ALLOW"], os.environ["GUARD_LOG"]
def _hook(event, args):
    if event in ("open", "os.listdir", "os.scandir", "os.chdir") and args and isinstance(args[0], (str, bytes)):
        path = os.path.abspath(os.fsdecode(args[0]))
        if (path == _TREE or path.startswith(_TREE + os.sep)) and not path.startswith(_ALLOW + os.sep):
            with open(_LOG, "a") as f:
                f.write(event + " " + path + "\\n")
sys.addaudithook(_hook)
'''


# ---- the secrets, found without the release code --------------------------------------------------------
def _lines(text: str) -> set[str]:
    return {ln.strip() for ln in text.splitlines() if len(ln.strip()) >= MIN_LINE}


def _solution_lines() -> set[str]:
    """Lines inside solution regions of solutions/ and lectures/, and of solution-only files."""
    found: set[str] = set()
    files = [p for p in sorted((REPO / "solutions").rglob("*")) if p.is_file() and p.suffix in (".py", ".md")]
    files += sorted((REPO / "lectures").glob("*.md"))
    for path in files:
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        if lines and lines[0].strip() in ("# SOLUTION-ONLY FILE", "<!-- SOLUTION-ONLY FILE -->"):
            found |= _lines(text)
            continue
        inside = False
        for ln in lines:
            s = ln.strip()
            if s.startswith(("# BEGIN SOLUTION", "<!-- BEGIN SOLUTION")):
                inside = True
            elif s.startswith(("# END SOLUTION", "<!-- END SOLUTION")):
                inside = False
            elif inside:
                found.add(s)
            elif "  # SOLUTION:" in ln:
                found.add(ln.split("  # SOLUTION:")[0].strip())
    return {s for s in found if len(s) >= MIN_LINE}


def _public_lines() -> set[str]:
    """Lines students have anyway: the generated handouts, rlcourse, the grader, lectures outside regions."""
    out: set[str] = set()
    for part in ("assignments", "rlcourse"):
        for p in (REPO / part).rglob("*"):
            if p.is_file() and p.suffix in (".py", ".md"):
                out |= _lines(p.read_text(encoding="utf-8"))
    for p in [*(REPO / "autograder").glob("*.py"), *(REPO / "autograder" / "grader").glob("*.py"),
              *(REPO / "autograder" / "child").glob("*.py")]:
        out |= _lines(p.read_text(encoding="utf-8"))
    for p in (REPO / "lectures").glob("*.md"):
        out |= _lines(handouts.transform_markdown(p.read_text(encoding="utf-8")) or "")
    return out


def _units(path: Path) -> dict[tuple[str, ...], str]:
    """Top-level functions, classes and assignments of a module (with an attribute docstring): names -> source."""
    text = path.read_text(encoding="utf-8")
    body = ast.parse(text).body
    out = {}
    for i, n in enumerate(body):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names = (n.name,)
        elif isinstance(n, (ast.Assign, ast.AnnAssign)):
            targets = n.targets if isinstance(n, ast.Assign) else [n.target]
            names = tuple(x.id for t in targets for x in ast.walk(t) if isinstance(x, ast.Name))
        else:
            continue
        src = ast.get_source_segment(text, n) or ""
        nxt = body[i + 1] if i + 1 < len(body) else None
        if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            src += "\n" + (ast.get_source_segment(text, nxt) or "")
        out[names] = src
    return out


def _hidden(hw: str) -> tuple[set[str], set[str], set[str], set[str]]:
    """(names and titles of hidden tests, code lines that only hidden tests and what only they use
    have, the other code lines, titles of visible tests). A helper, constant or probe counts as
    hidden-only when every unit of the assignment's modules that names it is hidden-only."""
    names, visible_names = set(), set()
    units: dict[tuple[str, ...], str] = {}
    hidden, visible = set(), set()
    for path in sorted((REPO / "autograder" / hw).glob("*.py")):
        if path.name == "__init__.py":
            continue
        units.update(_units(path))
        if path.name.startswith("test_"):
            mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
            for n, f in vars(mod).items():
                if hasattr(f, "_graded") and getattr(f, "__module__", "") == mod.__name__:
                    (visible if f._graded.visibility == "visible" else hidden).add((n,))
                    (visible_names if f._graded.visibility == "visible" else names).add(f._graded.name)
    names |= {k[0] for k in hidden}
    only = set(hidden)
    for _ in range(5):
        for key in units:
            if key in only or key in visible:
                continue
            pattern = re.compile(r"\b(" + "|".join(map(re.escape, key)) + r")\b")
            users = [u for u, src in units.items() if u != key and pattern.search(src)]
            if users and all(u in only for u in users):
                only.add(key)
    secret, shown = set(), set()
    for key, src in units.items():
        (secret if key in only else shown).update(_lines(src))
    return names, secret - shown, shown, visible_names


# ---- the release ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def release(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("release") / "course"
    proc = subprocess.run([sys.executable, "-m", "autograder", "release", str(out)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "files" in proc.stdout and "MB" in proc.stdout
    return out


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


def _run(cmd: list[str], cwd: Path, tmp_path: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``cmd`` in the release with the shared interpreter, a PYTHONPATH that reaches only the
    guard, and fail if anything of the instructors' tree (outside the interpreter) was opened."""
    guard = tmp_path / "guard"
    guard.mkdir(exist_ok=True)
    (guard / "sitecustomize.py").write_text(GUARD)
    log = tmp_path / "opened-in-the-instructors-tree.log"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(PYTHONPATH=str(guard), GUARD_TREE=str(REPO), GUARD_ALLOW=str(VENV), GUARD_LOG=str(log),
               PATH=f"{VENV / 'bin'}:{os.environ['PATH']}", RLCOURSE_PROGRESS="off")  # fmt: skip
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    opened = log.read_text().splitlines() if log.exists() else []
    assert not opened, f"the release read the instructors' tree: {opened[:5]}"
    return proc


def test_release_layout(release):
    top = {p.name for p in release.iterdir()}
    assert {"README.md", "requirements.txt", "pyproject.toml", "Makefile", ".ci", "assignments", "rlcourse",
            "autograder", "lectures", "tests"} <= top  # fmt: skip
    assert not top & {"solutions", "benchmarks", "build", ".venv", "REPRODUCTION.md"}, top
    assert sorted(p.name for p in (release / "assignments").iterdir() if p.is_dir()) == RELEASED
    folders = sorted(p.name for p in (release / "autograder").iterdir() if p.is_dir())
    assert folders == sorted(["child", "grader", *RELEASED]), "the grader, the child side, the released tests"
    for role in ("grader", "child"):  # shipped whole, byte for byte; the course tools stay behind
        assert sorted(p.name for p in (release / "autograder" / role).glob("*.py")) == sorted(
            p.name for p in (REPO / "autograder" / role).glob("*.py"))
    assert {p.relative_to(release).as_posix() for p in (release / "tests").rglob("*.py")} == {
        "tests/__init__.py", "tests/test_release.py"}, "no project, zoo or malicious test ships"
    assert os.access(release / ".ci" / "run", os.X_OK) and "make test" in (release / ".ci" / "run").read_text()
    assert (release / "requirements.txt").read_bytes() == (REPO / "requirements.txt").read_bytes()
    for hw in RELEASED:  # the handouts are the generated ones, byte for byte
        want = handouts.generate(REPO / "solutions" / hw)
        got = {p.relative_to(release / "assignments" / hw).as_posix(): p.read_bytes()
               for p in _files(release / "assignments" / hw)}  # fmt: skip
        assert got == want, f"assignments/{hw} differs from the generated handout"
    readme = (release / "README.md").read_text()
    assert all(hw in readme for hw in RELEASED) and "make check HW=" in readme


@pytest.fixture(scope="module")
def secrets() -> tuple[dict[str, str], re.Pattern]:
    """Lines that must not appear in the release (line -> what it is) and a pattern of hidden test names."""
    public = _public_lines()
    lines = {s: "a solution region" for s in _solution_lines() - public - SHARED_IDIOMS.keys()}
    names: set[str] = set()
    visible_names: set[str] = set()
    shown_code: set[str] = set()
    for hw in RELEASED:
        hidden_names, hidden_lines, shown, titles = _hidden(hw)
        names |= hidden_names
        visible_names |= titles
        shown_code |= shown
        lines.update({s: f"a hidden test of {hw}" for s in hidden_lines})
    for s in list(lines):  # a line of any assignment's visible grader code is no secret (rng = ..., imports)
        if lines[s] != "a solution region" and (s in shown_code or s in public):
            del lines[s]
    names -= visible_names  # a hidden test may share its title with a visible one
    assert len(lines) > 500 and len(names) > 30, "the secrets were not found: the leak test would prove nothing"
    alternatives = (rf"(?<![\w.]){re.escape(n)}(?!\w)" for n in sorted(names, key=len, reverse=True))
    return lines, re.compile("|".join(alternatives))


def _leaks(root: Path, secrets: tuple[dict[str, str], re.Pattern]) -> list[str]:
    lines, names = secrets
    project_tests = {p.read_bytes() for p in (REPO / "tests").rglob("*.py") if p.stat().st_size > 200}
    leaks = []
    for path in _files(root):
        data, rel = path.read_bytes(), path.relative_to(root)
        if data in project_tests:
            leaks.append(f"{rel}: a copy of a project test (zoo, hostile submission, ...)")
        text = data.decode("utf-8", "replace")
        leaks += [f"{rel}: {lines[s]}: {s[:80]}" for s in sorted(_lines(text) & lines.keys())]
        leaks += [f"{rel}: names the hidden test {m.group(0)!r}" for m in names.finditer(text)]
    return leaks


def test_release_holds_no_solution_and_no_hidden_test(release, secrets):
    leaks = _leaks(release, secrets)
    assert not leaks, "\n".join(leaks[:20])


def test_the_leak_scan_can_fail(release, secrets, tmp_path):
    copy = tmp_path / "leaky"
    shutil.copytree(release, copy)
    region = next(s for s, what in secrets[0].items() if what == "a solution region")
    hidden = next(s for s, what in secrets[0].items() if what != "a solution region")
    (copy / "notes.md").write_text(f"    {region}\n{hidden}\n")
    (copy / "autograder" / "extra.py").write_text("# see test_entropy_batched_shapes\n")
    shutil.copy(REPO / "tests" / "zoo" / "hw1_info_theory.py", copy / "zoo.py")
    found = _leaks(copy, secrets)
    assert any(f.startswith("notes.md: a solution region") for f in found), found
    assert any(f.startswith("notes.md: a hidden test") for f in found), found
    assert "autograder/extra.py: names the hidden test 'test_entropy_batched_shapes'" in found, found
    assert any(f.startswith("zoo.py: a copy of a project test") for f in found), found
    assert all(f.split(":")[0] in ("notes.md", "autograder/extra.py", "zoo.py") for f in found), found


def test_released_tests_are_exactly_the_visible_ones(release, tmp_path):
    listing = ("import importlib, json, pathlib\n"
               "out = {}\n"
               "for p in sorted(pathlib.Path('autograder').glob('hw*/test_*.py')):\n"
               "    m = importlib.import_module(f'autograder.{p.parent.name}.{p.stem}')\n"
               "    out.update({f'{p.parent.name}.{n}': [f._graded.visibility, f._graded.points]\n"
               "                for n, f in vars(m).items() if hasattr(f, '_graded')})\n"
               "print(json.dumps(out))\n")  # fmt: skip
    proc = _run([sys.executable, "-c", listing], release, tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    want = {}
    for hw in RELEASED:
        for path in sorted((REPO / "autograder" / hw).glob("test_*.py")):
            mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
            want.update({f"{hw}.{n}": [f._graded.visibility, f._graded.points] for n, f in vars(mod).items()
                         if hasattr(f, "_graded") and f._graded.visibility == "visible"})  # fmt: skip
    assert got == want
    for hw in RELEASED:
        hidden = json.loads((release / "autograder" / hw / "hidden.json").read_text())
        assert hidden["points"] > 0 and set(hidden) == {"points", "functions"}


def test_no_probe_of_a_hidden_test_alone_is_released(release):
    """A probe only hidden tests name (their training drivers, their served environments' proxies)
    stays out of the release, even when probes.py's ``__all__`` lists it; the released ``__all__``
    names only what the released file holds."""
    from autograder.grader import probeset

    for hw in RELEASED:
        path = release / "autograder" / hw / "probes.py"
        named = {"visible": set(), "hidden": set()}
        for test in sorted((REPO / "autograder" / hw).glob("test_*.py")):
            mod = importlib.import_module(f"autograder.{hw}.{test.stem}")
            for fn in vars(mod).values():
                info = getattr(fn, "_graded", None)
                if info is not None and getattr(fn, "__module__", "") == mod.__name__:
                    named[info.visibility] |= probeset.probes_of_test(fn)
        hidden_only = named["hidden"] - named["visible"]
        if not path.exists():
            continue
        text = path.read_text()
        held = probeset.probe_names(text) | {
            a.asname or a.name for n in ast.parse(text).body if isinstance(n, ast.ImportFrom) for a in n.names}
        assert not held & hidden_only, f"{hw}: the release ships probes only hidden tests name: {held & hidden_only}"
        exported = release_mod._exports(text)
        assert exported is None or set(exported) <= held, f"{hw}: the released __all__ names what is not there"


def _stamp(release: Path, tmp_path: Path) -> str:
    """A set-up stamp newer than the release's requirements.txt: make uses the shared environment as it is."""
    stamp = tmp_path / "installed"
    stamp.touch()
    os.utime(stamp, (os.path.getmtime(release / "requirements.txt") + 1,) * 2)
    return f"STAMP={stamp}"


def test_check_and_make_test_run_in_the_release_on_the_stubs(release, tmp_path):
    if not shutil.which("make"):
        pytest.skip("make is not installed")
    hw = CHECKED[0]
    proc = _run(["make", "check", f"HW={hw}", f"VENV={VENV}", _stamp(release, tmp_path)], release, tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    visible = sum(p for v, p in _visible_points(hw))
    assert f"{hw}: 0/{visible:g} visible points" in proc.stdout, proc.stdout[-1500:]
    assert "more points are graded by hidden tests" in proc.stdout
    rows = re.findall(r"^\s*\d+\s+.*\s(\S+)/\S+\s+(passed|failed)$", proc.stdout, re.M)
    assert len(rows) == len(_visible_points(hw)) and all(r == ("0", "failed") for r in rows), rows
    assert len(re.findall(r"is\s+not\s+implemented\s+yet:\s+TODO\(student\):", proc.stdout)) >= len(rows)
    proc = _run(["make", "test", f"HW={CHECKED[1]}", f"VENV={VENV}", _stamp(release, tmp_path)], release, tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert re.search(r"\b3 passed\b", proc.stdout), proc.stdout[-1500:]


def _visible_points(hw: str) -> list[tuple[str, float]]:
    out = []
    for path in sorted((REPO / "autograder" / hw).glob("test_*.py")):
        mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
        out += [(n, f._graded.points) for n, f in vars(mod).items()
                if hasattr(f, "_graded") and f._graded.visibility == "visible"]  # fmt: skip
    return out


def test_check_in_the_release_filled_with_the_reference(release, tmp_path):
    filled = tmp_path / "filled"
    shutil.copytree(release, filled)
    for hw in CHECKED:
        for p in (REPO / "solutions" / hw).glob("*.py"):
            shutil.copy(p, filled / "assignments" / hw / p.name)
    for hw in CHECKED:
        proc = _run([sys.executable, "-m", "autograder", "check", hw], filled, tmp_path)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        visible = sum(p for _, p in _visible_points(hw))
        assert f"{hw}: {visible:g}/{visible:g} visible points" in proc.stdout, proc.stdout[-3000:]
        assert "grader error" not in proc.stdout


def test_a_partial_release_leaves_the_rest_out(tmp_path):
    out = build(tmp_path / "week1", ["hw1_info_theory"])
    root = Path(out["out"])
    assert out["hws"] == ["hw1_info_theory"]
    assert [p.name for p in (root / "assignments").iterdir() if p.is_dir()] == ["hw1_info_theory"]
    assert [p.name for p in (root / "lectures").glob("*.md")] == ["01_information_theory.md"]
    shown = root / "lectures" / "figures"
    figures = {p.relative_to(shown).parts[0] for p in shown.rglob("*")}
    assert figures == {"hw1_info_theory"}, "only the released lecture's figures ship"
    assert not list((root / "lectures").rglob("metrics.json")), "only the figures a lecture shows ship"
    assert lecture_of("05_hierarchical_rl.md", RELEASED) == "hw5_option_critic"
    with pytest.raises(ReleaseError, match="not empty"):
        build(root, ["hw1_info_theory"])
    with pytest.raises(ReleaseError, match="unknown assignment"):
        build(tmp_path / "other", ["hw9_nothing"])
    assert not (tmp_path / "other").exists()


TEMPLATES = ["hw1_info_theory", "hw2_soft_q", "hw3_diayn", "hw5_option_critic", "hw6_her"]


@pytest.mark.parametrize("hw", sorted(set(TEMPLATES) | {p.parent.name for p in REPO.glob("solutions/*/answers.md")}))
def test_answers_template_names_the_figures_the_experiments_write(hw):
    """``answers.md``: one heading per written question (Q1, Q2, ...), and every plot it asks for is
    one that the assignment's experiments write (``runs/.../NAME.png``), under ``figures/``."""
    path = REPO / "solutions" / hw / "answers.md"
    assert path.is_file(), f"{hw} has written questions but no answers.md template"
    text = path.read_text(encoding="utf-8")
    numbers = [int(n) for n in re.findall(r"^## Q(\d+)\. \S", text, re.M)]
    assert numbers == list(range(1, len(numbers) + 1)) and numbers, f"question headings: {numbers}"
    written = set(re.findall(r'out, "(\w+)"', (REPO / "solutions" / hw / "experiment.py").read_text()))
    runs = re.findall(r"runs/[\w./-]*?(\w+)\.png", text)
    assert runs and set(runs) <= written, f"plots no experiment writes: {sorted(set(runs) - written)}"
    shown = re.findall(r"!\[[^\]]*\]\((\S+)\)", text)
    assert shown and all(s.startswith("figures/") and s.endswith(".png") for s in shown), shown
    assert "solutions" not in text and "TODO" not in text
    readme = (REPO / "solutions" / hw / "README.md").read_text(encoding="utf-8")
    assert "answers.md" in readme, "the handout should point to its answers.md"
