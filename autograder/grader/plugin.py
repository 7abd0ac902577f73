"""Grade one assignment: the grader-side pytest plugin. Collects the assignment's graded tests, runs
each against a fresh sandboxed child (``sandbox.py``; the child side is ``child.py``) and turns
outcomes into scores and feedback. Runs in the grader process; no student code here.

The grader process stays clean: the submission is read once as plain files (``intake``), every
module that the assignment's graded tests and their helpers import inside a function is imported
at collection time, before the first child runs, and any module that appears after that from
outside the interpreter's own folders (the repository, a temp folder, anything a child might have
touched) is reported as a grader error.
"""

from __future__ import annotations

import ast
import contextlib
import importlib
import inspect
import io
import os
import re
import sys
import time
from pathlib import Path

import pytest

from autograder.api import Fail, Grade, GradedInfo
from autograder.child import lockdown
from autograder.grader import intake, probeset, report
from autograder.grader.sandbox import (
    ForkServer,
    Run,
    Sandbox,
    SandboxConfig,
    SandboxError,
    SecureModeError,
    StudentError,
    Submission,
    ZygotePool,
    python_roots,
)
from autograder.grader.verdict import HomeworkResult, TestResult

REPO = Path(__file__).resolve().parents[2]
FEEDBACK_CAP = 4000
_TIMING = re.compile(
    r"\b\d+(?:\.\d+)?\s?(?:[a-z]+/s|s/[a-z]+|ms|us|s|sec|min|h)\b"  # 15 s, 0.4ms, 98.3it/s, 2.1 s/it
    r"|\b\d+:\d\d(?::\d\d)?\b"  # tqdm's 00:15 and 1:02:03
)
_TRUSTED_ROOTS = [r for r in python_roots() if not os.path.realpath(REPO).startswith(r.rstrip("/") + "/")]


def mask_timings(text: str) -> str:
    """``text`` with every duration and rate in it (``15 s``, ``eta 1212 s``, ``98.3it/s``, ``00:15``) as
    ``...``: the child's printed lines are quoted in its feedback, and a grade must read the same at
    every grading, whatever the machine's speed that day (a progress bar's seconds are not)."""
    return _TIMING.sub("...", text)


SANDBOX_NOISE = ("Error in cpuinfo:",)
"""starts of lines the sandbox's libraries print, not the student's code (torch's cpuinfo cannot read the
``/proc/cpuinfo`` the sandbox hides)"""


def quoted_lines(printed: str, last: int = 6) -> list[str]:
    """The last lines of what the child printed, as its feedback quotes them: without the sandbox's own
    noise (``SANDBOX_NOISE``), timings masked (:func:`mask_timings`), each cut at 160 characters."""
    lines = [ln for ln in mask_timings(printed).splitlines() if ln.strip() and not ln.startswith(SANDBOX_NOISE)]
    return [ln if len(ln) <= 160 else ln[:157] + "..." for ln in lines[-last:]]


def assignments() -> list[str]:
    """The assignment ids that have graded tests."""
    return sorted(p.name for p in (REPO / "autograder").iterdir() if p.is_dir() and p.name.startswith("hw"))


def sandbox_config(hw: str) -> SandboxConfig:
    module = importlib.import_module(f"autograder.{hw}")
    return getattr(module, "SANDBOX", SandboxConfig())


def requires(hw: str) -> tuple[str, ...]:
    """The other assignments whose handouts ``hw``'s code imports (``from ..hw3_diayn.diayn import ...``),
    declared as ``REQUIRES`` in ``autograder/HW/__init__.py``: a release of ``hw`` carries them."""
    return tuple(getattr(importlib.import_module(f"autograder.{hw}"), "REQUIRES", ()))


def _first_lines(text: str, n: int = 6) -> str:
    lines = [ln for ln in str(text).splitlines() if ln.strip()]
    # pytest's assertion rewriting appends "assert <expr>" lines: the author's message comes first
    kept = []
    for ln in lines:
        if ln.lstrip().startswith(("assert ", "+  where", "where ")):
            break
        kept.append(ln)
    return "\n".join(kept[:n]) or "a check failed"


def _from_interpreter(module) -> bool:
    """Whether ``module`` was loaded from the interpreter's own folders (stdlib, site-packages),
    which no child can write to: libraries' lazy imports are fine, anything else is not."""
    file = getattr(module, "__file__", None)
    if not file:
        return True
    path = os.path.realpath(file)
    return any(path.startswith(root.rstrip("/") + "/") for root in _TRUSTED_ROOTS)


def _late_imports(folder: Path, tests: set[str]) -> list[str]:
    """Modules imported inside functions of the assignment's grader-side files (the test files in
    ``tests`` and the helpers beside them; not ``probes.py``, which runs in the child): the grader
    imports them up front."""
    names: list[str] = []
    for path in sorted(folder.glob("*.py")):
        if path.name == "probes.py" or (path.name.startswith("test_") and str(path) not in tests):
            continue
        try:
            tree = ast.parse(path.read_text())
        except (OSError, SyntaxError, ValueError):
            continue
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    names += [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    names.append(node.module)
    return sorted({n for n in names if n.split(".")[0] != "submission"})


class GradingPlugin:
    """pytest plugin: fixtures ``sub`` and ``grade``, and the verdict of each graded test."""

    def __init__(
        self,
        hw: str,
        target: Path,
        only: set[str] | None,
        visible_only: bool,
        timeout_s: float | None = None,
        secure: bool = False,
        zygotes: ZygotePool | None = None,
    ):
        self.hw, self.target, self.only, self.visible_only = hw, target, only, visible_only
        self.timeout_s, self.secure, self.zygotes = timeout_s, secure, zygotes
        self.config = sandbox_config(hw)
        self.results: list[TestResult] = []
        self.errors: list[str] = []
        self.hidden: dict[str, list[str]] = {"names": [], "lines": []}
        self.unseen_points = 0.0
        self.refused: str | None = None
        self._grades: dict[str, Grade] = {}
        self._subs: dict[str, Sandbox] = {}
        self._server: ForkServer | None = None
        self._server_failed = os.environ.get("RLGRADE_FORKSERVER", "1") == "0"
        self._modules: set[str] | None = None
        snapshot = intake.read_submission(target)
        self.notes = list(snapshot.notes)
        self.run = Run(hw, self.config, snapshot)
        if secure:
            self.refused = lockdown.preflight() or next(iter(self.run.problems()), None)

    def _fork_server(self) -> ForkServer | None:
        """One pre-imported process per grading run that forks each test's child (fast start-up),
        forked from the pool's zygote where the caller gave one; if it cannot start, every test
        falls back to a freshly exec'd child."""
        if self._server is None and not self._server_failed:
            zygote = self.zygotes.get(self.config.preimport) if self.zygotes is not None else None
            if zygote is not None:
                try:
                    self._server = ForkServer(self.run, zygote)
                except (OSError, SandboxError, ValueError):
                    self.zygotes.failed(zygote)
            try:
                self._server = self._server or ForkServer(self.run)
            except (OSError, SandboxError, ValueError):
                self._server_failed = True
        if self._server is not None and not self._server.alive():
            self._server.close()
            self._server, self._server_failed = None, True
        return self._server

    def close(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None
        self.run.close()

    def pytest_sessionfinish(self, session) -> None:
        if self._modules is not None:
            new = sorted(m for m in set(sys.modules) - self._modules if not _from_interpreter(sys.modules.get(m)))
            if new:
                shown = ", ".join(new[:10]) + (f", ... ({len(new)} in all)" if len(new) > 10 else "")
                self.errors.append(f"graded tests imported modules after the first child ran: {shown} "
                                   "(import them at the top of the test module)")  # fmt: skip
        self.close()

    # ---- collection -----------------------------------------------------------------------------
    def pytest_collection_modifyitems(self, session, config, items) -> None:
        keep, drop = [], []
        visible_src: set[str] = set()
        hidden_src: set[str] = set()
        for item in items:
            info: GradedInfo | None = getattr(getattr(item, "function", None), "_graded", None)
            if info is None:
                self.errors.append(f"{item.nodeid}: not marked @graded (every test under autograder/ is graded)")
                drop.append(item)
                continue
            try:
                src = {ln.strip() for ln in inspect.getsource(item.function).splitlines() if len(ln.strip()) >= 16}
            except (OSError, TypeError):
                src = set()
            if info.visibility == "visible":
                visible_src |= src
            else:
                self.hidden["names"] += [item.name, info.name]
                hidden_src |= src
            if (self.only and item.name not in self.only) or (self.visible_only and info.visibility != "visible"):
                drop.append(item)
                if self.visible_only and info.visibility != "visible":
                    self.unseen_points += info.points
            else:
                keep.append(item)
        self.hidden["lines"] = sorted(hidden_src - visible_src)
        items[:] = keep
        config.hook.pytest_deselected(items=drop)
        files = {str(Path(item.fspath)) for item in keep}
        for name in _late_imports(REPO / "autograder" / self.hw, files):  # before any child runs
            try:
                importlib.import_module(name)
            except ImportError as exc:
                self.errors.append(f"autograder/{self.hw}: cannot import {name} ({exc})")
        if self.refused:
            session.shouldstop = self.refused
            items[:] = []

    def pytest_collectreport(self, report) -> None:
        if report.failed:
            self.errors.append(f"could not collect {report.nodeid}: {str(report.longrepr)[-800:]}")

    # ---- fixtures ---------------------------------------------------------------------------------
    @pytest.fixture
    def grade(self, request) -> Grade:
        g = Grade(request.node.function._graded.points)
        self._grades[request.node.nodeid] = g
        return g

    @pytest.fixture
    def sub(self, request):
        info: GradedInfo = request.node.function._graded
        if self._modules is None:
            self._modules = set(sys.modules)
        box = Sandbox(
            self.target, self.hw, self.config, timeout_s=self.timeout_s or info.timeout,
            server=self._fork_server(), run=self.run, secure=self.secure,
            probes=probeset.probes_of_test(request.node.function),  # only the probes this test names
        )  # fmt: skip
        self._subs[request.node.nodeid] = box
        try:
            if self.secure:
                box.start()  # a layer that cannot be applied stops the run before student code runs
            yield Submission(box)
        except SecureModeError as exc:
            self.refused = str(exc)
            request.session.shouldstop = self.refused
            raise
        finally:
            box.close()

    # ---- verdicts ---------------------------------------------------------------------------------
    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_makereport(self, item, call):
        outcome = yield
        report = outcome.get_result()
        if report.when == "call" or (report.when == "setup" and report.failed):
            self._record(item, call, report)

    def _record(self, item, call, report) -> None:
        info: GradedInfo = item.function._graded
        grade = self._grades.get(item.nodeid, Grade(info.points))
        feedback: list[str] = []
        exc = call.excinfo.value if call.excinfo is not None else None
        if isinstance(exc, SecureModeError):
            self.refused = str(exc)
        if report.passed:
            if grade.parts:
                total = sum(p.points for p in grade.parts)
                if abs(total - info.points) > 1e-9:
                    self.errors.append(f"{item.nodeid}: parts add up to {total}, the test is worth {info.points}")
                score = min(grade.score(), info.points)
            else:
                score = info.points
        else:
            score = grade.score()
            if isinstance(exc, (Fail, AssertionError)):
                feedback.append(_first_lines(exc))
            elif isinstance(exc, StudentError):
                feedback.append(str(exc))
            elif isinstance(exc, SandboxError):
                feedback.append(f"Your code did not finish this test: {exc}.")
            elif isinstance(exc, SecureModeError):
                feedback.append(f"Not graded: {exc}.")
            elif report.skipped:
                feedback.append(f"skipped: {getattr(exc, 'msg', exc)}")
            elif exc is not None:
                feedback.append(
                    f"The grader could not check your result ({type(exc).__name__}: {str(exc)[:300]}); "
                    "does your function return what its docstring describes?"
                )
        feedback = grade.feedback() + feedback
        box = self._subs.get(item.nodeid)
        if box is not None and score < info.points:
            printed = box.output_tail().strip()
            if printed:
                tail = quoted_lines(printed)
                if tail:
                    feedback.append("Your code printed (last lines):\n" + "\n".join(tail))
        self.results.append(
            TestResult(
                number=str(len(self.results) + 1),
                test=item.name,
                name=info.name,
                points=info.points,
                score=round(score, 6),
                visibility=info.visibility,
                feedback=feedback,
                seconds=report.duration,
            )
        )


def grade_homework(
    hw: str,
    target: Path,
    only: set[str] | None = None,
    visible_only: bool = False,
    quiet: bool = True,
    timeout_s: float | None = None,
    secure: bool = False,
    zygotes: ZygotePool | None = None,
) -> HomeworkResult:
    """Run the graded tests of ``hw`` against the submission folder ``target``.

    ``target`` may hold the files directly or in its one sub-folder (a line in ``notes`` says so).
    ``secure``: refuse (:class:`SecureModeError`, a one-line reason) when any sandbox layer cannot
    be applied; otherwise the layers are applied best-effort. ``zygotes``: for a process that grades
    many submissions in turn, the pool whose zygotes fork each run's server with its libraries
    already imported (the caller closes it); without it, each run's server imports them itself.
    """
    start = time.perf_counter()
    folder, notes = intake.locate(Path(target).resolve(), hw, REPO)
    plugin = GradingPlugin(hw, folder, only, visible_only, timeout_s, secure, zygotes)
    try:
        if plugin.refused is None:
            # no:unraisableexception: that plugin's clean-up runs gc.collect() five times per session,
            # about 0.5 CPU-s once torch and the tests are loaded, for warnings this run never shows
            args = [
                str(REPO / "autograder" / hw),
                "-p", "no:cacheprovider",
                "-p", "no:unraisableexception",
                "--rootdir", str(REPO),
                "-c", str(REPO / "autograder" / "pytest.ini"),
                "-qq", "--tb=no", "--disable-warnings",
            ]  # fmt: skip
            sink = io.StringIO()
            with contextlib.redirect_stdout(sink) if quiet else contextlib.nullcontext():
                pytest.main(args, plugins=[plugin])
    finally:
        plugin.close()
    if plugin.refused is not None:
        raise SecureModeError(plugin.refused)
    result = HomeworkResult(hw, str(target), plugin.results, time.perf_counter() - start, plugin.errors,
                            notes + plugin.notes, plugin.hidden, plugin.unseen_points, secure)  # fmt: skip
    return report.finalize(result, FEEDBACK_CAP)
