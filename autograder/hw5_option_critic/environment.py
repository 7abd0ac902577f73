"""The four-rooms runs of hw5's learning checks, kept in the grader and served to the student's train().

The layout of four-rooms is public, so tables planned from it (a shortest path to the goal) need no
learning at all. The learning checks therefore never let the child hold the environment: the probe
``learn`` puts a proxy where train() looks for ``FourRoomsBatch`` (probes.py), and every ``reset`` and
``step`` of it is one round trip to :class:`ServedFourRooms` here, which steps the real
:class:`rlcourse.envs.four_rooms.FourRoomsBatch` with the grader's own generator. What the child sees:

- **secret cell ids**: the 104 states are relabelled by a permutation drawn on the child's first
  request from a generator keyed by the grader's secret key, the submission's bytes and the check
  (``autograder/grader/keyed.py``), never sent to the child. Tables planned from the layout land on the
  wrong cells; the returned tables are mapped back before the grader's rollouts. Relabelling the
  states is an exact symmetry of a tabular learner that only reads and writes the rows of the
  states it visits (the three given train() loops): the same random draws give the same real
  trajectory under every permutation, so the grade does not depend on the draw.
- **actions shuffled per cell**: at each cell the four action ids are permuted too, by a permutation
  drawn from the check's seed (so the grade is reproducible; without the secret cell ids the
  shuffle is of no use to the child). Without it, a policy that ignores the state but knows what
  the directions are (mostly down, some left and right) would head for a goal in the lower-right
  room with no learning at all; with it, the child's action ids mean different directions in
  cells it cannot tell apart without learning. The returned tables are mapped back the same way.
- nothing else: the goal, its move (the recovery check's switch episode and new goal), the
  generator and the real states stay in the grader. Episodes end where the grader's environment
  says they end (entering the goal, or ``episode_length``), whatever the child asks.

What the grader counts: the run is refused (the check earns nothing, with a message) unless every
run finished its episodes in this environment, and a request it will not answer (a second reset, a
step after the last episode, more steps than ``step_cap``, a malformed action) refuses it too.

Wire format, one frame each way (``wire.exchange``), little-endian, ``n`` runs:

========  ===============================  ==================================================================
request   payload                          answer (after the status byte)
========  ===============================  ==================================================================
hello     ``b"H"``                         int32 ``n``, ``episodes``, ``episode_length``
reset     ``b"R"``                         int16[n] start states
step      ``b"S"`` + uint8[n] actions      int16[n] next states, float64[n] rewards, uint8[n] terminated,
                                           uint8[n] truncated, int16[n] states once the episodes that ended
                                           restarted (a run that goes on: its next state)
========  ===============================  ==================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from autograder.api import Grade
from autograder.grader.served import Refused, ServedEnvironment
from rlcourse.envs.four_rooms import EAST_HALLWAY, N_ACTIONS, N_STATES, FourRoomsBatch

ENV_STREAM, ACTION_STREAM = 0x4652_0001, 0x4652_0002
"""the generators of the served runs and of the per-cell action shuffle: ``default_rng([stream, seed])``"""
STATE_TABLES = ("q_omega", "termination")
"""returned tables indexed ``(runs, state, ...)``"""
STATE_ACTION_TABLES = ("policy", "q", "q_u")
"""returned tables indexed ``(runs, state, ..., action)``"""


class ServedFourRooms(ServedEnvironment):
    """``runs`` four-rooms runs of ``episodes`` episodes in the grader, served with secret labels.

    Args:
        runs: runs stepped together.
        episodes: episodes every run must finish for its tables to count.
        seed: the check's seed (the runs' generator and the action shuffle derive from it).
        episode_length: step limit of an episode.
        switch_episode, switch_goals: the goal's move, as in ``FourRoomsBatch`` (never shown to the child).
        step_cap: most batched steps answered (default ``episodes * episode_length``, the most a run can
            take before its last episode ends).
        relabel: the state permutation ``label[s]`` (the child's id of state ``s``); default a fresh
            secret one. Tests pass one to check that the grade does not depend on it.
    """

    def __init__(
        self,
        runs: int,
        episodes: int,
        seed: int,
        *,
        episode_length: int = 1000,
        switch_episode: int | None = None,
        switch_goals: Sequence[int] | None = None,
        step_cap: int | None = None,
        relabel: np.ndarray | None = None,
    ):
        super().__init__()
        self.env = FourRoomsBatch(runs, np.random.default_rng([ENV_STREAM, seed]), episodes=episodes,
                                  episode_length=episode_length, goal=EAST_HALLWAY, switch_episode=switch_episode,
                                  switch_goals=None if switch_goals is None else np.asarray(switch_goals))  # fmt: skip
        self.label = self.state_of = np.zeros(0, dtype=np.int64)
        """``(104,)``: the child's id of each state, and the state behind each id (secret; drawn on the
        child's first request from :meth:`secret_rng`, keyed to the submission, unless given)"""
        if relabel is not None:
            self._set_labels(relabel)
        shuffle = np.random.default_rng([ACTION_STREAM, seed]).random((N_STATES, N_ACTIONS)).argsort(axis=1)
        self.action_label = np.argsort(shuffle, axis=1)
        """``(104, 4)``: the child's id of action ``a`` in state ``s`` is ``action_label[s, a]``"""
        self.action_of = shuffle
        """``(104, 4)``: the action behind the child's id ``c`` in state ``s`` is ``action_of[s, c]``"""
        self.step_cap = int(step_cap if step_cap is not None else episodes * episode_length)
        self.resets = 0
        self.steps = 0
        """batched steps taken (every run moves on each)"""

    def _set_labels(self, relabel: np.ndarray) -> None:
        label = np.asarray(relabel, dtype=np.int64)
        if sorted(label.tolist()) != list(range(N_STATES)):
            raise ValueError("relabel must be a permutation of the 104 states")
        self.label, self.state_of = label, np.argsort(label)

    def _labels(self) -> None:
        """Draw the secret cell ids if none are set yet (on the first request, or for the verdict)."""
        if not self.label.size:
            self._set_labels(self.secret_rng().permutation(N_STATES))

    # ---- requests -------------------------------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        self._labels()
        op, body = payload[:1], payload[1:]
        env = self.env
        if op == b"H":
            return np.array([env.n, env.episodes, env.episode_length], dtype="<i4").tobytes()
        if op == b"R":
            if self.resets or self.steps:
                raise Refused("reset() starts the runs once; episodes restart by themselves after step()")
            self.resets += 1
            return self.label[env.reset()].astype("<i2").tobytes()
        if op == b"S":
            return self._step(body)
        raise Refused(f"unknown request {op!r}")

    def _step(self, body: bytes) -> bytes:
        env = self.env
        if not self.resets:
            raise Refused("step() before reset()")
        if len(body) != env.n:
            raise Refused(f"step() needs one action per run ({env.n}), got {len(body)}")
        if not env.running:
            raise Refused(f"step() after every run finished its {env.episodes} episodes")
        if self.steps >= self.step_cap:
            raise Refused(f"more than {self.step_cap} steps")
        child_actions = np.frombuffer(body, dtype=np.uint8).astype(np.int64)
        if child_actions.max(initial=0) >= N_ACTIONS:
            raise Refused(f"actions must be integers in 0..{N_ACTIONS - 1}")
        actions = self.action_of[env.state, child_actions]
        s_next, reward, terminated, truncated = env.step(actions)
        self.steps += 1
        label = self.label
        shown = label[s_next].astype("<i2").tobytes()  # before end_episodes, which restarts runs in place
        env.end_episodes(terminated | truncated)  # the environment ends its episodes, not the agent
        return b"".join((shown, reward.astype("<f8").tobytes(), terminated.astype(np.uint8).tobytes(),
                         truncated.astype(np.uint8).tobytes(), label[env.state].astype("<i2").tobytes()))

    # ---- the verdict ----------------------------------------------------------------------------
    def shortfall(self) -> str | None:
        env = self.env
        if not self.resets:
            return ("your train() returned its tables without running a single episode in the grader's "
                    "four-rooms runs, so they were not learned there: train() must step the environment that "
                    "FourRoomsBatch.from_config(config, rng) builds (the given loop does)")  # fmt: skip
        if env.running:
            done, want = int(np.minimum(env.episode, env.episodes).sum()), env.n * env.episodes
            return (f"your train() returned after {done} of the {want} episodes it had to run in the grader's "
                    f"four-rooms runs ({self.steps} steps): its tables do not count; run the given loop "
                    "while env.running")  # fmt: skip
        return None

    def restore(self, grade: Grade, out: Any) -> Any:
        """The returned tables with the real state and action ids (what does not fit is left for the
        shape checks of the metrics, which name it)."""
        if not isinstance(out, dict):
            return out
        self._labels()
        restored = dict(out)
        for key, value in out.items():
            if not isinstance(value, np.ndarray) or value.ndim < 2 or value.shape[1] != N_STATES:
                continue
            if key in STATE_TABLES:
                restored[key] = value[:, self.label]
            elif key in STATE_ACTION_TABLES and value.ndim >= 3 and value.shape[-1] == N_ACTIONS:
                by_state = value[:, self.label]
                index = self.action_label.reshape((1, N_STATES) + (1,) * (value.ndim - 3) + (N_ACTIONS,))
                restored[key] = np.take_along_axis(by_state, np.broadcast_to(index, by_state.shape), axis=-1)
        return restored


def served_four_rooms(runs: int, episodes: int, **kwargs: Any) -> Callable[[int], ServedFourRooms]:
    """A learning check's ``environment``: ``seed -> ServedFourRooms(runs, episodes, seed, **kwargs)``."""

    def make(seed: int) -> ServedFourRooms:
        return ServedFourRooms(runs, episodes, seed, **kwargs)

    return make
