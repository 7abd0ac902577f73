"""A small tabular gridworld with an explicit model (``P[s, a, s']`` and ``R[s, a]``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

DEFAULT_LAYOUT = """
#######
#.....#
#.....#
#..#..#
#..#..#
#..#.G#
#######
"""

# (row, col) moves: up, right, down, left, stay
MOVES = np.array([(-1, 0), (0, 1), (1, 0), (0, -1), (0, 0)])
ACTION_NAMES = ("up", "right", "down", "left", "stay")


class GridWorldEnv(gym.Env):
    """A gridworld of free cells and walls, with an optional goal and slippery moves.

    ## Description
    The agent moves between the free cells of a grid drawn as text (``#`` wall, ``.`` free,
    ``G`` goal, ``S`` start). Its model is available in closed form, which is what the tabular
    assignments need: ``transition_matrix()`` returns ``P[s, a, s']`` and ``reward_matrix()``
    returns ``R[s, a]`` (expected reward), so dynamic programming (soft value iteration,
    empowerment by Blahut-Arimoto) and sample-based learning can be compared exactly.

    ## Action Space
    ``Discrete(5)`` (``Discrete(4)``, without stay, with ``stay_action=False``); ``MOVES[a]`` is the
    (row, column) displacement of action ``a``:

    ======  =====  ========
    action  name   MOVES[a]
    ======  =====  ========
    0       up     (-1, 0)
    1       right  (0, 1)
    2       down   (1, 0)
    3       left   (0, -1)
    4       stay   (0, 0)
    ======  =====  ========

    A move into a wall leaves the agent where it is. With probability
    ``slip`` the intended move is replaced by a uniformly random action (any of them).

    ## Observation Space
    ``Discrete(n_states)``: the index of the agent's free cell, in row-major order of the layout
    (``cells[i]`` is its ``(row, col)``).

    ## Rewards
    ``goal_reward`` (default 1) on entering the goal cell, ``step_reward`` (default 0) on every
    other step.

    ## Starting State
    The ``S`` cell if the layout has one, else a uniformly random free cell other than the goal.

    ## Episode End
    Terminates on entering the goal (if there is one); truncation is left to the ``TimeLimit``
    wrapper of the registered id (100 steps).

    ## Arguments
    ``layout`` (str, default a 5x5 room split by a wall), ``slip`` (float in [0, 1], default 0),
    ``stay_action`` (bool, default True), ``goal_reward`` (float, 1.0), ``step_reward`` (float, 0.0),
    ``render_mode`` (``"ansi"`` or None).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        layout: str = DEFAULT_LAYOUT,
        slip: float = 0.0,
        stay_action: bool = True,
        goal_reward: float = 1.0,
        step_reward: float = 0.0,
        render_mode: str | None = None,
    ):
        if not 0.0 <= slip <= 1.0:
            raise ValueError(f"slip must be in [0, 1], got {slip}")
        rows = [r for r in layout.strip("\n").splitlines() if r.strip()]
        if len({len(r) for r in rows}) != 1:
            raise ValueError("every layout row must have the same length")
        self.grid = np.array([list(r) for r in rows])
        self.cells = [tuple(rc) for rc in np.argwhere(self.grid != "#")]
        self.index = {rc: i for i, rc in enumerate(self.cells)}
        self.n_states = len(self.cells)
        self.n_actions = 5 if stay_action else 4
        self.slip = float(slip)
        self.goal_reward, self.step_reward = float(goal_reward), float(step_reward)
        goals = [self.index[tuple(rc)] for rc in np.argwhere(self.grid == "G")]
        starts = [self.index[tuple(rc)] for rc in np.argwhere(self.grid == "S")]
        self.goal: int | None = goals[0] if goals else None
        self.start: int | None = starts[0] if starts else None
        self.observation_space = spaces.Discrete(self.n_states)
        self.action_space = spaces.Discrete(self.n_actions)
        self.render_mode = render_mode
        self._P = self._build_transitions()
        self.state = 0

    def _next_cell(self, s: int, a: int) -> int:
        r, c = self.cells[s]
        dr, dc = MOVES[a]
        nxt = (r + dr, c + dc)
        return self.index.get(nxt, s)

    def _build_transitions(self) -> np.ndarray:
        S, A = self.n_states, self.n_actions
        det = np.zeros((S, A, S))
        for s in range(S):
            for a in range(A):
                det[s, a, self._next_cell(s, a)] = 1.0
        P = (1 - self.slip) * det + self.slip * det.mean(axis=1, keepdims=True)
        if self.goal is not None:  # the goal is absorbing in the model (the episode ends there)
            P[self.goal] = 0.0
            P[self.goal, :, self.goal] = 1.0
        return P

    def transition_matrix(self) -> np.ndarray:
        """``P[s, a, s']``, shape (S, A, S); rows sum to 1; the goal is absorbing."""
        return self._P.copy()

    def reward_matrix(self) -> np.ndarray:
        """Expected reward ``R[s, a]``, shape (S, A); 0 in the absorbing goal."""
        R = np.full((self.n_states, self.n_actions), self.step_reward)
        if self.goal is not None:
            R += (self.goal_reward - self.step_reward) * self._P[:, :, self.goal]
            R[self.goal] = 0.0
        return R

    def terminal_mask(self) -> np.ndarray:
        """Boolean (S,): states where an episode has ended."""
        mask = np.zeros(self.n_states, dtype=bool)
        if self.goal is not None:
            mask[self.goal] = True
        return mask

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.start is not None:
            self.state = self.start
        else:
            choices = [s for s in range(self.n_states) if s != self.goal]
            self.state = int(self.np_random.choice(choices))
        return self.state, {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}")
        a = int(action)
        if self.slip > 0 and self.np_random.random() < self.slip:
            a = int(self.np_random.integers(self.n_actions))
        self.state = self._next_cell(self.state, a)
        terminated = self.goal is not None and self.state == self.goal
        reward = self.goal_reward if terminated else self.step_reward
        return self.state, reward, terminated, False, {}

    def render(self):
        grid = self.grid.copy()
        r, c = self.cells[self.state]
        grid[r, c] = "A"
        text = "\n".join("".join(row) for row in grid)
        if self.render_mode == "ansi":
            return text
        return None

    def value_image(self, values: np.ndarray) -> np.ndarray:
        """Per-state values laid out on the grid (walls NaN), for ``imshow``."""
        img = np.full(self.grid.shape, np.nan)
        for i, (r, c) in enumerate(self.cells):
            img[r, c] = values[i]
        return img
