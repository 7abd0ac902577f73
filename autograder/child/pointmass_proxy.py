"""The child's side of the served point mass (``autograder/grader/served_pointmass.py``): a proxy with
the point mass's interface whose every ``reset`` and ``step`` is one round trip to the grader.

Only the probes of hw3's and hw4's learning checks import it (their sandboxes pre-import gymnasium
and rlcourse; the child's own modules never do). :func:`serving` puts :func:`served_skill_env`
where the student's module calls ``make_skill_env`` (the given ``make_env`` does), for the
duration of one train().
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
import wire
from gymnasium import spaces

from rlcourse.skills import SkillWrapper

ENV_ID = "rlcourse/PointMass-v0"


class ServedPointMassEnv(gym.Env):
    """The point mass as the grader serves it: the shown position (the real one under a secret the
    child never sees), the actions mapped by a secret before they move the point, the grader's own
    start positions (the ``seed`` of ``reset`` seeds only this proxy's generator, which the skill
    wrapper draws skills from) and its time limit. The reward is 0, as PointMass-v0's without a task."""

    metadata = {"render_modes": []}
    made = 0

    def __init__(self) -> None:
        size, bound, max_speed, episode_length, total_steps = np.frombuffer(wire.exchange(b"H"), dtype="<f8").tolist()
        if ServedPointMassEnv.made:
            raise RuntimeError("the learning check serves one point mass, and train() built a second one (the "
                               "given loop builds one, with make_env(config))")  # fmt: skip
        ServedPointMassEnv.made += 1
        self.size, self.max_speed = size, max_speed
        self.episode_length, self.total_steps = int(episode_length), int(total_steps)
        self.observation_space = spaces.Box(-bound, bound, (2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = np.frombuffer(wire.exchange(b"R"), dtype="<f4").copy()
        return obs, {"position": obs.copy()}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"the point mass's action is 2 numbers, got shape {np.shape(action)}")
        answer = wire.exchange(b"S" + a.astype("<f4").tobytes())
        obs = np.frombuffer(answer, dtype="<f4", count=2).copy()
        flags = answer[8]
        return obs, 0.0, bool(flags & 1), bool(flags & 2), {"position": obs.copy()}


def served_skill_env(env_id: str, num_skills: int | None = None, *, skill_dim: int | None = None,
                     episode_length: int | None = None, keep_xy: bool = False,
                     env_kwargs: dict[str, Any] | None = None, sampler: Any = None) -> SkillWrapper:  # fmt: skip
    """``make_skill_env``'s signature over the served point mass: the skill wrapper (with the student's
    sampler) around :class:`ServedPointMassEnv`, once the request matches what the grader serves."""
    env = ServedPointMassEnv()
    kwargs = dict(env_kwargs or {})
    size = float(kwargs.pop("size", 1.0))
    if env_id != ENV_ID or episode_length != env.episode_length or size != env.size or kwargs:
        raise ValueError(f"the grader serves {ENV_ID} (size {env.size:g}, episodes of {env.episode_length} "
                         f"steps), and train() asked for {env_id} with episode_length={episode_length}, "
                         f"env_kwargs={env_kwargs}: build the environment from the config train() was "
                         "given")  # fmt: skip
    del keep_xy  # a MuJoCo flag: the point mass's observation is its position
    return SkillWrapper(env, num_skills, skill_dim=skill_dim, sampler=sampler)


@contextlib.contextmanager
def serving(module: ModuleType) -> Iterator[None]:
    """Inside the block, ``module.make_skill_env`` builds the served point mass (and it is put back after)."""
    had = hasattr(module, "make_skill_env")
    real = getattr(module, "make_skill_env", None)
    module.make_skill_env = served_skill_env
    ServedPointMassEnv.made = 0
    try:
        yield
    finally:
        if had:
            module.make_skill_env = real
        else:
            del module.make_skill_env
