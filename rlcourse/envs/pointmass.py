"""PointMass-v0: a point in a bounded 2-D arena driven by velocity commands (pure numpy, fast).

Made for minute-scale skill discovery (DIAYN and its successors): the state is the x-y position,
so discovered skills can be drawn as x-y traces (:func:`rlcourse.plotting.plot_traces`).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class PointMassEnv(gym.Env):
    """A point mass in the square arena ``[-size, size]^2``, moved by velocity commands.

    ## Description
    Each step the point moves by ``max_speed * action`` and is clipped to the arena (it slides
    along the walls). Without a task the reward is zero: the environment exists to learn skills
    without reward. Optional tasks reuse the same dynamics: reach one ``goal`` (dense or sparse
    reward) or visit ``waypoints`` in order (sparse, for hierarchical use of skills).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the velocity command (vx, vy) as a fraction of ``max_speed``.
    Actions outside the box are clipped.

    ## Observation Space
    ``Box(-size, size, (2,), float32)``: the position (x, y). With ``waypoints`` the observation
    is ``(x, y, e_0, ..., e_n)`` where ``e`` one-hot encodes how many waypoints were reached so far
    (n = number of waypoints), so the task is Markov.

    ## Rewards
    - no task: 0 every step.
    - ``goal`` with ``sparse=False``: ``-||p - goal||`` every step; with ``sparse=True``: 1 on the
      step the point comes within ``goal_radius`` of the goal (the episode then terminates), else 0.
    - ``waypoints``: 1 each time the point comes within ``goal_radius`` of the next waypoint.

    ## Starting State
    ``start`` (default the origin) plus uniform noise in ``[-start_noise, start_noise]^2``.

    ## Episode End
    Terminates when a sparse goal or the last waypoint is reached; otherwise only the time limit
    truncates it (100 steps for ``rlcourse/PointMass-v0``; pass ``max_episode_steps`` to change it).

    ## Arguments
    - ``size`` (1.0): half-width of the arena.
    - ``max_speed`` (0.1): displacement per step at full action.
    - ``start`` ((0, 0)) and ``start_noise`` (0.01): the starting position and its jitter.
    - ``goal`` (None): a goal position for the reaching task.
    - ``sparse`` (False): sparse goal reward instead of the negative distance.
    - ``goal_radius`` (0.1): how close counts as reaching a goal or waypoint.
    - ``waypoints`` (None): a sequence of positions to visit in order.
    - ``render_mode`` (None or "rgb_array"): a small top-down image with the path so far.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        size: float = 1.0,
        max_speed: float = 0.1,
        start: Sequence[float] = (0.0, 0.0),
        start_noise: float = 0.01,
        goal: Sequence[float] | None = None,
        sparse: bool = False,
        goal_radius: float = 0.1,
        waypoints: Sequence[Sequence[float]] | None = None,
        render_mode: str | None = None,
    ):
        if goal is not None and waypoints is not None:
            raise ValueError("give a goal or waypoints, not both")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.size, self.max_speed = float(size), float(max_speed)
        self.start = np.asarray(start, dtype=np.float64)
        self.start_noise = float(start_noise)
        self.goal = None if goal is None else np.asarray(goal, dtype=np.float64)
        self.sparse = bool(sparse)
        self.goal_radius = float(goal_radius)
        self.waypoints = None if waypoints is None else np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        self.render_mode = render_mode
        n_extra = 0 if self.waypoints is None else len(self.waypoints) + 1
        low = np.concatenate([np.full(2, -self.size), np.zeros(n_extra)]).astype(np.float32)
        high = np.concatenate([np.full(2, self.size), np.ones(n_extra)]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.pos = np.zeros(2)
        self.reached = 0
        self._path: list[np.ndarray] = []

    def _obs(self) -> np.ndarray:
        if self.waypoints is None:
            return self.pos.astype(np.float32)
        stage = np.zeros(len(self.waypoints) + 1, dtype=np.float32)
        stage[self.reached] = 1.0
        return np.concatenate([self.pos.astype(np.float32), stage])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        noise = self.np_random.uniform(-self.start_noise, self.start_noise, size=2)
        self.pos = np.clip(self.start + noise, -self.size, self.size)
        self.reached = 0
        self._path = [self.pos.copy()]
        return self._obs(), {"position": self.pos.copy()}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self.pos = np.clip(self.pos + self.max_speed * a, -self.size, self.size)
        self._path.append(self.pos.copy())
        reward, terminated = 0.0, False
        if self.goal is not None:
            dist = float(np.linalg.norm(self.pos - self.goal))
            if self.sparse:
                terminated = dist <= self.goal_radius
                reward = float(terminated)
            else:
                reward = -dist
        elif self.waypoints is not None:
            if np.linalg.norm(self.pos - self.waypoints[self.reached]) <= self.goal_radius:
                self.reached += 1
                reward = 1.0
                terminated = self.reached == len(self.waypoints)
        info = {"position": self.pos.copy(), "waypoints_reached": self.reached}
        return self._obs(), reward, terminated, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        n = 64
        img = np.full((n, n, 3), 255, dtype=np.uint8)

        def pix(p: np.ndarray) -> tuple[int, int]:
            c = np.clip(((p + self.size) / (2 * self.size) * (n - 1)).round().astype(int), 0, n - 1)
            return n - 1 - c[1], c[0]  # row (y up), column

        targets = [] if self.goal is None else [self.goal]
        targets += [] if self.waypoints is None else list(self.waypoints)
        for t in targets:
            r, c = pix(t)
            img[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = (40, 160, 40)
        for p in self._path:
            img[pix(p)] = (120, 120, 220)
        r, c = pix(self.pos)
        img[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = (200, 30, 30)
        return img

