"""Environments that live in the grader and are served to the student's training code.

A learning check whose optimal artefact could be computed from an environment the child can see
(a public grid world: a shortest-path table needs no learning) keeps the environment in the
grader. The check's probe installs, where the student's ``train()`` looks for the environment, a
proxy with the same interface whose every ``reset``/``step`` is one round trip to the grader
(``wire.exchange``: one small binary frame each way); the grader steps the real environment with
its own generator, seeded by the grader. So the grader

- **decides what the child sees**: a served environment may relabel what it shows (secret ids for
  the cells of a grid world), and maps the returned artefacts back before its own rollouts; its
  secrets come from :meth:`ServedEnvironment.secret_rng`, keyed to the grader's installation and the
  submission (``keyed``), so a submission graded again meets the same secret and the same grade;
- **counts what the child did**: a run that did not take its episodes in the grader's
  environment, or that asked for more than the environment allows, is refused with a message,
  whatever tables it returns.

Subclasses implement :meth:`ServedEnvironment.handle` (one request, its answer), :meth:`ServedEnvironment.shortfall`
(why the finished run does not count, or ``None``) and :meth:`ServedEnvironment.restore` (the
returned artefacts in the environment's own labels). The graded test declares the environment on
its :class:`autograder.grader.learning.LearningCheck`; the check refuses, before any measurement,
the artefacts of a run the environment does not count.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from typing import Any

import numpy as np

from autograder.api import Grade
from autograder.child import wire
from autograder.grader import keyed


class Refused(Exception):
    """A request the served environment will not answer; the message says why (the child sees it too)."""


class ServedEnvironment:
    """Base of an environment served to one call of the child (see the module docstring)."""

    def __init__(self) -> None:
        self.requests = 0
        """requests answered or refused"""
        self.refusals: list[str] = []
        """the reasons of the refused requests, in order"""
        self._digest: Callable[[], str] | None = None
        self._label = ""
        self.draw = 0
        """which of a check's independent secret draws this run is (``LearningCheck.draws``): keys the secret"""

    def bind(self, digest: Callable[[], str], label: str) -> None:
        """Key :meth:`secret_rng` to the submission (``digest()``, asked when the secret is drawn) and
        ``label`` (which check) and :attr:`draw` (draw 0 keys on ``label`` alone). ``Submission.probe``
        binds every environment it serves."""
        self._digest, self._label = digest, label if self.draw == 0 else f"{label}#draw{self.draw}"

    def secret_rng(self) -> np.random.Generator:
        """The generator of this environment's secrets: keyed by the grader's key, the submission and
        the check (``keyed``: the same submission meets the same secret at every grading); an
        environment never bound (a test of the environment itself) draws from the operating system."""
        if self._digest is None:
            return np.random.default_rng(secrets.randbits(128))
        return keyed.generator(self._digest(), self._label)

    def answer(self, payload: bytes) -> bytes:
        """One frame's answer: ``SERVED_OK`` and :meth:`handle`'s bytes, or ``SERVED_REFUSED`` and the reason.

        A refused request is remembered: the run it belongs to is refused too, whatever the child
        does with the refusal."""
        self.requests += 1
        try:
            return bytes([wire.SERVED_OK]) + self.handle(payload)
        except Refused as exc:
            reason = str(exc)
            if len(self.refusals) < 10:
                self.refusals.append(reason)
            return bytes([wire.SERVED_REFUSED]) + reason.encode("utf-8")

    def handle(self, payload: bytes) -> bytes:
        """The answer to one request (raise :class:`Refused` to refuse it)."""
        raise NotImplementedError

    def shortfall(self) -> str | None:
        """Why the run, now finished, does not count (``None``: it does)."""
        raise NotImplementedError

    def refusal(self) -> str | None:
        """Why the artefacts of this run are refused (a refused request, or :meth:`shortfall`), or ``None``."""
        if self.refusals:
            return f"the grader's environment refused a request of your training code: {self.refusals[0]}"
        return self.shortfall()

    def restore(self, grade: Grade, out: Any) -> Any:
        """The returned artefacts with the environment's own labels (the identity by default)."""
        return out
