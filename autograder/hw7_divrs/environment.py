"""The shadow grid of hw7's pipeline check, kept in the grader and served to the student's training code.

The shadow grid is public (``rlcourse.envs.shadow_grid``), and so are the source tasks' goals and
the exact values of the random policy for them (``features.coverage_values``): with the
environment in the child, a value network fitted by regression to those values, an encoder
hand-built to read only the position columns and discriminators set by hand would pass the check
with no learning code. The check therefore never lets the child hold the environment. The probe
``learn_pipeline`` puts a proxy where the given ``features.train`` builds its batch
(``make_task_batch``, probes.py), and every ``reset`` and ``step`` of it is one round trip to
:class:`ServedShadowGrid` here, which steps the real :class:`rlcourse.envs.shadow_grid.ShadowGridBatch`
with the grader's own generator. What the child sees:

- **secret goals**: the two source tasks' goal cells are an ordered pair of adjacent corners drawn
  from the keyed generator (``autograder/grader/keyed.py``), one of the eight images of the default
  pair (north-west, north-east) under the grid's rotations, reflections and the order of the tasks.
  Phase 1 under each draw is the default problem up to a relabelling of the grid (the random
  starts, the uniform policy and the one-hot input are symmetric), and opposite corners (whose
  pair of values sees only ``x + y``) are never drawn; the skills start facing east whatever the
  draw, and the thresholds' spreads were measured with each seed under its own draw. The goals
  reach the child only as rewards and terminations; what it reports is not read.
- **secret input columns**: the 26 one-hot columns of ``observation_features`` (x, y, direction,
  each wall's shadow) are permuted as a whole by a secret permutation, never the identity, so which
  column is a position, a direction or a shadow, and which value, is not where the public encoding
  puts it. Because the inputs are one-hot and every network's first layer is Linear, a column
  permutation is an exact relabelling: the grader maps the first layer's columns of the returned
  networks back (``psi`` of the value network, the distilled encoder, DIAYN's discriminator) and
  evaluates them on the real features. The initialisation and AdamW treat input columns alike, so
  the distribution of what the reference learns does not depend on the draw.
- **secret state ids**: the 8,100 states are numbered by a secret permutation (never the
  identity), and the child gets the input of every id as one table (the batch's
  ``observation_table()``, where the given loop reads it). No model: no transition table, no goal.
- nothing else: the random starts come from the grader's generator (the child's seed only draws
  the random policy's actions), and episodes end where the grader's batch ends them (entering the
  task's goal, or 100 steps), whatever the child asks.

The skills phase plans with the exact model (the given exact learner: soft value iteration on the
known grid), so after phase 1 the grader hands the child the model under a fresh secret numbering
of the states and the same secret columns, and only once the child has **committed** its phase-1
networks: the value network and the distilled network cross the wire before the model does, and
those committed weights are the ones graded (values, shadows, and the encoder that DIVRS's
discriminator is graded on). The model is refused before the commit, and the commit is refused
before the child has taken every step of phase 1 and distillation in the served batch. Serving
the skills phase as well (the sampled learner, tabular soft Q-learning from served transitions)
would hand out no model at all, but it is another learner than the one the check's thresholds
were measured with, and after the commit the model is of no use for phase 1: what it still gives
a forger is a discriminator shaped by hand, and DIVRS's is graded on the committed encoder.

What a forger can and cannot do. It cannot compute phase 1's artefacts from the public grid: the
goals, the meaning of each input column and the model are the grader's, and its values and encoder
are graded on the real features through the secret map. What it can do is what a learner does:
read them off the served transitions and rewards (including by identifying the grid from its
transitions; that is learning from the served data). It can also see from the input table which
columns are mutually exclusive and how large each group is (two groups of 5, one of 4, four of 3):
so an encoder reading only the two groups of five, a position-only encoder, can be built without
learning. The check's shadows and skills parts count only when the values read through that
encoder are value-relevant (``test_learning``), which needs the values learned. After the commit
the model is the child's: a discriminator may be shaped by hand then, but it is graded on the
committed encoder and on the real grid by the grader's own solver.

What the grader counts: the run is refused (the check earns nothing, with a message) unless the
child took all of its steps here and committed its networks; a request it will not answer (a
second reset, a step before reset or after the commit, more steps than the budget, a malformed
action or commit, the model before the commit) refuses it too.

Wire format, one frame each way (``wire.exchange``), little-endian, ``n`` environments, ``S`` states,
``D`` input columns:

=========  ==============================  ================================================================
request    payload                         answer (after the status byte)
=========  ==============================  ================================================================
hello      ``b"H"``                        int32 ``n``, tasks, ``episode_length``, ``levels``, steps to take
features   ``b"F"``                        uint8[S, D] the input of every shown state id
reset      ``b"R"``                        int16[n] shown start states
step       ``b"S"`` + uint8[n] actions     int16[n] shown next states, float64[n] rewards, uint8[n]
                                           terminated, uint8[n] truncated, int16[n] shown states once the
                                           episodes that ended restarted
commit     ``b"C"`` + JSON (``wire``)      nothing: ``{"value_net": {...}, "distilled": {...}}`` state dicts
model      ``b"M"``                        int32 ``S``, ``A``, ``D``, start id; int16[S, A] next ids,
                                           uint8[S, D] the input of every id (a fresh numbering)
=========  ==============================  ================================================================
"""

from __future__ import annotations

from typing import Any

import numpy as np

from autograder.api import Grade
from autograder.child import wire
from autograder.grader.served import Refused, ServedEnvironment
from rlcourse.envs.shadow_grid import (
    CORNERS,
    N_ACTIONS,
    ShadowGridBatch,
    cell_index,
    feature_dim,
    n_states,
    observation_features,
    start_state,
    state_table,
    transition_table,
)

ENV_STREAM = 0x4457_0001
"""the generator of the served batch's random starts: ``default_rng([ENV_STREAM, seed])``"""
LEVELS, NUM_ENVS, EPISODE_LENGTH = 3, 512, 100
"""the served batch: ``FeatureConfig``'s defaults"""
TD_STEPS, DISTILL_STEPS = 256_000 // NUM_ENVS, 400
"""batched steps of phase 1 and of distillation at the grading budget (probes.GRADING_FEATURES)"""
_NW, _NE, _SW, _SE = (CORNERS[k] for k in ("north-west", "north-east", "south-west", "south-east"))
GOAL_PAIRS = tuple((a, b) for p in ((_NW, _NE), (_NE, _SE), (_SE, _SW), (_SW, _NW)) for a, b in (p, p[::-1]))
"""the eight ordered pairs of adjacent corners: the default pair's images under the grid's symmetries"""
FIRST_LAYERS = {"value_net": "psi", "distilled": "encoder", "diayn": "net"}
"""the returned networks that read the input, and the prefix of their layers (the first one is mapped back)"""
MAX_TABLES = 16
"""most feature-table and model requests answered (the given code makes one and two)"""


def _derangement(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random permutation of ``n`` that is not the identity (redrawn in the rare case)."""
    while True:
        perm = rng.permutation(n)
        if not np.array_equal(perm, np.arange(n)):
            return perm


class Secret:
    """What the grader hides: the goals, the input columns' order and two numberings of the states.

    ``column[c]`` is the shown column of real column ``c`` (``column_of`` its inverse); ``label[s]``
    and ``model_label[s]`` are the shown ids of real state ``s`` in phase 1 and in the model.
    """

    def __init__(self, goals, column: np.ndarray, label: np.ndarray, model_label: np.ndarray):
        self.goals = [tuple(int(v) for v in g) for g in goals]
        self.column = np.asarray(column, dtype=np.int64)
        self.column_of = np.argsort(self.column)
        self.label = np.asarray(label, dtype=np.int64)
        self.state_of = np.argsort(self.label)
        self.model_label = np.asarray(model_label, dtype=np.int64)
        self.model_state_of = np.argsort(self.model_label)

    @classmethod
    def draw(cls, rng: np.random.Generator, levels: int = LEVELS) -> Secret:
        goals = GOAL_PAIRS[int(rng.integers(len(GOAL_PAIRS)))]
        d, s = feature_dim(levels), n_states(levels)
        return cls(goals, _derangement(rng, d), _derangement(rng, s), _derangement(rng, s))

    def shown_features(self, state_of: np.ndarray, levels: int = LEVELS) -> np.ndarray:
        """``(S, D)`` uint8: the input of every shown id (rows ``state_of``, columns in the shown order)."""
        real = observation_features(state_table(levels), levels).astype(np.uint8)
        return real[state_of][:, self.column_of]

    def real_columns(self, weight: np.ndarray) -> np.ndarray:
        """A first layer's ``(out, D)`` weight on shown columns as the same map of the real features."""
        return weight[:, self.column]


class ServedShadowGrid(ServedEnvironment):
    """The pipeline check's coverage batch in the grader, served with secret goals, columns and ids.

    Args:
        seed: the check's seed (the batch's generator derives from it).
        td_steps, distill_steps: batched steps the child must take (phase 1, distillation).
        secret: the :class:`Secret` (default: drawn from :meth:`secret_rng` on the first request or
            for the verdict). Tests pass one.
    """

    def __init__(self, seed: int, *, td_steps: int = TD_STEPS, distill_steps: int = DISTILL_STEPS,
                 secret: Secret | None = None):
        super().__init__()
        self.seed = int(seed)
        self.required = int(td_steps) + int(distill_steps)
        """batched steps the run must take before it commits"""
        self.secret = secret
        self.env: ShadowGridBatch | None = None
        self.resets = self.steps = self.tables = 0
        self.committed: dict | None = None
        """the phase-1 networks the child committed (decoded, in the shown columns)"""

    def _ready(self) -> Secret:
        if self.secret is None:
            self.secret = Secret.draw(self.secret_rng())
        if self.env is None:
            goals = np.array([int(cell_index(*g)) for g in self.secret.goals])
            self.env = ShadowGridBatch(NUM_ENVS, np.random.default_rng([ENV_STREAM, self.seed]), levels=LEVELS,
                                       goal_cells=goals[np.arange(NUM_ENVS) % len(goals)],
                                       episode_length=EPISODE_LENGTH, random_start=True)  # fmt: skip
        return self.secret

    # ---- requests -------------------------------------------------------------------------------
    def handle(self, payload: bytes) -> bytes:
        secret = self._ready()
        op, body = payload[:1], payload[1:]
        if op == b"H":
            return np.array([NUM_ENVS, len(secret.goals), EPISODE_LENGTH, LEVELS, self.required], "<i4").tobytes()
        if op in (b"F", b"M"):
            self.tables += 1
            if self.tables > MAX_TABLES:
                raise Refused(f"more than {MAX_TABLES} requests for the grid's tables")
            if op == b"F":
                return secret.shown_features(secret.state_of).tobytes()
            return self._model(secret)
        if op == b"R":
            if self.resets or self.steps:
                raise Refused("reset() starts the batch once; episodes restart by themselves after step()")
            self.resets += 1
            return secret.label[self.env.reset()].astype("<i2").tobytes()
        if op == b"S":
            return self._step(secret, body)
        if op == b"C":
            return self._commit(body)
        raise Refused(f"unknown request {op!r}")

    def _step(self, secret: Secret, body: bytes) -> bytes:
        env = self.env
        if not self.resets:
            raise Refused("step() before reset()")
        if self.committed is not None:
            raise Refused("step() after the phase-1 networks were committed")
        if self.steps >= self.required:
            raise Refused(f"more than {self.required} batched steps (phase 1 and distillation at the grading budget)")
        if len(body) != env.n:
            raise Refused(f"step() needs one action per environment ({env.n}), got {len(body)}")
        actions = np.frombuffer(body, dtype=np.uint8).astype(np.int64)
        if actions.max(initial=0) >= N_ACTIONS:
            raise Refused(f"actions must be integers in 0..{N_ACTIONS - 1}")
        nxt, reward, terminated, truncated = env.step(actions)
        self.steps += 1
        shown = secret.label[nxt].astype("<i2").tobytes()  # before end_episodes, which restarts in place
        env.end_episodes(terminated | truncated)  # the environment ends its episodes, not the learner
        return b"".join((shown, reward.astype("<f8").tobytes(), terminated.astype(np.uint8).tobytes(),
                         truncated.astype(np.uint8).tobytes(), secret.label[env.state].astype("<i2").tobytes()))

    def _commit(self, body: bytes) -> bytes:
        if self.committed is not None:
            raise Refused("the phase-1 networks are committed once")
        if self.steps < self.required:
            raise Refused(f"the phase-1 networks were committed after {self.steps} of the {self.required} "
                          "batched steps of phase 1 and distillation")
        try:
            nets = wire.loads_untrusted(body, max_items=200_000)
        except (ValueError, UnicodeDecodeError) as err:
            raise Refused(f"a malformed commit of the phase-1 networks ({err})") from None
        if not (isinstance(nets, dict) and all(isinstance(nets.get(k), dict) for k in ("value_net", "distilled"))):
            raise Refused("a commit holds the value network's and the distilled network's state dicts")
        self.committed = {k: {str(n): np.asarray(v, dtype=np.float64) for n, v in nets[k].items()
                              if isinstance(v, np.ndarray)} for k in ("value_net", "distilled")}  # fmt: skip
        return b""

    def _model(self, secret: Secret) -> bytes:
        if self.committed is None:
            raise Refused("the grid's model is handed out after the phase-1 networks are committed")
        label, state_of = secret.model_label, secret.model_state_of
        nxt = label[transition_table(LEVELS)[state_of]]  # row i: the shown next ids of the state shown as i
        start = int(label[start_state(LEVELS)])
        header = np.array([len(nxt), N_ACTIONS, feature_dim(LEVELS), start], "<i4").tobytes()
        return header + nxt.astype("<i2").tobytes() + secret.shown_features(state_of).tobytes()

    # ---- the verdict ----------------------------------------------------------------------------
    def shortfall(self) -> str | None:
        if not self.steps:
            return ("your features.train() returned without taking a single step in the grader's shadow grid, so "
                    "its networks were not learned there: train() must step the batch that make_task_batch(config, "
                    "rng) builds (the given loop does)")  # fmt: skip
        if self.steps < self.required:
            return (f"your features.train() returned after {self.steps} of the {self.required} batched steps it had "
                    "to take in the grader's shadow grid (phase 1 and distillation): its networks do not count; run "
                    "the given loop")  # fmt: skip
        if self.committed is None:
            return "the phase-1 networks never reached the grader (the check hands them over after features.train())"
        return None

    def restore(self, grade: Grade, out: Any) -> Any:
        """The committed phase-1 networks and the returned discriminators, mapped back to the real input
        columns, with the grader's own goals (what does not fit is left for the metrics, which name it)."""
        secret = self._ready()
        if not (isinstance(out, dict) and all(isinstance(out.get(k), dict) for k in ("divrs", "diayn"))):
            grade.fail("the check's probe returned no discriminators for DIVRS and DIAYN")
        nets = {**(self.committed or {}), "divrs": out["divrs"], "diayn": out["diayn"]}
        restored: dict[str, Any] = {"goals": [v for g in secret.goals for v in g]}
        for key, weights in nets.items():
            # numeric arrays only: anything else in a state dict is missing to the metrics, which say so
            weights = {str(k): np.asarray(v, dtype=np.float64) for k, v in weights.items()
                       if isinstance(v, np.ndarray) and v.dtype.kind in "biuf"}  # fmt: skip
            prefix = FIRST_LAYERS.get(key)
            layers = sorted(int(k.split(".")[1]) for k in weights
                            if prefix and k.startswith(prefix + ".") and k.endswith(".weight")
                            and k.split(".")[1].isdigit())  # fmt: skip
            if layers:
                first = f"{prefix}.{layers[0]}.weight"
                w = np.asarray(weights[first])
                if w.ndim == 2 and w.shape[1] == len(secret.column):
                    weights[first] = secret.real_columns(w)
            restored[key] = weights
        return restored


def served_shadow_grid(seed: int) -> ServedShadowGrid:
    """A learning check's ``environment``: the coverage batch of the pipeline check for ``seed``."""
    return ServedShadowGrid(seed)

