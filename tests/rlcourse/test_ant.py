"""rlcourse/Ant-v0 and the sparse goal wrapper against Gymnasium's own Ant-v5 and MuJoCo's actuator
model (the registry-wide checks, check_env and determinism, are in test_envs.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rlcourse.envs  # noqa: F401  (registers rlcourse/Ant-v0)
from rlcourse.envs.ant import GEAR, AntEnv, SparseGoal, make_ant
from rlcourse.skills import make_skill_env, xy_dims


def test_reset_matches_gymnasium_ant_v5_with_positions_kept():
    ours = gym.make("rlcourse/Ant-v0")
    theirs = gym.make("Ant-v5", exclude_current_positions_from_observation=False,
                      include_cfrc_ext_in_observation=False)  # fmt: skip
    a, _ = ours.reset(seed=11)
    b, _ = theirs.reset(seed=11)
    assert a.shape == b.shape == (29,)
    assert np.array_equal(a, b)  # the same start: the gear changes the dynamics only
    assert np.array_equal(a[:2], ours.unwrapped.data.qpos[:2])  # x-y first, as rlcourse.skills.XY_DIMS says
    assert xy_dims("rlcourse/Ant-v0") == (0, 1)


def test_the_motors_have_gear_30():
    env = gym.make("rlcourse/Ant-v0")
    env.reset(seed=0)
    assert GEAR == 30.0 and np.all(env.unwrapped.model.actuator_gear[:, 0] == 30.0)
    stock = gym.make("Ant-v5")
    assert np.all(stock.unwrapped.model.actuator_gear[:, 0] == 150.0)  # what Gymnasium ships
    action = np.linspace(-0.9, 0.9, 8).astype(np.float32)
    env.step(action)
    # a MuJoCo motor's torque on its hinge is gear * control
    model, data = env.unwrapped.model, env.unwrapped.data
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    assert np.allclose(data.qfrc_actuator[dofs], 30.0 * action, atol=1e-5)


def test_weaker_motors_move_the_body_less():
    def travel(env_id: str, **kwargs) -> float:
        env = gym.make(env_id, **kwargs)
        env.reset(seed=5)
        rng = np.random.default_rng(5)
        path = 0.0
        for _ in range(100):
            before = env.unwrapped.data.qpos[:2].copy()
            env.step(rng.uniform(-1, 1, 8).astype(np.float32))
            path += float(np.linalg.norm(env.unwrapped.data.qpos[:2] - before))
        return path

    assert travel("rlcourse/Ant-v0") < travel("rlcourse/Ant-v0", gear=150.0)


def test_random_xy_starts_cover_the_square_and_are_seeded():
    env = gym.make("rlcourse/Ant-v0", xy_noise=2.0)
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(200)])
    noise = 0.1  # Ant-v5's reset noise on every position
    assert np.all(np.abs(starts) <= 2.0 + noise)
    assert starts.min(0).max() < -1.5 and starts.max(0).min() > 1.5  # spread over the whole square
    assert np.array_equal(env.reset(seed=7)[0], env.reset(seed=7)[0])
    still = gym.make("rlcourse/Ant-v0")
    assert np.all(np.abs(np.array([still.reset(seed=s)[0][:2] for s in range(20)])) <= noise)


def test_sparse_goal_pays_once_and_ends_the_episode():
    env = make_ant(goal=(0.0, 0.0), goal_radius=1.0, episode_length=30)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(8, np.float32))
    assert reward == 1.0 and terminated and not truncated and info["goal_reached"]
    assert np.isclose(info["goal_distance"], np.linalg.norm(env.unwrapped.data.qpos[:2]))
    far = make_ant(goal=(5.0, 5.0), episode_length=30)
    far.reset(seed=0)
    rewards, ends = [], []
    for _ in range(30):
        _, r, term, trunc, info = far.step(np.zeros(8, np.float32))
        rewards.append(r)
        ends.append((term, trunc))
        if term or trunc:
            break
    assert sum(rewards) == 0.0 and ends[-1] == (False, True) and len(rewards) == 30  # the time limit
    assert not info["goal_reached"] and info["goal_distance"] > 6.0


def test_sparse_goal_passes_the_body_termination_on_with_no_reward():
    env = SparseGoal(gym.make("rlcourse/Ant-v0", healthy_z_range=(5.0, 6.0)), goal=(4.0, 0.0))  # always unhealthy
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(8, np.float32))
    assert terminated and reward == 0.0 and not info["goal_reached"]


@pytest.mark.parametrize("kwargs", [{"goal": (1.0,)}, {"goal": (np.nan, 0.0)}, {"goal": (0.0, 0.0), "radius": 0.0}])
def test_sparse_goal_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        SparseGoal(gym.make("rlcourse/Ant-v0"), **kwargs)


@pytest.mark.parametrize("kwargs", [{"gear": 0.0}, {"xy_noise": -1.0}])
def test_ant_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        AntEnv(**kwargs)


def test_skill_wrapper_on_the_ant():
    env = make_skill_env("rlcourse/Ant-v0", 4, episode_length=5, keep_xy=True, env_kwargs={"xy_noise": 1.0})
    obs, info = env.reset(seed=3, options={"skill": 2})
    assert obs.shape == (29 + 4,) and obs[29 + 2] == 1.0 and info["skill"] == 2
    assert np.allclose(obs[:2], env.unwrapped.data.qpos[:2], atol=1e-6)  # the wrapper's float32
