"""The reference HER storage and buffer, checked by brute force on small episodes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import rlcourse  # noqa: F401
from solutions.hw6_her.her import EpisodeStorage, HerReplayBuffer, agent_batch


def _episode(T: int, e: int) -> dict:
    ts = np.arange(T + 1)
    return {"observation": np.stack([np.full(T + 1, e), ts], 1), "achieved_goal": np.stack([np.full(T + 1, e), ts], 1),
            "desired_goal": np.full((T, 2), -1.0), "action": np.arange(T), "reward": -np.ones(T),
            "terminated": np.zeros(T)}


def test_storage_ring_overwrites_oldest():
    st = EpisodeStorage.empty(3, 5, 2, 2)
    for e, T in enumerate([2, 5, 1, 4]):
        st.add_episode(_episode(T, e))
    assert st.n_episodes == 3 and st.next_slot == 1
    assert list(st.length) == [4, 5, 1] and st.n_transitions == 10
    assert st.observation[0, 4, 0] == 3  # episode 3 replaced episode 0


def test_storage_rejects_bad_episodes():
    st = EpisodeStorage.empty(2, 3, 2, 2)
    bad = _episode(3, 0)
    bad["achieved_goal"] = bad["achieved_goal"][:-1]
    for ep in (bad, _episode(4, 0)):
        try:
            st.add_episode(ep)
        except ValueError:
            continue
        raise AssertionError("a malformed episode was stored")


def test_buffer_on_bitflip_relabels_and_rewards_agree():
    env = gym.make("rlcourse/BitFlip-v0", n_bits=6)
    buf = HerReplayBuffer(env.unwrapped, 100, 6, 6, 6, strategy="future", k=4)
    rng = np.random.default_rng(0)
    for ep in range(20):
        obs, _ = env.reset(seed=ep)
        tr = {"observation": [obs["observation"]], "achieved_goal": [obs["achieved_goal"]], "desired_goal": [],
              "action": [], "reward": [], "terminated": []}
        done = False
        while not done:
            a = int(rng.integers(6))
            g = obs["desired_goal"]
            obs, r, term, trunc, _ = env.step(a)
            for k, v in (("observation", obs["observation"]), ("achieved_goal", obs["achieved_goal"]),
                         ("desired_goal", g), ("action", a), ("reward", r), ("terminated", float(term))):
                tr[k].append(v)
            done = term or trunc
        buf.add_episode({k: np.asarray(v) for k, v in tr.items()})
    batch = buf.sample(4096, rng)
    want = np.array([0.0 if np.array_equal(a, g) else -1.0
                     for a, g in zip(batch["next_achieved_goal"], batch["desired_goal"])])
    np.testing.assert_array_equal(batch["reward"], want)
    np.testing.assert_array_equal(batch["terminated"], want == 0)
    assert abs(batch["relabelled"].mean() - 0.8) < 0.03
    assert (batch["reward"][batch["relabelled"]] == 0).mean() > 0.1  # hindsight successes exist
    # one bit flipped per transition
    assert np.all(np.abs(batch["next_observation"] - batch["observation"]).sum(1) == 1)
    flat = agent_batch(batch)
    assert flat["obs"].shape == (4096, 12) and flat["next_obs"].shape == (4096, 12)
    np.testing.assert_array_equal(flat["obs"][:, 6:], batch["desired_goal"])
