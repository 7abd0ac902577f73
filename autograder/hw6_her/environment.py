"""The bit-flipping environment of hw6's learning check, kept in the grader and served to the student's train().

Bit flipping has a one-line optimal policy, "flip a bit where the state and the goal differ", and a
network that computes it needs no learning at all: hidden units ``relu(s_i - g_i)`` and
``relu(g_i - s_i)``, summed per bit, score every differing bit 2 and every other 0. Written as
weights and handed back, it reaches every goal. The learning check therefore never lets the child
hold the environment: the probe ``train_bitflip`` puts a proxy where train() builds its
environments (``make_bitflip_env``, probes.py), and every ``reset`` and ``step`` of it is one
round trip to :class:`ServedBitFlip` here, which steps real
:class:`rlcourse.envs.bitflip.BitFlipEnv` instances with the grader's own generator. What the
child sees:

- **secret action ids**: the child's action ``c`` flips the real bit ``flips[c]``, a permutation
  of the bits drawn on the child's first request from a generator keyed by the grader's secret
  key, the submission's bytes and the check (``autograder/grader/keyed.py``: the same submission
  meets the same permutation at every grading; no child holds the key), never sent to the child,
  and never the identity. "Flip the first differing bit" then flips another bit: hand-made
  weights reach the goal only by chance (the threshold's docstring gives how often), while a
  learner reads the permutation off the transitions it is served, as the reference does.
- **secret bit mask**: the shown state and goal are the real ones XOR a secret mask (drawn with the
  permutation). The reward and termination depend only on whether the state equals the goal, which
  the mask keeps, so ``compute_reward`` on the shown bits is the real reward and a learner does
  not notice; the mask keeps the real bit strings in the grader. (It adds nothing against a
  planner of differences, which the mask keeps too: the permutation is what defeats that.)
- nothing else: the start states and goals come from the grader's generator (the child's seeds
  are ignored), and episodes end where the grader's environment says they end (the goal reached,
  or ``episode_length`` steps), whatever the child asks.

The permutation and the mask are not symmetries of a neural network's learning from a given seed
(its initial weights are fixed, and which output unit means which bit changes its updates), so the
measurement of one seed varies a little with the draw; the threshold's docstring gives the spread
over seeds, each with its own draw. That is why the draw is keyed to the submission rather than
fresh at each grading: a submission near the threshold gets one grade, however often it is graded.

What the grader counts: the run is refused (the check earns nothing, with a message) unless
``episodes`` episodes ended in this environment (the goal reached or truncated: episodes abandoned
by a second ``reset`` do not count), and a request it will not answer (more environments than
``max_envs``, more resets than ``episodes + max_envs``, a step before ``reset`` or after the
episode ended, a malformed action) refuses it too.

The grader's measurement (:meth:`ServedBitFlip.greedy_success`) runs the returned network's greedy
policy in this environment, under the same secret, on goals of its own generator: the network reads
the shown bits and its action ids mean what they meant in training.

Wire format, one frame each way (``wire.exchange``), ``n`` bits, environment id ``i`` (uint8):

========  ================================  ===============================================================
request   payload                           answer (after the status byte)
========  ================================  ===============================================================
hello     ``b"H"``                          int32 ``n``, ``episode_length``, ``episodes``, ``max_envs``
reset     ``b"R"`` + ``i``                  uint8[n] shown state, uint8[n] shown goal
step      ``b"S"`` + ``i`` + uint8 action   uint8[n] shown next state, uint8 flags (1: terminated, the goal
                                            reached, reward 0; 2: truncated; neither: reward -1)
========  ================================  ===============================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from autograder.api import Grade
from autograder.grader.served import Refused, ServedEnvironment
from rlcourse.envs.bitflip import BitFlipEnv

ENV_STREAM, EVAL_STREAM = 0x4246_0001, 0x4246_0002
"""the generators of the served episodes and of the grader's evaluation goals: ``default_rng([stream, seed])``"""
TERMINATED, TRUNCATED = 1, 2
"""bits of a step's flags byte"""


class ServedBitFlip(ServedEnvironment):
    """Bit flipping with ``bits`` bits in the grader, served to up to ``max_envs`` proxies under a secret.

    Args:
        bits: number of bits (and actions).
        episodes: episodes that must end here for the returned network to count.
        seed: the check's seed (the generator of the start states and goals derives from it).
        episode_length: step limit of an episode (default ``bits``, as ``BitFlipEnv``).
        max_envs: most environments (proxies) served at once (the given loop runs
            ``episodes_per_cycle`` of them).
        flips: the permutation ``flips[c]`` (the real bit the child's action ``c`` flips); default a
            fresh secret one, drawn on the first request. Tests pass one.
        mask: ``(bits,)`` 0/1 mask XORed onto the shown bits; default a fresh secret one, drawn with
            ``flips``.
    """

    def __init__(
        self,
        bits: int,
        episodes: int,
        seed: int,
        *,
        episode_length: int | None = None,
        max_envs: int = 64,
        flips: Sequence[int] | None = None,
        mask: Sequence[int] | None = None,
    ):
        super().__init__()
        self.bits, self.episodes, self.max_envs = int(bits), int(episodes), int(max_envs)
        self.episode_length = int(episode_length) if episode_length is not None else self.bits
        self.rng = np.random.default_rng([ENV_STREAM, seed])
        self.flips: np.ndarray | None = None
        """``(bits,)``: the real bit the child's action ``c`` flips (secret; drawn on the first request)"""
        self.mask: np.ndarray | None = None
        """``(bits,)`` int8: XORed onto the real bits before the child sees them (secret)"""
        if flips is not None or mask is not None:
            self._set_secret(np.arange(self.bits) if flips is None else flips,
                             np.zeros(self.bits) if mask is None else mask)  # fmt: skip
        self.envs: dict[int, BitFlipEnv] = {}
        self.running: dict[int, bool] = {}
        """whether environment ``i``'s episode is under way (reset and not ended)"""
        self.resets = 0
        self.ended = 0
        """episodes that ended here (terminated or truncated)"""
        self.steps = 0

    def _set_secret(self, flips: Sequence[int], mask: Sequence[int]) -> None:
        flips, mask = np.asarray(flips, dtype=np.int64), np.asarray(mask, dtype=np.int8)
        if sorted(flips.tolist()) != list(range(self.bits)):
            raise ValueError(f"flips must be a permutation of the {self.bits} bits")
        if mask.shape != (self.bits,) or not np.isin(mask, (0, 1)).all():
            raise ValueError(f"mask must be {self.bits} zeros and ones")
        self.flips, self.mask = flips, mask

    def _draw_secret(self) -> None:
        """A permutation and a mask from :meth:`secret_rng` (keyed to the submission; the identity is
        redrawn: under it a planner of differences reaches every goal)."""
        rng = self.secret_rng()
        flips = rng.permutation(self.bits)
        while self.bits > 1 and np.array_equal(flips, np.arange(self.bits)):
            flips = rng.permutation(self.bits)
        self._set_secret(flips, rng.integers(0, 2, size=self.bits))

    def shown(self, real_bits: np.ndarray) -> np.ndarray:
        """What the child sees of real bits (the last axis): XOR the secret mask."""
        assert self.mask is not None
        return (np.asarray(real_bits, dtype=np.int8) ^ self.mask).astype(np.uint8)

    # ---- requests -------------------------------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        if self.flips is None:
            self._draw_secret()
        op, body = payload[:1], payload[1:]
        if op == b"H":
            return np.array([self.bits, self.episode_length, self.episodes, self.max_envs], dtype="<i4").tobytes()
        if op == b"R":
            return self._reset(body)
        if op == b"S":
            return self._step(body)
        raise Refused(f"unknown request {op!r}")

    def _env(self, body: bytes, size: int, what: str) -> int:
        if len(body) != size:
            raise Refused(f"a malformed {what} request ({len(body)} bytes after the request byte, want {size})")
        i = body[0]
        if i >= self.max_envs:
            raise Refused(f"more than {self.max_envs} environments (train() builds episodes_per_cycle of them)")
        return i

    def _reset(self, body: bytes) -> bytes:
        i = self._env(body, 1, "reset")
        if self.resets >= self.episodes + self.max_envs:
            raise Refused(f"more than {self.episodes + self.max_envs} resets: the check serves {self.episodes} "
                          "episodes (and one reset of each environment before its first, as seed_env does)")
        env = self.envs.get(i)
        if env is None:  # the grader's generator seeds each environment once; its own generator goes on
            env = self.envs[i] = BitFlipEnv(self.bits, episode_length=self.episode_length)
            obs, _ = env.reset(seed=int(self.rng.integers(2**31)))
        else:
            obs, _ = env.reset()
        self.resets += 1
        self.running[i] = True
        return self.shown(obs["observation"]).tobytes() + self.shown(obs["desired_goal"]).tobytes()

    def _step(self, body: bytes) -> bytes:
        i = self._env(body, 2, "step")
        if i not in self.envs:
            raise Refused("step() before reset()")
        if not self.running[i]:
            raise Refused("step() after the episode ended: reset() starts the next one")
        action = body[1]
        if action >= self.bits:
            raise Refused(f"actions must be integers in 0..{self.bits - 1}")
        assert self.flips is not None
        obs, _, terminated, truncated, _ = self.envs[i].step(int(self.flips[action]))
        self.steps += 1
        if terminated or truncated:
            self.running[i] = False
            self.ended += 1
        flags = (TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0)
        return self.shown(obs["observation"]).tobytes() + bytes([flags])

    # ---- the verdict ----------------------------------------------------------------------------
    def shortfall(self) -> str | None:
        if not self.resets:
            return ("your train() returned its Q-network without running a single episode in the grader's "
                    "bit-flipping environment, so it was not learned there: train() must collect its episodes "
                    "in the environments make_bitflip_env(config.bits) builds (the given loop does)")  # fmt: skip
        if self.ended < self.episodes:
            return (f"your train() returned after {self.ended} of the {self.episodes} episodes it had to run in "
                    f"the grader's bit-flipping environment ({self.steps} steps): its Q-network does not count; "
                    "run every cycle of the given loop (config.cycles)")  # fmt: skip
        return None

    def restore(self, grade: Grade, out: Any) -> Any:
        """The returned weights, with this environment beside them (``out["served"]``) for the grader's
        rollouts. The network is not relabelled: sign flips of its inputs and a permutation of its
        outputs would do it, but greedy ties would then break by the real bit's index instead of the
        child's action id; the rollouts run here, where its ids mean what they meant in training."""
        if not isinstance(out, dict):
            return out
        return {**out, "served": self}

    # ---- the grader's measurement ---------------------------------------------------------------
    def greedy_success(self, q: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], episodes: int,
                       seed: int) -> float:  # fmt: skip
        """Success rate of ``argmax_c q(shown s, shown g)`` over ``episodes`` fresh goals of the grader's
        generator (``EVAL_STREAM``, ``seed``), stepped in real ``BitFlipEnv``s under this secret."""
        if self.flips is None:  # the run never asked: the refusal fails the check before this
            self._draw_secret()
        assert self.flips is not None
        seeds = np.random.default_rng([EVAL_STREAM, seed]).integers(2**31, size=episodes)
        envs = [BitFlipEnv(self.bits, episode_length=self.episode_length) for _ in range(episodes)]
        obs = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds)]
        active = np.ones(episodes, dtype=bool)
        success = np.zeros(episodes, dtype=bool)
        while active.any():
            idx = np.flatnonzero(active)
            o = torch.as_tensor(self.shown(np.stack([obs[i]["observation"] for i in idx])), dtype=torch.float32)
            g = torch.as_tensor(self.shown(np.stack([obs[i]["desired_goal"] for i in idx])), dtype=torch.float32)
            with torch.no_grad():
                actions = q(o, g).argmax(-1).numpy()
            for i, c in zip(idx, actions):
                obs[i], _, term, trunc, info = envs[i].step(int(self.flips[c]))
                if term or trunc:
                    active[i], success[i] = False, bool(info["is_success"])
        return float(success.mean())


def served_bitflip(bits: int, episodes: int, **kwargs: Any) -> Callable[[int], ServedBitFlip]:
    """A learning check's ``environment``: ``seed -> ServedBitFlip(bits, episodes, seed, **kwargs)``."""

    def make(seed: int) -> ServedBitFlip:
        return ServedBitFlip(bits, episodes, seed, **kwargs)

    return make
