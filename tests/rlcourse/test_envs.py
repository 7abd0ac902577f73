"""Every registered course environment: gymnasium's env checker, same-seed determinism, the
documented docstring sections, and randomness drawn only from ``self.np_random``."""

from __future__ import annotations

import importlib
import inspect
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse.envs import ENVIRONMENTS

SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End", "Arguments")


def _available() -> list[str]:
    ids = []
    for env_id, (entry, _, _) in ENVIRONMENTS.items():
        module = entry.split(":")[0]
        if importlib.util.find_spec(module) is not None:
            ids.append(env_id)
    return ids


IDS = _available()


def _env_class(env_id: str):
    module, cls = ENVIRONMENTS[env_id][0].split(":")
    return getattr(importlib.import_module(module), cls)


def _flatten(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)]).astype(float)
    return np.ravel(np.asarray(obs, dtype=float))


def _rollout(env_id: str, seed: int, steps: int = 60) -> list[np.ndarray]:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace = [_flatten(obs)]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        trace.append(np.append(_flatten(obs), [reward, terminated, truncated]))
        if terminated or truncated:
            obs, _ = env.reset()
            trace.append(_flatten(obs))
    env.close()
    return trace


def test_some_environments_exist():
    assert "rlcourse/GridWorld-v0" in IDS


@pytest.mark.parametrize("env_id", IDS)
def test_passes_gymnasium_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    a, b = _rollout(env_id, seed=3), _rollout(env_id, seed=3)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    c = _rollout(env_id, seed=4)
    differs = len(a) != len(c) or any(not np.array_equal(x, y) for x, y in zip(a, c))
    assert differs, f"{env_id}: seeds 3 and 4 give identical rollouts; is reset(seed=...) used?"


@pytest.mark.parametrize("env_id", IDS)
def test_docstring_has_gymnasium_sections(env_id):
    doc = inspect.getdoc(_env_class(env_id)) or ""
    missing = [s for s in SECTIONS if f"## {s}" not in doc]
    assert not missing, f"{env_id}'s docstring lacks the sections {missing}"


GLOBAL_RNG = re.compile(r"(?<![\w.])(np\.random\.(?!Generator\b)\w+\(|random\.\w+\(|torch\.rand\w*\()")


@pytest.mark.parametrize("env_id", IDS)
def test_randomness_only_from_np_random(env_id):
    src = inspect.getsource(inspect.getmodule(_env_class(env_id)))
    found = GLOBAL_RNG.findall(src)
    assert not found, f"{env_id} draws from a global generator ({found}): use self.np_random"


@pytest.mark.parametrize("env_id", IDS)
def test_registered_with_versioned_id(env_id):
    assert env_id.startswith("rlcourse/") and env_id.rsplit("-v", 1)[-1].isdigit()
    assert gym.spec(env_id) is not None
