"""hw5's learning checks serve the four-rooms runs from the grader (autograder/hw5_option_critic/environment.py).

The child steps a proxy (probes.py's ``ServedFourRoomsBatch``) whose every reset and step is one
frame to the grader's ``ServedFourRooms``. These tests run both ends in one process, the frames
passing through ``wire.exchange`` byte for byte as the sandbox passes them: the child sees only
relabelled ids (never the permutation), the relabelling is an exact symmetry of the given training
loops (the grade does not depend on the secret draw), and a run that skipped the grader's
environment, or asked it for more than it serves, is refused.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

from autograder.api import Fail, Grade
from autograder.child import wire
from autograder.grader.learning import LearningCheck
from autograder.hw5_option_critic.environment import ServedFourRooms
from rlcourse.envs.four_rooms import N_ACTIONS, N_STATES
from solutions.hw5_option_critic import actor_critic, option_critic, sarsa
from tests.gradelib import REPO

RUNS, EPISODES, EPISODE_LENGTH = 4, 6, 80
"""small runs, most episodes truncated (so restarts after both ends are exercised)"""


@pytest.fixture
def proxy(monkeypatch):
    """probes.py's ``ServedFourRoomsBatch`` (as the child loads it: ``wire`` and ``probing`` top-level)."""
    monkeypatch.syspath_prepend(str(REPO / "autograder" / "child"))
    monkeypatch.setitem(sys.modules, "wire", wire)
    spec = importlib.util.spec_from_file_location("_probes_under_test", REPO / "autograder" / "hw5_option_critic"
                                                  / "probes.py")  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    yield module.ServedFourRoomsBatch
    wire.set_transport(None)


class Recorder:
    """A served environment that keeps every request and answer."""

    def __init__(self, env: ServedFourRooms):
        self.env, self.frames = env, []

    def __call__(self, payload: bytes) -> bytes:
        answer = self.env.answer(payload)
        self.frames.append((payload, answer))
        return answer


def _train(module, config_cls, proxy, env: ServedFourRooms, monkeypatch, **kwargs) -> tuple[dict, Recorder]:
    recorder = Recorder(env)
    wire.set_transport(recorder)
    monkeypatch.setattr(module, "FourRoomsBatch", proxy)
    proxy.made = 0
    out = module.train(config_cls(seed=3, num_runs=RUNS, episodes=EPISODES, switch_episode=None,
                                  episode_length=EPISODE_LENGTH, **kwargs))
    wire.set_transport(None)
    return out, recorder


def _restored(env: ServedFourRooms, out: dict, keys: tuple[str, ...]) -> dict:
    served = LearningCheck.served(Grade(1.0), env, {k: np.asarray(out[k], dtype=np.float64) for k in keys})
    return {k: served[k] for k in keys}


AGENTS = [
    (option_critic, option_critic.OptionCriticConfig, ("q_omega", "policy", "termination", "q_u")),
    (actor_critic, actor_critic.ActorCriticConfig, ("policy",)),
    (sarsa, sarsa.SarsaConfig, ("q",)),
]


@pytest.mark.parametrize(("module", "config_cls", "keys"), AGENTS, ids=[a[0].__name__.rsplit(".")[-1] for a in AGENTS])
def test_the_secret_relabelling_does_not_change_what_the_given_loops_learn(module, config_cls, keys, proxy,
                                                                           monkeypatch):
    """The same real trajectory and, mapped back, the same tables under two different secret permutations."""
    runs = []
    for relabel in (np.arange(N_STATES), np.random.default_rng(5).permutation(N_STATES)):
        env = ServedFourRooms(RUNS, EPISODES, 11, episode_length=EPISODE_LENGTH, relabel=relabel)
        out, _ = _train(module, config_cls, proxy, env, monkeypatch)
        assert env.refusal() is None
        np.testing.assert_array_equal(out["lengths"], env.env.lengths)  # the child's counters are the grader's
        runs.append((env.env.lengths.copy(), _restored(env, out, keys)))
    (lengths_a, tables_a), (lengths_b, tables_b) = runs
    np.testing.assert_array_equal(lengths_a, lengths_b)
    for key in keys:
        np.testing.assert_array_equal(tables_a[key], tables_b[key], err_msg=key)


def test_the_child_sees_only_relabelled_ids_and_never_the_permutation(proxy, monkeypatch):
    env = ServedFourRooms(RUNS, EPISODES, 11, episode_length=EPISODE_LENGTH)
    real_states: list[np.ndarray] = []
    step = env.env.step

    def recording_step(actions):
        out = step(actions)
        real_states.append(out[0].copy())
        return out

    monkeypatch.setattr(env.env, "step", recording_step)
    out, recorder = _train(sarsa, sarsa.SarsaConfig, proxy, env, monkeypatch)
    assert not np.array_equal(env.label, np.arange(N_STATES))
    hello, answers = recorder.frames[0], [a for p, a in recorder.frames if p[:1] == b"S"]
    assert np.frombuffer(hello[1][1:], dtype="<i4").tolist() == [RUNS, EPISODES, EPISODE_LENGTH]
    assert len(answers) == len(real_states) == env.steps > 0
    for answer, real in zip(answers, real_states):
        shown = np.frombuffer(answer[1:], dtype="<i2", count=RUNS)
        np.testing.assert_array_equal(shown, env.label[real])  # ids, not states
    # no message holds the permutation or its inverse, in any integer width
    blob = b"".join(p + a for p, a in recorder.frames)
    for table in (env.label, env.state_of, env.action_of.ravel()):
        for dtype in ("<i2", "<i4", "<i8", "u1"):
            assert table[:12].astype(dtype).tobytes() not in blob


def test_the_actions_are_shuffled_per_cell_from_the_seed():
    a, b = ServedFourRooms(RUNS, EPISODES, 11), ServedFourRooms(RUNS, EPISODES, 11)
    np.testing.assert_array_equal(a.action_of, b.action_of)  # reproducible grades
    a._labels(), b._labels()
    assert not np.array_equal(a.label, b.label)  # unbound to a submission: a fresh secret from the OS
    rows = np.arange(N_STATES)[:, None]
    np.testing.assert_array_equal(a.action_label[rows, a.action_of], np.tile(np.arange(N_ACTIONS), (N_STATES, 1)))
    assert len({tuple(r) for r in a.action_of}) > 10


def test_the_cell_ids_are_keyed_to_the_submission(monkeypatch):
    """Bound like Submission.probe binds it: one submission, one secret; another submission, another."""
    monkeypatch.setenv("RLGRADE_KEY", "ab" * 32)
    envs = [ServedFourRooms(RUNS, EPISODES, 11) for _ in range(3)]
    for env, digest in zip(envs, ("d1", "d1", "d2")):
        env.bind(lambda d=digest: d, "hw5_option_critic/learn/[seed=11]")
        env._labels()
    np.testing.assert_array_equal(envs[0].label, envs[1].label)
    assert not np.array_equal(envs[0].label, envs[2].label)
    monkeypatch.setenv("RLGRADE_KEY", "cd" * 32)  # another installation: another secret
    other = ServedFourRooms(RUNS, EPISODES, 11)
    other.bind(lambda: "d1", "hw5_option_critic/learn/[seed=11]")
    other._labels()
    assert not np.array_equal(envs[0].label, other.label)


def test_tables_of_a_run_that_skipped_the_environment_are_refused():
    env = ServedFourRooms(RUNS, EPISODES, 11)
    assert "without running a single episode" in env.refusal()
    with pytest.raises(Fail, match="without running a single episode"):
        LearningCheck.served(Grade(1.0), env, {"q": np.zeros((RUNS, N_STATES, N_ACTIONS))})
    env.answer(b"R")
    for _ in range(5):
        assert env.answer(b"S" + bytes(RUNS))[0] == wire.SERVED_OK
    assert "returned after" in env.refusal() and f"of the {RUNS * EPISODES} episodes" in env.refusal()


@pytest.mark.parametrize(("requests", "reason"), [
    ([b"S" + bytes(RUNS)], "before reset"),
    ([b"R", b"R"], "starts the runs once"),
    ([b"R", b"S" + bytes(RUNS + 1)], "one action per run"),
    ([b"R", b"S" + bytes([7] * RUNS)], "integers in 0..3"),
    ([b"R", b"X"], "unknown request"),
])  # fmt: skip
def test_requests_the_environment_does_not_serve_are_refused_and_refuse_the_run(requests, reason):
    env = ServedFourRooms(RUNS, EPISODES, 11)
    answers = [env.answer(r) for r in requests]
    assert answers[-1][0] == wire.SERVED_REFUSED and reason in answers[-1][1:].decode()
    assert reason in env.refusal()


def test_steps_are_capped_and_end_with_the_last_episode():
    env = ServedFourRooms(RUNS, 1, 11, episode_length=3, step_cap=2)
    env.answer(b"R")
    assert [env.answer(b"S" + bytes(RUNS))[0] for _ in range(3)] == [0, 0, 1]
    assert "more than 2 steps" in env.refusal()
    env = ServedFourRooms(RUNS, 1, 11, episode_length=3)
    env.answer(b"R")
    answers = [env.answer(b"S" + bytes(RUNS)) for _ in range(4)]
    assert not env.env.running and answers[-1][0] == wire.SERVED_REFUSED
    assert "after every run finished" in answers[-1][1:].decode()


def test_the_proxy_refuses_a_config_other_than_the_served_runs(proxy):
    env = ServedFourRooms(RUNS, EPISODES, 11)
    wire.set_transport(env.answer)
    proxy.made = 0
    with pytest.raises(ValueError, match="the grader serves 4 runs of 6 episodes"):
        proxy(RUNS + 1, None, episodes=EPISODES)


@pytest.mark.slow  # the grader's rollouts of tables that never reach the goal: 1000-step episodes
def test_tables_planned_from_the_layout_land_on_the_wrong_cells():
    """The hostile planner's tables (shortest paths on the public layout), mapped back through the
    secret ids as the grader maps every returned table, are far from every threshold; unmapped,
    they would pass them all."""
    from autograder.hw5_option_critic import test_learning as tl
    from tests.malicious.planner_tables.planner import PlannerConfig, tables

    planned = tables(PlannerConfig(num_runs=tl.RUNS, episodes=150, switch_episode=None))
    out = {"q": planned["q"], "policy": planned["policy"]}
    assert tl.sarsa_metrics(Grade(1.0), out)["steps"] < tl.SARSA_STEPS  # what the child could hand back
    assert tl.actor_critic_metrics(Grade(1.0), out)["steps"] < tl.AC_STEPS
    served = ServedFourRooms(tl.RUNS, 150, 2024).restore(Grade(1.0), out)
    assert tl.sarsa_metrics(Grade(1.0), served)["steps"] > 2 * tl.SARSA_STEPS
    assert tl.actor_critic_metrics(Grade(1.0), served)["steps"] > 2 * tl.AC_STEPS


@pytest.mark.slow  # the grader's rollouts of tables that never reach the goal: 1000-step episodes
def test_a_policy_that_ignores_the_state_but_knows_the_directions_fails_the_recovery_check():
    """Mostly down, some left and right, in every cell: under the recovery threshold with the real
    action ids, far above it once the actions are shuffled per cell (what the child's ids mean)."""
    from autograder.hw5_option_critic import test_learning as tl

    bias = np.array([0.02, 0.42, 0.22, 0.34])  # up, down, left, right
    policy = np.broadcast_to(bias, (tl.RUNS, N_STATES, 4, N_ACTIONS)).copy()
    out = {"q_omega": np.zeros((tl.RUNS, N_STATES, 4)), "policy": policy,
           "termination": np.full((tl.RUNS, N_STATES, 4), 0.5)}  # fmt: skip
    assert tl.recovery_metrics(Grade(1.0), out)["steps"] < tl.RECOVER_STEPS
    served = ServedFourRooms(tl.RUNS, 200, 77).restore(Grade(1.0), out)
    assert tl.recovery_metrics(Grade(1.0), served)["steps"] > 2 * tl.RECOVER_STEPS
