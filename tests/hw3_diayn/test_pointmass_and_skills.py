"""PointMass-v0 (dynamics, tasks, checker), the skill wrapper, and hw3's given helpers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse.envs.pointmass import PointMassEnv
from rlcourse.wrappers import SkillWrapper, one_hot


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


def test_skill_wrapper_appends_one_hot_and_resamples():
    env = SkillWrapper(gym.make("rlcourse/PointMass-v0", max_episode_steps=3), 5)
    assert env.observation_space.shape == (7,)
    check_env(env.unwrapped, skip_render_check=True)
    skills = []
    for ep in range(400):
        obs, info = env.reset(seed=ep)
        np.testing.assert_array_equal(obs[2:], one_hot(info["skill"], 5))
        obs, _, _, _, info2 = env.step(env.action_space.sample())
        assert info2["skill"] == info["skill"]
        np.testing.assert_array_equal(obs[2:], one_hot(info["skill"], 5))
        skills.append(info["skill"])
    counts = np.bincount(skills, minlength=5)
    assert counts.min() > 50, counts  # 80 expected per skill
    # same seed, same skill; options fix it
    assert env.reset(seed=7)[1]["skill"] == env.reset(seed=7)[1]["skill"]
    assert env.reset(seed=7, options={"skill": 3})[1]["skill"] == 3
    with pytest.raises(ValueError):
        env.reset(options={"skill": 5})


def test_skill_wrapper_prior_and_continuing_episodes():
    env = SkillWrapper(gym.make("rlcourse/PointMass-v0", max_episode_steps=2), 3, prior=[0.0, 0.0, 1.0])
    env.reset(seed=0)
    for _ in range(20):  # unseeded resets keep drawing from the same stream
        assert env.reset()[1]["skill"] == 2
    with pytest.raises(ValueError):
        SkillWrapper(gym.make("rlcourse/PointMass-v0"), 3, prior=[0.5, 0.5, 0.5])


def test_optimal_goal_return_is_optimal():
    from solutions.hw3_diayn.smerl import optimal_goal_return

    env = PointMassEnv(start_noise=0.0, goal=(0.7, 0.0))
    r_star = optimal_goal_return(np.zeros(2), np.array([0.7, 0.0]), 0.1, 30)
    rng = np.random.default_rng(0)
    for _ in range(20):  # random perturbations of the greedy policy never beat it
        env.reset(seed=0)
        ret = 0.0
        for _ in range(30):
            a = np.clip((np.array([0.7, 0.0]) - env.pos) / 0.1, -1, 1) + rng.normal(0, 0.3, 2)
            ret += env.step(a.astype(np.float32))[1]
        assert ret <= r_star + 1e-9
    assert r_star == pytest.approx(-sum(max(0.7 - 0.1 * t, 0) for t in range(1, 31)))


def test_diayn_smoke_and_xy_prior_config():
    from solutions.hw3_diayn.diayn import DIAYNConfig, disc_dims, make_env, train

    out = train(DIAYNConfig(total_steps=1000, learning_starts=900, batch_size=32, hidden=(16,)))
    row = out["history"][-1]
    assert row["step"] == 1000 and {"disc_loss", "pseudo_reward", "critic_loss"} <= set(row)
    cfg = DIAYNConfig(env_id="HalfCheetah-v5", xy_prior=True, skills=3)
    env = make_env(cfg)
    obs, info = env.reset(seed=0)
    assert obs.shape == (18 + 3,)  # the x position is kept in the observation under the x-y prior
    assert disc_dims(cfg) == (0,)
    assert disc_dims(DIAYNConfig(env_id="Ant-v5", xy_prior=True)) == (0, 1)
    assert disc_dims(DIAYNConfig()) is None


def test_experiment_cli_lists_every_experiment():
    from rlcourse.experiment import build_parser
    from solutions.hw3_diayn.experiment import EXPERIMENTS

    names = {e.name for e in EXPERIMENTS}
    assert names == {"pointmass", "zero_shot", "hierarchy", "smerl", "mujoco"}
    args = build_parser(EXPERIMENTS).parse_args(["pointmass", "--skills", "4", "--hidden", "32", "32"])
    assert args.skills == 4 and args.hidden == [32, 32]
