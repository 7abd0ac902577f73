"""The grades mean something: the reference gets full marks, the generated stubs get 0 on every test,
grading is deterministic, and the results file has Gradescope's shape."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from autograder.grader.plugin import mask_timings, quoted_lines
from tests.gradelib import REPO, assignments, by_test, grade_batch

pytestmark = pytest.mark.integration  # grades or releases end to end: `make test`, not `make test-fast`

HWS = assignments()


@pytest.fixture(scope="session")
def graded_runs() -> dict[str, dict]:
    """Each assignment graded as reference and as stub, and the reference graded a second time by
    another grader process running at the same time (for the determinism check), whose fork servers
    import their libraries themselves, as the command line's do, where the first batch's are forked
    from its zygotes: the two ways of starting a server give the same grades."""
    first = [{"hw": hw, "target": str(REPO / "solutions" / hw)} for hw in HWS]
    first += [{"hw": hw, "target": str(REPO / "assignments" / hw)} for hw in HWS]
    second = [{"hw": hw, "target": str(REPO / "solutions" / hw)} for hw in HWS]
    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(lambda job: grade_batch(job[0], timeout=1500, zygote=job[1]), ((first, True), (second, False)))
    runs = {f"{job['hw']}:{'ref' if '/solutions/' in job['target'] else 'stub'}": r for job, r in zip(first, a)}
    runs.update({f"{job['hw']}:ref2": r for job, r in zip(second, b)})
    return runs


@pytest.mark.parametrize("hw", HWS)
def test_reference_scores_full_marks(graded_runs, hw):
    res = graded_runs[f"{hw}:ref"]
    assert not res["errors"], res["errors"]
    assert res["tests"], f"{hw} has no graded tests"
    lost = {t["test"]: t["feedback"] for t in res["tests"] if t["score"] < t["max_score"]}
    assert not lost, f"the reference loses points on {hw}: {lost}"


@pytest.mark.parametrize("hw", HWS)
def test_stubs_score_zero_on_every_test(graded_runs, hw):
    res = graded_runs[f"{hw}:stub"]
    assert not res["errors"], res["errors"]
    scored = {t["test"]: t["score"] for t in res["tests"] if t["score"] > 0}
    assert not scored, f"the generated stubs of {hw} earn points on {scored}: these tests cannot fail"
    ref = graded_runs[f"{hw}:ref"]
    assert set(by_test(res)) == set(by_test(ref)), "stub and reference runs graded different tests"


@pytest.mark.parametrize("hw", HWS)
def test_has_visible_and_hidden_tests(graded_runs, hw):
    vis = {t["visibility"] for t in graded_runs[f"{hw}:ref"]["tests"]}
    assert "visible" in vis and "hidden" in vis, f"{hw} needs both visible and hidden graded tests, has {vis}"


@pytest.mark.parametrize("hw", HWS)
def test_grading_twice_gives_identical_results(graded_runs, hw):
    a, b = graded_runs[f"{hw}:ref"], graded_runs[f"{hw}:ref2"]
    assert [(t["test"], t["score"], t["feedback"]) for t in a["tests"]] == [
        (t["test"], t["score"], t["feedback"]) for t in b["tests"]
    ], (f"two gradings of the {hw} reference differ: a learning check is not seeded end to end, or a fork server "
        "forked from a zygote is not what an exec'd one is")


def test_cli_writes_gradescope_results(tmp_path):
    out = tmp_path / "results.json"
    proc = subprocess.run(
        [sys.executable, "-m", "autograder", "grade", "hw1_info_theory", "--target", "solutions",
         "--only", "test_entropy_matches_scipy,test_kl_divergence", "--json", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert {"score", "max_score", "execution_time", "output", "visibility", "stdout_visibility", "tests"} <= set(data)
    assert data["score"] == data["max_score"] == 6
    for t in data["tests"]:
        assert {"name", "number", "score", "max_score", "status", "output", "visibility"} <= set(t)
        assert t["visibility"] in ("visible", "hidden", "after_due_date", "after_published")
    assert "entropy" in proc.stdout and "6/6" in proc.stdout


@pytest.mark.parametrize(
    "argv, message",
    [
        (["grade", "hw99_nothing"], "unknown assignment"),
        (["grade", "hw1_info_theory", "--target", "/nonexistent/folder"], "does not exist"),
    ],
)
def test_cli_bad_usage_is_one_line_and_nonzero(argv, message):
    proc = subprocess.run([sys.executable, "-m", "autograder", *argv], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode != 0
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_check_mode_runs_only_visible_tests():
    proc = subprocess.run(
        [sys.executable, "-m", "autograder", "check", "hw1_info_theory", "--target", "solutions"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    mod = importlib.import_module("autograder.hw1_info_theory.test_capacity")
    hidden = mod.test_blahut_arimoto_random_channels._graded.name
    visible = mod.test_blahut_arimoto_closed_forms._graded.name
    assert visible[:40] in proc.stdout and hidden[:40] not in proc.stdout


def test_the_late_import_check_tells_library_modules_from_others():
    """Modules that appear after the first child must come from the interpreter's own folders
    (which no child can write); a module from the repository or a temp folder is flagged. The
    reference runs above prove that no assignment triggers it (their ``errors`` are empty)."""
    import types

    import numpy

    from autograder.grader.plugin import _from_interpreter

    assert _from_interpreter(numpy) and _from_interpreter(json)
    fake = types.ModuleType("planted")
    fake.__file__ = str(REPO / "autograder" / "planted.py")
    assert not _from_interpreter(fake)
    fake.__file__ = "/tmp/rlgrade-x/planted.py"
    assert not _from_interpreter(fake)


@pytest.mark.parametrize("hw", HWS)
def test_every_student_function_has_a_visible_test(hw):
    from autograder.course.coverage import exercised, student_functions, untested

    assert student_functions(hw), f"{hw} has no TODO(student) functions"
    missing = untested(hw)
    assert not missing, f"{hw}: no visible test exercises {missing}; students could check them only by submitting"
    assert exercised(hw)["hidden"] <= set(student_functions(hw))


def test_check_ends_with_the_visible_points_and_what_hidden_tests_grade():
    proc = subprocess.run(
        [sys.executable, "-m", "autograder", "check", "hw1_info_theory", "--target", "solutions"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    last = [ln for ln in proc.stdout.splitlines() if ln.startswith("hw1_info_theory:")]
    assert last and "visible points" in last[-1] and "graded by hidden tests" in last[-1], proc.stdout[-500:]


@pytest.mark.parametrize("printed, quoted", [
    ("diayn: 1500/1500 step (100%) 15 s", "diayn: 1500/1500 step (100%) ..."),
    ("fwd: 12080/500000 step (2%) 30 s, eta 1212 s", "fwd: 12080/500000 step (2%) ..., eta ..."),
    ("50/50 [00:15<00:00, 98.3it/s]", "50/50 [...<..., ...]"),
    ("loss 0.25 acc 0.9 step 1500 of 4 skills", "loss 0.25 acc 0.9 step 1500 of 4 skills"),
])  # fmt: skip
def test_quoted_output_drops_timings(printed, quoted):
    """A failing check quotes what the child printed; its seconds would make two gradings differ."""
    assert mask_timings(printed) == quoted


def test_quoted_output_drops_the_sandboxs_noise():
    printed = "Error in cpuinfo: failed to parse processor information from /proc/cpuinfo\nloss 0.3\n\n" + "x" * 200
    assert quoted_lines(printed) == ["loss 0.3", "x" * 157 + "..."]
    assert quoted_lines("Error in cpuinfo: failed\n") == []
