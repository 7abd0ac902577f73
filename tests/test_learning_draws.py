"""A learning check over several secret draws (``LearningCheck.draws``, autograder/grader/learning.py).

A fixed guess of a served secret passes one draw in the share ``p`` of the draws near it; a check
that runs once per independent draw and grades each metric's worst passes the guess in ``p ** draws``.
These tests use a served environment whose secret is one number from its keyed generator, and a
submission stand-in that binds it as ``Submission.probe`` does: each draw meets its own keyed secret
(draw 0 the check's secret of one draw), the test sees each metric's worst, a draw that already loses
every point stops the check, a spare draw spares a learner's rare loss, and the same submission graded
again meets the same draws. hw3's and hw4's checks: the forgers' measured one-draw shares and the draws
the checks run.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autograder.api import Grade
from autograder.grader import keyed
from autograder.grader.learning import LearningCheck, which_draw
from autograder.grader.served import ServedEnvironment
from tests.gradelib import REPO


class SecretNumber(ServedEnvironment):
    """A served environment whose whole secret is one uniform number, drawn on the first request."""

    def __init__(self) -> None:
        super().__init__()
        self.secret: float | None = None

    def handle(self, payload: bytes) -> bytes:
        if self.secret is None:
            self.secret = float(self.secret_rng().random())
        return b""

    def shortfall(self) -> str | None:
        return None if self.secret is not None else "never asked"


class Submission:
    """Binds each served environment as ``Submission.probe`` does and asks it once; records the draws."""

    def __init__(self, digest: str = "d1"):
        self.digest, self.served = digest, []

    def probe(self, name, *args, serve=None, **kwargs):
        serve.bind(lambda: self.digest, f"hw0/{name}/" + json.dumps([args, kwargs], sort_keys=True))
        serve.answer(b"?")
        self.served.append(serve)
        return {"secret": serve.secret}


def _check(draws: int, earns_nothing=None, spare: int = 0) -> LearningCheck:
    def metrics(grade, out):  # a guess of the secret scores 1 - |secret - 0.5|; a spread rises with it
        return {"score": 1.0 - abs(out["secret"] - 0.5), "error": abs(out["secret"] - 0.5)}

    return LearningCheck("probe", {"k": 1}, 3, metrics, lambda seed: SecretNumber(), draws=draws, spare=spare,
                         higher_is_better={"score": True, "error": False}, earns_nothing=earns_nothing)  # fmt: skip


@pytest.fixture(autouse=True)
def key(monkeypatch):
    monkeypatch.setenv(keyed.KEY_ENV, "cd" * 32)


def test_each_draw_meets_its_own_keyed_secret_and_draw_0_is_the_one_draw_secret():
    one, sub1 = _check(1), Submission()
    one.run(sub1, Grade(1.0))
    five, sub5 = _check(5), Submission()
    five.run(sub5, Grade(1.0))
    secrets = [e.secret for e in sub5.served]
    assert len(secrets) == 5 and len(set(secrets)) == 5
    assert secrets[0] == sub1.served[0].secret  # a check of one draw grades as before
    again = Submission()
    five.run(again, Grade(1.0))
    assert [e.secret for e in again.served] == secrets  # the same submission meets the same draws
    other = Submission("d2")
    five.run(other, Grade(1.0))
    assert not set(e.secret for e in other.served) & set(secrets)


def test_the_test_sees_each_metric_s_worst_draw():
    sub = Submission()
    m = _check(5).run(sub, Grade(1.0))
    errors = [abs(e.secret - 0.5) for e in sub.served]
    assert m["draws_run"] == 5
    assert m["score"] == pytest.approx(1.0 - max(errors)) and m["error"] == pytest.approx(max(errors))


def test_with_a_spare_the_test_sees_each_metric_s_second_worst_draw():
    sub = Submission()
    check = _check(7, spare=1)
    m = check.run(sub, Grade(1.0))
    errors = sorted(abs(e.secret - 0.5) for e in sub.served)
    assert m["draws_run"] == 7
    assert m["error"] == pytest.approx(errors[-2]) and m["score"] == pytest.approx(1.0 - errors[-2])
    assert which_draw(m, 1) == " (the second worst of 7 runs, each under its own secret)"
    assert which_draw({"draws_run": 2}) == " (the worst of 2 runs, each under its own secret)"
    assert which_draw({}) == "" and which_draw({"draws_run": 1}, 1) == ""


def test_a_nan_draw_counts_as_the_worst():
    """A metric that is NaN in one draw is that metric's worst draw (NaN fails every threshold), not a
    value a sort leaves where it lies."""
    rows = [{"score": 0.9, "error": 0.1}, {"score": float("nan"), "error": float("nan")}, {"score": 0.8, "error": 0.2}]
    graded = _check(3).graded(rows)
    assert np.isnan(graded["score"]) and np.isnan(graded["error"])
    graded = _check(3, spare=1).graded(rows)  # one spare draw: the NaN is the one spared
    assert graded == {"score": 0.8, "error": 0.2}


def test_a_draw_that_loses_every_point_stops_the_check():
    sub = Submission()
    m = _check(5, earns_nothing=lambda worst: True).run(sub, Grade(1.0))
    assert m["draws_run"] == 1 and len(sub.served) == 1
    sub = Submission()  # with a spare, only once spare + 1 draws have lost
    m = _check(7, earns_nothing=lambda graded: True, spare=1).run(sub, Grade(1.0))
    assert m["draws_run"] == 2 and len(sub.served) == 2


def test_a_metric_without_a_direction_and_bad_draws_are_the_check_author_s_error():
    def metrics(grade, out):
        return {"unsaid": 1.0}

    check = LearningCheck("probe", {}, 3, metrics, lambda seed: SecretNumber(), draws=2)
    with pytest.raises(KeyError, match="higher_is_better"):
        check.run(Submission(), Grade(1.0))
    with pytest.raises(ValueError, match="at least 1"):
        LearningCheck("probe", {}, 3, metrics, lambda seed: SecretNumber(), draws=0)
    with pytest.raises(ValueError, match="served environment"):
        LearningCheck("probe", {}, 3, metrics, None, draws=2)
    with pytest.raises(ValueError, match="spare"):
        LearningCheck("probe", {}, 3, metrics, lambda seed: SecretNumber(), draws=2, spare=2)


def test_a_guess_passing_a_share_of_the_draws_passes_the_check_in_that_share_to_the_draws():
    """Over 4,000 submissions, a guess that passes a draw when its secret is within 0.16 of 0.5 (p = 0.32)
    passes the check of 5 draws in p ** 5 = 0.0034 of them: each draw's secret is independent of the others
    (one-draw share: 0.32 within 0.03)."""
    check = _check(5, earns_nothing=lambda worst: worst["score"] < 0.84)  # passes iff every secret in [0.34, 0.66]
    passed = [check.run(Submission(f"s{i}"), Grade(1.0))["score"] >= 0.84 for i in range(4000)]
    assert np.mean(passed) == pytest.approx(0.32**5, abs=0.003)
    once = [_check(1).run(Submission(f"s{i}"), Grade(1.0))["score"] >= 0.84 for i in range(4000)]
    assert np.mean(once) == pytest.approx(0.32, abs=0.03)


def test_a_spare_draw_spares_a_learner_s_rare_loss_and_still_stops_the_guess():
    """A learner that loses a draw with chance q = 0.2 (its secret within 0.1 of 0 or 1) fails the worst of
    7 in 1 - 0.8^7 = 0.79 of the gradings but the second worst in 1 - 0.8^7 - 7 (0.2)(0.8^6) = 0.42; a guess
    passing a draw with p = 0.32 passes 6 of 7 in 7 p^6 (1 - p) + p^7 = 0.0055 (4,000 submissions each)."""
    def learner_fails(spare):
        check = _check(7, spare=spare)
        rows = [check.run(Submission(f"l{i}"), Grade(1.0)) for i in range(4000)]
        return np.mean([m["score"] < 0.6 for m in rows])  # score < 0.6 iff the secret is above 0.9 (or below 0.1)

    assert learner_fails(0) == pytest.approx(1 - 0.8**7, abs=0.03)  # both tails: q = 0.2 here
    assert learner_fails(1) == pytest.approx(1 - 0.8**7 - 7 * 0.2 * 0.8**6, abs=0.03)
    guess = _check(7, earns_nothing=lambda g: g["score"] < 0.84, spare=1)
    passed = [guess.run(Submission(f"s{i}"), Grade(1.0))["score"] >= 0.84 for i in range(4000)]
    assert np.mean(passed) == pytest.approx(7 * 0.32**6 * 0.68 + 0.32**7, abs=0.004)


def test_hw3_and_hw4_run_enough_draws_for_the_measured_forgers():
    """The chance that the turned forgers, from their one-draw share of points
    (benchmarks/results/pointmass_forgers.json, 300 draws), win the draws - spare draws a check needs is
    below 1%."""
    from autograder.hw3_diayn import test_update as t3
    from autograder.hw4_dads import test_learning as t4

    measured = json.loads((REPO / "benchmarks" / "results" / "pointmass_forgers.json").read_text())
    for check, forgers in ((t3.CHECKS["diayn"], ("hw3", "hw3_turned", "hw3_speed")),
                           (t4.CHECKS["dads"], ("hw4", "hw4_turned"))):  # fmt: skip
        n, need = check.draws, check.draws - check.spare
        for name in forgers:
            p = measured[name]["share_with_points"]
            chance = sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(need, n + 1))
            assert chance < 0.01, (name, n, need, chance)
