"""One helper seeds every source of randomness in the course.

Use it at the top of every ``train(config)`` and learning check::

    rng = seed_everything(config.seed)
    obs, _ = env.reset(seed=config.seed)
    env.action_space.seed(config.seed)

``seed_everything`` seeds Python's ``random``, numpy's legacy global state and torch (when it is
installed), makes torch deterministic on the CPU, and returns a fresh ``numpy.random.Generator``
that the caller should thread through its own sampling. (String hashing is seeded only by
``PYTHONHASHSEED`` in the environment *before* the interpreter starts; nothing in the course
depends on set or dict iteration order of strings, and the grader's children run with it fixed.)
"""

from __future__ import annotations

import random

import numpy as np


def seed_everything(
    seed: int, *, torch_threads: int | None = None, seed_torch: bool = True
) -> np.random.Generator:
    """Seed python, numpy and torch; return a numpy Generator seeded with ``seed``.

    Args:
        seed: a non-negative integer.
        torch_threads: if given, ``torch.set_num_threads(torch_threads)`` (1 makes CPU runs
            reproducible across machines and is usually fastest for small networks).
        seed_torch: False leaves torch alone (not even imported), for numpy-only code: importing
            torch takes seconds.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    if not seed_torch:
        return np.random.default_rng(seed)
    try:
        import torch
    except ImportError:  # torch-free assignments still work
        pass
    else:
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        if torch_threads is not None:
            torch.set_num_threads(torch_threads)
    return np.random.default_rng(seed)


def seed_env(env, seed: int):
    """Reset ``env`` with ``seed`` and seed its action and observation spaces; returns ``reset``'s result."""
    out = env.reset(seed=seed)
    env.action_space.seed(seed)
    env.observation_space.seed(seed)
    return out
