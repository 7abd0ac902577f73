"""hw7's SAC skills (continuous.py) and the Ant pipeline (ant.py): the update against scipy and closed
forms, frozen features, determinism, and both experiments end to end on tiny budgets."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from rlcourse.experiment import run_experiment
from rlcourse.nets import mlp
from solutions.hw7_divrs import ant, continuous, experiment


class Recorder:
    """Stands in for the SAC agent: keeps the batch it was asked to learn from."""

    def __init__(self):
        self.batches = []

    def update(self, batch):
        self.batches.append({k: (v.clone() if torch.is_tensor(v) else v) for k, v in batch.items()})
        return {}


def _batch(rng, n, state_dim, k):
    skill = rng.integers(k, size=n)
    state = rng.normal(size=(n, state_dim)).astype(np.float32)
    next_obs = np.concatenate([state, np.eye(k, dtype=np.float32)[skill]], axis=1)
    return {"obs": torch.as_tensor(next_obs), "next_obs": torch.as_tensor(next_obs),
            "skill": torch.as_tensor(skill), "reward": torch.zeros(n)}  # fmt: skip


def test_forward_update_relabels_with_the_gaussian_reward_and_moves_the_means():
    rng = np.random.default_rng(0)
    k, d, sigma, lr = 3, 2, 0.4, 0.3
    batch = _batch(rng, 40, d, k)
    model = continuous.ForwardModel(k, d, sigma)
    means = rng.normal(size=(k, d)).astype(np.float32)
    model.means.copy_(torch.as_tensor(means))
    model.ready.fill_(1.0)
    agent = Recorder()
    info = continuous.skill_update(agent, batch, continuous.FeatureMap(dim=d), model, None, k,
                                   torch.full((k,), -np.log(k)), lr)  # fmt: skip
    x, z = batch["next_obs"][:, :d].double().numpy(), batch["skill"].numpy()
    log_q = np.stack([multivariate_normal(means[j], sigma**2 * np.eye(d)).logpdf(x) for j in range(k)], axis=1)
    want = log_q[np.arange(len(z)), z] - logsumexp(log_q - np.log(k), axis=1)
    got = agent.batches[0]["reward"].double().numpy()
    assert np.allclose(got, want, atol=1e-4)
    assert np.isclose(info["pseudo_reward"], want.mean(), atol=1e-4)
    xbar = np.stack([x[z == j].mean(0) for j in range(k)])
    assert np.allclose(model.means.numpy(), means + lr * (xbar - means), atol=1e-5)


def test_forward_means_start_at_states_of_the_first_batch():
    rng = np.random.default_rng(1)
    batch = _batch(rng, 16, 2, 4)
    model = continuous.ForwardModel(4, 2, 0.5)
    continuous.skill_update(Recorder(), batch, continuous.FeatureMap(dim=2), model, None, 4,
                            torch.full((4,), -np.log(4)), 0.0)  # fmt: skip
    assert model.ready.item() == 1.0
    assert np.allclose(model.means.numpy(), batch["next_obs"][:4, :2].numpy())


def test_reverse_update_rewards_log_softmax_and_trains_the_classifier():
    rng = np.random.default_rng(2)
    k, d = 4, 3
    batch = _batch(rng, 64, d, k)
    torch.manual_seed(0)
    disc = continuous.Discriminator(d, k, (8,))
    before = {n: p.detach().numpy().copy() for n, p in disc.state_dict().items()}
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    agent = Recorder()
    info = continuous.skill_update(agent, batch, continuous.FeatureMap(dim=d), disc, opt, k,
                                   torch.full((k,), -np.log(k)), 0.0)  # fmt: skip
    x, z = batch["next_obs"][:, :d].double().numpy(), batch["skill"].numpy()
    h = np.maximum(x @ before["net.0.weight"].T + before["net.0.bias"], 0)
    logits = h @ before["net.2.weight"].T + before["net.2.bias"]
    want = logits[np.arange(len(z)), z] - logsumexp(logits, axis=1) + np.log(k)
    assert np.allclose(agent.batches[0]["reward"].double().numpy(), want, atol=1e-5)
    assert np.isclose(info["disc_loss"], -(want - np.log(k)).mean(), atol=1e-5)  # the loss before the step
    assert not np.allclose(disc.state_dict()["net.0.weight"].numpy(), before["net.0.weight"])


def test_feature_map_reads_only_the_frozen_encoder():
    torch.manual_seed(0)
    enc = mlp(5, 2, (7,))
    states = torch.randn(200, 5)
    fmap = continuous.FeatureMap(enc).standardise(states, per_dimension=False)
    with torch.no_grad():
        g = enc(states).double()
    centred = g - g.mean(0)
    rms = centred.pow(2).sum(-1).mean().sqrt()
    assert torch.allclose(fmap(states).double(), centred / rms, atol=1e-5)
    assert not any(p.requires_grad for p in enc.parameters()) and not fmap(states).requires_grad
    raw = continuous.FeatureMap(dims=(0, 3)).standardise(states, per_dimension=True)
    x = states[:, [0, 3]].double()
    assert torch.allclose(raw(states).double(), (x - x.mean(0)) / x.std(0), atol=1e-5)


TINY = continuous.SkillSACConfig(num_skills=3, total_steps=240, learning_starts=120, episode_length=20, batch_size=32,
                                 hidden=(16,), disc_hidden=(16,), eval_episodes=2)  # fmt: skip


def test_train_keeps_the_encoder_bit_identical_and_is_deterministic():
    torch.manual_seed(0)
    enc = mlp(2, 3, (8,))
    before = {k: v.clone() for k, v in enc.state_dict().items()}
    for objective in continuous.OBJECTIVES:
        cfg = replace(TINY, objective=objective)
        a = continuous.train(cfg, continuous.FeatureMap(enc))
        assert all(torch.equal(before[k], v) for k, v in enc.state_dict().items())
        b = continuous.train(cfg, continuous.FeatureMap(enc))
        wa, wb = a["agent"].actor.state_dict(), b["agent"].actor.state_dict()
        assert all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="objective"):
        continuous.train(replace(TINY, objective="sideways"))


def test_stored_features_are_the_encoders_and_train_as_recomputed_ones(monkeypatch):
    """The replay's deferred ``features`` column equals the frozen map on every row a batch draws,
    and a run that reads it learns what a run recomputing the map on each batch learns."""
    torch.manual_seed(0)
    enc = mlp(2, 3, (8,))
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    update = continuous.skill_update

    def spy(agent, batch, features, *args, **kwargs):
        seen.append((torch.as_tensor(batch["features"]).clone(), features(torch.as_tensor(batch["next_obs"])[:, :-3])))
        return update(agent, batch, features, *args, **kwargs)

    monkeypatch.setattr(continuous, "skill_update", spy)
    stored = continuous.train(replace(TINY, objective="forward"), continuous.FeatureMap(enc))
    assert len(seen) > 50 and all(torch.allclose(a, b, atol=1e-6) for a, b in seen)
    assert not any(torch.isnan(a).any() for a, _ in seen)

    def recompute(agent, batch, *args, **kwargs):  # the batch without its stored column
        return update(agent, {k: v for k, v in batch.items() if k != "features"}, *args, **kwargs)

    monkeypatch.setattr(continuous, "skill_update", recompute)
    fresh = continuous.train(replace(TINY, objective="forward"), continuous.FeatureMap(enc))
    assert torch.allclose(stored["discriminator"].means, fresh["discriminator"].means, atol=1e-4)


def test_deferred_replay_fills_the_rows_since_the_last_sample_and_wraps():
    from rlcourse.agents import sac

    calls: list[int] = []

    def fill(rows):
        calls.append(len(rows["obs"]))
        return {"double": 2 * rows["obs"][:, 0]}

    replay = sac.DeferredReplay(5, 1, 1, {"double": ()}, lambda step: {"double": np.nan}, fill=fill)
    rng = np.random.default_rng(0)
    for t in range(8):
        replay.store(sac.Step(t + 1, np.array([t], np.float32), np.zeros(1, np.float32), 0.0,
                              np.zeros(1, np.float32), False, {}))  # fmt: skip
        if t in (2, 7):
            replay.sample(4, rng)
    assert calls == [3, 5]  # the three first rows, then the five newest (the ring holds five)
    data = replay.buffer.data
    assert np.array_equal(data["double"], 2 * data["obs"][:, 0])
    with pytest.raises(ValueError, match="episode_extras"):
        sac.DeferredReplay(5, 1, 1, {}, None, lambda ep: {}, fill=fill)


@pytest.mark.integration  # runs an experiment end to end: `make test`, not `make test-fast`
def test_fwd_rev_experiment_writes_both_objectives(tmp_path):
    exp = next(e for e in experiment.EXPERIMENTS if e.name == "fwd_rev")
    cfg = experiment.FwdRevConfig(**{f: getattr(TINY, f) for f in ("num_skills", "total_steps", "learning_starts",
                                                                    "episode_length", "batch_size", "hidden",
                                                                    "disc_hidden", "eval_episodes")},
                                  num_seeds=1, workers=1)  # fmt: skip
    run_experiment(exp, cfg, tmp_path)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("final_spread", "skill_accuracy"):
        assert set(saved[key]) == {"forward", "reverse"}, key
    assert len(saved["final_spread_per_skill"]["forward"][0]) == 3
    assert (tmp_path / "traces.png").exists()


def test_zero_shot_chooses_the_first_skill_to_arrive_and_scores_its_other_episodes():
    line = lambda end: np.linspace([0.0, 0.0], end, 11)  # noqa: E731
    goals = np.array([[3.0, 0.0], [0.0, -3.0], [9.0, 9.0]])
    traces = [
        [line([4.0, 0.0]), line([4.0, 0.0]), line([0.0, 0.0])],  # skill 0 reaches goal 0 at step 6, then 1 of 2
        [line([8.0, 0.0]), line([8.0, 0.0]), line([8.0, 0.0])],  # skill 1 reaches goal 0 sooner (step 3), 2 of 2
        [line([0.0, -3.0]), line([0.0, -3.0]), line([0.0, -3.0])],  # skill 2 reaches goal 1
    ]
    out = ant.zero_shot(traces, goals, radius=0.9)
    assert out["chosen_skills"][:2] == [1, 2]
    assert out["per_goal"] == [1.0, 1.0, 0.0]
    assert np.isclose(out["zero_shot_return"], 2 / 3) and np.isclose(out["any_skill_reaches"], 2 / 3)
    reached, first = ant.hits([line([4.0, 0.0])], goals, 0.9)
    # 0.4 m per step: within 0.9 m of x = 3 at 2.4 m
    assert reached.tolist() == [[True, False, False]] and first[0, 0] == 6


def test_task_rewards_are_one_within_the_radius():
    goals = ant.goal_points(ant.AntConfig())
    assert goals.shape == (3, 2) and np.allclose(np.linalg.norm(goals, axis=1), 2.0, atol=1e-3)
    xy = np.array([[2.0, 0.5], [0.0, 0.0], [-1.0, -1.0]])
    assert ant.task_rewards(xy, goals, 1.0).tolist() == [[1, 0, 0], [0, 0, 0], [0, 0, 1]]


@pytest.mark.integration  # runs an experiment end to end: `make test`, not `make test-fast`
def test_ant_pipeline_smoke(tmp_path):
    exp = next(e for e in experiment.EXPERIMENTS if e.name == "ant")
    cfg = ant.AntConfig(coverage_envs=2, coverage_steps=60, coverage_episode_length=20, td_steps=3, td_batch_size=16,
                        distill_steps=3, hidden=(16,), embed_dim=8, head_hidden=(8,), num_skills=2, skill_steps=60,
                        episode_length=15, eval_goals=2, eval_episodes=2,
                        sac=replace(ant.ant_sac(), learning_starts=30, batch_size=16, buffer_size=200,
                                    hidden=(16,)))  # fmt: skip
    metrics = run_experiment(exp, cfg, tmp_path)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert set(saved["success"]) == set(ant.METHODS) == {"divrs", "diayn", "diayn_xy", "fwd_mi", "fwd_mi_xy", "sac"}
    assert all(0.0 <= v <= 1.0 for v in metrics["success"].values())
    assert set(saved["position_saliency"]) == {"divrs", "diayn"}
    assert set(saved["skill_steps"]) == set(ant.METHODS) - {"sac"}
    assert set(saved["saliency"]) == {"divrs", "diayn"}
    assert np.isclose(sum(saved["saliency"]["divrs"].values()), 1.0)
    for name in ("values", "traces", "zero_shot"):
        assert (tmp_path / f"{name}.png").exists(), name


def _tiny_ant(skill_steps: int = 60, **kw) -> ant.AntConfig:
    return ant.AntConfig(coverage_envs=2, coverage_steps=60, coverage_episode_length=20, td_steps=3, td_batch_size=16,
                         distill_steps=3, hidden=(16,), embed_dim=8, head_hidden=(8,), num_skills=2,
                         skill_steps=skill_steps,
                         episode_length=15, eval_goals=2, eval_episodes=2,
                         sac=replace(ant.ant_sac(), learning_starts=30, batch_size=16, buffer_size=200, hidden=(16,)),
                         **kw)  # fmt: skip


@pytest.mark.integration
def test_ant_pipeline_builds_the_table_one_method_at_a_time(tmp_path):
    """With a checkpoint folder, a method trained in one sitting is reused (not retrained) in the next,
    phase 1 too; a folder made by another config is refused."""
    first = ant.train(_tiny_ant(methods=("fwd_mi_xy",), checkpoint_dir=str(tmp_path)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fwd_mi_xy.result.pkl", "phase1.pkl"]
    both = ant.train(_tiny_ant(methods=("fwd_mi_xy", "diayn"), checkpoint_dir=str(tmp_path)))
    assert both["results"]["fwd_mi_xy"]["per_goal"] == first["results"]["fwd_mi_xy"]["per_goal"]
    assert both["results"]["fwd_mi_xy"]["wall_seconds"] == first["results"]["fwd_mi_xy"]["wall_seconds"]
    assert (tmp_path / "diayn.result.pkl").exists()
    with pytest.raises(ValueError, match="another config"):
        ant.train(_tiny_ant(methods=("diayn",), checkpoint_dir=str(tmp_path), gamma=0.9))
    # a longer skill phase reuses phase 1 (which does not read skill_steps), not the shorter results
    longer = tmp_path.parent / "longer"
    longer.mkdir()
    shutil.copy(tmp_path / "phase1.pkl", longer / "phase1.pkl")
    more = ant.train(_tiny_ant(methods=("fwd_mi_xy",), checkpoint_dir=str(longer), skill_steps=90))
    assert more["phase_seconds"]["coverage"] == first["phase_seconds"]["coverage"]
    assert more["results"]["fwd_mi_xy"]["wall_seconds"] != first["results"]["fwd_mi_xy"]["wall_seconds"]
