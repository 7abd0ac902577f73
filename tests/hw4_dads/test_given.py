"""hw4's given code: the skill-dynamics network (its density, mean prediction, standardisation and
state), the predictor the planner uses, and the MPC evaluation harness on known dynamics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import distributions as td

from solutions.hw4_dads import dads, planning


def _model(input_dim: int = 3, target_dim: int = 2, seed: int = 0) -> dads.SkillDynamics:
    torch.manual_seed(seed)
    model = dads.SkillDynamics(input_dim, 2, target_dim, num_components=4, hidden=(16, 16))
    rng = np.random.default_rng(seed)
    model.observe(rng.normal(size=(50, input_dim)) * 3 + 1, rng.normal(size=(50, target_dim)) * 0.1)
    return model


def test_skill_dynamics_density_is_a_unit_variance_mixture():
    model = _model()
    s, z, delta = torch.randn(7, 3), torch.rand(7, 2) * 2 - 1, torch.randn(7, 2) * 0.1
    logits, means = model(s, z)
    assert logits.shape == (7, 4) and means.shape == (7, 4, 2)
    mix = td.MixtureSameFamily(td.Categorical(logits=logits), td.Independent(td.Normal(means, 1.0), 1))
    y = (delta.double() - model.out_norm.mean) / model.out_norm.std
    torch.testing.assert_close(model.log_prob(s, z, delta), mix.log_prob(y.float()), rtol=1e-5, atol=1e-5)
    # the prediction is the mixture's mean, back in the environment's units
    expected = mix.mean.double() * model.out_norm.std + model.out_norm.mean
    torch.testing.assert_close(model.predict_delta(s, z).double(), expected, rtol=1e-5, atol=1e-6)


def test_skill_dynamics_standardises_its_input_and_keeps_the_statistics_in_its_state():
    model = _model()
    s, z = torch.randn(5, 3), torch.rand(5, 2)
    shifted = s * model.in_norm.std.float() + model.in_norm.mean.float()
    # feeding x and (x * std + mean) to a model whose statistics are (mean, std) gives the same output
    fresh = dads.SkillDynamics(3, 2, 2, num_components=4, hidden=(16, 16))
    fresh.net.load_state_dict(model.net.state_dict())
    torch.testing.assert_close(model(shifted, z)[0], fresh(s, z)[0], rtol=1e-4, atol=1e-5)
    state = model.state_dict()
    assert {"in_norm.mean", "in_norm.var", "out_norm.mean", "out_norm.var"} <= set(state)
    clone = dads.SkillDynamics(3, 2, 2, num_components=4, hidden=(16, 16))
    clone.load_state_dict(state, strict=True)
    torch.testing.assert_close(clone.log_prob(s, z, torch.zeros(5, 2)), model.log_prob(s, z, torch.zeros(5, 2)))


def test_x_y_prior_model_sees_z_alone_and_the_predictor_adds_delta():
    model = _model(input_dim=0)
    o = np.array([[0.0, 0.0], [5.0, -3.0]])
    z = np.array([[0.3, -0.7], [0.3, -0.7]])
    predict = dads.make_predictor(model, [])
    out = predict(o, z)
    assert out.shape == (2, 2) and out.dtype == np.float64
    np.testing.assert_allclose(out - o, np.repeat(out[:1] - o[:1], 2, 0), rtol=1e-6)  # same skill, same change
    full = _model(input_dim=1)
    predict = dads.make_predictor(full, [1])  # s~ is the second entry of o
    expected = o + full.predict_delta(torch.tensor(o[:, [1]], dtype=torch.float32), torch.tensor(z).float()).numpy()
    np.testing.assert_allclose(predict(o, z), expected, rtol=1e-6)


def _known(primitive_horizon: int, table: np.ndarray | None = None):
    """Environment = model: o' = o + 0.1 clip(z) (continuous) or o + 0.1 z @ table (discrete)."""

    def step(o, z):
        return o + 0.1 * (np.clip(z, -1, 1) if table is None else np.asarray(z) @ table)

    def factory(goal, seed):
        state = {"o": np.zeros(2)}

        def execute(z):
            out = []
            for _ in range(primitive_horizon):
                state["o"] = step(state["o"][None], np.asarray(z)[None])[0]
                out.append(state["o"].copy())
            return np.array(out)

        return np.zeros(2), execute

    return step, factory


def test_mpc_harness_on_known_dynamics_beats_random_skills():
    """With the true dynamics as the model: MPPI normalised distance 0.20 and discrete re-planning
    0.28 over 20 goals (seed 0), random skills 1.14; all MPPI and discrete episodes end within 0.5."""
    cfg = planning.MPCConfig(num_goals=8)
    goals = planning.sample_goals(np.random.default_rng(0), 8, cfg.goal_low, cfg.goal_high, np.zeros(2), 1.0)
    assert goals.shape == (8, 2) and np.all(np.abs(goals) <= 3) and np.all(np.linalg.norm(goals, axis=1) >= 1)
    step, factory = _known(cfg.primitive_horizon)
    dirs = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 9)[:-1]])
    dstep, dfactory = _known(cfg.primitive_horizon, dirs)

    def random_control(goal, seed):
        rng = np.random.default_rng(seed)
        start, execute = factory(goal, seed)
        n = cfg.episode_length // cfg.primitive_horizon
        return np.concatenate([start[None], *[execute(rng.uniform(-1, 1, 2)) for _ in range(n)]])

    controllers = {
        "dads": planning.mppi_controller(step, factory, cfg, 2),
        "discrete": planning.discrete_controller(dstep, dfactory, cfg, 8),
        "random": random_control,
    }
    table = planning.evaluate_controllers(controllers, goals, seed=0, success_radius=cfg.success_radius)
    assert set(table) == {"normalized_distance", "final_distance", "success_rate", "per_goal", "paths"}
    for key in ("normalized_distance", "final_distance", "success_rate"):
        assert set(table[key]) == set(controllers)
    nd = table["normalized_distance"]
    assert nd["dads"] < 0.3 and nd["discrete"] < 0.4 and nd["random"] > 0.8, nd
    assert table["success_rate"]["dads"] == 1.0
    assert len(table["per_goal"]["dads"]["final_distance"]) == 8


def test_normalized_distance_rejects_a_goal_at_the_start():
    with pytest.raises(ValueError, match="undefined"):
        planning.normalized_distance(np.zeros((3, 2)), np.zeros(2))
