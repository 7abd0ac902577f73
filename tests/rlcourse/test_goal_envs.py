"""BitFlip-v0 and GoalReacher-v0: env checker, determinism, docstrings, and compute_reward against step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)

IDS = ["rlcourse/BitFlip-v0", "rlcourse/GoalReacher-v0"]
SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments")


def _rollout(env_id: str, seed: int, steps: int, **kwargs) -> list:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append((obs, r, term, trunc, info["is_success"]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return bool(np.array_equal(a, b))


@pytest.mark.parametrize("env_id", IDS)
def test_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id):
    a, b = _rollout(env_id, 3, 120), _rollout(env_id, 3, 120)
    assert _equal(a, b)
    assert not _equal(a, _rollout(env_id, 4, 120))


@pytest.mark.parametrize("env_id", IDS)
def test_docstring_sections(env_id):
    doc = gym.make(env_id).unwrapped.__class__.__doc__
    missing = [s for s in SECTIONS if f"## {s}" not in doc]
    assert not missing, f"{env_id} docstring lacks sections {missing}"


@pytest.mark.parametrize("env_id", IDS)
def test_compute_reward_matches_step_single_and_batched(env_id):
    env = gym.make(env_id)
    goal_env = env.unwrapped
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    ags, gs, rs, terms, succ = [], [], [], [], []
    for _ in range(300):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        ags.append(obs["achieved_goal"])
        gs.append(obs["desired_goal"])
        rs.append(r)
        terms.append(term)
        succ.append(info["is_success"])
        single = goal_env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert np.shape(single) == () and float(single) == r
        assert bool(goal_env.compute_terminated(obs["achieved_goal"], obs["desired_goal"], info)) == term
        if term or trunc:
            obs, _ = env.reset()
    ags, gs = np.asarray(ags), np.asarray(gs)
    batched = goal_env.compute_reward(ags, gs, None)
    assert batched.shape == (len(rs),) and batched.dtype == np.float32
    np.testing.assert_array_equal(batched, np.asarray(rs, dtype=np.float32))
    np.testing.assert_array_equal(batched == 0, np.asarray(succ))
    # any leading shape
    assert goal_env.compute_reward(ags.reshape(-1, 3, ags.shape[-1])[:10], gs.reshape(-1, 3, gs.shape[-1])[:10],
                                   None).shape == (10, 3)
    np.testing.assert_array_equal(goal_env.compute_terminated(ags, gs, None), np.asarray(terms))


def test_bitflip_dynamics():
    env = gym.make("rlcourse/BitFlip-v0", n_bits=4)
    obs, _ = env.reset(seed=1)
    assert not np.array_equal(obs["observation"], obs["desired_goal"])
    assert np.array_equal(obs["observation"], obs["achieved_goal"])
    diff = np.flatnonzero(obs["observation"] != obs["desired_goal"])
    for i, bit in enumerate(diff):  # flipping the differing bits solves the episode, the last flip terminates
        obs, r, term, trunc, info = env.step(int(bit))
        assert term == (i == len(diff) - 1) and r == (0.0 if term else -1.0) and not trunc
    assert info["is_success"]
    obs, _ = env.reset(seed=2)
    for _ in range(4):  # four flips of bit 0: success only if the goal differs in bit 0 alone, else truncation
        obs, r, term, trunc, _ = env.step(0)
        if term:
            break
    assert term or trunc


def test_goal_reacher_observation_has_no_goal():
    env = gym.make("rlcourse/GoalReacher-v0")
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (6,) and obs["achieved_goal"].shape == (2,)
    # the same arm state with another goal: the observation must not change (relabelling stays consistent)
    reacher = env.unwrapped._reacher
    qpos, qvel = reacher.data.qpos.copy(), reacher.data.qvel.copy()
    qpos[2:4] = [0.1, -0.1]
    reacher.set_state(qpos, qvel)
    obs2 = env.unwrapped._obs()
    np.testing.assert_allclose(obs2["observation"], obs["observation"])
    np.testing.assert_allclose(obs2["achieved_goal"], obs["achieved_goal"])
    np.testing.assert_allclose(obs2["desired_goal"], [0.1, -0.1])
    assert np.linalg.norm(obs["desired_goal"]) < 0.2
    assert env.spec.max_episode_steps == 50
