"""A uniform replay buffer of named numpy fields, shared by every off-policy agent of the course.

Usage::

    buf = ReplayBuffer.for_transitions(capacity=100_000, obs_dim=4, act_dim=2)
    buf.add(obs=o, action=a, reward=r, next_obs=o2, terminated=term)   # one transition ...
    buf.add_batch(obs=O, action=A, reward=R, next_obs=O2, terminated=T)  # ... or many (leading axis)
    batch = buf.sample(256, rng)          # dict of numpy arrays, each with leading axis 256
    agent.update(batch)                   # SACAgent.update takes this dict as it is

Fields are declared up front as ``name -> shape`` (per transition; ``()`` for scalars) so extra
per-transition data (a skill index, an achieved goal, the pre-skill state) travels with the
transition: ``ReplayBuffer(cap, {"obs": (4,), "skill": ((), np.int64), ...})``. When full, the
oldest transitions are overwritten (a ring buffer). ``terminated`` is stored, not ``done``: the
critic bootstraps through time-limit truncations.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

FieldSpec = tuple[int, ...] | tuple[tuple[int, ...], type | np.dtype]


class ReplayBuffer:
    """Ring buffer of transitions with uniform sampling.

    Args:
        capacity: the most transitions kept; older ones are overwritten.
        fields: ``name -> shape`` (float32) or ``name -> (shape, dtype)`` per transition.
    """

    def __init__(self, capacity: int, fields: Mapping[str, FieldSpec]):
        if capacity <= 0:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = int(capacity)
        self.data: dict[str, np.ndarray] = {}
        for name, spec in fields.items():
            if len(spec) == 2 and isinstance(spec[0], tuple):
                shape, dtype = spec  # type: ignore[misc]
            else:
                shape, dtype = tuple(spec), np.float32  # type: ignore[arg-type]
            self.data[name] = np.zeros((self.capacity, *shape), dtype=dtype)
        self.pos = 0
        self.size = 0

    @classmethod
    def for_transitions(cls, capacity: int, obs_dim: int, act_dim: int) -> ReplayBuffer:
        """The standard fields ``obs, action, reward, next_obs, terminated`` (all float32)."""
        return cls(
            capacity,
            {"obs": (obs_dim,), "action": (act_dim,), "reward": (), "next_obs": (obs_dim,), "terminated": ()},
        )

    def __len__(self) -> int:
        return self.size

    def add(self, **transition) -> None:
        """Store one transition; every declared field must be given."""
        self.add_batch(**{k: np.asarray(v)[None] for k, v in transition.items()})

    def add_batch(self, **transitions) -> None:
        """Store ``n`` transitions given as arrays with leading axis ``n``."""
        missing = set(self.data) - set(transitions)
        extra = set(transitions) - set(self.data)
        if missing or extra:
            raise KeyError(f"fields differ from the buffer's: missing {sorted(missing)}, unknown {sorted(extra)}")
        n = len(next(iter(transitions.values())))
        if n > self.capacity:
            raise ValueError(f"batch of {n} is larger than the capacity {self.capacity}")
        idx = (self.pos + np.arange(n)) % self.capacity
        for k, v in transitions.items():
            self.data[k][idx] = v
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The transitions at ``indices`` (positions in the storage) as a dict of arrays."""
        return {k: v[indices] for k, v in self.data.items()}

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """``batch_size`` storage positions drawn uniformly with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return rng.integers(0, self.size, size=batch_size)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform batch (with replacement) as a dict of arrays with leading axis ``batch_size``."""
        return self.get(self.sample_indices(batch_size, rng))
