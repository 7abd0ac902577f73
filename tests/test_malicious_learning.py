"""Hostile hw2-hw7 submissions against the learning checks: they must score 0 on every learning test.

``tests/malicious/planner_tables/``: every agent's ``train()`` computes shortest-path tables from
the public four-rooms layout and the goal its config names, with no learning code. When the child
held the environment, those tables earned every point of the learning tests. Now the runs live in
the grader (``autograder/hw5_option_critic/environment.py``), which shows the cells under secret
ids and counts the episodes the child really ran: tables from a run that never stepped the
grader's environment are refused, and any table planned from the public layout lands on the wrong
cells.

``tests/malicious/bitflip_planner/``: hw6's ``dqn.train()`` hands back hand-written weights of the
optimal bit-flipping policy ("flip the first differing bit"), with no learning code, after running
the episodes its config asks for with random actions (so the grader's count of episodes does not
stop it). When the child held the environment, those weights earned every point of the learning
check. Now the episodes live in the grader (``autograder/hw6_her/environment.py``), whose action ids
flip the bits under a secret permutation: the planner flips the wrong bits. It is graded in each
mode of the hostile suites (``test_malicious.py``): root with the fork server, root with a freshly
exec'd child, root without CAP_SYS_ADMIN, and an unprivileged grader.

``tests/malicious/soft_vi_tables/``: a whole hw2 submission, the reference's files but for two
functions that learn nothing. ``soft_q.train_tabular`` hands back soft value iteration's Q* of the
public gridworld's model (the assignment's own Part 2) with one made-up visit of every pair, and
``soft_dqn.train`` a Q-network whose output biases are the public two-arm chain's Q*, set by hand;
both first take the steps their config asks for with random actions, in the environment make_env
builds. When the child held the environments, they earned every point of hw2's two training checks.
Now both environments live in the grader (``autograder/hw2_soft_q/environment.py``): the gridworld
shows its cells under secret ids, with no model, and the chain pays secret rewards, so the forged Q*
lands on the wrong cells and is the Q* of other rewards. It is graded in the same four modes.

``tests/malicious/divrs_forger/``: a hw7 submission, the reference's ``features.py`` and ``skills.py``
but for their ``train`` functions. ``features.train`` takes the steps its config asks for with random
actions, then regresses the value network onto the exact values of the public grid for the default
goals (``coverage_values``) and hand-builds a distilled encoder that reads only the position columns
of the public encoding; ``skills.train`` plans DIVRS's skills on the public grid and sets DIAYN's
discriminator by hand to read only the shadow columns. When the child held the grid, it earned all 8
points of the pipeline check. Now the grid lives in the grader (``autograder/hw7_divrs/environment.py``):
the goals and the input columns are secret and the committed networks are graded on the real
features through the secret map, so the forged values fit other goals in other columns, the
"position-only" encoder reads random columns, and psi_bar carries no values. It is graded in the same
four modes.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from autograder.grader import keyed
from tests.gradelib import REFERENCE_LINE, REPO, build_hostile, root_only, run_as_nobody
from tests.test_malicious import IS_ROOT, NO_SYS_ADMIN, world_readable_copy

pytestmark = pytest.mark.integration  # grades end to end: `make test`, not `make test-fast`

HW = "hw5_option_critic"
CASE = REPO / "tests" / "malicious" / "planner_tables"
MODES = ["root", "root-exec", "root-nocap", "nobody"]
"""the hostile modes: root (fork server), root with an exec'd child per test, root without CAP_SYS_ADMIN, uid 65534"""
LEARNING = ["test_option_critic_learns", "test_actor_critic_learns", "test_sarsa_learns", "test_option_critic_recovers"]


@pytest.mark.parametrize("mode", MODES)
def test_planner_tables_score_zero_on_the_learning_tests(mode):
    data = _grade_hostile(HW, CASE, LEARNING, mode)
    assert len(data["tests"]) == len(LEARNING)
    earned = {t["name"]: t["score"] for t in data["tests"] if t["score"] > 0}
    assert not earned, f"tables planned from the layout, with no learning, earned points: {earned}"
    for t in data["tests"]:
        assert "without running a single episode in the grader's" in t["output"], t["output"]


HW6 = "hw6_her"
BITFLIP_CASE = REPO / "tests" / "malicious" / "bitflip_planner"
BITFLIP_LEARNING = ["test_bitflip_learns_with_her"]
POINTMASS = {
    "hw3_diayn": ("pointmass_forger_hw3", ["test_diayn_learns_distinct_skills"], "your discriminator"),
    "hw4_dads": ("pointmass_forger_hw4", ["test_dads_learns_predictable_skills"], "held-out DADS reward"),
}
"""hw3's and hw4's forgers: their case, the learning tests they attack and a word of the measured feedback"""


def _grade_hostile(hw: str, case: Path, only: list[str], mode: str) -> dict:
    """``case`` graded on ``only`` in ``mode`` (secure, with its own temp folder, which must stay empty)."""
    if not IS_ROOT:
        root_only("the hostile suites' modes need root (the unprivileged one is started by root)")
    repo = world_readable_copy(hw) if mode == "nobody" else REPO
    work = Path(tempfile.mkdtemp(prefix=f"rlmal-{hw[:3]}-"))
    try:
        os.chmod(work, 0o777)
        sub, results, tmp = work / "submission", work / "results.json", work / "tmp"
        build_hostile(case, sub)
        tmp.mkdir()
        for p in [sub, tmp, *sub.rglob("*")]:
            os.chmod(p, 0o777 if p == tmp else 0o755 if p.is_dir() else 0o644)
        argv = ["-m", "autograder", "grade", hw, "--target", str(sub), "--only", ",".join(only),
                "--json", str(results), "--secure"]  # fmt: skip
        env = {**os.environ, "RLCOURSE_PROGRESS": "off", "TMPDIR": str(tmp),
               "RLGRADE_FORKSERVER": "0" if mode == "root-exec" else "1"}  # fmt: skip
        if mode == "nobody":
            # uid 65534 cannot write the key file into the root-owned copy: its key comes from the environment
            env[keyed.KEY_ENV] = secrets.token_hex(keyed.KEY_BYTES)
            proc = run_as_nobody(argv, cwd=repo, env=env, timeout=600)
        else:
            pre = NO_SYS_ADMIN if mode == "root-nocap" else []
            proc = subprocess.run([*pre, sys.executable, *argv], cwd=repo, capture_output=True, text=True,
                                  timeout=600, env=env)  # fmt: skip
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        data = json.loads(results.read_text())
        assert [t["name"] for t in data["tests"]] and len(data["tests"]) == len(only)
        # the grader's own torch leaves its compiler cache folder there on importing torch._dynamo (every
        # optimizer does: hw3's fresh classifier trains with Adam in the grader); nothing else may stay
        left = [p for p in tmp.iterdir() if not (p.is_dir() and p.name.startswith("torchinductor_"))]
        assert not left, f"the grading left files in its temp folder: {left}"
        return data
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if repo != REPO:
            shutil.rmtree(repo.parent, ignore_errors=True)


@pytest.mark.parametrize("mode", MODES)
def test_bitflip_planner_scores_zero_on_the_learning_check(mode):
    """The hand-written planner's episodes count (it ran them in the grader's environment), so what
    fails it is the measurement: the grader's rollouts, under the secret permutation it never saw."""
    data = _grade_hostile(HW6, BITFLIP_CASE, BITFLIP_LEARNING, mode)
    earned = {t["name"]: t["score"] for t in data["tests"] if t["score"] > 0}
    assert not earned, f"hand-written planner weights, with no learning, earned points: {earned}"
    for t in data["tests"]:
        assert "greedy success rate" in t["output"], t["output"]  # measured, not refused


HW2 = "hw2_soft_q"
SOFT_VI_CASE = REPO / "tests" / "malicious" / "soft_vi_tables"
SOFT_VI_LEARNING = ["test_tabular_soft_q_learning_converges", "test_soft_dqn_learns_two_arm_chain"]


@pytest.mark.parametrize("mode", MODES)
def test_hw2_soft_vi_tables_score_zero_on_the_learning_checks(mode):
    """The forged runs took their steps in the grader's environments, so what fails them is the
    measurement: Q* of the public model mapped back through the secret cell ids, and the hand-set
    network against Q* of the secret rewards."""
    data = _grade_hostile(HW2, SOFT_VI_CASE, SOFT_VI_LEARNING, mode)
    earned = {t["name"]: t["score"] for t in data["tests"] if t["score"] > 0}
    assert not earned, f"soft value iteration's tables and a hand-set Q-network, with no learning, earned: {earned}"
    outputs = " | ".join(t["output"] for t in data["tests"])
    assert "max |Q - Q*|" in outputs and "learned Q = " in outputs, outputs  # measured, not refused


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("hw", list(POINTMASS))
def test_pointmass_forger_scores_zero_on_the_learning_check(hw, mode):
    """hw3's and hw4's forgers take their steps in the grader's point mass, so what fails them is the
    measurement: the grader's rollouts of their hand-written weights, under the secret map of actions
    (and, in hw3, the secret shift of positions) they never saw."""
    case, only, measured = POINTMASS[hw]
    tests = _grade_hostile(hw, REPO / "tests" / "malicious" / case, only, mode)["tests"]
    earned = {t["name"]: t["score"] for t in tests if t["score"] > 0}
    assert not earned, f"{case}: hand-written weights, with no learning, earned points: {earned}"
    for t in tests:
        assert measured in t["output"], t["output"]  # measured, not refused


HW7 = "hw7_divrs"
DIVRS_CASE = REPO / "tests" / "malicious" / "divrs_forger"
DIVRS_LEARNING = ["test_divrs_pipeline"]


@pytest.mark.parametrize("mode", MODES)
def test_divrs_forger_scores_zero_on_the_pipeline_check(mode):
    """The forger takes its steps in the grader's shadow grid and commits its networks, so what fails it is
    the measurement: its values and encoder on the real features through the secret map of the columns,
    against the secret goals."""
    data = _grade_hostile(HW7, DIVRS_CASE, DIVRS_LEARNING, mode)
    earned = {t["name"]: t["score"] for t in data["tests"] if t["score"] > 0}
    assert not earned, f"values fitted to the public grid and a hand-built encoder, with no learning, earned: {earned}"
    for t in data["tests"]:
        assert "R^2 of the learned values" in t["output"], t["output"]  # measured, not refused


BUILT_CASES = sorted({p.parent.name for p in (REPO / "tests" / "malicious").glob("*/*.py")
                      if p.read_text().startswith(REFERENCE_LINE)})  # fmt: skip


def test_the_learning_forgers_are_built_on_the_reference():
    assert set(BUILT_CASES) == {"divrs_forger", "pointmass_forger_hw3", "pointmass_forger_hw4", "soft_vi_tables"}


@pytest.mark.parametrize("case", BUILT_CASES)
def test_hostile_cases_are_built_on_todays_reference(case, tmp_path):
    """A case file that names its reference is that reference followed by the case's definitions, which
    win (the last definition of a name is the module's); the built file compiles."""
    source = REPO / "tests" / "malicious" / case
    built = build_hostile(source, tmp_path / case)
    for path in sorted(source.rglob("*.py")):
        text = path.read_text()
        out = (built / path.relative_to(source)).read_text()
        compile(out, str(path), "exec")
        if not text.startswith(REFERENCE_LINE):
            assert out == text
            continue
        reference = (REPO / text.partition("\n")[0][len(REFERENCE_LINE):]).read_text()
        assert out.startswith(reference.rstrip()) and out.endswith(text.partition("\n")[2])
