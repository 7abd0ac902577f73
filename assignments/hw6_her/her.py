"""Hindsight experience replay: an episode buffer that relabels goals when it samples (Part 2).

Andrychowicz et al. (2017), "Hindsight Experience Replay", Algorithm 1. A transition
``(s_t, a_t, r_t, s_{t+1}, g)`` of a failed episode is also a successful transition for the goal
the agent did reach. Given the goal-conditioned reward ``r(s_{t+1}, g) = compute_reward(ag_{t+1}, g)``
(known and cheap to evaluate, the precondition for relabelling), we may replay it with any other
goal ``g'`` as long as its reward is recomputed:

    (s_t || g, a_t, r(ag_{t+1}, g), s_{t+1} || g)   ->   (s_t || g', a_t, r(ag_{t+1}, g'), s_{t+1} || g')

Relabelling happens at *sampling* time (as in the authors' implementation): each sampled
transition keeps its goal with probability ``1 / (k + 1)`` and is relabelled otherwise, which is
the paper's "k additional goals per stored transition" in expectation (Section 4.5). The
relabelled goal ``g'`` is an achieved goal chosen by a *strategy* (Section 4.5):

- ``final``: the goal achieved at the end of the episode, ``ag_T``;
- ``future``: ``ag_{t'}`` for ``t'`` uniform in ``{t+1, ..., T}``, a state reached *after* the
  transition (the next state ``ag_{t+1}`` included: it makes the transition itself a success);
- ``episode``: ``ag_{t'}`` for ``t'`` uniform in ``{1, ..., T}``, any state of the same episode;
- ``random``: ``ag_{t'}`` of a random transition of a random stored episode.

Storage is episode-major. Episode ``e`` of length ``T_e`` keeps ``T_e + 1`` observations and
achieved goals (``achieved_goal[e, t]`` is ``ag_t``, so the transition ``t`` goes from
``ag_t`` to ``ag_{t+1}``) and ``T_e`` goals, actions, rewards and termination flags.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

RewardFn = Callable[[np.ndarray, np.ndarray, object], np.ndarray]
"""``compute_reward(achieved_goal, desired_goal, info)`` (or ``compute_terminated``), vectorized."""

STRATEGIES = ("final", "future", "episode", "random")


# ---- given: do not edit below (storage) ----
@dataclass
class EpisodeStorage:
    """Episode-major arrays; slot ``e`` holds one episode of ``length[e]`` transitions.

    Shapes (``E`` episodes of at most ``T`` steps, observation ``O``, goal ``G``, action ``A``):
    ``observation (E, T+1, O)``, ``achieved_goal (E, T+1, G)``, ``desired_goal (E, T, G)``,
    ``action (E, T, *A)``, ``reward (E, T)``, ``terminated (E, T)``, ``length (E,)`` (int64,
    0 for an empty slot). Entries past an episode's length are padding and never read.
    """

    observation: np.ndarray
    achieved_goal: np.ndarray
    desired_goal: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    length: np.ndarray
    n_episodes: int = 0
    """how many slots hold an episode (slots ``0 .. n_episodes-1``)"""
    next_slot: int = 0
    """where the next episode goes (the oldest is overwritten once the storage is full)"""

    @classmethod
    def empty(
        cls, capacity_episodes: int, max_steps: int, obs_dim: int, goal_dim: int,
        action_shape: tuple[int, ...] = (), action_dtype: type = np.int64,
    ) -> EpisodeStorage:
        E, T = int(capacity_episodes), int(max_steps)
        if E < 1 or T < 1:
            raise ValueError(f"need at least one episode of one step, got {E} x {T}")
        return cls(
            observation=np.zeros((E, T + 1, obs_dim), np.float32),
            achieved_goal=np.zeros((E, T + 1, goal_dim), np.float32),
            desired_goal=np.zeros((E, T, goal_dim), np.float32),
            action=np.zeros((E, T, *action_shape), action_dtype),
            reward=np.zeros((E, T), np.float32),
            terminated=np.zeros((E, T), np.float32),
            length=np.zeros(E, np.int64),
        )

    @property
    def capacity(self) -> int:
        return len(self.length)

    @property
    def max_steps(self) -> int:
        return self.reward.shape[1]

    def add_episode(self, episode: dict[str, np.ndarray]) -> None:
        """Store one episode: ``T + 1`` observations and achieved goals, ``T`` of everything else."""
        T = len(episode["action"])
        if not 1 <= T <= self.max_steps:
            raise ValueError(f"episode of {T} steps; this storage holds 1 to {self.max_steps}")
        for key in ("observation", "achieved_goal"):
            if len(episode[key]) != T + 1:
                got = len(episode[key])
                raise ValueError(f"episode[{key!r}] needs T + 1 = {T + 1} entries (s_0 .. s_T), got {got}")
        for key in ("desired_goal", "reward", "terminated"):
            if len(episode[key]) != T:
                raise ValueError(f"episode[{key!r}] needs T = {T} entries, got {len(episode[key])}")
        e = self.next_slot
        self.observation[e, : T + 1] = episode["observation"]
        self.achieved_goal[e, : T + 1] = episode["achieved_goal"]
        self.desired_goal[e, :T] = episode["desired_goal"]
        self.action[e, :T] = episode["action"]
        self.reward[e, :T] = episode["reward"]
        self.terminated[e, :T] = episode["terminated"]
        self.length[e] = T
        self.next_slot = (e + 1) % self.capacity
        self.n_episodes = min(self.n_episodes + 1, self.capacity)

    @property
    def n_transitions(self) -> int:
        return int(self.length[: self.n_episodes].sum())
# ---- end of given code ----


def relabel_probability(k: int) -> float:
    """Probability that a sampled transition gets a hindsight goal, for ``k`` relabelled goals per real one.

    Storing each transition once with its own goal and ``k`` more times with hindsight goals
    (Algorithm 1 of Andrychowicz et al. 2017 with ``k`` goals from the strategy) makes a uniformly
    sampled copy a relabelled one with probability ``k / (k + 1)`` (``k = 4``: 0.8). ``k = 0`` is
    plain experience replay.
    """
    if k < 0:
        raise ValueError(f"k must be non-negative, got {k}")
    raise NotImplementedError(
        "TODO(student): 1 real and k relabelled copies of each transition: which fraction is relabelled?"
    )


def sample_transition_indices(
    length: np.ndarray, batch_size: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``batch_size`` transitions uniformly over all stored *transitions* (not episodes).

    Args:
        length: ``(E,)`` int episode lengths of the stored episodes (every entry >= 1).
        batch_size: how many transitions.
        rng: the only source of randomness.

    Returns:
        ``(episode, t)``, two ``(batch_size,)`` int64 arrays with ``0 <= t < length[episode]``;
        every one of the ``sum(length)`` transitions is equally likely (an episode of 50 steps
        is drawn 50 times as often as one of a single step). No Python loop over the batch.
    """
    length = np.asarray(length, dtype=np.int64)
    if length.ndim != 1 or len(length) == 0 or np.any(length < 1):
        raise ValueError("length must be a non-empty 1-d array of positive episode lengths")
    raise NotImplementedError(
        "TODO(student): flat indices in [0, sum(length)), mapped to (episode, t) by cumsum + searchsorted"
    )


def hindsight_goal_index(
    t: np.ndarray, length: np.ndarray, strategy: str, rng: np.random.Generator
) -> np.ndarray:
    """Time index ``t'`` of the achieved goal ``ag_{t'}`` that relabels transition ``t`` of its episode.

    Args:
        t: ``(B,)`` int transition indices, ``0 <= t < length``.
        length: ``(B,)`` int lengths ``T`` of the episodes these transitions belong to.
        strategy: ``"final"``, ``"future"`` or ``"episode"`` (``"random"`` draws from other
            episodes and is handled by ``sample_her_batch``).
        rng: the only source of randomness.

    Returns:
        ``(B,)`` int64 indices into the episode's achieved goals ``ag_0 .. ag_T``:

        - ``final``:   ``t' = T``;
        - ``future``:  ``t'`` uniform in ``{t + 1, ..., T}`` (the next state ``t + 1`` included);
        - ``episode``: ``t'`` uniform in ``{1, ..., T}``.

        (Andrychowicz et al. 2017, Section 4.5.) Vectorized: no Python loop over the batch.
    """
    if strategy not in ("final", "future", "episode"):
        raise ValueError(f"strategy must be 'final', 'future' or 'episode' here, got {strategy!r}")
    if np.shape(t) != np.shape(length):
        raise ValueError(f"t {np.shape(t)} and length {np.shape(length)} must have the same shape")
    raise NotImplementedError(
        "TODO(student): final -> T; future -> uniform in {t+1, ..., T}; episode -> uniform in {1, ..., T}"
    )


def relabel(
    batch: dict[str, np.ndarray],
    new_goal: np.ndarray,
    mask: np.ndarray,
    compute_reward: RewardFn,
    compute_terminated: RewardFn,
) -> dict[str, np.ndarray]:
    """Replace the goal of the transitions where ``mask`` holds and recompute rewards and termination.

    Args:
        batch: transitions with at least ``desired_goal (B, G)``, ``next_achieved_goal (B, G)``,
            ``reward (B,)`` and ``terminated (B,)``.
        new_goal: ``(B, G)`` hindsight goals (rows where ``mask`` is false are ignored).
        mask: ``(B,)`` bool, which transitions to relabel.
        compute_reward, compute_terminated: the environment's vectorized functions; call each
            *once* on the whole batch as ``f(next_achieved_goal, desired_goal, None)``.

    Returns:
        A new dict with every key of ``batch``; ``desired_goal`` is ``new_goal`` where ``mask``,
        and ``reward`` and ``terminated`` are ``compute_reward(ag_{t+1}, g)`` and
        ``compute_terminated(ag_{t+1}, g)`` for the transition's goal ``g`` after relabelling,
        as float32 ``(B,)`` arrays. The reward depends on the state the action *led to*,
        ``ag_{t+1}``, and must be the one for the *new* goal (a stale reward teaches the critic
        that reaching the new goal is still worth -1). ``batch`` is not modified.
    """
    mask = np.asarray(mask, dtype=bool)
    if new_goal.shape != batch["desired_goal"].shape or mask.shape != batch["reward"].shape:
        raise ValueError(
            f"new_goal {new_goal.shape} must match desired_goal {batch['desired_goal'].shape}, "
            f"mask {mask.shape} must match reward {batch['reward'].shape}"
        )
    raise NotImplementedError(
        "TODO(student): new_goal where mask, then reward and terminated for the new goals (one call each)"
    )


def sample_her_batch(
    storage: EpisodeStorage,
    batch_size: int,
    strategy: str,
    k: int,
    compute_reward: RewardFn,
    compute_terminated: RewardFn,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """A batch of transitions, a fraction ``k / (k + 1)`` of them with hindsight goals.

    Steps (all vectorized over the batch):

    1. draw ``(episode, t)`` with ``sample_transition_indices`` over the stored episodes;
    2. gather ``observation`` (``s_t``), ``next_observation`` (``s_{t+1}``), ``achieved_goal``
       (``ag_t``), ``next_achieved_goal`` (``ag_{t+1}``), ``desired_goal``, ``action``,
       ``reward`` and ``terminated`` of those transitions;
    3. draw the relabel mask with probability ``relabel_probability(k)``;
    4. pick the hindsight goals: ``storage.achieved_goal[episode, t']`` with ``t'`` from
       ``hindsight_goal_index`` for final/future/episode; for ``random``, ``ag_{t'+1}`` of an
       independent uniform draw ``(episode', t')`` from ``sample_transition_indices``;
    5. ``relabel`` the batch.

    Returns:
        dict with the eight keys of step 2 (leading axis ``batch_size``, float32 except
        ``action`` which keeps the storage dtype) and ``relabelled``, the ``(batch_size,)`` bool mask.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if storage.n_episodes == 0:
        raise ValueError("cannot sample from an empty buffer")
    raise NotImplementedError(
        "TODO(student): sample (episode, t), gather the fields, draw the mask, choose goals, relabel"
    )


# ---- given: do not edit below ----
class HerReplayBuffer:
    """Episode storage plus hindsight sampling: what the training loops use.

    ``env`` is the unwrapped goal environment (for ``compute_reward`` / ``compute_terminated``)::

        buf = HerReplayBuffer(env.unwrapped, capacity_episodes=20_000, max_steps=50, obs_dim=6, goal_dim=2,
                              action_shape=(2,), action_dtype=np.float32, strategy="future", k=4)
        buf.add_episode(episode)            # arrays: T+1 observations / achieved goals, T of the rest
        batch = buf.sample(256, rng)        # see sample_her_batch
    """

    def __init__(
        self, env, capacity_episodes: int, max_steps: int, obs_dim: int, goal_dim: int,
        action_shape: tuple[int, ...] = (), action_dtype: type = np.int64,
        strategy: str = "future", k: int = 4,
    ):
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
        self.storage = EpisodeStorage.empty(
            capacity_episodes, max_steps, obs_dim, goal_dim, action_shape, action_dtype
        )
        self.compute_reward, self.compute_terminated = env.compute_reward, env.compute_terminated
        self.strategy, self.k = strategy, int(k)

    def __len__(self) -> int:
        return self.storage.n_transitions

    def add_episode(self, episode: dict[str, np.ndarray]) -> None:
        self.storage.add_episode(episode)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        return sample_her_batch(self.storage, batch_size, self.strategy, self.k,
                                self.compute_reward, self.compute_terminated, rng)


def agent_batch(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Goal-conditioned inputs ``s || g`` for an agent's update: keys ``obs``, ``next_obs``, ``action``,
    ``reward``, ``terminated`` (the layout of ``rlcourse.agents.sac.SACAgent.update``)."""
    return {
        "obs": np.concatenate([batch["observation"], batch["desired_goal"]], axis=-1),
        "next_obs": np.concatenate([batch["next_observation"], batch["desired_goal"]], axis=-1),
        "action": batch["action"],
        "reward": batch["reward"],
        "terminated": batch["terminated"],
    }
