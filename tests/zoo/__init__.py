"""Buggy variants of the reference solutions ("mutants") and the graded tests that must catch them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Mutant:
    """A realistic bug: replace ``old`` by ``new`` in ``solutions/HW/<file>``.

    ``catches`` names the graded tests (function names) that must lose points on it; ``count`` is
    how many times ``old`` must occur (so a mutant goes stale loudly when the reference changes).
    """

    name: str
    file: str
    old: str
    new: str
    catches: tuple[str, ...] | list[str]
    count: int = 1
    why: str = ""
