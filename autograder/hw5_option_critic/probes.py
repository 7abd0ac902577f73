"""Trusted drivers run inside the sandbox: they build configs around the submission and return plain data.

Learning checks return the learned tables only; the grader rolls them out itself. Their runs live in
the grader (``autograder/hw5_option_critic/environment.py``): ``learn`` hands train() a proxy of
``FourRoomsBatch`` whose every reset and step is one round trip there, and sees only the ids the
grader shows."""

from __future__ import annotations

import sys

import numpy as np
import wire
from probing import submission
from served_batch import ServedBatch


def plan(**kwargs) -> dict:
    """``options.plan(PlanningConfig(**kwargs))``: values and sweep counts of both option sets."""
    options = submission("options")
    out = options.plan(options.PlanningConfig(**kwargs))
    return {name: {"values": r["values"], "iterations": int(r["iterations"]), "first": r["history"][:4]}
            for name, r in out.items()}


#: what each agent's train() hands back for the grader's rollouts
TABLES = {
    "option_critic": ("q_omega", "policy", "termination"),
    "actor_critic": ("policy",),
    "sarsa": ("q",),
}


class ServedFourRoomsBatch(ServedBatch):
    """``FourRoomsBatch``'s interface (what the given train() loops use) over the grader's runs.

    Every :meth:`reset` and :meth:`step` is one round trip to the grader, which steps the real runs
    (``served_batch.ServedBatch``); states and actions are the ids the grader shows (a secret
    relabelling of the cells, the actions shuffled per cell). :meth:`end_episodes` also keeps the
    counters (``episode``, ``t``, ``lengths``, ``active``) as ``FourRoomsBatch`` does. Only one is
    made per check.
    """

    num_actions, noun, action_kinds = 4, "run", "iub"
    made = 0

    def __init__(self, n: int, rng: object = None, *, episodes: int, episode_length: int = 1000, **_: object):
        ServedFourRoomsBatch.made += 1
        if ServedFourRoomsBatch.made > 1:
            raise RuntimeError("a learning check serves one FourRoomsBatch: train() made a second one")
        served_n, served_episodes, served_max = np.frombuffer(wire.exchange(b"H"), dtype="<i4").tolist()
        if (int(n), int(episodes), int(episode_length)) != (served_n, served_episodes, served_max):
            raise ValueError(f"the grader serves {served_n} runs of {served_episodes} episodes of at most {served_max} "
                             f"steps, and train() asked for {n} runs, {episodes} episodes, {episode_length} steps: "
                             "build the environment from the config train() was given")
        super().__init__(served_n)
        self.episodes, self.episode_length = served_episodes, served_max
        self.episode = np.zeros(self.n, dtype=np.int64)
        self.t = np.zeros(self.n, dtype=np.int64)
        self.lengths = np.zeros((self.n, self.episodes), dtype=np.int64)
        self.active = np.ones(self.n, dtype=bool)

    @classmethod
    def from_config(cls, config, rng=None) -> ServedFourRoomsBatch:
        return cls(config.num_runs, rng, episodes=config.episodes, episode_length=config.episode_length)

    def _stepped(self) -> None:
        self.t += 1

    def _live(self) -> np.ndarray:
        return self.active

    def _restart(self, idx: np.ndarray) -> np.ndarray:
        self.lengths[idx, self.episode[idx]] = self.t[idx]
        self.episode[idx] += 1
        self.t[idx] = 0
        finished = self.episode[idx] >= self.episodes
        self.active[idx[finished]] = False
        return idx[~finished]

    @property
    def total_steps(self) -> int:
        return int(self.lengths.sum())

    @property
    def running(self) -> bool:
        return bool(self.active.any())


def learn(agent: str, **kwargs) -> dict:
    """Train one agent on many runs at once in the grader's four-rooms runs (``ServedFourRoomsBatch``,
    where train() looks for ``FourRoomsBatch``); returns its learned tables (no statistics of its own)."""
    module = submission(agent)
    holders = [m for m in (module, sys.modules.get("rlcourse.envs.four_rooms")) if hasattr(m, "FourRoomsBatch")]
    real = [m.FourRoomsBatch for m in holders]
    for m in holders:
        m.FourRoomsBatch = ServedFourRoomsBatch
    config_cls = {"option_critic": "OptionCriticConfig", "actor_critic": "ActorCriticConfig", "sarsa": "SarsaConfig"}
    try:
        out = module.train(getattr(module, config_cls[agent])(**kwargs))
    finally:
        for m, cls in zip(holders, real):
            m.FourRoomsBatch = cls
    return {key: np.asarray(out[key], dtype=np.float64) for key in TABLES[agent]}


def option_critic_trace(**kwargs) -> dict:
    """A short option-critic training with every step recorded, and the final tables."""
    option_critic = submission("option_critic")
    out = option_critic.train(option_critic.OptionCriticConfig(**kwargs))
    return {key: np.asarray(out[key]) for key in ("q_u", "policy", "termination")} | {
        "trajectory": {k: np.asarray(v) for k, v in out["trajectory"].items()}
    }
