"""Grade one assignment: collect its graded tests with pytest, run each against a fresh sandbox,
and turn outcomes into scores and feedback. Runs in the grader process; no student code here."""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from autograder.api import Fail, Grade, GradedInfo
from autograder.sandbox import ForkServer, Sandbox, SandboxConfig, SandboxError, StudentError, Submission

REPO = Path(__file__).resolve().parent.parent


@dataclass
class TestResult:
    number: str
    test: str  # function name
    name: str
    points: float
    score: float
    visibility: str
    feedback: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def status(self) -> str:
        return "passed" if self.score >= self.points - 1e-9 else "failed"


@dataclass
class HomeworkResult:
    hw: str
    target: str
    tests: list[TestResult]
    seconds: float
    errors: list[str] = field(default_factory=list)

    @property
    def score(self) -> float:
        return sum(t.score for t in self.tests)

    @property
    def max_score(self) -> float:
        return sum(t.points for t in self.tests)


def assignments() -> list[str]:
    """The assignment ids that have graded tests."""
    return sorted(p.name for p in (REPO / "autograder").iterdir() if p.is_dir() and p.name.startswith("hw"))


def sandbox_config(hw: str) -> SandboxConfig:
    module = importlib.import_module(f"autograder.{hw}")
    return getattr(module, "SANDBOX", SandboxConfig())


def _first_lines(text: str, n: int = 6) -> str:
    lines = [ln for ln in str(text).splitlines() if ln.strip()]
    # pytest's assertion rewriting appends "assert <expr>" lines: the author's message comes first
    kept = []
    for ln in lines:
        if ln.lstrip().startswith(("assert ", "+  where", "where ")):
            break
        kept.append(ln)
    return "\n".join(kept[:n]) or "a check failed"


class GradingPlugin:
    """pytest plugin: fixtures ``sub`` and ``grade``, and the verdict of each graded test."""

    def __init__(
        self, hw: str, target: Path, only: set[str] | None, visible_only: bool, timeout_s: float | None = None
    ):
        self.hw, self.target, self.only, self.visible_only = hw, target, only, visible_only
        self.timeout_s = timeout_s
        self.config = sandbox_config(hw)
        self.results: list[TestResult] = []
        self.errors: list[str] = []
        self._grades: dict[str, Grade] = {}
        self._subs: dict[str, Sandbox] = {}
        self._server: ForkServer | None = None
        self._server_failed = os.environ.get("RLGRADE_FORKSERVER", "1") == "0"

    def _fork_server(self) -> ForkServer | None:
        """One pre-imported process per grading run that forks each test's child (fast start-up);
        if it cannot start, every test falls back to a freshly exec'd child."""
        if self._server is None and not self._server_failed:
            try:
                self._server = ForkServer(self.config)
            except (OSError, SandboxError, ValueError):
                self._server_failed = True
        if self._server is not None and not self._server.alive():
            self._server.close()
            self._server, self._server_failed = None, True
        return self._server

    def pytest_sessionfinish(self, session) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None

    # ---- collection -----------------------------------------------------------------------------
    def pytest_collection_modifyitems(self, session, config, items) -> None:
        keep, drop = [], []
        for item in items:
            info: GradedInfo | None = getattr(getattr(item, "function", None), "_graded", None)
            if info is None:
                self.errors.append(f"{item.nodeid}: not marked @graded (every test under autograder/ is graded)")
                drop.append(item)
            elif (self.only and item.name not in self.only) or (self.visible_only and info.visibility != "visible"):
                drop.append(item)
            else:
                keep.append(item)
        items[:] = keep
        config.hook.pytest_deselected(items=drop)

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
        box = Sandbox(
            self.target, self.hw, self.config, timeout_s=self.timeout_s or info.timeout, server=self._fork_server()
        )
        self._subs[request.node.nodeid] = box
        try:
            yield Submission(box)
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
                tail = [ln if len(ln) <= 160 else ln[:157] + "..." for ln in printed.splitlines()[-6:]]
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
) -> HomeworkResult:
    """Run the graded tests of ``hw`` against the submission folder ``target``."""
    start = time.perf_counter()
    plugin = GradingPlugin(hw, target.resolve(), only, visible_only, timeout_s)
    args = [
        str(REPO / "autograder" / hw),
        "-p", "no:cacheprovider",
        "--rootdir", str(REPO),
        "-c", str(REPO / "autograder" / "pytest.ini"),
        "-qq", "--tb=no", "--disable-warnings",
    ]  # fmt: skip
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink) if quiet else contextlib.nullcontext():
        pytest.main(args, plugins=[plugin])
    return HomeworkResult(hw, str(target), plugin.results, time.perf_counter() - start, plugin.errors)
