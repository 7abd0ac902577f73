"""The shadow grid world of DIVRS (Smith et al., 2022, App. D): a MiniGrid-style room with extra
controllable "shadow" dimensions that no navigation task cares about.

Two simulators share one transition rule, as in :mod:`rlcourse.envs.four_rooms`:

- :class:`ShadowGridEnv`, a Gymnasium environment (``rlcourse/ShadowGrid-v0``), one agent;
- :class:`ShadowGridBatch`, the same dynamics for ``n`` environments at once as numpy arrays
  (per-environment goals, automatic step counters, random or fixed starts).

Beside them, the exact model as tables over the finite state set: :func:`transition_table` (the
next state of every state and action; the dynamics are deterministic), :func:`state_table`
(the observation of every state) and :func:`observation_features` (the one-hot input of every
learner). Exact solvers (soft value iteration, occupancies, mutual informations) and vectorised
learners index these tables instead of stepping Python objects.

The room follows MiniGrid's conventions (Chevalier-Boisvert et al., 2018): a 7 x 7 grid whose
border is wall, free cells at ``x, y`` in 1..5 (``x`` the column, ``y`` the row, growing down),
directions 0 east, 1 south, 2 west, 3 north, actions 0 turn left, 1 turn right, 2 forward.
It is written in numpy rather than on the ``minigrid`` package: a MiniGrid step builds and
renders a partial view through Python objects (tens of microseconds), while the exact table
here has only ``25 * 4 * levels**4`` states (8,100 with 3 levels) and a batched step is one
``take``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

SIZE = 7
"""Side of the room including its walls (free cells have coordinates 1..5)."""
FREE = SIZE - 2
N_CELLS = FREE * FREE
"""25 free cells, numbered row by row: ``cell = (y - 1) * 5 + (x - 1)``."""
N_DIRS = 4
N_SHADOWS = 4
"""One shadow dimension per wall: the one the agent faces is the one it changes."""
N_ACTIONS = 5
ACTION_NAMES = ("left", "right", "forward", "increase", "decrease")
"""0 turn left (counter-clockwise), 1 turn right, 2 forward, 3/4 increase/decrease the shadow faced."""
DIR_NAMES = ("east", "south", "west", "north")
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)
"""``(4, 2)`` (dx, dy) of each direction (MiniGrid's ``DIR_TO_VEC``)."""
START_POS = (3, 3)
START_DIR = 0
CORNERS = {"north-west": (1, 1), "north-east": (5, 1), "south-west": (1, 5), "south-east": (5, 5)}
SOURCE_GOALS = ((1, 1), (5, 1))
"""The two source tasks: reach the north-west or the north-east corner. Adjacent corners, so that
the pair of values identifies both coordinates (opposite corners would see only ``x + y``)."""
DEFAULT_LEVELS = 3
OBS_DIM = 7
"""An observation is ``(x, y, direction, shadow_0, ..., shadow_3)``."""


def cell_index(x, y):
    """The cell number of free position ``(x, y)`` (row by row, 0..24)."""
    return (np.asarray(y) - 1) * FREE + (np.asarray(x) - 1)


def n_states(levels: int = DEFAULT_LEVELS) -> int:
    """``25 * 4 * levels**4``: every position, direction and shadow setting."""
    return N_CELLS * N_DIRS * levels**N_SHADOWS


def states_per_cell(levels: int = DEFAULT_LEVELS) -> int:
    """States sharing one position (all directions and shadow settings): ``4 * levels**4``."""
    return N_DIRS * levels**N_SHADOWS


def encode(obs: np.ndarray, levels: int = DEFAULT_LEVELS) -> np.ndarray:
    """State index of observations ``(..., 7)`` (int): cell-major, then direction, then shadows
    (shadow 0 the most significant digit in base ``levels``)."""
    obs = np.asarray(obs, dtype=np.int64)
    code = obs[..., 3]
    for k in range(1, N_SHADOWS):
        code = code * levels + obs[..., 3 + k]
    return (cell_index(obs[..., 0], obs[..., 1]) * N_DIRS + obs[..., 2]) * levels**N_SHADOWS + code


def state_table(levels: int = DEFAULT_LEVELS) -> np.ndarray:
    """``(S, 7)`` int64: the observation of every state index (the inverse of :func:`encode`)."""
    s = np.arange(n_states(levels))
    out = np.empty((len(s), OBS_DIM), dtype=np.int64)
    rest = s
    for k in reversed(range(N_SHADOWS)):
        out[:, 3 + k] = rest % levels
        rest = rest // levels
    out[:, 2] = rest % N_DIRS
    cell = rest // N_DIRS
    out[:, 0] = cell % FREE + 1
    out[:, 1] = cell // FREE + 1
    return out


def transition_table(levels: int = DEFAULT_LEVELS) -> np.ndarray:
    """``(S, 5)`` int64: the next state of every state and action (the dynamics are deterministic).

    Built for all states at once with array operations, independently of :meth:`ShadowGridEnv.step`
    (the project tests check that the two agree on every state and action).
    """
    obs = state_table(levels)
    nxt = np.repeat(obs[:, None, :], N_ACTIONS, axis=1)
    d = obs[:, 2]
    nxt[:, 0, 2] = (d - 1) % N_DIRS
    nxt[:, 1, 2] = (d + 1) % N_DIRS
    fx, fy = obs[:, 0] + DIR_TO_VEC[d, 0], obs[:, 1] + DIR_TO_VEC[d, 1]
    inside = (fx >= 1) & (fx <= FREE) & (fy >= 1) & (fy <= FREE)
    nxt[:, 2, 0] = np.where(inside, fx, obs[:, 0])
    nxt[:, 2, 1] = np.where(inside, fy, obs[:, 1])
    rows = np.arange(len(obs))
    faced = obs[rows, 3 + d]
    nxt[rows, 3, 3 + d] = np.minimum(faced + 1, levels - 1)
    nxt[rows, 4, 3 + d] = np.maximum(faced - 1, 0)
    return encode(nxt, levels)


def observation_features(obs: np.ndarray, levels: int = DEFAULT_LEVELS) -> np.ndarray:
    """The learners' input: one-hot ``x`` (5), ``y`` (5), direction (4) and each shadow (4 x levels).

    ``obs`` is ``(..., 7)`` int; returns ``(..., 14 + 4 * levels)`` float32. One-hot codes keep every
    feature on the same scale, so no input dimension is favoured by its units.
    """
    obs = np.asarray(obs, dtype=np.int64)
    parts = [
        np.eye(FREE, dtype=np.float32)[obs[..., 0] - 1],
        np.eye(FREE, dtype=np.float32)[obs[..., 1] - 1],
        np.eye(N_DIRS, dtype=np.float32)[obs[..., 2]],
    ]
    parts += [np.eye(levels, dtype=np.float32)[obs[..., 3 + k]] for k in range(N_SHADOWS)]
    return np.concatenate(parts, axis=-1)


def feature_dim(levels: int = DEFAULT_LEVELS) -> int:
    """Length of :func:`observation_features`: ``14 + 4 * levels``."""
    return 2 * FREE + N_DIRS + N_SHADOWS * levels


def start_state(levels: int = DEFAULT_LEVELS) -> int:
    """The fixed start: position (3, 3), facing east, every shadow at the middle level ``levels // 2``."""
    return int(encode(np.array([*START_POS, START_DIR] + [levels // 2] * N_SHADOWS), levels))


def sample_start(goal_cell: np.ndarray, k: np.ndarray, levels: int = DEFAULT_LEVELS) -> np.ndarray:
    """Uniform random starts off the goal cell: ``k`` uniform on ``0..S - 1 - states_per_cell``.

    States are numbered cell by cell, so skipping the goal cell's block of states is one shift.
    ``goal_cell = -1`` (no goal) uses ``k`` uniform on ``0..S - 1`` instead.
    """
    k, goal_cell = np.asarray(k, dtype=np.int64), np.asarray(goal_cell, dtype=np.int64)
    block = states_per_cell(levels)
    return np.where(goal_cell >= 0, k + block * (k >= goal_cell * block), k)


def render_rgb(
    obs: np.ndarray, goal: tuple[int, int] | None, levels: int = DEFAULT_LEVELS, cell: int = 24
) -> np.ndarray:
    """``(7 * cell, 7 * cell, 3)`` uint8 picture: each wall's grey is its shadow level (darker is
    higher), the goal green, the agent a red square with a yellow mark on the side it faces."""
    x, y, d = int(obs[0]), int(obs[1]), int(obs[2])
    img = np.full((SIZE, SIZE, 3), 235, dtype=np.uint8)
    for k, (rows, cols) in enumerate(((slice(None), SIZE - 1), (SIZE - 1, slice(None)), (slice(None), 0),
                                      (0, slice(None)))):
        grey = int(170 - 130 * obs[3 + k] / max(levels - 1, 1))
        img[rows, cols] = (grey, grey, grey)
    if goal is not None:
        img[goal[1], goal[0]] = (60, 170, 60)
    big = np.kron(img, np.ones((cell, cell, 1), dtype=np.uint8))
    big[y * cell + 3 : (y + 1) * cell - 3, x * cell + 3 : (x + 1) * cell - 3] = (210, 50, 50)
    cx, cy = x * cell + cell // 2 + DIR_TO_VEC[d, 0] * cell // 3, y * cell + cell // 2 + DIR_TO_VEC[d, 1] * cell // 3
    big[cy - 2 : cy + 3, cx - 2 : cx + 3] = (250, 220, 40)
    return big


def render_ansi(obs: np.ndarray, goal: tuple[int, int] | None) -> str:
    """Text picture: ``#`` walls, ``G`` goal, the agent as ``> v < ^`` by direction; then the shadows."""
    chars = np.full((SIZE, SIZE), ".", dtype="<U1")
    chars[0, :] = chars[-1, :] = chars[:, 0] = chars[:, -1] = "#"
    if goal is not None:
        chars[goal[1], goal[0]] = "G"
    chars[int(obs[1]), int(obs[0])] = ">v<^"[int(obs[2])]
    shadows = " ".join(f"{DIR_NAMES[k]}={int(obs[3 + k])}" for k in range(N_SHADOWS))
    return "\n".join("".join(row) for row in chars) + f"\nshadows: {shadows}\n"


class ShadowGridEnv(gym.Env):
    """A 5 x 5 room in which the agent navigates and can also darken or lighten the four walls.

    ## Description
    The 7 x 7 room of MiniGrid's ``Empty`` environment (a wall border around 5 x 5 free cells)
    with four added *shadow* dimensions, one per wall, as in the grid world of DIVRS (Smith et
    al., 2022, App. D). Besides turning and moving forward the agent can raise or lower the
    shadow level of the wall it is facing. The shadows are easy to control (one action changes
    one) and irrelevant to every navigation task, the grid-world analogue of an Ant's joint
    angles: skill discovery on raw observations can produce skills that stand still and play
    with the shadows, while skills diverse in value-relevant features move.

    The dynamics are deterministic; :func:`transition_table` holds them for every state.

    ## Action Space
    ``Discrete(5)``: 0 turn left (counter-clockwise), 1 turn right, 2 move forward one cell
    (a wall in front: stay), 3 increase and 4 decrease the level of the shadow the agent faces
    (clipped to ``0..levels - 1``). Facing east changes shadow 0, south 1, west 2, north 3.

    ## Observation Space
    ``MultiDiscrete([5, 5, 4, L, L, L, L], start=[1, 1, 0, 0, 0, 0, 0])`` with ``L = levels``:
    ``(x, y, direction, shadow_0, ..., shadow_3)``, ``x`` the column and ``y`` the row (growing
    south) of the agent, direction 0 east, 1 south, 2 west, 3 north. :func:`encode` maps an
    observation to its state index, :func:`observation_features` to a one-hot float vector.

    ## Rewards
    1 on the step that enters the goal cell (any direction and shadows), 0 otherwise. Without a
    goal (``goal=None``, for skill discovery) the reward is always 0.

    ## Starting State
    Position (3, 3) facing east with every shadow at the middle level ``levels // 2``, or, with
    ``random_start=True`` (the coverage of DIVRS's first phase), a uniformly random state off
    the goal cell.

    ## Episode End
    Terminates when the agent enters the goal cell. ``rlcourse/ShadowGrid-v0`` truncates after
    100 steps (a random walk from the start reaches a source corner in 75 steps on average).

    ## Arguments
    - ``levels`` (3): shadow levels per wall, at least 2.
    - ``goal`` ((1, 1), the north-west corner): the goal cell ``(x, y)``, or None for no task.
      ``reset(options={"goal": ...})`` changes it; ``SOURCE_GOALS`` lists DIVRS's two source tasks.
    - ``random_start`` (False): start each episode in a uniformly random state off the goal.
    - ``render_mode``: ``"ansi"`` (text) or ``"rgb_array"`` (a 168 x 168 picture).
    ``reset(options={"state": s})`` starts from state index ``s``.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 6}

    def __init__(
        self,
        levels: int = DEFAULT_LEVELS,
        goal: tuple[int, int] | None = SOURCE_GOALS[0],
        random_start: bool = False,
        render_mode: str | None = None,
    ):
        if int(levels) < 2:
            raise ValueError(f"levels must be at least 2, got {levels}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.levels = int(levels)
        self.goal = self._check_goal(goal)
        self.random_start = bool(random_start)
        self.render_mode = render_mode
        self.observation_space = spaces.MultiDiscrete(
            [FREE, FREE, N_DIRS] + [self.levels] * N_SHADOWS, start=[1, 1, 0] + [0] * N_SHADOWS, dtype=np.int64
        )
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._table = state_table(self.levels)
        self._obs = self._table[start_state(self.levels)].copy()

    @staticmethod
    def _check_goal(goal) -> tuple[int, int] | None:
        if goal is None:
            return None
        x, y = (int(v) for v in goal)
        if not (1 <= x <= FREE and 1 <= y <= FREE):
            raise ValueError(f"goal must be a free cell (x, y) with 1 <= x, y <= {FREE}, got {goal}")
        return (x, y)

    @property
    def state(self) -> int:
        """The current state index (see :func:`encode`)."""
        return int(encode(self._obs, self.levels))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "goal" in options:
            self.goal = self._check_goal(options["goal"])
        if "state" in options:
            s = int(options["state"])
            if not 0 <= s < n_states(self.levels):
                raise ValueError(f"state must be in [0, {n_states(self.levels)}), got {s}")
        elif self.random_start:
            goal_cell = -1 if self.goal is None else int(cell_index(*self.goal))
            span = n_states(self.levels) - (states_per_cell(self.levels) if goal_cell >= 0 else 0)
            s = int(sample_start(goal_cell, int(self.np_random.integers(span)), self.levels))
        else:
            s = start_state(self.levels)
        self._obs = self._table[s].copy()
        return self._obs.copy(), {"state": s}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}")
        a = int(action)
        x, y, d = (int(v) for v in self._obs[:3])
        if a == 0:
            self._obs[2] = (d + 3) % 4
        elif a == 1:
            self._obs[2] = (d + 1) % 4
        elif a == 2:
            dx, dy = DIR_TO_VEC[d]
            if 1 <= x + dx <= FREE and 1 <= y + dy <= FREE:
                self._obs[0], self._obs[1] = x + dx, y + dy
        elif a == 3:
            self._obs[3 + d] = min(int(self._obs[3 + d]) + 1, self.levels - 1)
        else:
            self._obs[3 + d] = max(int(self._obs[3 + d]) - 1, 0)
        terminated = self.goal is not None and (int(self._obs[0]), int(self._obs[1])) == self.goal
        return self._obs.copy(), float(terminated), bool(terminated), False, {"state": self.state}

    def render(self):
        if self.render_mode == "ansi":
            return render_ansi(self._obs, self.goal)
        if self.render_mode == "rgb_array":
            return render_rgb(self._obs, self.goal, self.levels)
        return None


class ShadowGridBatch:
    """``n`` shadow grid worlds stepped together (the dynamics of :class:`ShadowGridEnv`).

    Each environment has its own state, goal cell (``-1``: none) and step counter. :meth:`step`
    moves all of them by one table lookup; :meth:`end_episodes` starts new episodes where asked.
    With ``n = 1``, the same seed and the same actions, a :class:`ShadowGridEnv` follows the same
    trajectory (both draw one integer per random start), which the project tests check.

    Args:
        n: number of environments.
        rng: the generator all randomness comes from (a ``seed_everything`` generator).
        levels: shadow levels per wall.
        goal_cells: ``(n,)`` int cell numbers (:func:`cell_index`) of each environment's goal, -1 for none
            (default: none).
        episode_length: an episode is truncated after this many steps (not a terminal state: bootstrap).
        random_start: uniformly random starts off the goal cell (else the fixed start).
    """

    def __init__(
        self,
        n: int,
        rng: np.random.Generator,
        *,
        levels: int = DEFAULT_LEVELS,
        goal_cells: np.ndarray | None = None,
        episode_length: int = 100,
        random_start: bool = False,
    ):
        if n < 1 or episode_length < 1 or levels < 2:
            raise ValueError("n and episode_length must be positive and levels at least 2")
        self.n, self.rng, self.levels, self.episode_length = int(n), rng, int(levels), int(episode_length)
        self.random_start = bool(random_start)
        self.next_state = transition_table(self.levels)
        self._next_flat = self.next_state.ravel()
        self.cell_of_state = np.repeat(np.arange(N_CELLS), states_per_cell(self.levels))
        """``(S,)`` the cell number of every state."""
        goal_cells = np.full(self.n, -1) if goal_cells is None else np.asarray(goal_cells, dtype=np.int64)
        if goal_cells.shape != (self.n,) or goal_cells.min() < -1 or goal_cells.max() >= N_CELLS:
            raise ValueError(f"goal_cells must be ({self.n},) cell numbers in [-1, {N_CELLS})")
        self.goal_cells = goal_cells
        self.state = np.zeros(self.n, dtype=np.int64)
        self.t = np.zeros(self.n, dtype=np.int64)

    def _starts(self, idx: np.ndarray) -> np.ndarray:
        if not self.random_start:
            return np.full(len(idx), start_state(self.levels), dtype=np.int64)
        goal = self.goal_cells[idx]
        span = n_states(self.levels) - np.where(goal >= 0, states_per_cell(self.levels), 0)
        return sample_start(goal, self.rng.integers(span), self.levels)

    def reset(self) -> np.ndarray:
        """Start every environment's first episode; returns the ``(n,)`` start states."""
        self.state = self._starts(np.arange(self.n))
        self.t[:] = 0
        return self.state.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Move every environment; returns ``(next_state, reward, terminated, truncated)``, each ``(n,)``."""
        nxt = self._next_flat.take(self.state * N_ACTIONS + np.asarray(actions, dtype=np.int64))
        self.state = nxt
        self.t += 1
        terminated = self.cell_of_state[nxt] == self.goal_cells
        truncated = (self.t >= self.episode_length) & ~terminated
        return nxt, terminated.astype(np.float64), terminated, truncated

    def observation_table(self) -> np.ndarray:
        """``(S, 14 + 4 * levels)`` float32: the learner's input (:func:`observation_features`) of every
        state index :meth:`step` returns. A learner reads it from the environment rather than
        rebuilding it, so an environment that numbers its states or orders its features otherwise
        (the grader's, which relabels them) gives the table that matches its ids."""
        return observation_features(state_table(self.levels), self.levels)

    def end_episodes(self, done: np.ndarray) -> np.ndarray:
        """Start new episodes where ``done``; returns their indices (new states in :attr:`state`)."""
        idx = np.flatnonzero(done)
        if idx.size:
            self.state[idx] = self._starts(idx)
            self.t[idx] = 0
        return idx
