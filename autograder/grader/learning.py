"""Learning checks: a probe that trains with the student's code and hands back artefacts, and a
grader-side measurement of those artefacts.

Each learning check of an assignment is declared once, as a :class:`LearningCheck`, and the graded
test only compares its measurements with thresholds::

    CHECKS = {"skills": LearningCheck("train_skills", {"num_skills": 4, "total_steps": 2000}, 7,
                                      skill_metrics)}

    @graded(points=4, visibility="hidden", timeout=90)
    def test_skills_are_distinct(sub, grade):
        m = CHECKS["skills"].run(sub, grade)
        grade.part(4, m["skill_accuracy"] >= ACC, ...)

``metrics(grade, out)`` runs in the grader on the plain data ``out`` the probe returned (weights,
tables) and evaluates it with the grader's own rollouts and seeds. A check with an ``environment``
(``environment(seed)`` builds an :class:`autograder.grader.served.ServedEnvironment`) serves the
probe that environment from the grader: the artefacts of a run it refuses (one that did not take its
episodes there) earn nothing, and the rest are mapped back to the environment's own labels before
``metrics`` sees them. ``python -m benchmarks.thresholds``
runs the same probes on the reference solution over many seeds and the same ``metrics``, so the
spread written in a threshold's docstring is measured by the code that grades.

A served secret is one draw: a fixed guess of it (weights written for one map of the actions, say)
passes a check in the share ``p`` of the draws that lie near the guess. A check with ``draws`` > 1
trains and measures once per draw, each under its own independent secret (keyed to the draw:
:attr:`ServedEnvironment.draw`), and hands the test each metric's worst draw (``higher_is_better``
says which end is worst); a threshold on the worst holds in every draw, so the guess passes with
``p ** draws``. A learner fails a draw now and then too (a rare secret under which its run learns
less); ``spare`` grades each metric on its ``spare + 1``-th worst draw instead, so that a learner
failing a draw with chance ``q`` loses the points with about ``C(draws, spare + 1) q ** (spare + 1)``
and the guess still needs ``draws - spare`` lucky draws. ``earns_nothing`` stops the check once
the graded metrics lose every point, so a failing run costs ``spare + 1`` draws.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from autograder.api import Grade
from autograder.grader.served import ServedEnvironment

ORDINALS = ("", "second", "third", "fourth")
"""feedback's words for a ``spare + 1``-th worst draw"""


def which_draw(metrics: Mapping[str, float], spare: int = 0) -> str:
    """Feedback's words for the draw a check of several graded (``metrics["draws_run"]``, ``spare``): ``""``
    for one draw, else e.g. `` (the second worst of 7 runs, each under its own secret)``."""
    n = int(metrics.get("draws_run", 1))
    if n == 1:
        return ""
    rank = "worst" if spare == 0 or n <= spare else f"{ORDINALS[spare]} worst"
    return f" (the {rank} of {n} runs, each under its own secret)"


@dataclass(frozen=True)
class LearningCheck:
    """One learning check: ``probe(seed=seed, **kwargs)`` in the sandbox, ``metrics`` in the grader."""

    probe: str
    """name of the function in the assignment's probes.py that trains and returns artefacts"""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """its keyword arguments besides the seed"""
    seed: int = 0
    """the graded seed"""
    metrics: Callable[[Grade, Any], dict[str, float]] | None = None
    """``metrics(grade, out)``: the grader's measurements of the returned artefacts"""
    environment: Callable[[int], ServedEnvironment] | None = None
    """``environment(seed)``: the environment the grader serves the probe (None: the probe builds its own)"""
    draws: int = 1
    """independent secret draws of the served environment, each a run of the probe (module docstring)"""
    higher_is_better: Mapping[str, bool] = field(default_factory=dict)
    """per metric, whether a higher value is better: with ``draws`` > 1 the test sees each metric's worst draw"""
    earns_nothing: Callable[[Mapping[str, float]], bool] | None = None
    """``earns_nothing(graded)``: whether the graded metrics so far lose every point (the later draws are skipped)"""
    spare: int = 0
    """draws a metric may lose: each metric is graded on its ``spare + 1``-th worst draw (0: the worst), so a
    learner's rare bad draw costs nothing while a guess must still pass ``draws - spare`` draws"""

    def __post_init__(self) -> None:
        if self.draws < 1:
            raise ValueError(f"learning check {self.probe}: draws must be at least 1, not {self.draws}")
        if not 0 <= self.spare < min(self.draws, len(ORDINALS)):
            raise ValueError(f"learning check {self.probe}: spare must be in [0, draws), not {self.spare}")
        if self.draws > 1 and self.environment is None:
            raise ValueError(f"learning check {self.probe}: draws > 1 needs a served environment to draw secrets")

    def run(self, sub: Any, grade: Grade, seed: int | None = None) -> dict[str, float]:
        """Train in the sandbox (the student's code), measure in the grader; returns the metrics (with
        ``draws`` > 1, each metric's ``spare + 1``-th worst over the draws run, and ``draws_run``)."""
        if self.metrics is None:
            raise ValueError(f"learning check {self.probe} has no metrics")
        seed = self.seed if seed is None else seed
        if self.environment is None:
            return self.metrics(grade, sub.probe(self.probe, seed=seed, **self.kwargs))
        if self.draws == 1:
            return self.run_draw(sub, grade, seed, 0)
        rows: list[dict[str, float]] = []
        for draw in range(self.draws):
            rows.append(self.run_draw(sub, grade, seed, draw))
            # more draws can only make a k-th worst value worse: once it earns nothing, the rest cannot help
            if len(rows) > self.spare and self.earns_nothing is not None and self.earns_nothing(self.graded(rows)):
                break
        return {**self.graded(rows), "draws_run": len(rows)}

    def graded(self, rows: list[Mapping[str, float]]) -> dict[str, float]:
        """Each metric's ``spare + 1``-th worst value over the draws' ``rows`` (the worst while fewer have run)."""
        out = {}
        for key in rows[0]:
            if key not in self.higher_is_better:
                raise KeyError(f"learning check {self.probe}: higher_is_better does not say which end of {key!r} "
                               "is worse")  # fmt: skip
            sign = 1.0 if self.higher_is_better[key] else -1.0  # worst first; a NaN before all (it passes nothing)
            values = sorted((float(r[key]) for r in rows), key=lambda v: (not math.isnan(v), sign * v))
            out[key] = values[min(self.spare, len(values) - 1)]
        return out

    def run_draw(self, sub: Any, grade: Grade, seed: int, draw: int) -> dict[str, float]:
        """One run of the probe in the served environment under the secret of draw ``draw``."""
        assert self.environment is not None and self.metrics is not None
        env = self.environment(seed)
        env.draw = draw
        out = sub.probe(self.probe, seed=seed, serve=env, **self.kwargs)
        return self.metrics(grade, self.served(grade, env, out))

    @staticmethod
    def served(grade: Grade, env: ServedEnvironment, out: Any) -> Any:
        """``out`` in the environment's own labels, or a failed check when the environment refuses the run."""
        refusal = env.refusal()
        if refusal is not None:
            grade.fail(refusal)
        return env.restore(grade, out)
