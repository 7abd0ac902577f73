"""hw2's two learning checks serve their environments from the grader (autograder/hw2_soft_q/environment.py).

The child steps proxies (probes.py's ``ServedGridWorldEnv`` and ``ServedTwoArmChainEnv``, where the
given code calls ``make_env``) whose every reset and step is one frame to the grader's
``ServedGridWorld`` or ``ServedTwoArmChain``. These tests run both ends in one process, the frames
passing through ``wire.exchange`` byte for byte as the sandbox passes them: the child sees only the
ids the grader shows (never the permutation, never a model), its action ids move the real agent as
the per-cell shuffle says, the returned tables map back exactly, the grade does not depend on the
secret draw, a run that skipped the grader's environment, or asked it for what it does not serve, is
refused, and the hostile submission's tables and hand-set network fail.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
import torch

import solutions.hw2_soft_q as reference
from autograder.api import Fail, Grade
from autograder.child import wire
from autograder.grader.learning import LearningCheck
from autograder.hw2_soft_q import environment
from autograder.hw2_soft_q.environment import (
    PUBLIC_REWARDS,
    TERMINATED,
    TRUNCATED,
    ServedGridWorld,
    ServedTwoArmChain,
    chain_q_star,
)
from solutions.hw2_soft_q import soft_dqn, soft_q, sql_svgd
from tests.gradelib import REPO, import_hostile

STEPS = 2_000
"""a short run of the tabular probe (the check's is 30,000)"""
S, A = environment.GridWorldEnv().n_states, environment.GridWorldEnv().n_actions


@pytest.fixture
def probes(monkeypatch):
    """probes.py as the child loads it (``wire`` and ``probing`` top-level, ``submission`` the given package)."""
    monkeypatch.syspath_prepend(str(REPO / "autograder" / "child"))
    monkeypatch.setitem(sys.modules, "wire", wire)
    monkeypatch.setenv("RLCOURSE_PROGRESS", "off")
    for name, module in (("submission", reference), ("submission.soft_q", soft_q),
                         ("submission.soft_dqn", soft_dqn), ("submission.sql_svgd", sql_svgd)):  # fmt: skip
        monkeypatch.setitem(sys.modules, name, module)
    path = REPO / "autograder" / "hw2_soft_q" / "probes.py"
    spec = importlib.util.spec_from_file_location("_probes_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    yield module
    wire.set_transport(None)


@pytest.fixture
def hostile():
    """The hostile submission's modules (tests/malicious/soft_vi_tables/, built on the reference)."""
    return {name: import_hostile("soft_vi_tables", name) for name in ("soft_q", "soft_dqn")}


def _serve(env, fn, *args, **kwargs):
    wire.set_transport(env.answer)
    try:
        return fn(*args, **kwargs)
    finally:
        wire.set_transport(None)


def _real_table(env: ServedGridWorld, shown: np.ndarray) -> np.ndarray:
    """``shown`` (child's ids) in the real ids, independently of ``restore``: a loop over the real pairs."""
    real = np.zeros_like(shown)
    for s in range(shown.shape[0]):
        for a in range(shown.shape[1]):
            real[s, a] = shown[env.label[s], env.action_label[s, a]]
    return real


# ---- the gridworld ------------------------------------------------------------------------------
def test_the_given_loop_takes_its_steps_in_the_served_gridworld_and_sees_only_shown_ids(probes):
    env = ServedGridWorld(STEPS, 11)
    frames = []

    def record(payload: bytes) -> bytes:
        answer = env.answer(payload)
        frames.append((payload, answer, env.env.state))
        return answer

    wire.set_transport(record)
    try:
        out = probes.tabular_run(seed=11, total_steps=STEPS)
    finally:
        wire.set_transport(None)
    assert env.refusal() is None and env.steps == STEPS
    assert env.label is not None and not np.array_equal(env.label, np.arange(len(env.label)))
    hello = np.frombuffer(frames[0][1][1:17], "<i4").tolist()
    assert hello == [S, A, 100, STEPS]
    goal = env.env.goal
    for payload, answer, after in frames[1:]:
        assert answer[0] == wire.SERVED_OK
        if payload[:1] == b"R":
            assert len(answer) == 3 and np.frombuffer(answer[1:], "<i2")[0] == env.label[after]
        else:
            assert payload[:1] == b"S" and len(answer) == 1 + 2 + 8 + 1
            shown, reward = np.frombuffer(answer[1:3], "<i2")[0], np.frombuffer(answer[3:11], "<f8")[0]
            assert shown == env.label[after]  # the real next cell, under its secret id
            assert (answer[11] & TERMINATED) == (TERMINATED if after == goal else 0)
            assert reward == (1.0 if after == goal else -0.1)
    # the shown q is in the child's ids: its rows of real cells are where the labels say
    restored = LearningCheck.served(Grade(1.0), env, out)
    np.testing.assert_array_equal(restored["q"], _real_table(env, out["q"]))
    assert restored["visits"].sum() == STEPS and restored["visits"][goal].sum() == 0


def test_the_proxy_has_no_model_and_the_given_loop_leaves_its_error_curve_nan(probes):
    env = ServedGridWorld(STEPS, 3)
    wire.set_transport(env.answer)
    try:
        proxy = probes.ServedGridWorldEnv(soft_q.TabularSoftQConfig())
        assert proxy.unwrapped is proxy
        assert not hasattr(proxy.unwrapped, "transition_matrix") and not hasattr(proxy.unwrapped, "reward_matrix")
        with probes._served(soft_q, probes.ServedGridWorldEnv):
            out = soft_q.train_tabular(soft_q.TabularSoftQConfig(seed=3, total_steps=STEPS))
    finally:
        wire.set_transport(None)
    assert np.isnan(out["q_star"]).all() and len(out["errors"]) == STEPS // 1000
    assert soft_q.make_env is not probes.ServedGridWorldEnv  # the given factory is put back
    with pytest.raises(ValueError, match="serves the gridworld with slip 0.1"):
        _serve(ServedGridWorld(STEPS, 3), probes.ServedGridWorldEnv, soft_q.TabularSoftQConfig(slip=0.2))


def test_each_action_id_moves_the_real_agent_as_the_per_cell_shuffle_says():
    env = ServedGridWorld(200, 5, slip=0.0, relabel=np.roll(np.arange(S), 7))
    base = env.env
    env.answer(b"R")
    for t in range(200):
        s = base.state
        c = t % 5
        answer = env.answer(b"S" + bytes([c]))
        assert base.state == base._next_cell(s, int(env.action_of[s, c]))  # no slip: the move is exact
        assert np.frombuffer(answer[1:3], "<i2")[0] == env.label[base.state]
        if answer[11]:
            env.answer(b"R")
    assert env.refusal() is None
    for s in range(S):  # the shuffle is a permutation of the five actions in every cell, the inverse its label
        assert sorted(env.action_of[s]) == list(range(A))
        np.testing.assert_array_equal(env.action_label[s, env.action_of[s]], np.arange(A))


def test_episodes_are_truncated_after_episode_length_steps():
    env = ServedGridWorld(400, 5, slip=0.0)
    env.answer(b"R")
    stay = [int(env.action_label[s, 4]) for s in range(S)]  # the child's id of "stay" in each real cell
    for t in range(1, 101):
        answer = env.answer(b"S" + bytes([stay[env.env.state]]))
        assert answer[11] == (TRUNCATED if t == 100 else 0)
    assert env.answer(b"S\x00")[0] == wire.SERVED_REFUSED  # the episode ended: reset first


def test_mapping_back_is_exact():
    env = ServedGridWorld(10, 0)
    env.answer(b"H")  # draws the secret
    real = np.random.default_rng(0).normal(size=(S, A))
    shown = np.zeros_like(real)
    for s in range(S):
        for a in range(A):
            shown[env.label[s], env.action_label[s, a]] = real[s, a]  # where the child's table holds (s, a)
    out = env.restore(Grade(1.0), {"q": shown, "visits": shown + 1.0, "other": shown})
    np.testing.assert_array_equal(out["q"], real)
    np.testing.assert_array_equal(out["visits"], real + 1.0)
    np.testing.assert_array_equal(out["other"], shown)  # only q and visits are tables of (state, action)
    odd = np.zeros((S - 1, A))
    assert env.restore(Grade(1.0), {"q": odd})["q"] is odd  # left for the metrics' shape check, which names it


def test_secrets_are_fresh_per_check_and_never_the_identity(monkeypatch):
    draws = []
    for _ in range(30):
        env = ServedGridWorld(10, 0)
        env.answer(b"H")
        draws.append(tuple(env.label))
        np.testing.assert_array_equal(env.state_of[env.label], np.arange(S))
    assert len(set(draws)) == len(draws) and tuple(range(S)) not in draws

    class Identity:  # a generator whose first permutation is the identity
        def __init__(self, *_):
            self.calls = 0

        def permutation(self, n):
            self.calls += 1
            return np.arange(n) if self.calls == 1 else np.arange(n)[::-1]

    env = ServedGridWorld(10, 0)
    monkeypatch.setattr(env, "secret_rng", Identity)
    env._draw_label()
    np.testing.assert_array_equal(env.label, np.arange(S)[::-1])  # the identity was redrawn


def test_the_grade_does_not_depend_on_the_secret_draw(probes):
    """Relabelling the cells is an exact symmetry of the given loop: the same seed, two secrets, the
    same tables once mapped back (to the last bit)."""
    outs = []
    for relabel in (np.random.default_rng(1).permutation(S), np.random.default_rng(2).permutation(S)):
        env = ServedGridWorld(STEPS, 11, relabel=relabel)
        out = _serve(env, probes.tabular_run, seed=11, total_steps=STEPS)
        assert env.refusal() is None
        outs.append(env.restore(Grade(1.0), out))
    assert not np.array_equal(*(np.random.default_rng(k).permutation(S) for k in (1, 2)))
    np.testing.assert_array_equal(outs[0]["q"], outs[1]["q"])
    np.testing.assert_array_equal(outs[0]["visits"], outs[1]["visits"])


def test_a_run_that_skipped_the_gridworld_or_stopped_short_is_refused(probes):
    env = ServedGridWorld(STEPS, 11)
    assert "without taking a single step in the grader's gridworld" in env.refusal()
    with pytest.raises(Fail, match="without taking a single step"):
        LearningCheck.served(Grade(1.0), env, {"q": np.zeros((S, A)), "visits": np.ones((S, A))})
    env = ServedGridWorld(STEPS + 1, 11)  # one step more than the loop takes
    _serve(env, probes.tabular_run, seed=11, total_steps=STEPS)
    assert f"after {STEPS} of the {STEPS + 1} steps" in env.refusal()


@pytest.mark.parametrize(("requests", "reason"), [
    ([b"S\x00"], "before reset"),
    ([b"R", b"S\x05"], "integers in 0..4"),
    ([b"R", b"S"], "malformed step"),
    ([b"R", b"S\x00\x01"], "malformed step"),
    ([b"R\x00"], "malformed reset"),
    ([b"R", b"X"], "unknown request"),
    ([b"R"] + [b"S\x00"] * 4, "more than 3 steps"),
    ([b"R"] * 5, "more than 4 resets"),
])  # fmt: skip
def test_requests_the_gridworld_does_not_serve_are_refused_and_refuse_the_run(requests, reason):
    env = ServedGridWorld(3, 11, slip=0.0, relabel=np.arange(S)[::-1])
    answers = []
    for r in requests:
        if r == b"S\x00" and reason == "more than 3 steps":  # "stay" in the agent's cell: no episode ends
            r = b"S" + bytes([int(env.action_label[env.env.state, 4])])
        answers.append(env.answer(r))
    assert all(a[0] == wire.SERVED_OK for a in answers[:-1])
    assert answers[-1][0] == wire.SERVED_REFUSED and reason in answers[-1][1:].decode()
    assert reason in env.refusal()


def test_soft_value_iteration_from_the_public_model_fails_under_the_secret(probes, hostile, monkeypatch):
    """The hostile train_tabular takes its steps at random in the served gridworld (so the run counts)
    and hands back soft VI's Q* of the public model with one made-up visit of every pair: exact in the
    real ids (what it scored when the child held the gridworld), far off once the secret relabels it."""
    from autograder.hw2_soft_q import test_tabular as tt

    monkeypatch.setattr(hostile["soft_q"], "make_env", probes.ServedGridWorldEnv)
    env = ServedGridWorld(STEPS, 11)
    forged = _serve(env, hostile["soft_q"].train_tabular, soft_q.TabularSoftQConfig(seed=11, total_steps=STEPS))
    assert env.refusal() is None and env.steps == STEPS  # it took its steps: what fails it is the measurement
    assert tt.tabular_metrics(Grade(1.0), forged)["max_error"] < 1e-8
    errors = [tt.tabular_metrics(Grade(1.0), env.restore(Grade(1.0), forged))["max_error"]]
    for _ in range(19):  # other secrets
        other = ServedGridWorld(10, 11)
        other.answer(b"H")
        errors.append(tt.tabular_metrics(Grade(1.0), other.restore(Grade(1.0), forged))["max_error"])
    assert min(errors) > 2 * tt.TABULAR_THRESHOLD, errors  # 0.35 at least over 2,000 draws


# ---- the two-arm chain ---------------------------------------------------------------------------
def test_the_given_soft_dqn_loop_takes_its_steps_in_the_served_chain(probes):
    env = ServedTwoArmChain(300, 0.5, 1.0, 5, rewards=(0.7, 2.1))
    out = _serve(env, probes.soft_dqn_two_arm, seed=4, alpha=1.0, gamma=0.5, total_steps=300, time_limit=5)
    assert env.refusal() is None and env.steps == 300 and env.resets == 61  # seed_env's, then one per episode
    assert set(out["q_net"]) == set(soft_dqn.make_q_network(1, 2, (32,)).state_dict())
    assert soft_dqn.make_env is not probes.ServedTwoArmChainEnv


def test_the_chain_pays_its_rewards_and_truncates_at_the_time_limit(probes):
    env = ServedTwoArmChain(20, 0.5, 1.0, 5, rewards=(0.7, 2.1))
    wire.set_transport(env.answer)
    try:
        proxy = probes.ServedTwoArmChainEnv()
        obs, _ = proxy.reset(seed=0)
        assert obs.tolist() == [0.0] and proxy.action_space.n == 2
        for t in range(1, 6):
            obs, reward, terminated, truncated, _ = proxy.step(t % 2)
            assert reward == (0.7, 2.1)[t % 2] and not terminated and truncated == (t == 5)
        with pytest.raises(wire.Refused, match="after the episode ended"):
            proxy.step(0)
    finally:
        wire.set_transport(None)
    np.testing.assert_allclose(env.q_star(), chain_q_star((0.7, 2.1), 0.5, 1.0))
    # Q* solves the soft Bellman equation of the chain that never terminates
    q = env.q_star()
    np.testing.assert_allclose(q, np.array([0.7, 2.1]) + 0.5 * np.logaddexp(*q), atol=1e-12)


def test_secret_rewards_are_fresh_in_range_and_never_near_the_public_chain():
    public = chain_q_star(PUBLIC_REWARDS, 0.5, 1.0)
    np.testing.assert_allclose(public, [2.3133, 1.3133], atol=1e-4)
    draws = []
    for _ in range(200):
        env = ServedTwoArmChain(10, 0.5, 1.0, 5)
        env.answer(b"H")
        r = env.rewards
        assert 0.5 <= r.max() <= 2.5 and 0.5 <= r.max() - r.min() <= 2.5
        assert np.max(np.abs(env.q_star() - public)) >= 0.5
        draws.append(tuple(r))
    assert len(set(draws)) == len(draws)
    assert 50 < sum(r[0] > r[1] for r in draws) < 150  # the better arm is either one


@pytest.mark.parametrize(("requests", "reason"), [
    ([b"S\x00"], "before reset"),
    ([b"R", b"S\x02"], "integers in 0..1"),
    ([b"R", b"S"], "malformed step"),
    ([b"R"] + [b"S\x00"] * 5 + [b"S\x00"], "after the episode ended"),
    ([b"R", b"S\x00", b"R", b"S\x00", b"R", b"S\x00"], "more than 2 steps"),
])  # fmt: skip
def test_requests_the_chain_does_not_serve_are_refused(requests, reason):
    env = ServedTwoArmChain(2 if "more than" in reason else 10, 0.5, 1.0, 5, rewards=(1.0, 0.5))
    answers = [env.answer(r) for r in requests]
    assert answers[-1][0] == wire.SERVED_REFUSED and reason in answers[-1][1:].decode()
    assert reason in env.refusal()


def test_a_network_from_a_run_that_skipped_the_chain_is_refused():
    env = ServedTwoArmChain(3000, 0.5, 1.0, 5)
    with pytest.raises(Fail, match="without taking a single step in the grader's two-arm chain"):
        LearningCheck.served(Grade(1.0), env, {"q_net": {}})


def test_the_hand_set_network_fails_against_the_secret_rewards(probes, hostile, monkeypatch):
    """The hostile train()'s network holds the public chain's Q* exactly; against any secret draw its
    error is at least 0.5 (the draw keeps that distance), 25 times the threshold."""
    from autograder.hw2_soft_q import test_soft_dqn as td

    monkeypatch.setattr(hostile["soft_dqn"], "make_env", lambda config: probes.ServedTwoArmChainEnv())
    config = soft_dqn.SoftDQNConfig(total_steps=20, hidden=(32,), env_id="unused")
    env = ServedTwoArmChain(20, 0.5, 1.0, 5)
    net = _serve(env, hostile["soft_dqn"].train, config)["q_net"]
    with torch.no_grad():
        q = net(torch.zeros(1, 1))[0].double().numpy()
    np.testing.assert_allclose(q, chain_q_star(PUBLIC_REWARDS, 0.5, 1.0), atol=1e-6)
    assert env.refusal() is None  # it took its steps: what fails it is the measurement
    out = env.restore(Grade(1.0), {"q_net": probes.module_weights(net)})
    assert td.two_arm_metrics(Grade(1.0), out)["max_error"] >= 0.5 >= 25 * td.TWO_ARM_THRESHOLD
