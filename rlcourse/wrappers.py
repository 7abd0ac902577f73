"""Gymnasium wrappers shared by the skill-discovery assignments.

``SkillWrapper`` turns any Box-observation environment into the input of a skill-conditioned
policy pi(a | s, z): it draws a discrete skill z ~ p(z) at every reset (or takes
``options={"skill": z}``) and appends the one-hot of z to every observation (Eysenbach et al.,
2019, Sec. 3: "we sample a skill z ~ p(z) and then act with that skill for the entire episode").
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def one_hot(index: int | np.ndarray, n: int) -> np.ndarray:
    """float32 one-hot vectors: ``(n,)`` for an int, ``(*index.shape, n)`` for an array."""
    return np.eye(n, dtype=np.float32)[np.asarray(index)]


class SkillWrapper(gym.ObservationWrapper):
    """Append the one-hot of a per-episode skill z to the observation.

    Args:
        env: an environment with a 1-D Box observation space.
        num_skills: K, the number of discrete skills.
        prior: p(z) as K probabilities (None: uniform, the choice of DIAYN).

    ``info["skill"]`` holds the current z after ``reset``/``step``; ``self.skill`` too.
    z is drawn from the wrapped environment's ``np_random``, so ``reset(seed=s)`` fixes it.
    """

    def __init__(self, env: gym.Env, num_skills: int, prior: Sequence[float] | np.ndarray | None = None):
        super().__init__(env)
        box = env.observation_space
        if not isinstance(box, spaces.Box) or len(box.shape) != 1:
            raise ValueError(f"SkillWrapper needs a 1-D Box observation space, got {box}")
        if num_skills < 1:
            raise ValueError(f"num_skills must be >= 1, got {num_skills}")
        self.num_skills = int(num_skills)
        p = np.full(num_skills, 1.0 / num_skills) if prior is None else np.asarray(prior, dtype=np.float64)
        if p.shape != (num_skills,) or np.any(p < 0) or not np.isclose(p.sum(), 1.0):
            raise ValueError(f"prior must be {num_skills} probabilities that sum to 1, got {p}")
        self.prior = p
        self.observation_space = spaces.Box(
            np.concatenate([box.low, np.zeros(num_skills)]).astype(np.float32),
            np.concatenate([box.high, np.ones(num_skills)]).astype(np.float32),
            dtype=np.float32,
        )
        self.skill = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        skill = options.pop("skill", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        if skill is None:
            skill = int(self.env.unwrapped.np_random.choice(self.num_skills, p=self.prior))
        elif not 0 <= int(skill) < self.num_skills:
            raise ValueError(f"skill must be in [0, {self.num_skills}), got {skill}")
        self.skill = int(skill)
        info["skill"] = self.skill
        return self.observation(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["skill"] = self.skill
        return self.observation(obs), reward, terminated, truncated, info

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(observation, dtype=np.float32), one_hot(self.skill, self.num_skills)])
