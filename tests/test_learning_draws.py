"""A learning check over several secret draws (``LearningCheck.draws``, autograder/grader/learning.py).

A fixed guess of a served secret passes one draw in the share ``p`` of the draws near it; a check
that runs once per independent draw and grades each metric's worst passes the guess in ``p ** draws``.
These tests use a served environment whose secret is one number from its keyed generator, and a
submission stand-in that binds it as ``Submission.probe`` does: each draw meets its own keyed secret
(draw 0 the check's secret of one draw), the test sees each metric's worst, a draw that already loses
every point stops the check, and the same submission graded again meets the same draws. hw3's and
hw4's checks: the forgers' measured one-draw shares and the draws the checks run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from autograder.api import Grade
from autograder.grader import keyed
from autograder.grader.learning import LearningCheck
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


def _check(draws: int, earns_nothing=None) -> LearningCheck:
    def metrics(grade, out):  # a guess of the secret scores 1 - |secret - 0.5|; a spread rises with it
        return {"score": 1.0 - abs(out["secret"] - 0.5), "error": abs(out["secret"] - 0.5)}

    return LearningCheck("probe", {"k": 1}, 3, metrics, lambda seed: SecretNumber(), draws=draws,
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


def test_a_draw_that_loses_every_point_stops_the_check():
    sub = Submission()
    m = _check(5, earns_nothing=lambda worst: True).run(sub, Grade(1.0))
    assert m["draws_run"] == 1 and len(sub.served) == 1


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


def test_a_guess_passing_a_share_of_the_draws_passes_the_check_in_that_share_to_the_draws():
    """Over 4,000 submissions, a guess that passes a draw when its secret is within 0.16 of 0.5 (p = 0.32)
    passes the check of 5 draws in p ** 5 = 0.0034 of them: each draw's secret is independent of the others
    (one-draw share: 0.32 within 0.03)."""
    check = _check(5, earns_nothing=lambda worst: worst["score"] < 0.84)  # passes iff every secret in [0.34, 0.66]
    passed = [check.run(Submission(f"s{i}"), Grade(1.0))["score"] >= 0.84 for i in range(4000)]
    assert np.mean(passed) == pytest.approx(0.32**5, abs=0.003)
    once = [_check(1).run(Submission(f"s{i}"), Grade(1.0))["score"] >= 0.84 for i in range(4000)]
    assert np.mean(once) == pytest.approx(0.32, abs=0.03)


def test_hw3_and_hw4_run_enough_draws_for_the_measured_forgers():
    """The one-draw share in which the turned forgers earn points (benchmarks/results/pointmass_forgers.json,
    300 draws) raised to the checks' draws is below 0.5%."""
    from autograder.hw3_diayn import test_update as t3
    from autograder.hw4_dads import test_learning as t4

    measured = json.loads((REPO / "benchmarks" / "results" / "pointmass_forgers.json").read_text())
    for check, forgers in ((t3.CHECKS["diayn"], ("hw3", "hw3_turned", "hw3_speed")),
                           (t4.CHECKS["dads"], ("hw4", "hw4_turned"))):  # fmt: skip
        for name in forgers:
            assert measured[name]["share_with_points"] ** check.draws < 0.005, (name, check.draws)
