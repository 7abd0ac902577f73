"""hw4's fast Ant loop: the reward with prior draws shared by the batch, the batched behaviour
log-probabilities, the reward scale, the warm-up from the initial policy and the ``ant`` experiment.
Each is an option whose default leaves today's runs as they were."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from rlcourse.agents import sac
from rlcourse.seeding import seed_everything
from solutions.hw4_dads import dads
from solutions.hw4_dads import experiment as hw4

TINY = {"total_steps": 600, "learning_starts": 400, "batch_size": 32, "hidden": (16,), "dynamics_hidden": (16,),
        "updates_per_step": 1.0, "log_every": 200, "is_clip_eps": 10.0}  # fmt: skip


def _model(seed: int = 0) -> tuple[dads.SkillDynamics, torch.Tensor, torch.Tensor, torch.Tensor]:
    seed_everything(seed)
    model = dads.SkillDynamics(0, 2, 2, 4, (16, 16))
    z = torch.rand(64, 2) * 2 - 1
    delta = 0.1 * z + 0.01 * torch.randn(64, 2)
    model.observe(np.zeros((64, 0)), delta.numpy())
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(200):  # a model whose q(Delta | z) depends on z, so the reward is not flat
        loss = dads.skill_dynamics_loss(model.log_prob(torch.zeros(64, 0), z, delta))
        opt.zero_grad()
        loss.backward()
        opt.step()
    return model, torch.zeros(64, 0), z, delta


def test_shared_draws_score_each_transition_like_fresh_draws_on_average():
    model, s_tilde, z, delta = _model()
    rng = np.random.default_rng(1)
    fresh = torch.stack([dads.compute_dads_reward(model, s_tilde, z, delta, rng, False, 100) for _ in range(200)])
    shared = torch.stack([dads.shared_draw_reward(model, s_tilde, z, delta, rng, 100) for _ in range(200)])
    assert shared.shape == fresh.shape == (200, 64)
    assert float(fresh.mean(0).std()) > 0.05, "the test model should tell transitions apart"
    # per transition, the same expectation (both estimate log q - log p with L prior draws)
    assert torch.allclose(shared.mean(0), fresh.mean(0), atol=0.03)
    # one shared draw set: the transitions' estimates move together from one batch to the next
    assert float(torch.corrcoef(shared.T - shared.T.mean(1, keepdim=True)).mean()) > float(
        torch.corrcoef(fresh.T - fresh.T.mean(1, keepdim=True)).mean())


def test_the_reward_table_is_the_mixture_density_of_every_pair():
    """``mixture_log_prob_table`` against scipy's logsumexp of the Gaussian terms, pair by pair, and
    bit for bit the reference ``mixture_log_prob`` on the expanded rows (what the shared reward
    computed before the table: the committed Ant runs rerun to the same numbers)."""
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(0)
    for scale, size in ((1.0, (7, 5)), (40.0, (7, 5)), (1.0, (100, 256))):
        num, batch = size
        logits = torch.as_tensor(rng.normal(size=(num, 4)) * 3, dtype=torch.float32)
        means = torch.as_tensor(rng.normal(size=(num, 4, 2)) * scale, dtype=torch.float32)
        target = torch.as_tensor(rng.normal(size=(batch, 2)) * scale, dtype=torch.float32)
        table = dads.mixture_log_prob_table(logits, means, target)
        assert table.shape == (num, batch) and table.dtype == torch.float32
        rows = dads.mixture_log_prob(logits.repeat_interleave(batch, 0), means.repeat_interleave(batch, 0),
                                     target.repeat(num, 1))  # fmt: skip
        assert torch.equal(table, rows.reshape(num, batch))
        if num * batch > 100:
            continue
        lw = logits.double().numpy() - logsumexp(logits.double().numpy(), axis=1, keepdims=True)
        want = np.array([[logsumexp([lw[i, c] + multivariate_normal(means[i, c].double().numpy()).logpdf(
            target[j].double().numpy()) for c in range(4)]) for j in range(batch)] for i in range(num)])  # fmt: skip
        assert np.allclose(table.double().numpy(), want, rtol=1e-6, atol=1e-4)


def test_shared_draws_need_a_model_of_z_alone():
    model = dads.SkillDynamics(3, 2, 2, 4, (8,))
    try:
        dads.shared_draw_reward(model, torch.zeros(4, 3), torch.zeros(4, 2), torch.zeros(4, 2),
                                np.random.default_rng(0), 10)  # fmt: skip
    except ValueError as exc:
        assert "z alone" in str(exc)
    else:
        raise AssertionError("a model that reads s~ cannot share the prior draws")


def _run(cfg: dads.DADSConfig) -> tuple[dict, sac.TransitionReplay]:
    """``dads.train`` with the replay kept (the loop's default one when the learner brings none)."""
    kept: dict[str, sac.TransitionReplay] = {}

    def make_learner(config: dads.DADSConfig, env) -> sac.Learner:
        learner = dads.dads_learner(config, env)
        if learner.replay is None:
            learner.replay = sac.TransitionReplay(config.buffer_size, env.observation_space.shape[0], 2,
                                                  learner.extra_fields, learner.extras)  # fmt: skip
        kept["replay"] = learner.replay
        return learner

    return sac.train(cfg, make_learner, env=dads.make_env(cfg)), kept["replay"]


def test_batched_log_probs_equal_the_per_step_ones():
    cfg = dads.DADSConfig(**TINY)
    _, per_step = _run(cfg)
    _, batched = _run(replace(cfg, batched_log_prob=True))
    assert isinstance(batched, dads.BatchedLogProbReplay) and not isinstance(per_step, dads.BatchedLogProbReplay)
    batched.fill()  # the steps after the last update
    a, b = (r.buffer.data["log_prob"][: len(r)] for r in (per_step, batched))
    assert len(a) == len(b) == 600 and not np.isnan(b).any()
    assert np.allclose(a, b, atol=1e-3)
    assert np.allclose(a[:400], -2 * np.log(2.0)), "the uniform warm-up keeps its density"


def test_reward_scale_and_replaced_reward_reach_the_sac_step():
    class Recorder:
        def update(self, batch):
            self.reward = torch.as_tensor(batch["reward"])
            return {}

    rec = Recorder()
    step = dads.RewardedStep(dads.PolicyView(rec, [0]), reward_scale=10.0, reward_fn=lambda b: torch.full((3,), 0.5))
    step.update({"obs": np.zeros((3, 2)), "next_obs": np.zeros((3, 2)), "reward": np.ones(3)})
    assert torch.allclose(rec.reward, torch.full((3,), 5.0)) and torch.allclose(step.last_reward, torch.full((3,), 0.5))
    scaled = dads.RewardedStep(dads.PolicyView(rec, [0]), reward_scale=10.0)
    scaled.update({"obs": np.zeros((3, 2)), "next_obs": np.zeros((3, 2)), "reward": torch.arange(3.0)})
    assert torch.allclose(rec.reward, 10 * torch.arange(3.0)) and scaled.last_reward is None
    # the learner hands dads_update the view itself unless an option changes the SAC step's reward
    env = dads.make_env(dads.DADSConfig())
    plain = dads.DADSLearner(dads.DADSConfig(), env)
    assert plain.sac_step is plain.view
    assert isinstance(dads.DADSLearner(dads.DADSConfig(reward_scale=10.0), env).sac_step, dads.RewardedStep)
    assert dads.DADSLearner(dads.DADSConfig(shared_prior_draws=True), env).sac_step.reward_fn is not None
    discrete = dads.DADSConfig(shared_prior_draws=True, discrete=True, skill_dim=4)
    learner = dads.DADSLearner(discrete, dads.make_env(discrete))
    assert learner.sac_step is learner.view, "discrete skills always use the K - 1 others: nothing to share"


def test_warmup_from_the_initial_policy_acts_with_the_policy():
    cfg = dads.DADSConfig(**{**TINY, "total_steps": 100, "learning_starts": 100})
    out, uniform = _run(cfg)
    out_policy, policy = _run(replace(cfg, random_warmup=False))
    assert out["agent"].updates == out_policy["agent"].updates == 0, "no updates during the warm-up either way"
    lp_uniform, lp_policy = uniform.buffer.data["log_prob"][:100], policy.buffer.data["log_prob"][:100]
    assert np.allclose(lp_uniform, -2 * np.log(2.0))
    # the policy acted: its actions' own log-probabilities, recomputed now, are what was stored
    obs, action = policy.buffer.data["obs"][:100], policy.buffer.data["action"][:100]
    assert np.allclose(lp_policy, out_policy["policy"].log_prob(obs, action).numpy(), atol=1e-4)
    assert lp_policy.std() > 0


def test_ant_experiment_config_follows_the_official_run():
    cfg = hw4.AntDADSConfig()
    assert (cfg.lr, cfg.reward_scale, cfg.learn_alpha, cfg.alpha, cfg.target_entropy) == (3e-4, 10.0, True, 1.0, -4.0)
    assert (cfg.learning_starts, cfg.random_warmup, cfg.update_every, cfg.updates_per_step) == (2000, False, 500, 0.128)
    assert (cfg.buffer_size, cfg.episode_length, cfg.num_components, cfg.prior_samples) == (10_000, 200, 4, 100)
    assert cfg.dynamics_every == 8 and cfg.is_clip_eps == 10.0
    # the defaults of today's configs are unchanged
    assert not dads.DADSConfig().shared_prior_draws and dads.DADSConfig().reward_scale == 1.0
    assert dads.DADSConfig().random_warmup and not dads.DADSAntConfig().batched_log_prob


def test_ring_goals_lie_between_the_distances():
    goals = hw4.ring_goals(np.random.default_rng(0), 50, 2.0, 5.0)
    r = np.linalg.norm(goals, axis=1)
    assert goals.shape == (50, 2) and r.min() >= 2.0 and r.max() <= 5.0


def test_displacement_curve_bins_the_episodes():
    curve = hw4.displacement_curve([(200, 1.0), (400, 3.0), (600, 5.0), (800, 7.0)], bins=2)
    assert curve == {"step": [400.0, 800.0], "displacement": [2.0, 6.0]}
    assert hw4.displacement_curve([]) == {"step": [], "displacement": []}


def test_ant_experiment_writes_the_interface_keys(tmp_path):
    from rlcourse.experiment import main

    argv = ["ant", "--out", str(tmp_path), "--total-steps", "2600", "--hidden", "16", "--dynamics-hidden", "16",
            "--mpc-goals", "1", "--mpc-episode-length", "20", "--fixed-grid", "2", "--heldout-skills", "2",
            "--eval-grid", "2", "--eval-episodes", "1"]  # fmt: skip
    metrics = main(hw4.EXPERIMENTS, argv)
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "ant.png").exists()
    assert {"dads", "best_fixed", "random"} <= set(metrics["normalized_distance"])
    assert metrics["total_steps"] == 2600 and metrics["displacement_ratio"] > 0
    assert metrics["prediction_error_ratio"] > 0 and metrics["displacement_curve"]["step"]
