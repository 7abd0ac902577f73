"""MuJoCo Reacher as a goal-conditioned task with a sparse reward (a small Fetch-style goal env)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv


class GoalReacherEnv(gym.Env):
    """Move the fingertip of a two-link arm to within ``distance_threshold`` of a goal.

    ## Description
    Gymnasium's MuJoCo ``Reacher-v5`` (a planar arm with links of 0.1 and 0.11) recast in the
    goal-conditioned layout of the robotics tasks of Plappert et al. (2018): the goal is a
    point in the plane, the reward only says whether the fingertip is close to it. The
    ``observation`` holds no trace of the goal (no target position, no fingertip-minus-target
    vector), so a goal replaced by hindsight relabelling never contradicts the observation.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: torques at the shoulder and the elbow (as in ``Reacher-v5``).

    ## Observation Space
    A ``Dict``:

    | key             | shape | meaning                                                    |
    |-----------------|-------|------------------------------------------------------------|
    | `observation`   | (6,)  | cos and sin of the two joint angles, two joint velocities |
    | `achieved_goal` | (2,)  | fingertip x-y                                              |
    | `desired_goal`  | (2,)  | goal x-y                                                   |

    All float64.

    ## Rewards
    ``0`` when ``||achieved_goal - desired_goal|| <= distance_threshold`` after the step, ``-1``
    otherwise; ``compute_reward(achieved_goal, desired_goal, info)`` gives the same values for
    batches of goals with any leading shape.

    ## Starting State
    As in ``Reacher-v5``: joint angles uniform in ``[-0.1, 0.1]``, velocities in
    ``[-0.005, 0.005]``, the goal uniform on the disc of radius 0.2 (every such point is
    reachable: the fingertip covers the annulus of radii 0.01 to 0.21).

    ## Episode End
    Never terminates: the task is to reach the goal *and stay there*, and ``info["is_success"]``
    at the last step is the episode's success. ``gymnasium.make`` truncates after 50 steps.

    ## Arguments
    ``gymnasium.make("rlcourse/GoalReacher-v0", distance_threshold=0.05)``; no render modes (the
    course runs headless; ``Reacher-v5`` renders the same arm).
    """

    # No render modes: the course runs headless (use ``Reacher-v5`` itself to watch the arm).
    metadata = {"render_modes": [], "render_fps": 50}

    def __init__(self, distance_threshold: float = 0.05, render_mode: str | None = None):
        if distance_threshold <= 0:
            raise ValueError(f"distance_threshold must be positive, got {distance_threshold}")
        if render_mode is not None:
            raise ValueError(f"GoalReacher-v0 has no render modes, got render_mode={render_mode!r}")
        self.distance_threshold = float(distance_threshold)
        self.render_mode = None
        self._reacher = ReacherEnv()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64),
             "achieved_goal": spaces.Box(-0.25, 0.25, shape=(2,), dtype=np.float64),
             "desired_goal": spaces.Box(-0.25, 0.25, shape=(2,), dtype=np.float64)}
        )

    # ---- goal-conditioned interface (vectorized) ----
    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """Rewards for goals of shape ``(..., 2)``: ``0.0`` within the threshold, else ``-1.0``.

        Returns a float32 array of shape ``(...)`` (0-d for single goals).
        """
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(d > self.distance_threshold).astype(np.float32)

    def compute_terminated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """Always false: reaching the goal does not end the episode (shape ``(...)``)."""
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def _obs(self) -> dict[str, np.ndarray]:
        data = self._reacher.data
        theta = data.qpos[:2]
        return {
            "observation": np.concatenate([np.cos(theta), np.sin(theta), data.qvel[:2]]).astype(np.float64),
            "achieved_goal": self._reacher.get_body_com("fingertip")[:2].astype(np.float64),
            "desired_goal": data.qpos[2:4].astype(np.float64),
        }

    def _success(self, obs: dict[str, np.ndarray]) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) <= self.distance_threshold)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # The arm's and the goal's randomness come from this env's generator (one source of randomness).
        self._reacher.np_random = self.np_random
        self._reacher.reset()
        obs = self._obs()
        return obs, {"is_success": self._success(obs)}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._reacher.do_simulation(action, self._reacher.frame_skip)
        obs = self._obs()
        success = self._success(obs)
        return obs, (0.0 if success else -1.0), False, False, {"is_success": success}

    def render(self) -> None:
        return None

    def close(self) -> None:
        self._reacher.close()
