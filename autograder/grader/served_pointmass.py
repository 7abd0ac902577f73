"""The point mass of hw3's and hw4's learning checks, kept in the grader and served to the student's train().

On ``rlcourse/PointMass-v0`` the skills a learning check looks for need no learning when the child
knows the dynamics: an actor whose output bias sends skill ``k`` in direction ``k`` has distinct
skills (hw3), and a skill-dynamics model that predicts ``0.1 a_k`` for them predicts them exactly
(hw4). The checks therefore never let the child hold the environment: the probe puts a proxy
(``autograder/child/pointmass_proxy.py``) where the given ``make_env`` calls ``make_skill_env``,
and every ``reset`` and ``step`` of it is one round trip to :class:`ServedPointMass` here, which
steps a real ``rlcourse/PointMass-v0`` (the check's arena and episode length) seeded by the
grader. What the child sees:

- **a secret orthogonal map of its actions**: the child's action ``a`` (clipped to the action box,
  as the real environment clips it) reaches the real environment as ``Q a``, ``Q`` drawn on the
  child's first request from :meth:`ServedEnvironment.secret_rng` (keyed to the submission and the
  check) and never sent. With probability 1/2 ``Q`` is a rotation by an angle in
  ``[MARGIN, 2 pi - MARGIN]``, else a reflection across a line at a uniform angle: "skill ``k``
  moves in direction ``k``" then moves elsewhere, and which action moves where must be read off the
  transitions the child is served, as a learner does. ``MARGIN`` keeps the rotations away from the
  identity (below).
- **positions under a secret shift** (hw3; ``offset`` > 0): the shown position is the real one plus
  ``c``, uniform in ``[-offset, offset]^2`` and drawn with ``Q``. An orthogonal ``Q`` keeps lengths,
  so without the shift an actor with one speed per skill and a discriminator of ``|s|`` would keep
  its accuracy under any ``Q``, and a discriminator of directions keeps part of it under a guessed
  ``Q``; with it, no fixed function of the shown position knows where the start is. The
  observation box the proxy declares is the arena widened by ``offset``, so it shows nothing of
  ``c``. (hw4's actor sees only the skill and its model only displacements, which no shift
  changes: its check uses ``offset`` 0.)
- nothing else: the start positions come from the grader's generator (the child's seeds are
  ignored) and episodes end where the grader's time limit says.

The map and the shift change nothing a learner relies on (the arena's walls stay where they are;
a rotation or a reflection of the actions relabels their directions, and DIAYN's
and DADS's networks see positions and skills, never a fixed direction), so the reference learns as
before; the thresholds' docstrings give its spread in this environment.

``MARGIN``: a rotation by less than 75 degrees is never drawn. Weights written for the identity
(constant per-skill actions, a model or a discriminator of the unrotated displacements) keep
working under small rotations: a planner that trusts unrotated displacements still gains
``cos theta`` of each step towards its goal. Measured on the hostile cases' weights, hw4's planner
stays within its threshold up to about 65 degrees and its held-out reward up to about 45, and
hw3's discriminator falls from 0.91 of the states at 30 degrees to 0.26 at 60 and 0 from 75 on;
75 degrees leaves 10 degrees beyond the last of these. A reflection is never near the identity
(``||Q - I|| = 2``), though it keeps the directions along its line: the identity's weights scored
nothing under any of the reflections of the measurements. The margin does not stop a guess of
another map: a fixed guess lies within 65 degrees of the drawn rotation for at most 130 of the 210
degrees of rotations drawn, so in at most 31% of the draws; the checks' docstrings give what such
a guess scores.

What a guess earns is measured by ``python -m benchmarks.pointmass_forgers``
(``benchmarks/results/pointmass_forgers.json``: the hostile cases' weights, and the same weights
written for the rotation by 180 degrees, under 300 draws). More action numbers are not the lever:
with a ``2 x 4`` map with orthonormal rows, every guess (the identity's too, with no margin
possible) meets one distribution of maps, and the benchmark's Monte Carlo of the map alone puts the
chance that all 4 skills move within 45 degrees of their guessed directions at 0.073, against 0.127
for the best guess here; what sets a guess's chance is the checks' tolerance (a discriminator of
directions, a reward that asks only which skill is nearest). What lowers it multiplicatively is
more skills, or runs of a check under independent secrets: hw3's check runs under 2 draws
(``LearningCheck.draws``) and grades each metric's worst, so a guess that earns points in one
draw with chance ``p`` earns them with ``p ** 2`` (0.45% for the turned weights); hw4's runs
under 7 and grades each metric's second worst (``spare``: its reference loses a draw in about
200), so the guess must win 6 of 7 (0.77%), at the draws' cost in grading time.

What the grader counts: the run is refused (the check earns nothing, with a message) unless the
child took ``total_steps`` steps here (the given loop takes exactly ``config.total_steps``), and a
request it will not answer (a step before ``reset`` or after the episode ended, more steps than
``total_steps`` or more resets than its episodes need, a malformed or non-finite action) refuses
it too.

The grader's measurements run in this environment under the same secret
(:meth:`ServedPointMass.make_env`): the returned networks read shown positions and act as they did
in training.

Wire format, one frame each way (``wire.exchange``), float32 little-endian:

========  ===========================  ==========================================================
request   payload                      answer (after the status byte)
========  ===========================  ==========================================================
hello     ``b"H"``                     float64 ``size``, observation bound, ``max_speed``,
                                       ``episode_length``, ``total_steps``
reset     ``b"R"``                     float32[2] shown position
step      ``b"S"`` + float32[2]        float32[2] shown position, uint8 flags (1: terminated,
                                       2: truncated); the reward is 0 (no task)
========  ===========================  ==========================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import rlcourse.envs.pointmass  # noqa: F401  (registers rlcourse/PointMass-v0)
from autograder.api import Grade
from autograder.grader.served import Refused, ServedEnvironment
from rlcourse.skills import SkillWrapper

ENV_ID = "rlcourse/PointMass-v0"
ENV_STREAM = 0x504D_0001
"""the generator of the served episodes' start positions: ``default_rng([ENV_STREAM, seed])``"""
MARGIN = 5 * np.pi / 12
"""the smallest rotation drawn (75 degrees; the module docstring says why)"""
TERMINATED, TRUNCATED = 1, 2
"""bits of a step's flags byte"""


def rotation(theta: float) -> np.ndarray:
    """The 2x2 rotation by ``theta`` (radians, counter-clockwise)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def reflection(phi: float) -> np.ndarray:
    """The 2x2 reflection across the line through the origin at angle ``phi``."""
    c, s = np.cos(2 * phi), np.sin(2 * phi)
    return np.array([[c, s], [s, -c]])


def draw_secret(rng: np.random.Generator, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, c)``: a rotation by an angle in ``[MARGIN, 2 pi - MARGIN]`` or a reflection (even odds), and
    a shift uniform in ``[-offset, offset]^2``."""
    if rng.random() < 0.5:
        q = rotation(rng.uniform(MARGIN, 2 * np.pi - MARGIN))
    else:
        q = reflection(rng.uniform(0.0, np.pi))
    return q, rng.uniform(-offset, offset, size=2)


class SecretPointMass(gym.Wrapper):
    """A point mass seen through the secret: actions ``a -> Q clip(a)``, positions ``p -> p + c``.

    The grader's own rollouts use it (:meth:`ServedPointMass.make_env`), and so does the served
    environment, so what the child was served and what the grader measures are one mapping."""

    def __init__(self, env: gym.Env, transform: np.ndarray, shift: np.ndarray, bound: float):
        super().__init__(env)
        self.transform, self.shift = np.asarray(transform, dtype=np.float64), np.asarray(shift, dtype=np.float64)
        self.observation_space = gym.spaces.Box(-bound, bound, (2,), dtype=np.float32)

    def shown(self, position: np.ndarray) -> np.ndarray:
        return (np.asarray(position, dtype=np.float64) + self.shift).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.shown(obs), {**info, "position": self.shown(obs)}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(self.transform @ a)
        return self.shown(obs), reward, terminated, truncated, {**info, "position": self.shown(obs)}


class ServedPointMass(ServedEnvironment):
    """``rlcourse/PointMass-v0`` in the grader, served to one proxy under a secret map (module docstring).

    Args:
        total_steps: steps the child must take here (the config's ``total_steps``), and the most it may.
        seed: the check's seed (the start positions' generator derives from it).
        episode_length: the time limit of an episode.
        env_kwargs: keyword arguments of the point mass (hw4: ``size=10``).
        offset: the largest shift of the shown positions per axis (0: positions shown as they are).
        transform: the 2x2 orthogonal ``Q``; default a secret one, drawn on the first request. Tests pass one.
        shift: the shift ``c`` of the shown positions; default a secret one, drawn with ``Q``.
    """

    def __init__(
        self,
        total_steps: int,
        seed: int,
        *,
        episode_length: int,
        env_kwargs: dict[str, Any] | None = None,
        offset: float = 0.0,
        transform: Sequence[Sequence[float]] | None = None,
        shift: Sequence[float] | None = None,
    ):
        super().__init__()
        self.total_steps, self.episode_length = int(total_steps), int(episode_length)
        self.env_kwargs = dict(env_kwargs or {})
        self.offset = float(offset)
        self.size = float(self.env_kwargs.get("size", 1.0))
        self.max_speed = float(self.env_kwargs.get("max_speed", 0.1))
        self.bound = self.size + self.offset
        self.rng = np.random.default_rng([ENV_STREAM, seed])
        self.transform: np.ndarray | None = None
        """``(2, 2)`` orthogonal: the child's action ``a`` moves the point by ``max_speed * transform @ a`` (secret)"""
        self.shift: np.ndarray | None = None
        """``(2,)``: added to the real position before the child sees it (secret)"""
        if transform is not None or shift is not None:
            self._set_secret(np.eye(2) if transform is None else transform, np.zeros(2) if shift is None else shift)
        self.env: SecretPointMass | None = None
        self.running = False
        self.resets = self.steps = 0
        self.max_resets = -(-self.total_steps // self.episode_length) + 2
        """one reset per episode, seed_env's before the first and the loop's after the last step"""

    def _set_secret(self, transform: Sequence[Sequence[float]], shift: Sequence[float]) -> None:
        q, c = np.asarray(transform, dtype=np.float64), np.asarray(shift, dtype=np.float64)
        if q.shape != (2, 2) or not np.allclose(q @ q.T, np.eye(2)):
            raise ValueError("transform must be a 2x2 orthogonal matrix")
        if c.shape != (2,) or np.abs(c).max() > self.offset + 1e-12:
            raise ValueError(f"shift must be 2 numbers in [-{self.offset}, {self.offset}]")
        self.transform, self.shift = q, c

    def _draw_secret(self) -> None:
        self._set_secret(*draw_secret(self.secret_rng(), self.offset))

    def make_env(self, num_skills: int) -> SkillWrapper:
        """A skill environment of the point mass under this secret, for the grader's rollouts: the
        returned networks see what they saw in training, and their actions move the point as they did."""
        if self.transform is None:  # the run never asked: the refusal fails the check before this
            self._draw_secret()
        return SkillWrapper(self._point_mass(), num_skills)

    def _point_mass(self) -> SecretPointMass:
        assert self.transform is not None and self.shift is not None
        env = gym.make(ENV_ID, max_episode_steps=self.episode_length, **self.env_kwargs)
        return SecretPointMass(env, self.transform, self.shift, self.bound)

    # ---- requests -------------------------------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        if self.transform is None:
            self._draw_secret()
        op, body = payload[:1], payload[1:]
        if op == b"H":
            return np.array([self.size, self.bound, self.max_speed, self.episode_length, self.total_steps],
                            dtype="<f8").tobytes()  # fmt: skip
        if op == b"R":
            return self._reset(body)
        if op == b"S":
            return self._step(body)
        raise Refused(f"unknown request {op!r}")

    def _reset(self, body: bytes) -> bytes:
        if body:
            raise Refused(f"a malformed reset request ({len(body)} bytes after the request byte, want 0)")
        if self.resets >= self.max_resets:
            raise Refused(f"more than {self.max_resets} resets: the check serves {self.total_steps} steps in "
                          f"episodes of {self.episode_length}")  # fmt: skip
        if self.env is None:  # the grader's generator seeds the environment once; its own generator goes on
            self.env = self._point_mass()
            obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)))
        else:
            obs, _ = self.env.reset()
        self.resets += 1
        self.running = True
        return np.asarray(obs, dtype="<f4").tobytes()

    def _step(self, body: bytes) -> bytes:
        if len(body) != 8:
            raise Refused(f"a malformed step request ({len(body)} bytes after the request byte, want 8: "
                          "two float32)")  # fmt: skip
        if self.env is None:
            raise Refused("step() before reset()")
        if not self.running:
            raise Refused("step() after the episode ended: reset() starts the next one")
        if self.steps >= self.total_steps:
            raise Refused(f"more than {self.total_steps} steps: the check's budget is config.total_steps")
        action = np.frombuffer(body, dtype="<f4").astype(np.float64)
        if not np.all(np.isfinite(action)):
            raise Refused("actions must be two finite numbers")
        obs, _, terminated, truncated, _ = self.env.step(action)
        self.steps += 1
        if terminated or truncated:
            self.running = False
        flags = (TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0)
        return np.asarray(obs, dtype="<f4").tobytes() + bytes([flags])

    # ---- the verdict ----------------------------------------------------------------------------
    def shortfall(self) -> str | None:
        if not self.steps:
            return ("your train() returned its networks without taking a single step in the grader's point "
                    "mass, so they were not learned there: train() must collect its steps in the environment "
                    "make_env(config) builds (the given factory and loop do)")  # fmt: skip
        if self.steps < self.total_steps:
            return (f"your train() returned after {self.steps} of the {self.total_steps} steps it had to take "
                    "in the grader's point mass: its networks do not count; run the whole given loop "
                    "(config.total_steps)")  # fmt: skip
        return None

    def restore(self, grade: Grade, out: Any) -> Any:
        """The returned weights, with this environment beside them (``out["served"]``) for the grader's
        rollouts, which run here under the same secret (the networks are not relabelled: their inputs
        and outputs mean what they meant in training)."""
        if not isinstance(out, dict):
            return out
        return {**out, "served": self}


def served_pointmass(total_steps: int, **kwargs: Any) -> Callable[[int], ServedPointMass]:
    """A learning check's ``environment``: ``seed -> ServedPointMass(total_steps, seed, **kwargs)``."""

    def make(seed: int) -> ServedPointMass:
        return ServedPointMass(total_steps, seed, **kwargs)

    return make
