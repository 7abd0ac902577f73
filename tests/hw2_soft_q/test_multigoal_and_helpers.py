"""MultiGoal-v0 against its documented constants, and the given helpers of hw2_soft_q."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse.envs.multigoal import GOALS, MultiGoalEnv


def test_multigoal_reward_matches_the_documented_formula():
    env = MultiGoalEnv()
    env.reset(seed=0, options={"position": (0.0, 0.0)})
    obs, r, term, trunc, info = env.step(np.array([0.5, -0.2], dtype=np.float32))
    a = np.array([0.5, -0.2])
    pos = a
    expected = -30 * a @ a - np.min(((pos - GOALS) ** 2).sum(1))
    assert np.allclose(obs, pos, atol=1e-6)
    assert r == pytest.approx(expected, rel=1e-6)
    assert not term and not trunc and info["goal"] == -1


def test_multigoal_actions_are_clipped_and_goal_ends_the_episode():
    env = MultiGoalEnv()
    env.reset(seed=0, options={"position": (3.5, 0.0)})
    obs, r, term, _, info = env.step(np.array([3.0, 0.0], dtype=np.float32))  # clipped to (1, 0)
    assert np.allclose(obs, [4.5, 0.0])
    assert term and info["goal"] == 0
    assert r == pytest.approx(-30 * 1.0 - 0.25 + 10.0)
    env.reset(seed=0, options={"position": (0.0, -4.2)})
    *_, term, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert term and info["goal"] == 3


def test_multigoal_start_and_time_limit():
    env = gym.make("rlcourse/MultiGoal-v0")
    starts = np.array([env.reset(seed=s)[0] for s in range(200)])
    assert np.abs(starts.mean(0)).max() < 0.03 and np.allclose(starts.std(0), 0.1, atol=0.02)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        *_, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
        steps += 1
        done = term or trunc
    assert steps == 30 and trunc and not term


def test_reward_landscape_is_minus_squared_distance():
    env = MultiGoalEnv()
    pts = np.array([[0.0, 0.0], [5.0, 0.0], [1.0, 1.0]])
    assert np.allclose(env.reward_landscape(pts), [-25.0, 0.0, -(16 + 1)])


def test_tabular_model_ends_episodes_at_the_goal():
    from solutions.hw2_soft_q.soft_q import TabularSoftQConfig, make_env, tabular_model

    env = make_env(TabularSoftQConfig())
    P, R = tabular_model(env)
    goal = np.flatnonzero(env.unwrapped.terminal_mask())
    assert P[:, :, goal].sum() == 0 and np.all(P.sum(-1) <= 1 + 1e-12)
    into_goal = env.unwrapped.transition_matrix()[:, :, goal].sum(-1)
    assert np.allclose(P.sum(-1), 1.0 - into_goal)  # the missing mass is exactly the termination probability


def test_hard_value_iteration_matches_brute_force_policy_enumeration():
    from itertools import product

    from solutions.hw2_soft_q.soft_q import hard_value_iteration

    rng = np.random.default_rng(0)
    P = rng.dirichlet(np.ones(3), size=(3, 2)) * 0.9
    R = rng.normal(size=(3, 2))
    best = None
    for pol in product(range(2), repeat=3):  # every deterministic policy, evaluated exactly
        idx = np.arange(3), np.array(pol)
        v = np.linalg.solve(np.eye(3) - 0.8 * P[idx], R[idx])
        best = v if best is None else np.maximum(best, v)
    _, v = hard_value_iteration(P, R, 0.8)
    assert np.allclose(v, best, atol=1e-8)


def test_soft_dqn_train_is_deterministic():
    from solutions.hw2_soft_q.soft_dqn import SoftDQNConfig, train

    cfg = SoftDQNConfig(total_steps=400, learning_starts=100, eval_episodes=1, hidden=(16,))
    a, b = train(cfg), train(cfg)
    assert a["curve"]["episode_return"] == b["curve"]["episode_return"] and a["losses"] == b["losses"]
    assert a["eval_returns"] == b["eval_returns"]


def test_sql_networks_and_sampler_step_shapes():
    from solutions.hw2_soft_q.sql_svgd import QNetwork, Sampler, SQLConfig, svgd_sampler_step

    torch.manual_seed(0)
    q, f = QNetwork(2, 2, (16,)), Sampler(2, 2, (16,))
    obs = torch.randn(5, 2)
    acts = f(obs, 7)
    assert acts.shape == (5, 7, 2) and acts.abs().max() <= 1
    assert q(obs[:, None, :], acts).shape == (5, 7)
    loss, particles = svgd_sampler_step(q, f, obs, SQLConfig(kernel_particles=8))
    assert loss.ndim == 0 and particles.shape == (5, 8, 2)
    loss.backward()
    assert all(p.grad is not None for p in f.parameters())
