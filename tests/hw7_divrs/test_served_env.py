"""hw7's pipeline check serves its shadow grid from the grader (autograder/hw7_divrs/environment.py).

The child steps a proxy (probes.py's ``ServedShadowGridBatch``, where the given ``features.train``
calls ``make_task_batch``), commits its phase-1 networks, and gets the grid's model for the skills
phase (where ``skills.train`` calls ``grid_model``). These tests run both ends in one process, the
frames passing through ``wire.exchange`` byte for byte as the sandbox passes them: the child sees
only shown ids and the shown input table (never the secret), the secret is never the identity and
is keyed to the submission, mapping the first layers back is exact, the numbering of the states is
an exact symmetry of the given loop, and a run that skipped the grader's batch, or asked it for
what it does not serve, is refused.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
import torch

import solutions.hw7_divrs as reference
from autograder.api import Fail, Grade
from autograder.child import wire
from autograder.grader.learning import LearningCheck
from autograder.hw7_divrs import references as ref
from autograder.hw7_divrs.environment import GOAL_PAIRS, NUM_ENVS, Secret, ServedShadowGrid
from autograder.hw7_divrs.test_learning import pipeline_metrics
from rlcourse.envs import shadow_grid as sg
from solutions.hw7_divrs import features, skills
from tests.gradelib import REPO

TD, DISTILL = 4, 3
"""a short run: 4 batched TD steps and 3 of distillation (the check's are 500 and 400)"""
SMALL = {"total_steps": TD * NUM_ENVS, "distill_steps": DISTILL}
S, D = sg.n_states(3), sg.feature_dim(3)


@pytest.fixture
def probes(monkeypatch):
    """probes.py as the child loads it (``wire`` and ``probing`` top-level, ``submission`` the reference)."""
    monkeypatch.syspath_prepend(str(REPO / "autograder" / "child"))
    monkeypatch.setitem(sys.modules, "wire", wire)
    monkeypatch.setenv("RLCOURSE_PROGRESS", "off")
    for name, module in (("submission", reference), ("submission.features", features),
                         ("submission.skills", skills)):  # fmt: skip
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("_probes_under_test", REPO / "autograder" / "hw7_divrs" / "probes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    monkeypatch.setattr(module, "GRADING_FEATURES", SMALL)
    yield module
    wire.set_transport(None)


class Recorder:
    """A served environment that keeps every request and answer."""

    def __init__(self, env: ServedShadowGrid):
        self.env, self.frames = env, []

    def __call__(self, payload: bytes) -> bytes:
        answer = self.env.answer(payload)
        self.frames.append((payload, answer))
        return answer


def _secret(seed: int = 0, **fixed) -> Secret:
    drawn = Secret.draw(np.random.default_rng(seed))
    parts = {"goals": drawn.goals, "column": drawn.column, "label": drawn.label, "model_label": drawn.model_label}
    return Secret(**{**parts, **fixed})


def _pipeline(probes, env: ServedShadowGrid, seed: int = 1) -> tuple[dict, Recorder]:
    recorder = Recorder(env)
    wire.set_transport(recorder)
    try:
        out = probes.learn_pipeline(seed, num_skills=3, iterations=1)
    finally:
        wire.set_transport(None)
    return wire.loads(wire.dumps(wire.encode(out))), recorder


def test_the_pipeline_runs_in_the_served_grid_and_the_child_sees_only_shown_ids(probes, monkeypatch):
    env = ServedShadowGrid(7, td_steps=TD, distill_steps=DISTILL)
    real_states: list[np.ndarray] = []

    def recording(step):
        def inner(actions):
            result = step(actions)
            real_states.append(result[0].copy())
            return result
        return inner

    env._ready()
    monkeypatch.setattr(env.env, "step", recording(env.env.step))
    out, recorder = _pipeline(probes, env)
    assert env.refusal() is None and env.steps == TD + DISTILL and env.committed is not None
    secret = env.secret
    assert not np.array_equal(secret.column, np.arange(D)) and not np.array_equal(secret.label, np.arange(S))
    answers = [a for p, a in recorder.frames if p[:1] == b"S"]
    assert len(answers) == len(real_states) == TD + DISTILL
    for answer, real in zip(answers, real_states):
        np.testing.assert_array_equal(np.frombuffer(answer[1:], dtype="<i2", count=NUM_ENVS), secret.label[real])
    # no message holds a secret table in any integer width, nor the goals' cells
    blob = b"".join(p + a for p, a in recorder.frames)
    for table in (secret.column, secret.column_of, secret.label[:12], secret.state_of[:12], secret.model_label[:12]):
        for dtype in ("<i2", "<i4", "<i8", "u1"):
            assert table.astype(dtype).tobytes() not in blob
    # the grader grades its own goals and the committed networks, whatever the child returned
    restored = LearningCheck.served(Grade(1.0), env, {**out, "goals": [1, 1, 5, 1]})
    assert restored["goals"] == [v for g in secret.goals for v in g]
    metrics = pipeline_metrics(Grade(1.0), restored)
    assert all(np.isfinite(v) for v in metrics.values())


def test_mapping_the_first_layers_back_is_exact():
    """A network on the shown columns, mapped back, is the same function of the real features."""
    secret = _secret(3)
    env = ServedShadowGrid(0, secret=secret)
    torch.manual_seed(0)
    value_net = features.FactoredValue(D, 2).double()
    distilled = features.Distilled(D).double()
    disc = skills.Discriminator(D, 4).double()
    env.committed = {"value_net": _state(value_net), "distilled": _state(distilled)}
    restored = env.restore(Grade(1.0), {"divrs": {}, "diayn": _state(disc)})
    shown = torch.as_tensor(secret.shown_features(secret.state_of), dtype=torch.float64)
    real = sg.observation_features(sg.state_table(3))[secret.state_of].astype(np.float64)  # the same states
    with torch.no_grad():
        for net, key, prefix in ((value_net.psi, "value_net", "psi"), (distilled.encoder, "distilled", "encoder"),
                                 (disc.net, "diayn", "net")):  # fmt: skip
            np.testing.assert_allclose(ref.mlp_forward(restored[key], prefix, real), net(shown).numpy(), atol=1e-12)
            assert not np.allclose(ref.mlp_forward(_state_of(net, prefix), prefix, real), net(shown).numpy())


def _state(module: torch.nn.Module) -> dict:
    return {k: v.detach().double().numpy().copy() for k, v in module.state_dict().items()}


def _state_of(seq: torch.nn.Module, prefix: str) -> dict:
    return {f"{prefix}.{k}": v for k, v in _state(seq).items()}


def test_the_numbering_of_the_states_is_an_exact_symmetry_of_the_given_loop(probes):
    """Same goals and columns, two numberings of the states: the same committed networks, bit for bit."""
    nets = []
    for seed in (1, 2):
        drawn = Secret.draw(np.random.default_rng(seed))
        env = ServedShadowGrid(5, td_steps=TD, distill_steps=DISTILL,
                               secret=_secret(0, label=drawn.label, model_label=drawn.model_label))  # fmt: skip
        _pipeline(probes, env)
        nets.append(env.committed)
    for key in ("value_net", "distilled"):
        for name, value in nets[0][key].items():
            np.testing.assert_array_equal(value, nets[1][key][name], err_msg=f"{key}.{name}")


def test_the_model_is_the_grid_under_the_fresh_numbering_and_the_shown_columns():
    secret = _secret(4)
    env = ServedShadowGrid(0, td_steps=0, distill_steps=0, secret=secret)
    assert "after the phase-1 networks are committed" in _refused(env, b"M")
    env.answer(b"C" + wire.dumps({"value_net": {}, "distilled": {}}).encode())
    answer = env.answer(b"M")[1:]
    n_s, n_a, width, start = np.frombuffer(answer, dtype="<i4", count=4).tolist()
    nxt = np.frombuffer(answer, dtype="<i2", count=n_s * n_a, offset=16).reshape(n_s, n_a)
    feats = np.frombuffer(answer, dtype=np.uint8, offset=16 + 2 * n_s * n_a).reshape(n_s, width)
    assert (n_s, n_a, width) == (S, sg.N_ACTIONS, D)
    real_next, real_x = sg.transition_table(3), sg.observation_features(sg.state_table(3))
    np.testing.assert_array_equal(secret.model_state_of[nxt], real_next[secret.model_state_of])
    np.testing.assert_array_equal(feats[:, secret.column], real_x[secret.model_state_of])
    assert secret.model_state_of[start] == sg.start_state(3)
    assert not np.array_equal(secret.model_label, secret.label)  # a fresh numbering


def test_the_secrets_are_never_the_identity_and_the_goals_adjacent_corners():
    rng = np.random.default_rng(0)
    drawn = [Secret.draw(rng) for _ in range(40)]
    assert len(GOAL_PAIRS) == 8 and {s.goals[0] for s in drawn} == set(sg.CORNERS.values())
    for s in drawn:
        (ax, ay), (bx, by) = s.goals
        assert (ax == bx) != (ay == by) and {ax, ay, bx, by} <= {1, 5}  # two corners on one wall
        for perm in (s.column, s.label, s.model_label):
            assert not np.array_equal(perm, np.arange(len(perm)))
    assert len({tuple(s.column) for s in drawn}) == len(drawn)


def test_the_secret_is_keyed_to_the_submission(monkeypatch):
    """Bound as Submission.probe binds it: one submission, one secret; another submission, another."""
    monkeypatch.setenv("RLGRADE_KEY", "ab" * 32)
    envs = [ServedShadowGrid(2024) for _ in range(3)]
    for env, digest in zip(envs, ("d1", "d1", "d2")):
        env.bind(lambda d=digest: d, "hw7_divrs/learn_pipeline/[seed=2024]")
        env._ready()
    a, b, c = (e.secret for e in envs)
    assert a.goals == b.goals
    for name in ("column", "label", "model_label"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))


def _refused(env: ServedShadowGrid, payload: bytes) -> str:
    answer = env.answer(payload)
    assert answer[0] == wire.SERVED_REFUSED, payload[:1]
    return answer[1:].decode()


def test_runs_that_skipped_or_cut_the_served_batch_are_refused():
    env = ServedShadowGrid(0, td_steps=2, distill_steps=1, secret=_secret())
    assert "without taking a single step" in env.refusal()
    assert "step() before reset()" in _refused(env, b"S" + bytes(NUM_ENVS))
    env.refusals.clear()
    env.answer(b"R")
    assert "starts the batch once" in _refused(env, b"R")
    assert "one action per environment" in _refused(env, b"S" + bytes(3))
    assert "actions must be integers in 0..4" in _refused(env, b"S" + bytes([5]) * NUM_ENVS)
    assert "unknown request" in _refused(env, b"X")
    env.refusals.clear()
    env.answer(b"S" + bytes(NUM_ENVS))
    assert "after 1 of the 3 batched steps" in env.refusal()
    assert "committed after 1 of the 3" in _refused(env, b"C{}")
    env.refusals.clear()
    env.answer(b"S" + bytes(NUM_ENVS)), env.answer(b"S" + bytes(NUM_ENVS))
    assert "more than 3 batched steps" in _refused(env, b"S" + bytes(NUM_ENVS))
    env.refusals.clear()
    assert "never reached the grader" in env.refusal()
    assert "malformed commit" in _refused(env, b"C{not json")
    assert "state dicts" in _refused(env, b"C[1, 2]")
    env.refusals.clear()
    env.answer(b"C" + wire.dumps({"value_net": {}, "distilled": {}}).encode())
    assert env.refusal() is None
    assert "committed once" in _refused(env, b"C{}")
    assert "after the phase-1 networks were committed" in _refused(env, b"S" + bytes(NUM_ENVS))
    with pytest.raises(Fail, match="refused a request"):
        LearningCheck.served(Grade(1.0), env, {"divrs": {}, "diayn": {}})


def test_the_proxy_refuses_a_config_the_grader_does_not_serve(probes):
    env = ServedShadowGrid(0, secret=_secret())
    wire.set_transport(env.answer)
    with pytest.raises(ValueError, match="build the batch from the config"):
        probes._served_task_batch(features.FeatureConfig(num_envs=64))


def test_the_batch_gives_the_input_of_every_state_it_numbers():
    batch = sg.ShadowGridBatch(2, np.random.default_rng(0))
    np.testing.assert_array_equal(batch.observation_table(), sg.observation_features(sg.state_table(3)))


def test_what_is_not_a_numeric_array_is_missing_to_the_metrics():
    """A state dict holding other values (strings, lists) fails the check with a message, not the grader."""
    env = ServedShadowGrid(0, secret=_secret())
    env.committed = {"value_net": {"psi.0.weight": "weights", "task.weight": [1, 2]}, "distilled": {}}
    restored = env.restore(Grade(1.0), {"divrs": {"net.0.weight": "x"}, "diayn": {"net.0.weight": None}})
    assert restored["value_net"] == {} and restored["divrs"] == {}
    with pytest.raises(Fail, match="do not fit"):
        pipeline_metrics(Grade(1.0), restored)
