"""The child's side of a served batch of grid environments: the interface the given batched loops
use (``reset``, ``step``, ``end_episodes``, ``state``) over a batch that lives in the grader.

hw5's learning checks (``autograder/hw5_option_critic/probes.py``, four-rooms runs) and hw7's
pipeline check (``autograder/hw7_divrs/probes.py``, the shadow grid) subclass :class:`ServedBatch`;
only the probes of those checks import it. Every :meth:`~ServedBatch.reset` and
:meth:`~ServedBatch.step` is one round trip to the grader (``environment.py`` of either assignment's
autograder folder), which steps the real batch; states and actions are the ids the grader shows. The
grader restarts the episodes that terminated or were truncated on each step and sends where they
restarted; :meth:`~ServedBatch.end_episodes` applies it when the loop asks.

The frames after the status byte, both graders alike (``n`` environments):

========  ===========================  =========================================================
request   payload                      answer
========  ===========================  =========================================================
reset     ``b"R"``                     int16[n] shown states
step      ``b"S"`` + uint8[n] actions  int16[n] next states, float64[n] rewards, uint8[n]
                                       terminated, uint8[n] truncated, int16[n] restarted state
                                       of each environment whose episode ended
========  ===========================  =========================================================
"""

from __future__ import annotations

import numpy as np
import wire


class ServedBatch:
    """``n`` served environments with ``num_actions`` actions each (subclasses set both and the
    ``noun`` of their messages, and say hello to the grader before calling this)."""

    num_actions: int = 4
    """actions per state: a step's action is in ``0 .. num_actions - 1``"""
    noun: str = "environment"
    """what one of the ``n`` is called in a message"""
    action_kinds: str = "iu"
    """numpy dtype kinds an action array may have"""

    def __init__(self, n: int):
        self.n = int(n)
        self.state = np.zeros(self.n, dtype=np.int64)
        self._ended: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> np.ndarray:
        self.state = np.frombuffer(wire.exchange(b"R"), dtype="<i2").astype(np.int64)
        return self.state.copy()

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._ended is not None:  # the grader has restarted those episodes already
            self.end_episodes(self._ended[0])
        a = np.asarray(actions)
        top = self.num_actions - 1
        if a.shape != (self.n,) or a.dtype.kind not in self.action_kinds or (a.size and (a.min() < 0 or a.max() > top)):
            raise ValueError(f"step() takes one action in 0..{top} per {self.noun}, shape ({self.n},), got {a.dtype} "
                             f"{a.shape}")  # fmt: skip
        n = self.n
        answer = wire.exchange(b"S" + a.astype(np.uint8).tobytes())
        nxt = np.frombuffer(answer, dtype="<i2", count=n).astype(np.int64)
        reward = np.frombuffer(answer, dtype="<f8", count=n, offset=2 * n).copy()
        terminated = np.frombuffer(answer, dtype=np.uint8, count=n, offset=10 * n).astype(bool)
        truncated = np.frombuffer(answer, dtype=np.uint8, count=n, offset=11 * n).astype(bool)
        restarted = np.frombuffer(answer, dtype="<i2", count=n, offset=12 * n).astype(np.int64)
        self.state = nxt
        self._stepped()
        self._ended = (terminated | truncated, restarted)
        return nxt.copy(), reward, terminated, truncated

    def end_episodes(self, done) -> np.ndarray:
        """Restart the environments whose episode ended on the last step (``done`` must say which:
        ``terminated | truncated``); returns the indices of those that go on running."""
        if self._ended is None:
            return np.zeros(0, dtype=np.int64)
        ended, restarted = self._ended
        live = self._live()
        if not np.array_equal(np.asarray(done, dtype=bool) & live, ended & live):
            raise ValueError(f"end_episodes(done) got other {self.noun}s than those whose episode ended on the last "
                             "step: the grader ends an episode when it terminates or is truncated (pass "
                             "terminated | truncated)")  # fmt: skip
        self._ended = None
        idx = self._restart(np.flatnonzero(ended & live))
        self.state[idx] = restarted[idx]
        return idx

    # hooks of the batches that keep more than the states

    def _stepped(self) -> None:
        """Called after every step (a batch with per-episode counters advances them)."""

    def _live(self) -> np.ndarray:
        """Which environments are still running (all, unless a batch retires finished runs)."""
        return np.ones(self.n, dtype=bool)

    def _restart(self, idx: np.ndarray) -> np.ndarray:
        """Book the ended episodes of ``idx``; returns those that start another one."""
        return idx
