"""The environments of hw2's two learning checks, kept in the grader and served to the student's code.

Both checks have an optimal artefact that needs no learning when the child holds the environment:
the gridworld is public and exposes its model (``transition_matrix``, ``reward_matrix``), and Part 2
of this very assignment is soft value iteration, so a ``train_tabular`` that returns soft value
iteration's Q* (and made-up visit counts) would pass the tabular check; the two-arm chain's Q* has
a closed form, so output biases set by hand would pass the soft DQN check. The checks therefore
never let the child hold either environment: the probes put a proxy where the given code builds its
environment (``make_env`` of ``soft_q`` and of ``soft_dqn``, probes.py), and every ``reset`` and
``step`` of it is one round trip to an environment here, stepped with the grader's own generator.

:class:`ServedGridWorld` (the tabular check) shows the child

- **secret state ids**: the gridworld's 22 cells are relabelled by a permutation drawn on the
  child's first request from a generator keyed by the grader's secret key, the submission's bytes
  and the check (``autograder/grader/keyed.py``: no child holds the key), never sent to the child,
  and never the identity.
  A table computed from the public model lands on the wrong cells; the returned ``q`` and
  ``visits`` are mapped back before they are compared with Q*.
- **actions shuffled per cell**: at each real cell the five action ids are permuted by a
  permutation drawn from the check's seed (so the grade is reproducible; without the secret state
  ids the shuffle is of no use to the child), so that the child cannot read the directions off a
  cell it cannot place either. The returned tables are mapped back the same way.
- **no model**: the proxy has no ``transition_matrix`` or ``reward_matrix``; the given
  ``train_tabular`` reads the model only for its error curve, and leaves that curve NaN without one.
- nothing else: the start cells and the slips come from the grader's generator (the child's seed
  is ignored), and episodes end where the grader's environment says they end (entering the goal,
  or ``episode_length`` steps), whatever the child asks.

Relabelling the states is an exact symmetry of the given loop: it reads and writes only the rows
``q[s]`` and ``visits[s]`` of the state it is in, and its two draws (the epsilon coin and the
Boltzmann action, from the child's seeded generator) depend only on that row's values; the real
trajectory comes from the grader's generator and from the real action, which the action shuffle
(keyed by the real cell) fixes. So the same seed gives the same real trajectory and, mapped back,
the same tables under every permutation: the grade does not depend on the secret draw
(``tests/hw2_soft_q/test_served_env.py`` checks it).

:class:`ServedTwoArmChain` (the soft DQN check) keeps the chain's rewards secret: one reward per arm,
drawn for each check from the keyed generator (see :meth:`ServedTwoArmChain.draw_rewards`: the same
submission meets the same rewards at every grading);
the grader computes Q* for those rewards and compares the returned network's outputs with it. The
observation is the chain's one state, zeros; episodes are truncated after ``time_limit`` steps and
never terminate.

What the grader counts: the run is refused (the check earns nothing, with a message) unless it took
its ``total_steps`` steps in the served environment, and a request the environment will not answer
(a step before ``reset``, a step after the episode ended, more than ``total_steps`` steps, more than
``total_steps + 1`` resets, a malformed request or action) refuses it too.

Wire format, one frame each way (``wire.exchange``), little-endian:

=========  ========================  ===================================================================
request    payload                   answer (after the status byte)
=========  ========================  ===================================================================
hello      ``b"H"``                  gridworld: int32 ``n_states``, ``n_actions``, ``episode_length``,
                                     ``total_steps``, float64 ``slip``, ``step_reward``; chain: int32
                                     ``n_actions``, ``time_limit``, ``total_steps``
reset      ``b"R"``                  gridworld: int16 shown state; chain: nothing
step       ``b"S"`` + uint8 action   gridworld: int16 shown next state, float64 reward, uint8 flags;
                                     chain: float64 reward, uint8 flags (1: terminated, 2: truncated)
=========  ========================  ===================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from autograder.api import Grade
from autograder.grader.served import Refused, ServedEnvironment
from autograder.hw2_soft_q.references import soft_v
from rlcourse.envs.gridworld import GridWorldEnv

GRID_STREAM, ACTION_STREAM = 0x4857_0001, 0x4857_0002
"""the generators of the served gridworld and of its per-cell action shuffle: ``default_rng([stream, seed])``"""
TERMINATED, TRUNCATED = 1, 2
"""bits of a step's flags byte"""
TABLES = ("q", "visits")
"""returned tables indexed ``(state, action)``"""


class _Counted(ServedEnvironment):
    """Step and reset counting shared by the two served environments: one episode at a time, at
    most ``total_steps`` steps, a reset before the first step and after each ended episode."""

    def __init__(self, total_steps: int):
        super().__init__()
        self.total_steps = int(total_steps)
        self.steps = 0
        """steps taken"""
        self.resets = 0
        self.running = False
        """whether an episode is under way (reset and not ended)"""
        self.t = 0
        """steps of the episode under way"""

    def _reset(self) -> None:
        # every episode takes a step, so a run of total_steps steps needs at most total_steps + 1
        # resets (seed_env's, then one after each ended episode); more only make the grader work
        if self.resets > self.total_steps:
            raise Refused(f"more than {self.total_steps + 1} resets for {self.total_steps} steps")
        self.resets += 1
        self.running, self.t = True, 0

    def _action(self, body: bytes, n_actions: int) -> int:
        if len(body) != 1:
            raise Refused(f"a malformed step request ({len(body)} bytes after the request byte, want 1)")
        if not self.resets:
            raise Refused("step() before reset()")
        if not self.running:
            raise Refused("step() after the episode ended: reset() starts the next one")
        if self.steps >= self.total_steps:
            raise Refused(f"more than {self.total_steps} steps (config.total_steps)")
        if body[0] >= n_actions:
            raise Refused(f"actions must be integers in 0..{n_actions - 1}")
        self.steps += 1
        self.t += 1
        return body[0]

    def _ended(self, terminated: bool, truncated: bool) -> bytes:
        if terminated or truncated:
            self.running = False
        return bytes([(TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0)])

    def shortfall(self) -> str | None:
        if not self.steps:
            return (f"your training code returned without taking a single step in the grader's {self.what}, so "
                    f"what it returned was not learned there: train must step the environment make_env(config) "
                    "builds (the given loop does)")  # fmt: skip
        if self.steps < self.total_steps:
            return (f"your training code returned after {self.steps} of the {self.total_steps} steps it had to "
                    f"take in the grader's {self.what}: what it returned does not count; run the given loop for "
                    "config.total_steps steps")  # fmt: skip
        return None

    what = "environment"


class ServedGridWorld(_Counted):
    """The course gridworld in the grader, served under secret state ids and per-cell action shuffles.

    Args:
        total_steps: steps the run must take here (``TabularSoftQConfig.total_steps``).
        seed: the check's seed (the gridworld's generator and the action shuffle derive from it).
        slip, step_reward: the gridworld's, as the check's config (its defaults).
        episode_length: step limit of an episode (the registered id's ``TimeLimit``).
        relabel: the state permutation ``label[s]`` (the child's id of real state ``s``); default
            a secret one (keyed: ``secret_rng``), drawn on the first request. Tests pass one.
    """

    what = "gridworld"

    def __init__(
        self,
        total_steps: int,
        seed: int,
        *,
        slip: float = 0.1,
        step_reward: float = -0.1,
        episode_length: int = 100,
        relabel: Sequence[int] | None = None,
    ):
        super().__init__(total_steps)
        self.env = GridWorldEnv(slip=slip, step_reward=step_reward)
        self.env.reset(seed=int(np.random.default_rng([GRID_STREAM, seed]).integers(2**31)))
        self.slip, self.step_reward, self.episode_length = float(slip), float(step_reward), int(episode_length)
        S, A = self.env.n_states, self.env.n_actions
        self.label: np.ndarray | None = None
        """``(S,)``: the child's id of each real state (secret; drawn on the first request)"""
        self.state_of: np.ndarray | None = None
        """``(S,)``: the real state behind each id the child sees"""
        if relabel is not None:
            self._set_label(relabel)
        shuffle = np.random.default_rng([ACTION_STREAM, seed]).random((S, A)).argsort(axis=1)
        self.action_of = shuffle
        """``(S, A)``: the real action behind the child's id ``c`` in real state ``s`` is ``action_of[s, c]``"""
        self.action_label = np.argsort(shuffle, axis=1)
        """``(S, A)``: the child's id of real action ``a`` in real state ``s`` is ``action_label[s, a]``"""

    def _set_label(self, relabel: Sequence[int]) -> None:
        label = np.asarray(relabel, dtype=np.int64)
        if sorted(label.tolist()) != list(range(self.env.n_states)):
            raise ValueError(f"relabel must be a permutation of the {self.env.n_states} states")
        self.label, self.state_of = label, np.argsort(label)

    def _draw_label(self) -> None:
        """A permutation from :meth:`secret_rng` (keyed to the submission; the identity is redrawn:
        under it the public model's tables would land on the right cells)."""
        rng = self.secret_rng()
        label = rng.permutation(self.env.n_states)
        while np.array_equal(label, np.arange(self.env.n_states)):
            label = rng.permutation(self.env.n_states)
        self._set_label(label)

    # ---- requests -------------------------------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        if self.label is None:
            self._draw_label()
        assert self.label is not None
        op, body = payload[:1], payload[1:]
        if op == b"H":
            ints = np.array([self.env.n_states, self.env.n_actions, self.episode_length, self.total_steps], "<i4")
            return ints.tobytes() + np.array([self.slip, self.step_reward], "<f8").tobytes()
        if op == b"R":
            if body:
                raise Refused(f"a malformed reset request ({len(body)} bytes after the request byte, want 0)")
            self._reset()
            state, _ = self.env.reset()  # the grader's generator goes on: the child's seed is not used
            return self.label[[state]].astype("<i2").tobytes()
        if op == b"S":
            env = self.env
            action = int(self.action_of[env.state, self._action(body, env.n_actions)])
            state, reward, terminated, _, _ = env.step(action)
            truncated = not terminated and self.t >= self.episode_length
            return (self.label[[state]].astype("<i2").tobytes() + np.array([reward], "<f8").tobytes()
                    + self._ended(terminated, truncated))  # fmt: skip
        raise Refused(f"unknown request {op!r}")

    # ---- the verdict ----------------------------------------------------------------------------
    def restore(self, grade: Grade, out: Any) -> Any:
        """``q`` and ``visits`` with the real state and action ids (a table of another shape is left
        for the shape checks of the metrics, which name it)."""
        if not isinstance(out, dict) or self.label is None:
            return out
        S, A = self.env.n_states, self.env.n_actions
        restored = dict(out)
        for key in TABLES:
            value = out.get(key)
            if isinstance(value, np.ndarray) and value.shape == (S, A):
                restored[key] = np.take_along_axis(value[self.label], self.action_label, axis=1)
        return restored


def served_gridworld(total_steps: int, **kwargs: Any) -> Callable[[int], ServedGridWorld]:
    """A learning check's ``environment``: ``seed -> ServedGridWorld(total_steps, seed, **kwargs)``."""

    def make(seed: int) -> ServedGridWorld:
        return ServedGridWorld(total_steps, seed, **kwargs)

    return make


#: Q* of the public chain (rewards (1, 0), gamma = 0.5, alpha = 1): what a network set by hand would hold
PUBLIC_REWARDS = (1.0, 0.0)


def chain_q_star(rewards: Sequence[float], gamma: float, alpha: float) -> np.ndarray:
    """Q* of the one-state chain that never terminates: ``Q = r + gamma V`` with ``V = soft_v(Q)``, so
    ``V = alpha * logsumexp(r / alpha) / (1 - gamma)`` and ``Q = r + gamma V``."""
    r = np.asarray(rewards, dtype=np.float64)
    return r + gamma * soft_v(r, alpha) / (1.0 - gamma)


class ServedTwoArmChain(_Counted):
    """The one-state chain of the soft DQN check in the grader, paying secret rewards.

    Args:
        total_steps: steps the run must take here (``SoftDQNConfig.total_steps``).
        gamma, alpha: the check's (Q* depends on them).
        time_limit: steps after which every episode is truncated (none terminates).
        rewards: the two arms' rewards; default secret ones (keyed), drawn on the first request. Tests
            pass them.
    """

    what = "two-arm chain"
    n_actions = 2

    def __init__(self, total_steps: int, gamma: float, alpha: float, time_limit: int,
                 rewards: Sequence[float] | None = None):  # fmt: skip
        super().__init__(total_steps)
        self.gamma, self.alpha, self.time_limit = float(gamma), float(alpha), int(time_limit)
        self.rewards: np.ndarray | None = None
        """``(2,)``: each arm's reward (secret)"""
        if rewards is not None:
            self.rewards = np.asarray(rewards, dtype=np.float64).reshape(self.n_actions)

    def draw_rewards(self) -> np.ndarray:
        """Secret rewards from :meth:`secret_rng` (keyed to the submission): the better arm pays U(0.5, 2.5), the
        other U(0.5, 2.5) less, in a random order.

        The ranges keep both of hw2's classic mistakes visible above the threshold: the gap of at most
        2.5 keeps the soft value at least ``log(1 + e^-2.5) = 0.079`` above the hard max, and a better
        arm paying at least 0.5 keeps the soft value, which a truncation stored as termination cuts
        short, at least 1.1. Rewards whose Q* is within 0.5 of the public chain's (rewards (1, 0))
        are redrawn: that Q* is what a network set by hand without learning would hold."""
        rng = self.secret_rng()
        public = chain_q_star(PUBLIC_REWARDS, self.gamma, self.alpha)
        while True:
            best = rng.uniform(0.5, 2.5)
            rewards = np.array([best, best - rng.uniform(0.5, 2.5)])[rng.permutation(2)]
            if np.max(np.abs(chain_q_star(rewards, self.gamma, self.alpha) - public)) >= 0.5:
                return rewards

    def q_star(self) -> np.ndarray:
        """Q* of the chain with this check's rewards."""
        if self.rewards is None:  # the run never asked: its refusal fails the check before this
            self.rewards = self.draw_rewards()
        return chain_q_star(self.rewards, self.gamma, self.alpha)

    def handle(self, payload: bytes) -> bytes:
        if self.rewards is None:
            self.rewards = self.draw_rewards()
        op, body = payload[:1], payload[1:]
        if op == b"H":
            return np.array([self.n_actions, self.time_limit, self.total_steps], "<i4").tobytes()
        if op == b"R":
            if body:
                raise Refused(f"a malformed reset request ({len(body)} bytes after the request byte, want 0)")
            self._reset()
            return b""
        if op == b"S":
            reward = self.rewards[self._action(body, self.n_actions)]
            return np.array([reward], "<f8").tobytes() + self._ended(False, self.t >= self.time_limit)
        raise Refused(f"unknown request {op!r}")

    def restore(self, grade: Grade, out: Any) -> Any:
        """The returned weights, with this chain beside them (``out["served"]``) for the grader's Q*."""
        if not isinstance(out, dict):
            return out
        return {**out, "served": self}


def served_two_arm_chain(total_steps: int, gamma: float, alpha: float,
                         time_limit: int) -> Callable[[int], ServedTwoArmChain]:  # fmt: skip
    """A learning check's ``environment``: the chain does not depend on the seed (its rewards are secret)."""

    def make(seed: int) -> ServedTwoArmChain:
        return ServedTwoArmChain(total_steps, gamma, alpha, time_limit)

    return make
