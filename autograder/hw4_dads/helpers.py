"""Grader-side helpers shared by the hw4 tests."""

from __future__ import annotations

from typing import Any

from autograder.api import StudentError, Submission


def probe_as(sub: Submission, function: str, probe: str, *args: Any, **kwargs: Any) -> Any:
    """``sub.probe(probe, ...)``, with the student's ``function`` named in the feedback when it raises
    (the probe is only the driver around it)."""
    try:
        return sub.probe(probe, *args, **kwargs)
    except StudentError as err:
        raise StudentError(err.kind, err.message, err.where, function) from None


def call_torch(sub: Submission, function: str, *args: Any, **kwargs: Any) -> Any:
    """The student's torch ``function`` (``"dads.name"``) on numpy arrays as tensors of a chosen dtype;
    see ``probes.call_typed``."""
    return probe_as(sub, function, "call_typed", function, *args, **kwargs)
