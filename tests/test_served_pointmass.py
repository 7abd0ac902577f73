"""hw3's and hw4's learning checks serve the point mass from the grader (autograder/grader/served_pointmass.py).

The child steps a proxy (``autograder/child/pointmass_proxy.py``, put where the given ``make_env``
calls ``make_skill_env``) whose every reset and step is one frame to the grader's
``ServedPointMass``. These tests run both ends in one process, the frames passing through
``wire.exchange`` byte for byte as the sandbox passes them: the child sees only shown positions
(never the secret map or shift), its actions move the point by the secret orthogonal map, the
secret is never near the identity and is keyed to the submission, a run that skipped the grader's
point mass, or asked it for what it does not serve, is refused, and the hostile forgers'
hand-written weights fail under the secrets drawn.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

import solutions.hw3_diayn as hw3
import solutions.hw4_dads as hw4
from autograder.api import Fail, Grade
from autograder.child import wire
from autograder.grader import keyed
from autograder.grader.learning import LearningCheck
from autograder.grader.served_pointmass import (
    MARGIN,
    TRUNCATED,
    ServedPointMass,
    draw_secret,
    reflection,
    rotation,
)
from benchmarks import pointmass_forgers
from solutions.hw3_diayn import diayn
from solutions.hw4_dads import dads, planning
from tests.gradelib import REPO

STEPS, LENGTH = 75, 30
"""a tiny run of hw3's probe (no updates: learning_starts is 500): two whole episodes and a part"""


def _probes(monkeypatch, hw: str, package, modules: dict):
    """``autograder/HW/probes.py`` as the child loads it (``wire``, ``probing`` and ``pointmass_proxy``
    top-level, the reference as ``submission``)."""
    monkeypatch.syspath_prepend(str(REPO / "autograder" / "child"))
    monkeypatch.setitem(sys.modules, "wire", wire)
    monkeypatch.setitem(sys.modules, "submission", package)
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, f"submission.{name}", module)
    spec = importlib.util.spec_from_file_location(f"_probes_{hw}", REPO / "autograder" / hw / "probes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


@pytest.fixture
def probes3(monkeypatch):
    yield _probes(monkeypatch, "hw3_diayn", hw3, {"diayn": diayn})
    wire.set_transport(None)


@pytest.fixture
def proxy(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "autograder" / "child"))
    monkeypatch.setitem(sys.modules, "wire", wire)
    spec = importlib.util.spec_from_file_location("_pointmass_proxy", REPO / "autograder" / "child"
                                                  / "pointmass_proxy.py")  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    module.ServedPointMassEnv.made = 0
    yield module
    wire.set_transport(None)


class Recorder:
    """A served point mass that keeps every request and answer, and the real position after each."""

    def __init__(self, env: ServedPointMass):
        self.env, self.frames = env, []

    def __call__(self, payload: bytes) -> bytes:
        answer = self.env.answer(payload)
        real = self.env.env.unwrapped.pos.copy() if self.env.env is not None else None
        self.frames.append((payload, answer, real))
        return answer


def _served(**kwargs) -> ServedPointMass:
    return ServedPointMass(kwargs.pop("total_steps", STEPS), 11, episode_length=kwargs.pop("episode_length", LENGTH),
                           offset=kwargs.pop("offset", 1.0), **kwargs)  # fmt: skip


def test_the_given_loop_takes_its_steps_in_the_served_point_mass_and_sees_only_shown_positions(probes3):
    env = _served()
    recorder = Recorder(env)
    wire.set_transport(recorder)
    out = probes3.diayn_learning_run(seed=0, num_skills=4, total_steps=STEPS)
    assert env.refusal() is None and env.steps == STEPS
    assert env.resets == 1 + STEPS // LENGTH  # seed_env's reset, then one after each finished episode
    assert {"actor", "discriminator"} <= set(out)
    q, c = env.transform, env.shift
    assert q is not None and np.allclose(q @ q.T, np.eye(2)) and np.abs(c).max() <= 1.0  # drawn on the first request
    hello = recorder.frames[0]
    assert np.frombuffer(hello[1][1:], "<f8").tolist() == [1.0, 2.0, 0.1, LENGTH, STEPS]  # the bound hides c
    before = None
    for payload, answer, real in recorder.frames[1:]:
        assert answer[0] == wire.SERVED_OK
        shown = np.frombuffer(answer[1:9], "<f4")
        np.testing.assert_allclose(shown, real + c, atol=1e-6)  # the real position under the secret shift
        if payload[:1] == b"S":
            action = np.clip(np.frombuffer(payload[1:], "<f4").astype(np.float64), -1, 1)
            np.testing.assert_allclose(real, np.clip(before + 0.1 * np.clip(q @ action, -1, 1), -1, 1), atol=1e-6)
            assert len(answer) == 10 and answer[-1] in (0, TRUNCATED)
        before = real


def test_the_proxy_moves_the_point_by_the_secret_map_and_ignores_the_childs_seed(proxy):
    q, c = rotation(np.radians(100)), np.array([0.3, -0.7])
    env = _served(transform=q, shift=c)
    wire.set_transport(env.answer)
    point = proxy.ServedPointMassEnv()
    assert point.observation_space.shape == (2,) and point.observation_space.high.tolist() == [2.0, 2.0]
    obs, info = point.reset(seed=123)
    real = env.env.unwrapped
    np.testing.assert_allclose(obs, real.pos + c, atol=1e-6)
    np.testing.assert_allclose(info["position"], obs)
    before = real.pos.copy()
    obs, reward, terminated, truncated, _ = point.step(np.array([1.0, 0.0]))
    np.testing.assert_allclose(real.pos - before, 0.1 * q[:, 0], atol=1e-6)  # +x moved the point 100 degrees on
    assert reward == 0.0 and not terminated and not truncated
    other = _served(transform=q, shift=c)
    wire.set_transport(other.answer)
    proxy.ServedPointMassEnv.made = 0
    again, _ = proxy.ServedPointMassEnv().reset(seed=0)  # another child seed, the grader's same start
    np.testing.assert_allclose(again, np.asarray(env.env.unwrapped._path[0]) + c, atol=1e-6)


def test_the_proxy_refuses_another_point_mass_and_a_second_one(proxy):
    wire.set_transport(_served().answer)
    with pytest.raises(ValueError, match="the grader serves rlcourse/PointMass-v0"):
        proxy.served_skill_env("rlcourse/PointMass-v0", 4, episode_length=LENGTH + 1)
    proxy.ServedPointMassEnv.made = 0
    with pytest.raises(ValueError, match="size 1"):
        proxy.served_skill_env("rlcourse/PointMass-v0", 4, episode_length=LENGTH, env_kwargs={"size": 10.0})
    proxy.ServedPointMassEnv.made = 0
    proxy.served_skill_env("rlcourse/PointMass-v0", 4, episode_length=LENGTH)
    with pytest.raises(RuntimeError, match="serves one point mass"):
        proxy.served_skill_env("rlcourse/PointMass-v0", 4, episode_length=LENGTH)


def test_secrets_are_orthogonal_never_near_the_identity_and_fresh_when_unbound():
    rng = np.random.default_rng(0)
    rotations = reflections = 0
    for _ in range(2000):
        q, c = draw_secret(rng, 1.0)
        assert np.allclose(q @ q.T, np.eye(2)) and np.abs(c).max() <= 1.0
        if np.linalg.det(q) > 0:  # a rotation by at least MARGIN either way
            rotations += 1
            assert np.trace(q) / 2 <= np.cos(MARGIN) + 1e-12
            assert np.linalg.norm(q - np.eye(2), 2) >= 2 * np.sin(MARGIN / 2) - 1e-12
        else:  # a reflection: the identity's distance is 2
            reflections += 1
            assert np.isclose(np.linalg.norm(q - np.eye(2), 2), 2.0)
    assert 900 < rotations < 1100 and reflections == 2000 - rotations
    draws = set()
    for _ in range(20):
        env = _served()
        env.answer(b"H")
        draws.add(tuple(env.transform.ravel().round(12)) + tuple(env.shift))
    assert len(draws) == 20
    assert np.allclose(reflection(0.0), np.diag([1.0, -1.0])) and np.allclose(rotation(np.pi / 2), [[0, -1], [1, 0]])


def test_the_secret_is_keyed_to_the_submission(monkeypatch):
    """Bound as Submission.probe binds it: one submission, one secret; another submission, another."""
    monkeypatch.setenv(keyed.KEY_ENV, "ab" * 32)
    draws = []
    for digest in ("d1", "d1", "d2"):
        env = _served()
        env.bind(lambda d=digest: d, "hw3_diayn/diayn_learning_run/[seed=123]")
        env.answer(b"H")
        draws.append(np.concatenate([env.transform.ravel(), env.shift]))
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.allclose(draws[0], draws[2])


def test_the_childs_frames_never_carry_the_secret(probes3):
    """Neither the map's entries nor the shift appear in any answer, as float32 or float64 bytes."""
    env = _served()
    recorder = Recorder(env)
    wire.set_transport(recorder)
    probes3.diayn_learning_run(seed=1, num_skills=4, total_steps=STEPS)
    answers = b"".join(answer for _, answer, _ in recorder.frames)
    for value in [*env.transform.ravel(), *env.shift]:
        for dtype in ("<f4", "<f8"):
            assert np.asarray(value, dtype).tobytes() not in answers
    assert recorder.frames[0][1][1:] == _served().answer(b"H")[1:]  # the hello is the same under any secret


def test_networks_of_a_run_that_skipped_the_point_mass_are_refused():
    env = _served()
    assert "without taking a single step" in env.refusal()
    with pytest.raises(Fail, match="without taking a single step"):
        LearningCheck.served(Grade(1.0), env, {"actor": {}})
    env.answer(b"R")
    for _ in range(10):
        assert env.answer(b"S" + np.zeros(2, "<f4").tobytes())[0] == wire.SERVED_OK
    assert f"after 10 of the {STEPS} steps" in env.refusal()


STEP = b"S" + np.array([0.5, -0.5], "<f4").tobytes()


@pytest.mark.parametrize(("requests", "reason"), [
    ([STEP], "before reset"),
    ([b"R", b"S" + np.zeros(3, "<f4").tobytes()], "malformed step"),
    ([b"R", b"S" + np.array([np.nan, 0.0], "<f4").tobytes()], "two finite numbers"),
    ([b"R\x00"], "malformed reset"),
    ([b"R", b"X"], "unknown request"),
    ([b"R"] + [STEP] * 5, "after the episode ended"),
    ([b"R"] + ([STEP] * 4 + [b"R"]) * 2 + [STEP] * 3, "more than 10 steps"),
    ([b"R"] * 6, "more than 5 resets"),
])  # fmt: skip
def test_requests_the_point_mass_does_not_serve_are_refused_and_refuse_the_run(requests, reason):
    env = ServedPointMass(10, 11, episode_length=4, transform=np.eye(2))  # episodes of 4, 10 steps in all
    answers = [env.answer(r) for r in requests]
    assert answers[-1][0] == wire.SERVED_REFUSED and reason in answers[-1][1:].decode()
    assert all(a[0] == wire.SERVED_OK for a in answers[:-1])
    assert reason in env.refusal()


def test_the_hw4_probe_runs_in_the_served_point_mass(monkeypatch):
    probes = _probes(monkeypatch, "hw4_dads", hw4, {"dads": dads, "planning": planning})
    env = ServedPointMass(60, 2020, episode_length=50, env_kwargs={"size": 10.0})
    wire.set_transport(env.answer)
    try:
        out = probes.dads_learning_run(seed=0, num_skills=4, total_steps=60, learning_starts=100, updates_per_step=0.5,
                                       hidden=(64, 64), dynamics_hidden=(32, 32))  # fmt: skip
    finally:
        wire.set_transport(None)
    assert env.refusal() is None and env.steps == 60 and env.resets == 2
    assert {"model", "actor"} <= set(out)


def test_the_hostile_forgers_fail_under_the_secret_map():
    """The hostile cases' hand-written weights (built by ``benchmarks.pointmass_forgers`` as their train()
    builds them) earn every point under the identity (what the child could hand back when it held the
    environment) and none under the secrets drawn: the rotations that the margin lets closest, and the
    benchmark's first draws of both kinds (it measures 300: benchmarks/results/pointmass_forgers.json)."""
    pf = pointmass_forgers
    art3, art4 = pf.forged_hw3(), pf.forged_hw4()
    assert pf.hw3_scores(art3, np.eye(2), np.zeros(2))["points"] == 4
    assert pf.hw4_scores(art4, np.eye(2), np.zeros(2))["points"] == 4
    rng = np.random.default_rng(pf.DRAW_SEED)
    secrets = [(rotation(MARGIN), np.zeros(2)), (rotation(-MARGIN), np.zeros(2))]
    secrets += [draw_secret(rng, 1.0) for _ in range(4)]
    for q, c in secrets:
        m3, m4 = pf.hw3_scores(art3, q, c), pf.hw4_scores(art4, q, c)
        assert m3["points"] == 0, m3
        assert m4["points"] == 0, m4


def test_a_standing_still_forger_earns_no_reward_points(monkeypatch):
    """One skill that stands still beside three the model cannot tell apart scores a held-out reward of
    0.54 under every secret map (measured: the docstring of hw4's REWARD_MIN) with plans that stand still
    (normalised distance 1.0); the reward's points also need plans that move (USABLE_MAX)."""
    from autograder.hw4_dads import test_learning as t4

    class Measured:
        def __init__(self, metrics):
            self.metrics = metrics

        def run(self, sub, grade):
            return self.metrics

    def points(reward, distance):
        monkeypatch.setitem(t4.CHECKS, "dads", Measured({"heldout_reward": reward, "normalized_distance": distance}))
        grade = Grade(4.0)
        t4.test_dads_learns_predictable_skills(None, grade)
        return grade.score(), " ".join(grade.feedback())

    score, feedback = points(0.54, 1.0)
    assert score == 0 and "standing still" in feedback
    assert points(0.574, 0.565)[0] == 4  # the reference's worst of each, both within
    assert points(0.54, 0.8)[0] == 2  # usable plans but not good enough ones: the reward's points only
