"""Trusted drivers that run inside the sandbox: they build storages, generators and configs around
the student's functions and return plain data. They hold no expected values."""

from __future__ import annotations

import numpy as np
from probing import submission

from rlcourse.agents.sac import module_weights

her = submission("her")


def _exact_reward(achieved_goal, desired_goal, info=None):
    return -np.any(np.asarray(achieved_goal) != np.asarray(desired_goal), axis=-1).astype(np.float32)


def _exact_terminated(achieved_goal, desired_goal, info=None):
    return np.all(np.asarray(achieved_goal) == np.asarray(desired_goal), axis=-1)


def coded_storage(lengths: list[int], max_steps: int) -> her.EpisodeStorage:
    """Episodes whose every entry names its place: ``s_t`` of episode ``e`` is ``(e, t, 7)``, its
    achieved goal ``ag_t`` is ``(e, t)``, the action of transition ``t`` is ``1000 e + t``; goals
    are ``(-1, -1)`` (never achieved), so stored rewards are -1 and nothing terminates."""
    st = her.EpisodeStorage.empty(len(lengths), max_steps, 3, 2, (), np.int64)
    for e, T in enumerate(lengths):
        ts = np.arange(T + 1, dtype=np.float32)
        st.add_episode({
            "observation": np.stack([np.full(T + 1, e), ts, np.full(T + 1, 7)], axis=1),
            "achieved_goal": np.stack([np.full(T + 1, e), ts], axis=1),
            "desired_goal": np.full((T, 2), -1.0),
            "action": 1000 * e + np.arange(T),
            "reward": np.full(T, -1.0),
            "terminated": np.zeros(T),
        })
    return st


def her_batch(lengths: list[int], strategy: str, k: int, batch_size: int, seed: int) -> dict:
    """``sample_her_batch`` on a coded storage with exact-match reward / termination functions."""
    st = coded_storage(lengths, max(lengths))
    calls = {"reward": 0, "terminated": 0}

    def reward(ag, g, info=None):
        calls["reward"] += 1
        return _exact_reward(ag, g, info)

    def terminated(ag, g, info=None):
        calls["terminated"] += 1
        return _exact_terminated(ag, g, info)

    out = her.sample_her_batch(st, batch_size, strategy, k, reward, terminated, np.random.default_rng(seed))
    out = {key: np.asarray(v) for key, v in out.items()}
    out["relabelled"] = out["relabelled"].astype(bool)
    out["calls_reward"], out["calls_terminated"] = calls["reward"], calls["terminated"]
    return out


def transition_indices(lengths: list[int], batch_size: int, seed: int) -> list:
    ep, t = her.sample_transition_indices(np.asarray(lengths), batch_size, np.random.default_rng(seed))
    return [np.asarray(ep), np.asarray(t)]


def goal_index(t: np.ndarray, lengths: np.ndarray, strategy: str, seed: int) -> np.ndarray:
    return np.asarray(her.hindsight_goal_index(t, lengths, strategy, np.random.default_rng(seed)))


def relabel(batch: dict, new_goal: np.ndarray, mask: np.ndarray, threshold: float) -> dict:
    """``relabel`` with a distance-threshold reward (-1 outside ``threshold``) and a success termination;
    also reports how often each function was called and with what batch shape, and whether the
    input batch was modified."""
    before = {k: np.array(v, copy=True) for k, v in batch.items()}
    seen = {"reward": [], "terminated": []}

    def reward(ag, g, info=None):
        seen["reward"].append(list(np.shape(ag)))
        return -(np.linalg.norm(np.asarray(ag) - np.asarray(g), axis=-1) > threshold).astype(np.float32)

    def terminated(ag, g, info=None):
        seen["terminated"].append(list(np.shape(ag)))
        return np.linalg.norm(np.asarray(ag) - np.asarray(g), axis=-1) <= threshold

    out = her.relabel(batch, new_goal, mask, reward, terminated)
    result = {key: np.asarray(v) for key, v in out.items()}
    result["reward_call_shapes"] = seen["reward"]
    result["terminated_call_shapes"] = seen["terminated"]
    result["input_unchanged"] = all(np.array_equal(before[k], batch[k]) for k in before)
    return result


def train_bitflip(seed: int, bits: int, cycles: int, her_on: bool = True) -> dict:
    """The student's bit-flipping DQN with a small budget; returns the trained Q-network's weights
    (the grader measures the greedy policy itself)."""
    dqn = submission("dqn")
    cfg = dqn.BitFlipDQNConfig(seed=seed, bits=bits, her=her_on, cycles=cycles, eval_every=cycles,
                               eval_episodes=1, buffer_size=50_000)  # fmt: skip
    out = dqn.train(cfg)
    return {"q": module_weights(out["q"])}
