"""Given code of every skill-discovery assignment (hw3 DIAYN and SMERL, hw4 DADS, hw7 DIVRS).

A skill-conditioned policy pi(a | s, z) sees the state with the skill appended; the skill is drawn
once per episode and kept for all of it (Eysenbach et al. 2019, Sec. 3; Sharma et al.
2020). What lives here is infrastructure, not an exercise:

- :class:`SkillWrapper` appends a discrete skill (one-hot of K) or a continuous one (z in
  [-1, 1]^D) to the observation; :func:`make_skill_env` builds one for an env id, with the x-y
  position kept in MuJoCo observations when a method needs it (:data:`XY_DIMS`, :func:`xy_dims`).
- :class:`Discriminator` is the MLP q_phi(z | features) -> K logits.
- :func:`rollout_skills` runs a policy for several skills and episodes at once (one batched
  ``act`` per step for all of them) and returns the state traces.
- :func:`heldout_accuracy` trains a fresh classifier on half of the episodes and tests it on the
  other half: how well the skills can be told apart from the states they visit, independently of
  the discriminator a method trained. :func:`mean_pairwise_distance` and :func:`final_spread`
  measure how far apart the skills end and how consistent each skill is.
- :func:`evaluate_skills` puts these together; :func:`rlcourse.plotting.plot_traces` draws them.

What each method computes from the discriminator or the skill dynamics (pseudo-rewards, losses,
updates, the skill prior's sampler) is the assignments' own work and lives with them.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from rlcourse.nets import as_tensor, mlp

#: observation indices of the body's position when a MuJoCo env keeps it in the observation
#: (``exclude_current_positions_from_observation=False``): x for planar bodies, x-y for the others
XY_DIMS: dict[str, tuple[int, ...]] = {
    "HalfCheetah": (0,), "Hopper": (0,), "Walker2d": (0,), "Swimmer": (0,), "Ant": (0, 1), "Humanoid": (0, 1),
}  # fmt: skip


class Policy(Protocol):
    """Anything that acts: ``SACAgent``, ``ActorPolicy`` (numpy in, numpy out, batched or not)."""

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray: ...


def one_hot(index: int | np.ndarray, n: int) -> np.ndarray:
    """float32 one-hot vectors: ``(n,)`` for an int, ``(*index.shape, n)`` for an array."""
    return np.eye(n, dtype=np.float32)[np.asarray(index)]


def env_family(env_id: str) -> str:
    """``"Ant"`` for ``"Ant-v5"``, ``"PointMass"`` for ``"rlcourse/PointMass-v0"``."""
    return env_id.split("/")[-1].split("-")[0]


def xy_dims(env_id: str) -> tuple[int, ...]:
    """The position indices of the body in the observation (MuJoCo with positions kept; else (0, 1))."""
    return XY_DIMS.get(env_family(env_id), (0, 1))


class SkillWrapper(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Append a per-episode skill z to the observation.

    ## Description
    Wraps an environment with a 1-D Box observation for a skill-conditioned policy: at every reset
    a skill z is drawn (or taken from ``options={"skill": z}``) and kept until the next reset; the
    observation becomes ``(s, v(z))`` where ``v`` is the one-hot of a discrete z or z itself.

    ## Action Space
    The wrapped environment's.

    ## Observation Space
    The wrapped Box followed by K entries in [0, 1] (discrete) or D entries in [-1, 1] (continuous).

    ## Rewards
    The wrapped environment's (skill-discovery methods relabel them in their updates).

    ## Starting State
    The wrapped environment's; z from ``options["skill"]``, else ``sampler(np_random)``.

    ## Episode End
    The wrapped environment's.

    ## Arguments
    - ``env``: the environment; ``num_skills`` K for discrete skills (z an int in [0, K)) or
      ``skill_dim`` D for continuous ones (z in [-1, 1]^D): exactly one of the two.
    - ``sampler``: ``sampler(rng) -> z`` draws the skill from the environment's generator (so
      ``reset(seed=s)`` fixes it); default uniform over the K skills or U(-1, 1)^D. The
      assignments pass their own prior's sampler. A discrete z may be an index or its one-hot.

    ``info["skill"]`` and ``self.skill`` hold the current z.
    """

    def __init__(
        self,
        env: gym.Env,
        num_skills: int | None = None,
        *,
        skill_dim: int | None = None,
        sampler: Callable[[np.random.Generator], Any] | None = None,
    ):
        gym.utils.RecordConstructorArgs.__init__(self, num_skills=num_skills, skill_dim=skill_dim, sampler=sampler)
        gym.ObservationWrapper.__init__(self, env)
        box = env.observation_space
        if not isinstance(box, spaces.Box) or len(box.shape) != 1:
            raise ValueError(f"SkillWrapper needs a 1-D Box observation space, got {box}")
        if (num_skills is None) == (skill_dim is None):
            raise ValueError("give num_skills (discrete skills) or skill_dim (continuous skills), not both")
        self.discrete = num_skills is not None
        n = int(num_skills if self.discrete else skill_dim)  # type: ignore[arg-type]
        if n < 1:
            raise ValueError(f"the number of skills / skill dimensions must be >= 1, got {n}")
        self.num_skills = n if self.discrete else None
        self.skill_dim = n
        self.sampler = sampler
        low, high = (np.zeros(n), np.ones(n)) if self.discrete else (-np.ones(n), np.ones(n))
        self.observation_space = spaces.Box(
            np.concatenate([box.low, low]).astype(np.float32),
            np.concatenate([box.high, high]).astype(np.float32),
            dtype=np.float32,
        )
        self.skill: Any = 0 if self.discrete else np.zeros(n, dtype=np.float32)

    def _draw(self, rng: np.random.Generator) -> Any:
        if self.sampler is not None:
            return self.sampler(rng)
        if self.discrete:
            return int(rng.integers(self.skill_dim))
        return rng.uniform(-1.0, 1.0, self.skill_dim).astype(np.float32)

    def _check(self, skill: Any) -> Any:
        if self.discrete:
            arr = np.asarray(skill)
            if arr.shape == (self.skill_dim,) and np.all((arr == 0) | (arr == 1)) and arr.sum() == 1:
                skill = int(arr.argmax())  # a one-hot vector names its index
            if not isinstance(skill, (int, np.integer)) or not 0 <= int(skill) < self.skill_dim:
                raise ValueError(f"a discrete skill must be an int in [0, {self.skill_dim}), got {skill!r}")
            return int(skill)
        z = np.asarray(skill, dtype=np.float32)
        if z.shape != (self.skill_dim,) or not np.all(np.isfinite(z)):
            raise ValueError(f"a continuous skill must be a finite ({self.skill_dim},) vector, got {skill!r}")
        return z

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        skill = options.pop("skill", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        self.skill = self._check(self._draw(self.env.unwrapped.np_random) if skill is None else skill)
        info["skill"] = self.skill
        return self.observation(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["skill"] = self.skill
        return self.observation(obs), reward, terminated, truncated, info

    def skill_vector(self, skill: Any) -> np.ndarray:
        """What is appended to the observation for ``skill``: its one-hot, or z itself."""
        return one_hot(skill, self.skill_dim) if self.discrete else np.asarray(skill, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(observation, dtype=np.float32), self.skill_vector(self.skill)])


def make_skill_env(
    env_id: str,
    num_skills: int | None = None,
    *,
    skill_dim: int | None = None,
    episode_length: int | None = None,
    keep_xy: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    sampler: Callable[[np.random.Generator], Any] | None = None,
) -> SkillWrapper:
    """``SkillWrapper(gym.make(env_id, ...))``: the environment of a skill-discovery method.

    ``keep_xy`` keeps the body's position in a MuJoCo observation (it is dropped by default), so
    an x-y prior or an x-y skill-dynamics model can see it; ``episode_length`` is the time limit.
    """
    kwargs = dict(env_kwargs or {})
    if keep_xy and env_family(env_id) in XY_DIMS:
        kwargs["exclude_current_positions_from_observation"] = False
    if episode_length is not None:
        kwargs["max_episode_steps"] = episode_length
    return SkillWrapper(gym.make(env_id, **kwargs), num_skills, skill_dim=skill_dim, sampler=sampler)


class Discriminator(nn.Module):
    """q_phi(z | features): an MLP from the discriminator's features to K logits.

    ``input_noise`` > 0 adds Gaussian noise of that standard deviation to the features whenever the
    discriminator is trained (gradients on, training mode), never when it scores a reward (under
    ``torch.no_grad``). A classifier fitted to blurred features is confident only where the other
    skills' states are several ``input_noise`` away, so the pseudo-reward keeps paying for moving
    apart after the clean states are already separable (where DIAYN's reward saturates).
    """

    def __init__(self, in_dim: int, num_skills: int, hidden: tuple[int, ...] = (64, 64), input_noise: float = 0.0):
        super().__init__()
        if not input_noise >= 0:
            raise ValueError(f"input_noise must be >= 0, got {input_noise}")
        self.net = mlp(in_dim, num_skills, hidden)
        self.input_noise = float(input_noise)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, in_dim) float32 features -> (B, K) unnormalised logits."""
        if self.input_noise > 0 and self.training and torch.is_grad_enabled():
            features = features + self.input_noise * torch.randn_like(features)
        return self.net(features)


@contextlib.contextmanager
def seeded_noise(policy: Any, seed: int) -> Iterator[None]:
    """Make a policy's exploration noise come from ``seed`` inside the block (its own stream is
    restored afterwards), so an evaluation with a stochastic policy is reproducible."""
    saved_rng = getattr(policy, "rng", None)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        if saved_rng is not None:
            policy.rng = np.random.default_rng(seed)
        try:
            yield
        finally:
            if saved_rng is not None:
                policy.rng = saved_rng


def rollout_skills(
    policy: Policy,
    make_env: Callable[[], SkillWrapper],
    skills: Sequence[Any],
    episodes: int,
    seed: int,
    deterministic: bool = False,
) -> list[list[np.ndarray]]:
    """Roll out every skill ``episodes`` times, all episodes in lockstep (one batched ``act`` per step).

    Episode ``e`` of skill ``i`` starts from ``reset(seed=seed + 1000 * i + e)``. Returns, per
    skill, a list of state traces ``(T + 1, state_dim)`` (the observation without the skill part).
    """
    envs, jobs = [], []
    for i, z in enumerate(skills):
        for e in range(episodes):
            envs.append(make_env())
            jobs.append((i, z, seed + 1000 * i + e))
    if not envs:
        return [[] for _ in skills]
    d = envs[0].skill_dim
    obs = [env.reset(seed=s, options={"skill": z})[0] for env, (_, z, s) in zip(envs, jobs)]
    states: list[list[np.ndarray]] = [[o[:-d]] for o in obs]
    live = list(range(len(envs)))
    with seeded_noise(policy, seed):
        while live:
            actions = policy.act(np.stack([obs[j] for j in live]), deterministic=deterministic)
            still = []
            for j, a in zip(live, actions):
                obs[j], _, term, trunc, _ = envs[j].step(a)
                states[j].append(obs[j][:-d])
                if not (term or trunc):
                    still.append(j)
            live = still
    out: list[list[np.ndarray]] = [[] for _ in skills]
    for (i, _, _), trace in zip(jobs, states):
        out[i].append(np.stack(trace))
    return out


def heldout_accuracy(
    features: np.ndarray, labels: np.ndarray, episode: np.ndarray, num_skills: int, seed: int, steps: int = 400
) -> float:
    """Accuracy of a *fresh* classifier on held-out episodes: can the skills be told apart?

    Episodes with an even ``episode`` index train an MLP classifier from scratch (full-batch Adam,
    features standardised on the training half); the odd ones test it, state by state.
    """
    return float(heldout_correct(features, labels, episode, num_skills, seed, steps).float().mean())


def heldout_correct(
    features: np.ndarray, labels: np.ndarray, episode: np.ndarray, num_skills: int, seed: int, steps: int = 400
) -> torch.Tensor:
    """:func:`heldout_accuracy`'s verdicts: per state of the held-out (odd) episodes, in their order, a bool
    tensor of whether the fresh classifier names its skill."""
    train, test = episode % 2 == 0, episode % 2 == 1
    if not train.any() or not test.any():
        raise ValueError("heldout_accuracy needs at least two episodes per skill (one to train, one to test)")
    x, y = as_tensor(features), torch.as_tensor(labels, dtype=torch.long)
    mu, sd = x[train].mean(0), x[train].std(0) + 1e-6
    x = (x - mu) / sd
    with torch.random.fork_rng():  # a seeded classifier that leaves the caller's torch stream alone
        torch.manual_seed(seed)
        clf = mlp(x.shape[1], num_skills, (64, 64))
    opt = torch.optim.Adam(clf.parameters(), lr=1e-2)
    for _ in range(steps):
        loss = F.cross_entropy(clf(x[train]), y[train])
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return clf(x[test]).argmax(-1) == y[test]


def mean_pairwise_distance(points: np.ndarray) -> float:
    """Mean Euclidean distance over all pairs of rows of ``points`` (K, d); 0 for fewer than two."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(p), 1)].mean())


def final_spread(traces: Sequence[np.ndarray], dims: Sequence[int] = (0, 1)) -> float:
    """How consistent one skill is: the mean distance of its episodes' final positions from their mean."""
    finals = np.array([t[-1, list(dims)] for t in traces], dtype=np.float64)
    return float(np.linalg.norm(finals - finals.mean(0), axis=1).mean())


def evaluate_skills(
    policy: Policy,
    make_env: Callable[[], SkillWrapper],
    num_skills: int,
    episodes: int,
    seed: int,
    features: Sequence[int] | None = None,
    position: Sequence[int] = (0, 1),
    deterministic: bool = False,
) -> dict[str, Any]:
    """Roll out each of ``num_skills`` discrete skills ``episodes`` times and measure them.

    Args:
        features: state indices the held-out classifier sees (None: the whole state).
        position: state indices of the position (final positions, spreads, trace plots).

    Returns ``traces`` (per skill, a list of (T + 1, state_dim) arrays), ``final_positions``
    (K, len(position)) per-skill means, ``skill_accuracy`` (:func:`heldout_accuracy` on every
    visited state after the start; None for one episode per skill), ``skill_accuracy_second_half``
    (the same classifier's accuracy on the held-out states of each episode's second half, where skills
    that start together have had time to part), ``mean_pairwise_final_distance``
    (between the skills' mean final positions) and ``final_spread`` (per skill, :func:`final_spread`).
    """
    traces = rollout_skills(policy, make_env, list(range(num_skills)), episodes, seed, deterministic)
    feats, labels, eps, late = [], [], [], []
    for z, tz in enumerate(traces):
        for e, states in enumerate(tz):
            f = states[1:] if features is None else states[1:, list(features)]
            feats.append(f)
            labels.append(np.full(len(f), z))
            eps.append(np.full(len(f), e))
            late.append(np.arange(1, len(f) + 1) > len(f) / 2)
    pos = [i for i in position if i < traces[0][0].shape[1]]
    finals = np.array([np.mean([t[-1, pos] for t in tz], axis=0) for tz in traces])
    acc = acc_late = None  # one episode per skill leaves nothing to hold out
    if episodes >= 2:
        episode = np.concatenate(eps)
        correct = heldout_correct(np.concatenate(feats), np.concatenate(labels), episode, num_skills, seed)
        acc = float(correct.float().mean())
        acc_late = float(correct[torch.as_tensor(np.concatenate(late)[episode % 2 == 1])].float().mean())
    return {
        "traces": traces,
        "final_positions": finals,
        "skill_accuracy": acc,
        "skill_accuracy_second_half": acc_late,
        "mean_pairwise_final_distance": mean_pairwise_distance(finals),
        "final_spread": [final_spread(tz, pos) for tz in traces],
    }
