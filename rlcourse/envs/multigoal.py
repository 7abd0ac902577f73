"""The multi-goal point environment of Haarnoja et al. (2017), Section 5.1 ("Didactic example")."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

GOALS = np.array([[5.0, 0.0], [-5.0, 0.0], [0.0, 5.0], [0.0, -5.0]])
"""goal positions, in the order ``goal_fractions`` reports them: east, west, north, south"""


class MultiGoalEnv(gym.Env):
    """A 2-D point mass that should reach any one of four symmetric goals.

    ## Description
    The didactic task of Haarnoja et al. (2017, Section 5.1, Fig. 1): a point starts near the
    origin and moves by its action each step. Four goals sit at equal distance, so the optimal
    deterministic policy must break the symmetry arbitrarily, whereas the maximum-entropy policy
    keeps all four modes: rollouts from the origin should reach every goal.
    Dynamics: ``x_{t+1} = clip(x_t + clip(a_t, -1, 1), -7, 7)`` (no noise).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the displacement of this step (clipped to the box).

    ## Observation Space
    ``Box(-7, 7, (2,), float32)``: the position ``(x, y)``.

    ## Rewards
    ``r = -action_cost_coeff * ||a||^2 - distance_cost_coeff * min_g ||x_{t+1} - g||^2``, plus
    ``goal_reward`` on the step that ends within ``goal_threshold`` of a goal. Defaults (those of
    the paper's code): ``action_cost_coeff = 30``, ``distance_cost_coeff = 1``,
    ``goal_reward = 10``, ``goal_threshold = 1``. Goals at ``(5, 0)``, ``(-5, 0)``, ``(0, 5)``,
    ``(0, -5)`` (``GOALS``). ``reward_landscape(points)`` evaluates the action-free part.

    ## Starting State
    ``x_0 ~ N(0, init_sigma^2 I)`` clipped to the box, ``init_sigma = 0.1``; ``options={"position": (x, y)}``
    starts at a given point instead.

    ## Episode End
    Terminates when the point is within ``goal_threshold`` of a goal (``info["goal"]`` is then its
    index in ``GOALS``, else -1). The registered id ``rlcourse/MultiGoal-v0`` truncates after 30 steps.

    ## Arguments
    ``gymnasium.make("rlcourse/MultiGoal-v0", goal_reward=10.0, action_cost_coeff=30.0,
    distance_cost_coeff=1.0, goal_threshold=1.0, init_sigma=0.1)``.
    """

    metadata = {"render_modes": ["ansi"]}
    bound = 7.0
    """half-width of the square the point lives in"""

    def __init__(
        self,
        goal_reward: float = 10.0,
        action_cost_coeff: float = 30.0,
        distance_cost_coeff: float = 1.0,
        goal_threshold: float = 1.0,
        init_sigma: float = 0.1,
        render_mode: str | None = None,
    ):
        if goal_threshold <= 0 or init_sigma < 0:
            raise ValueError("goal_threshold must be positive and init_sigma non-negative")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.goal_reward = float(goal_reward)
        self.action_cost_coeff = float(action_cost_coeff)
        self.distance_cost_coeff = float(distance_cost_coeff)
        self.goal_threshold = float(goal_threshold)
        self.init_sigma = float(init_sigma)
        self.goals = GOALS.copy()
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-self.bound, self.bound, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._pos = np.zeros(2)

    def goal_distances(self, points: np.ndarray) -> np.ndarray:
        """Distances ``(..., 4)`` from points ``(..., 2)`` to each goal."""
        return np.linalg.norm(np.asarray(points, dtype=np.float64)[..., None, :] - self.goals, axis=-1)

    def reward_landscape(self, points: np.ndarray) -> np.ndarray:
        """``-distance_cost_coeff * min_g ||x - g||^2`` at points ``(..., 2)``: the reward without actions."""
        return -self.distance_cost_coeff * self.goal_distances(points).min(axis=-1) ** 2

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and "position" in options:
            pos = np.asarray(options["position"], dtype=np.float64).reshape(2)
        else:
            pos = self.init_sigma * self.np_random.standard_normal(2)
        self._pos = np.clip(pos, -self.bound, self.bound)
        return self._pos.astype(np.float32), {"goal": -1}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self._pos = np.clip(self._pos + a, -self.bound, self.bound)
        dists = self.goal_distances(self._pos)
        reward = -self.action_cost_coeff * float(a @ a) - self.distance_cost_coeff * float(dists.min()) ** 2
        terminated = bool(dists.min() < self.goal_threshold)
        if terminated:
            reward += self.goal_reward
        info = {"goal": int(dists.argmin()) if terminated else -1}
        return self._pos.astype(np.float32), float(reward), terminated, False, info

    def render(self) -> str | None:
        if self.render_mode == "ansi":
            return f"position ({self._pos[0]:+.2f}, {self._pos[1]:+.2f})"
        return None
