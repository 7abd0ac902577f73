"""The shared SAC agent and replay buffer, against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import distributions as D

from rlcourse.agents.sac import (
    SACAgent,
    SACConfig,
    SACTrainConfig,
    actor_loss,
    critic_loss,
    sample_tanh_gaussian,
    soft_q_target,
    tanh_gaussian_log_prob,
    temperature_loss,
    train,
)
from rlcourse.buffers import ReplayBuffer
from rlcourse.seeding import seed_everything


def _tanh_normal(mean: torch.Tensor, log_std: torch.Tensor) -> D.Distribution:
    base = D.Independent(D.Normal(mean, log_std.exp()), 1)
    return D.TransformedDistribution(base, [D.TanhTransform()])


def test_tanh_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mean = torch.randn(64, 3, generator=g, dtype=torch.float64)
    log_std = torch.randn(64, 3, generator=g, dtype=torch.float64) * 0.5
    u = mean + log_std.exp() * torch.randn(64, 3, generator=g, dtype=torch.float64)
    ref = _tanh_normal(mean, log_std).log_prob(torch.tanh(u))
    got = tanh_gaussian_log_prob(u, mean, log_std)
    assert got.shape == (64,)
    torch.testing.assert_close(got, ref, rtol=1e-7, atol=1e-7)


def test_tanh_log_prob_stable_where_tanh_saturates():
    mean = torch.zeros(3, 1)
    log_std = torch.zeros(3, 1)
    u = torch.tensor([[15.0], [-15.0], [30.0]])  # tanh(u) == +-1 in float32
    got = tanh_gaussian_log_prob(u, mean, log_std)
    ref = D.Normal(0.0, 1.0).log_prob(u[:, 0]) - 2 * (
        math.log(2) - u.abs()[:, 0] - torch.nn.functional.softplus(-2 * u.abs()[:, 0])
    )
    assert torch.isfinite(got).all()
    torch.testing.assert_close(got, ref)


def test_sample_is_reparameterised_and_consistent():
    torch.manual_seed(0)
    mean = torch.zeros(5000, 2, requires_grad=True)
    log_std = torch.full((5000, 2), -0.5, requires_grad=True)
    a, logp = sample_tanh_gaussian(mean, log_std)
    assert a.abs().max() < 1
    (a.sum() + logp.sum()).backward()
    assert mean.grad is not None and mean.grad.abs().sum() > 0
    ref = _tanh_normal(mean.detach(), log_std.detach()).log_prob(a.detach().clamp(-1 + 1e-6, 1 - 1e-6))
    # inverting tanh near +-1 loses precision; compare where the action is not saturated
    ok = a.detach().abs().max(-1).values < 0.999
    torch.testing.assert_close(logp.detach()[ok], ref[ok], rtol=1e-3, atol=1e-3)


def test_soft_q_target_by_hand():
    r = torch.tensor([1.0, 2.0, -1.0])
    term = torch.tensor([0.0, 1.0, 0.0])
    q1 = torch.tensor([3.0, 5.0, 0.0])
    q2 = torch.tensor([4.0, 1.0, -2.0])
    logp = torch.tensor([-1.0, 0.0, 2.0])
    got = soft_q_target(r, term, q1, q2, logp, gamma=0.9, alpha=0.5)
    expected = torch.tensor([1 + 0.9 * (3 + 0.5), 2.0, -1 + 0.9 * (-2 - 1.0)])
    torch.testing.assert_close(got, expected)


def test_losses_by_hand():
    q1 = torch.tensor([1.0, 2.0], requires_grad=True)
    q2 = torch.tensor([0.0, 3.0])
    y = torch.tensor([1.5, 1.0])
    torch.testing.assert_close(critic_loss(q1, q2, y), torch.tensor((0.25 + 1) / 2 + (2.25 + 4) / 2))
    logp = torch.tensor([-1.0, 0.5])
    torch.testing.assert_close(actor_loss(logp, q1, q2, alpha=0.2), torch.tensor(((-0.2 - 0) + (0.1 - 2)) / 2))
    log_alpha = torch.tensor(0.0, requires_grad=True)
    # entropy 2 > target -1: the gradient step must lower alpha
    loss = temperature_loss(log_alpha, torch.tensor([-2.0, -2.0]), target_entropy=-1.0)
    loss.backward()
    assert log_alpha.grad > 0


def test_act_batched_and_bounded():
    seed_everything(0)
    agent = SACAgent(4, 2, SACConfig(hidden=(16,)), action_low=np.array([-2.0, 0.0]), action_high=np.array([2.0, 1.0]))
    obs = np.random.default_rng(0).normal(size=(100, 4)).astype(np.float32)
    a = agent.act(obs)
    assert a.shape == (100, 2) and a.dtype == np.float32
    assert (a[:, 0] >= -2).all() and (a[:, 0] <= 2).all() and (a[:, 1] >= 0).all() and (a[:, 1] <= 1).all()
    assert agent.act(obs[0]).shape == (2,)
    np.testing.assert_array_equal(agent.act(obs, deterministic=True), agent.act(obs, deterministic=True))


def test_update_moves_targets_by_tau_and_reports_floats():
    seed_everything(0)
    cfg = SACConfig(hidden=(16,), tau=0.1)
    agent = SACAgent(3, 1, cfg)
    before = [p.detach().clone() for p in agent.critic_target.parameters()]
    rng = np.random.default_rng(0)
    batch = {
        "obs": rng.normal(size=(32, 3)),
        "action": rng.uniform(-1, 1, (32, 1)),
        "reward": rng.normal(size=32),
        "next_obs": rng.normal(size=(32, 3)),
        "terminated": np.zeros(32),
    }
    info = agent.update(batch)
    assert all(isinstance(v, float) for v in info.values())
    assert {"critic_loss", "actor_loss", "alpha", "alpha_loss", "entropy", "q_mean"} <= set(info)
    for b, t, c in zip(before, agent.critic_target.parameters(), agent.critic.parameters()):
        torch.testing.assert_close(t, 0.9 * b + 0.1 * c.detach())


def test_fixed_alpha_stays_fixed():
    agent = SACAgent(3, 1, SACConfig(hidden=(8,), learn_alpha=False, alpha=0.3))
    rng = np.random.default_rng(0)
    batch = {
        "obs": rng.normal(size=(8, 3)),
        "action": rng.uniform(-1, 1, (8, 1)),
        "reward": np.ones(8),
        "next_obs": rng.normal(size=(8, 3)),
        "terminated": np.ones(8),
    }
    for _ in range(3):
        info = agent.update(batch)
    assert info["alpha"] == pytest.approx(0.3) and "alpha_loss" not in info


def test_replay_buffer_ring_and_sample():
    buf = ReplayBuffer(5, {"x": (2,), "k": ((), np.int64)})
    for i in range(7):
        buf.add(x=np.array([i, -i]), k=i)
    assert len(buf) == 5
    assert sorted(buf.data["k"].tolist()) == [2, 3, 4, 5, 6]  # the two oldest were overwritten
    batch = buf.sample(100, np.random.default_rng(0))
    assert batch["x"].shape == (100, 2) and batch["k"].dtype == np.int64
    np.testing.assert_array_equal(batch["x"][:, 0], batch["k"])  # fields stay aligned
    with pytest.raises(KeyError):
        buf.add(x=np.zeros(2))
    buf.add_batch(x=np.zeros((3, 2)), k=np.array([10, 11, 12]))
    assert len(buf) == 5 and {10, 11, 12} <= set(buf.data["k"].tolist())


@pytest.mark.slow
def test_sac_learns_pendulum_quickly():
    """4000 steps of Pendulum-v1 (15-25 s on a loaded machine): random play scores about -1200.

    Deterministic evaluation return after 4000 steps, seeds 0-5: -425, -156, -181, -180, -486, -129;
    threshold -800.
    """
    out = train(SACTrainConfig(seed=0, total_steps=4000, learning_starts=500, hidden=(64, 64), lr=1e-3, alpha_lr=1e-3))
    assert out["eval_return"] > -800, out["eval_return"]
