"""PointMass-v0: dynamics, tasks, time limit, rendering (the generic checks are in test_envs.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse.envs.pointmass import PointMassEnv


@pytest.mark.parametrize(
    "kwargs", [{}, {"goal": (0.5, 0.5)}, {"goal": (0.5, 0.5), "sparse": True}, {"waypoints": [(0.3, 0), (0, 0.3)]}]
)
def test_check_env_variants(kwargs):
    check_env(PointMassEnv(**kwargs), skip_render_check=True)


def test_dynamics_velocity_and_walls():
    env = PointMassEnv(start_noise=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, [0, 0])
    obs, r, term, trunc, _ = env.step(np.array([1.0, -0.5], dtype=np.float32))
    np.testing.assert_allclose(obs, [0.1, -0.05], atol=1e-7)
    assert r == 0.0 and not term and not trunc
    for _ in range(30):
        obs, *_ = env.step(np.array([5.0, 0.0], dtype=np.float32))  # clipped action, then the wall
    np.testing.assert_allclose(obs, [1.0, -0.05], atol=1e-6)


def test_goal_and_waypoint_rewards():
    env = PointMassEnv(start_noise=0.0, goal=(0.3, 0.0))
    env.reset(seed=0)
    _, r, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert r == pytest.approx(-0.2)
    env = PointMassEnv(start_noise=0.0, goal=(0.3, 0.0), sparse=True, goal_radius=0.05)
    env.reset(seed=0)
    rewards = [env.step(np.array([1.0, 0.0], dtype=np.float32))[1:3] for _ in range(3)]
    assert rewards == [(0.0, False), (0.0, False), (1.0, True)]
    env = PointMassEnv(start_noise=0.0, waypoints=[(0.2, 0.0), (0.2, 0.2)], goal_radius=0.01)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[2:], [1, 0, 0])
    out = [env.step(np.array(a, dtype=np.float32)) for a in ([1, 0], [1, 0], [0, 1], [0, 1])]
    assert [o[1] for o in out] == [0.0, 1.0, 0.0, 1.0] and out[-1][2]
    np.testing.assert_array_equal(out[1][0][2:], [0, 1, 0])


def test_registered_time_limit_and_render():
    env = gym.make("rlcourse/PointMass-v0", render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(100):
        *_, trunc, _ = env.step(env.action_space.sample())
    assert trunc
    img = env.render()
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
