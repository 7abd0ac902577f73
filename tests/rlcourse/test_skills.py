"""rlcourse.skills: the skill wrapper, skill rollouts, held-out accuracy and spreads, against
direct computations."""

from __future__ import annotations

from functools import partial

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse.skills import (
    Discriminator,
    SkillWrapper,
    evaluate_skills,
    final_spread,
    heldout_accuracy,
    make_skill_env,
    mean_pairwise_distance,
    one_hot,
    rollout_skills,
    xy_dims,
)


def test_discrete_wrapper_appends_one_hot_and_resamples():
    env = SkillWrapper(gym.make("rlcourse/PointMass-v0", max_episode_steps=3), 5)
    assert env.observation_space.shape == (7,)
    check_env(env, skip_render_check=True)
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
    assert env.reset(seed=7)[1]["skill"] == env.reset(seed=7)[1]["skill"]
    assert env.reset(seed=7, options={"skill": 3})[1]["skill"] == 3
    assert env.reset(seed=7, options={"skill": one_hot(2, 5)})[1]["skill"] == 2
    with pytest.raises(ValueError):
        env.reset(options={"skill": 5})


def test_sampler_draws_from_the_envs_generator():
    draws = []
    env = SkillWrapper(gym.make("rlcourse/PointMass-v0", max_episode_steps=2), 3,
                       sampler=lambda rng: draws.append(rng) or 2)  # fmt: skip
    env.reset(seed=0)
    for _ in range(5):  # unseeded resets keep drawing from the same stream
        assert env.reset()[1]["skill"] == 2
    assert all(r is env.unwrapped.np_random for r in draws)
    bad = SkillWrapper(gym.make("rlcourse/PointMass-v0"), 3, sampler=lambda rng: 7)
    with pytest.raises(ValueError, match="discrete skill"):
        bad.reset(seed=0)


def test_continuous_wrapper_appends_z_in_the_box():
    env = SkillWrapper(gym.make("rlcourse/PointMass-v0", max_episode_steps=3), skill_dim=2)
    assert env.observation_space.shape == (4,)
    check_env(env, skip_render_check=True)
    zs = np.array([env.reset(seed=s)[1]["skill"] for s in range(500)])
    assert zs.shape == (500, 2) and zs.min() >= -1 and zs.max() <= 1
    assert abs(zs.mean()) < 0.1 and abs(zs.var() - 1 / 3) < 0.05  # U(-1, 1): mean 0, variance 1/3
    obs, info = env.reset(seed=0, options={"skill": np.array([0.5, -0.25])})
    np.testing.assert_allclose(obs[2:], [0.5, -0.25])
    with pytest.raises(ValueError):
        SkillWrapper(gym.make("rlcourse/PointMass-v0"), 3, skill_dim=2)


def test_make_skill_env_keeps_mujoco_positions_on_request():
    env = make_skill_env("HalfCheetah-v5", 3, keep_xy=True, episode_length=5)
    assert env.reset(seed=0)[0].shape == (18 + 3,)
    assert make_skill_env("HalfCheetah-v5", 3).reset(seed=0)[0].shape == (17 + 3,)
    assert xy_dims("Ant-v5") == (0, 1) and xy_dims("HalfCheetah-v5") == (0,)
    assert xy_dims("rlcourse/PointMass-v0") == (0, 1)


class _Constant:
    """Moves skill z in the direction of angle 2 pi z / K (skill from the one-hot part)."""

    def __init__(self, k: int):
        self.k = k

    def act(self, obs, deterministic=False):
        z = np.asarray(obs)[..., -self.k:].argmax(-1)
        angle = 2 * np.pi * z / self.k
        return np.stack([np.cos(angle), np.sin(angle)], -1).astype(np.float32)


def test_rollout_skills_in_lockstep_equals_one_by_one():
    k = 3
    make = partial(make_skill_env, "rlcourse/PointMass-v0", k, episode_length=7)
    traces = rollout_skills(_Constant(k), make, list(range(k)), episodes=2, seed=5)
    assert [len(t) for t in traces] == [2, 2, 2] and traces[0][0].shape == (8, 2)
    env = make()
    for z in range(k):
        for e in range(2):
            obs, _ = env.reset(seed=5 + 1000 * z + e, options={"skill": z})
            states = [obs[:-k]]
            for _ in range(7):
                obs, *_ = env.step(_Constant(k).act(obs))
                states.append(obs[:-k])
            np.testing.assert_allclose(traces[z][e], np.stack(states))


def test_heldout_accuracy_separable_and_not():
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(4), 50)
    episode = np.tile(np.repeat(np.arange(2), 25), 4)
    centres = np.array([[0, 0], [5, 0], [0, 5], [5, 5]])
    feats = centres[labels] + 0.1 * rng.normal(size=(200, 2))
    assert heldout_accuracy(feats, labels, episode, 4, seed=0) == 1.0
    noise = rng.normal(size=(200, 2))
    assert heldout_accuracy(noise, labels, episode, 4, seed=0) < 0.5  # chance is 0.25
    with pytest.raises(ValueError):
        heldout_accuracy(feats, labels, np.zeros(200, dtype=int), 4, seed=0)


def test_spreads_by_hand():
    assert mean_pairwise_distance(np.array([[0, 0], [3, 4], [0, 8]])) == pytest.approx((5 + 8 + 5) / 3)
    assert mean_pairwise_distance(np.zeros((1, 2))) == 0.0
    traces = [np.array([[0, 0], [1, 0]]), np.array([[0, 0], [-1, 0]])]
    assert final_spread(traces) == pytest.approx(1.0)


def test_evaluate_skills_of_distinct_directions():
    k = 4
    make = partial(make_skill_env, "rlcourse/PointMass-v0", k, episode_length=10)
    ev = evaluate_skills(_Constant(k), make, k, episodes=4, seed=0)
    assert ev["skill_accuracy"] > 0.9
    np.testing.assert_allclose(ev["final_positions"][0], [1.0, 0.0], atol=0.05)
    assert ev["mean_pairwise_final_distance"] > 1.0 and max(ev["final_spread"]) < 0.05


class _Late(_Constant):
    """Stands still for the first ``wait`` steps of every episode, then moves as :class:`_Constant`."""

    def __init__(self, k: int, wait: int):
        super().__init__(k)
        self.wait, self.calls = wait, 0

    def act(self, obs, deterministic=False):
        self.calls += 1  # rollout_skills calls act once per step, all episodes in lockstep
        moving = super().act(obs)
        return moving if self.calls > self.wait else np.zeros_like(moving)


def test_second_half_accuracy_scores_only_where_skills_have_parted():
    """Skills that wait at the start for half of each episode: a fresh classifier cannot tell them apart
    there, so the accuracy over every state stays well below the second half's."""
    k = 4
    make = partial(make_skill_env, "rlcourse/PointMass-v0", k, episode_length=10)
    ev = evaluate_skills(_Late(k, wait=5), make, k, episodes=4, seed=0)
    assert ev["skill_accuracy_second_half"] > 0.9
    assert ev["skill_accuracy"] < ev["skill_accuracy_second_half"] - 0.2


def test_evaluate_skills_with_one_episode_per_skill_has_no_accuracy():
    """One rollout per skill (SMERL's deterministic skills) leaves nothing to hold out."""
    k = 3
    make = partial(make_skill_env, "rlcourse/PointMass-v0", k, episode_length=10)
    ev = evaluate_skills(_Constant(k), make, k, episodes=1, seed=0, deterministic=True)
    assert ev["skill_accuracy"] is None and ev["skill_accuracy_second_half"] is None
    assert len(ev["traces"]) == k and all(len(tz) == 1 for tz in ev["traces"])


def test_discriminator_input_noise_only_when_trained():
    """The noise blurs what the discriminator is fitted to, never the reward it scores: under
    ``no_grad`` (the pseudo-reward) and in eval mode the logits are the clean ones, with gradients
    on they are not, and the noise comes from torch's seeded generator."""
    torch.manual_seed(0)
    disc = Discriminator(2, 4, (8,), input_noise=0.5)
    clean = Discriminator(2, 4, (8,))
    clean.load_state_dict(disc.state_dict())
    x = torch.randn(16, 2)
    with torch.no_grad():
        assert torch.equal(disc(x), clean(x))
    disc.eval()
    assert torch.equal(disc(x), clean(x))
    disc.train()
    torch.manual_seed(1)
    first = disc(x)
    assert not torch.allclose(first, clean(x)), "the trained discriminator must see blurred features"
    torch.manual_seed(1)
    assert torch.equal(disc(x), first), "the noise must come from torch's seeded generator"
    with pytest.raises(ValueError, match="input_noise"):
        Discriminator(2, 4, input_noise=-1.0)
