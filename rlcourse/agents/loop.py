"""The course's SAC training loop: ``train(config, make_learner) -> metrics``.

The loop seeds once, builds the environment, resets it with the seed, and only then calls the
algorithm's factory ``make_learner(config, env) -> Learner``: every network an algorithm adds
(DIAYN's discriminator, DADS's skill dynamics) and the SAC agent are built after that one seeding,
and the learner keeps its agent, so no hook receives it back.
"""

from __future__ import annotations

import dataclasses
import io
import os
import pickle
import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cloudpickle
import gymnasium as gym
import numpy as np
import torch

from rlcourse.agents.agent import ActorPolicy, SACAgent, SACConfig, make_agent
from rlcourse.buffers import FieldSpec, ReplayBuffer
from rlcourse.logger import RunLog, progress
from rlcourse.seeding import seed_env, seed_everything


@dataclass
class SACTrainConfig(SACConfig):
    """SAC on a Gymnasium environment with flat Box observations."""

    env_id: str = "Pendulum-v1"
    """Gymnasium environment id"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """keyword arguments of gymnasium.make (e.g. size=10 for a larger PointMass arena)"""
    seed: int = 0
    """random seed for python, numpy, torch and the environment"""
    total_steps: int = 10_000
    """environment steps"""
    episode_length: int | None = None
    """time limit of one episode in steps (None: the environment's own)"""
    learning_starts: int = 1_000
    """uniformly random actions (and no updates) for this many first steps (see random_warmup)"""
    random_warmup: bool = True
    """the learning_starts first steps take uniformly random actions; False: the initial policy acts
    (still no updates), as DADS's initial_collect_steps in the official dads_off.py"""
    batch_size: int = 256
    """transitions per update"""
    buffer_size: int = 100_000
    """replay capacity"""
    updates_per_step: float = 1.0
    """gradient updates per environment step after learning_starts (a ratio: fractions allowed)"""
    update_every: int = 1
    """environment steps between update phases; a phase does updates_per_step * update_every updates"""
    eval_every: int = 0
    """environment steps between evaluations (0: only at the end); needs an evaluate hook"""
    eval_episodes: int = 5
    """evaluation episodes of the deterministic policy"""
    log_every: int = 1_000
    """environment steps between rows of training diagnostics (mean update info, episode return)"""
    checkpoint: str | None = None
    """file of a resumable checkpoint (None: none). Written at the first episode end after every
    checkpoint_every steps; a run whose checkpoint exists resumes from it, step for step as if it
    had not stopped (the same config; only total_steps may grow, and the checkpoint's path and the
    saving and logging intervals may change)"""
    checkpoint_every: int = 100_000
    """environment steps between checkpoints (when checkpoint is set)"""


@dataclass
class Step:
    """One environment step as the loop saw it: what the hooks and the replay receive."""

    step: int
    """the environment step, from 1"""
    obs: Any
    """the observation the action was chosen at (the environment's own, before any input mapping)"""
    action: np.ndarray
    """the action taken, in the environment's units"""
    reward: float
    """the environment's reward"""
    next_obs: Any
    """the observation after the action (before a reset)"""
    terminated: bool
    """the episode ended in a terminal state (the target does not bootstrap there)"""
    info: dict
    """the environment's info dict after the step (the skill, a success flag, ...)"""


class Replay(Protocol):
    """What the loop needs from a replay: store steps, close episodes, sample update batches."""

    def __len__(self) -> int: ...

    def store(self, step: Step) -> None: ...

    def end_episode(self) -> None: ...

    def sample(self, batch_size: int, rng: np.random.Generator) -> Mapping[str, Any]: ...


class TransitionReplay:
    """The default replay: a uniform :class:`ReplayBuffer` of (s, a, r, s', terminated) plus
    ``extra_fields``; batches are tensors.

    It stores the environment's (flat) observations as float32. ``extras(step)``
    fills extra fields from each :class:`Step` (the skill in its info, the behaviour policy's
    log-probability, ...). ``episode_extras(episode)`` fills fields only known when an episode
    ends (its return, for SMERL): with it, the steps of an episode are held back and stored
    together when the episode ends; ``episode`` is a dict of arrays (``reward`` (T,), ...) and the
    result a dict of (T,) arrays.
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        extra_fields: Mapping[str, FieldSpec] | None = None,
        extras: Callable[[Step], dict] | None = None,
        episode_extras: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]] | None = None,
    ):
        self.buffer = ReplayBuffer.for_transitions(capacity, obs_dim, act_dim, extra_fields)
        self.extras, self.episode_extras = extras, episode_extras
        self.pending: list[dict] = []

    def __len__(self) -> int:
        return len(self.buffer)

    def store(self, step: Step) -> None:
        row = {"obs": as_float32(step.obs), "action": step.action, "reward": step.reward,
               "next_obs": as_float32(step.next_obs), "terminated": float(step.terminated)}  # fmt: skip
        if self.extras is not None:
            row.update(self.extras(step))
        if self.episode_extras is None:
            self.buffer.add(**row)
        else:
            self.pending.append(row)

    def end_episode(self) -> None:
        if self.episode_extras is None or not self.pending:
            return
        episode = {k: np.asarray([s[k] for s in self.pending]) for k in self.pending[0]}
        episode.update(self.episode_extras(episode))
        self.buffer.add_batch(**episode)
        self.pending = []

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        return self.buffer.sample_tensors(batch_size, rng)


class DeferredReplay(TransitionReplay):
    """The default replay with fields that are computed from the stored rows, not per step: when a
    batch is about to be sampled, ``fill(rows)`` gets the rows stored since the previous sample (a
    dict of arrays, oldest first) and returns ``{field: values}`` for them, in one batched call.

    For a frozen function of a transition that every update would otherwise recompute on its whole
    batch (hw7's distilled features of s'): each row is computed once, a few rows per update. The
    deferred fields must be declared in ``extra_fields``; ``extras`` stores any placeholder there
    (NaN). Nothing reads a row before the sample that fills it.
    """

    def __init__(self, *args: Any, fill: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]], **kwargs: Any):
        super().__init__(*args, **kwargs)
        if self.episode_extras is not None:
            raise ValueError("a deferred replay stores each step at once: it takes no episode_extras")
        self.fill_fields = fill
        self.unfilled = 0

    def store(self, step: Step) -> None:
        super().store(step)
        self.unfilled += 1

    def fill(self) -> None:
        """Compute the deferred fields of the rows stored since the last fill (the newest ones)."""
        n = min(self.unfilled, len(self.buffer))
        if n:
            idx = (self.buffer.pos - n + np.arange(n)) % self.buffer.capacity
            for name, values in self.fill_fields(self.buffer.get(idx)).items():
                self.buffer.data[name][idx] = values
        self.unfilled = 0

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        self.fill()
        return super().sample(batch_size, rng)


@dataclass
class Learner:
    """What one algorithm brings to :func:`train`: its agent, and what differs from plain SAC.

    An algorithm's factory ``make_learner(config, env) -> Learner`` builds it after the loop has
    seeded everything and reset ``env``; the learner keeps its agent (and its own networks), so
    no hook is handed an agent. Every field but ``agent`` is optional (None: plain SAC).
    """

    agent: SACAgent
    """the SAC agent that learns (returned as ``agent``)"""
    policy: Any = None
    """what acts in the environment: ``agent`` seen through an :class:`~rlcourse.agents.agent.AgentView`
    when the actor sees less (or another layout) than the environment's observation (None: ``agent``)"""
    update: Callable[[Any], dict] | None = None
    """one learning step on a sampled batch, ``update(batch) -> info`` (default: ``policy.update``);
    DIAYN's and DADS's updates relabel the reward and train their model here"""
    extra_fields: dict[str, FieldSpec] = field(default_factory=dict)
    """per-transition fields stored beside obs/action/reward/next_obs/terminated, e.g. {"skill": ((), np.int64)}"""
    extras: Callable[[Step], dict] | None = None
    """``extras(step)`` -> the values of extra_fields for one Step (e.g. the skill from step.info)"""
    episode_extras: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]] | None = None
    """``episode_extras(episode)`` -> extra fields known only when an episode ends (see TransitionReplay)"""
    replay: Replay | None = None
    """a replay other than the default uniform TransitionReplay of the environment's observations
    (e.g. HER's episode storage)"""
    evaluate: Callable[[], dict[str, float]] | None = None
    """``evaluate() -> scalars``, every eval_every steps and at the end; the scalars go into the curve"""
    results: Callable[[], dict[str, Any]] | None = None
    """``results()`` -> what the algorithm adds to train's output, read after the last step (its model, ...)"""
    desc: str = "SAC"
    """label of the progress bar"""

    def acting(self) -> Any:
        """What acts in the environment: ``policy``, or the agent itself."""
        return self.agent if self.policy is None else self.policy


def sac_learner(config: SACTrainConfig, env: gym.Env) -> Learner:
    """Plain SAC: the default factory of :func:`train`."""
    return Learner(make_agent(config, env))


def as_float32(obs: Any) -> np.ndarray:
    """What the default replay stores: the observation itself, as float32."""
    return np.asarray(obs, dtype=np.float32)


def make_env(config: SACTrainConfig) -> gym.Env:
    """``gymnasium.make(env_id, **env_kwargs)`` with ``episode_length`` as the time limit."""
    kwargs = dict(config.env_kwargs)
    if config.episode_length is not None:
        kwargs["max_episode_steps"] = config.episode_length
    return gym.make(config.env_id, **kwargs)


def train(
    config: SACTrainConfig,
    make_learner: Callable[[Any, gym.Env], Learner] | None = None,
    *,
    env: gym.Env | None = None,
) -> dict:
    """The course's SAC loop: seed, build the learner, then act, store, update, log, evaluate.

    Every ``update_every`` environment steps after ``learning_starts`` it runs an update phase of
    ``updates_per_step * update_every`` updates (fractions carry over), so ``updates_per_step`` is
    always the ratio of updates to environment steps: 1 and 1 is SAC's one update per step; DADS
    collects 500 steps and then updates 64 times (``update_every=500``, ``updates_per_step=0.128``).

    Args:
        config: the run (its SACConfig fields configure the agent).
        make_learner: ``make_learner(config, env) -> Learner``, called once after seeding and the
            environment's first reset (default: :func:`sac_learner`, plain SAC).
        env: the training environment (default: ``make_env(config)``); seeded here with ``config.seed``.

    Returns a dict with ``agent``, ``returns`` (environment return of each finished episode),
    ``episode_steps`` (the step at which each of them ended), ``history`` (a row of mean update
    diagnostics every ``log_every`` steps), ``eval`` (the last evaluation's scalars, when there is
    an evaluate hook), the :class:`RunLog` fields ``curve``, ``train_seconds``,
    ``train_cpu_seconds``, ``eval_seconds``, and the learner's ``results()``.
    """
    if config.update_every < 1 or config.updates_per_step < 0:
        raise ValueError("update_every must be >= 1 and updates_per_step >= 0")
    rng = seed_everything(config.seed, torch_threads=1)
    env = make_env(config) if env is None else env
    obs, info = seed_env(env, config.seed)
    resume = load_checkpoint(config, env) if config.checkpoint and Path(config.checkpoint).exists() else None
    if resume is None:
        learner = (make_learner or sac_learner)(config, env)
        if learner.replay is not None:
            replay = learner.replay
        else:
            replay = TransitionReplay(config.buffer_size, int(np.prod(np.shape(obs))), learner.agent.act_dim,
                                      learner.extra_fields, learner.extras, learner.episode_extras)  # fmt: skip
        # The loop's state between steps: everything a checkpoint holds besides the environment.
        state = {"learner": learner, "replay": replay, "rng": rng, "log": RunLog(), "history": [],
                 "window": [], "returns": [], "episode_steps": [], "ep_ret": 0.0, "last_eval": {}, "owed": 0.0,
                 "step": 0}  # fmt: skip
    else:
        state = resume
        obs, info = env.reset()  # the reset the stopped run made after its last step (its generators restored)
    learner, replay, rng, log = state["learner"], state["replay"], state["rng"], state["log"]
    history, window = state["history"], state["window"]
    returns, episode_steps = state["returns"], state["episode_steps"]
    ep_ret, last_eval, owed = state["ep_ret"], state["last_eval"], state["owed"]
    agent, policy = learner.agent, learner.acting()
    update = learner.update or policy.update
    # The loop's one schedule of environment steps and updates lives below. A change of schedule
    # (several environments stepped together, a warm-up of K steps from the initial policy instead
    # of uniform actions, N updates every M steps) goes here and in SACTrainConfig, nowhere else.
    next_checkpoint = (state["step"] // config.checkpoint_every + 1) * config.checkpoint_every
    env_before_reset = None
    bar = progress(config.total_steps, learner.desc, unit="step", initial=state["step"])
    for step in range(state["step"] + 1, config.total_steps + 1):
        warmup = step <= config.learning_starts and config.random_warmup
        action = env.action_space.sample() if warmup else policy.act(obs)
        next_obs, r, term, trunc, info = env.step(action)
        replay.store(Step(step, obs, action, float(r), next_obs, bool(term), info))
        ep_ret += float(r)
        if term or trunc:
            replay.end_episode()
            returns.append(ep_ret)
            episode_steps.append(step)
            ep_ret = 0.0
            if config.checkpoint and step >= next_checkpoint:
                env_before_reset = env_generators(env)  # a resumed run redoes this reset from these
            next_obs, info = env.reset()
        obs = next_obs
        if step > config.learning_starts and step % config.update_every == 0 and len(replay) > 0:
            owed += config.updates_per_step * config.update_every
            for _ in range(int(owed)):
                window.append(update(replay.sample(config.batch_size, rng)))
            owed -= int(owed)
        if step % config.log_every == 0:
            row: dict[str, float] = {"step": step}
            if window:
                row.update({k: float(np.mean([w[k] for w in window if k in w])) for k in window[-1]})
            recent = returns[-10:]
            if recent:
                row["episode_return"] = float(np.mean(recent))
            history.append(row)
            window = []
        if learner.evaluate is not None and ((config.eval_every and step % config.eval_every == 0)
                                             or step == config.total_steps):  # fmt: skip
            with log.paused():
                last_eval = learner.evaluate()
            log.record(step, **last_eval)
            bar.set_postfix(**{k: f"{v:.3g}" for k, v in last_eval.items()})
        if env_before_reset is not None:
            state.update(window=window, ep_ret=ep_ret, last_eval=last_eval, owed=owed, step=step)
            save_checkpoint(config, state, env, env_before_reset)
            next_checkpoint = (step // config.checkpoint_every + 1) * config.checkpoint_every
            env_before_reset = None
        bar.update(1)
    bar.close()
    extra = learner.results() if learner.results is not None else {}
    return {"agent": agent, "returns": returns, "episode_steps": episode_steps, "history": history,
            "eval": last_eval, **log.to_dict(), **extra}  # fmt: skip


# ---------------------------------------------------------------------------------------------
# checkpoints: the loop's state (learner, replay, generators, curve) and the environment's generators


def env_generators(env: gym.Env) -> dict[str, Any]:
    """The states of every numpy generator the environment draws from: each layer's (wrappers and the
    base environment, by position and attribute) and the action space's. A Gymnasium environment
    pickles as its constructor's arguments, not its state, so these are what a checkpoint keeps; at
    an episode's end they and the seed fix the next reset."""
    states: dict[str, Any] = {"action_space": env.action_space.np_random.bit_generator.state}
    for depth, layer in enumerate(_layers(env)):
        for name, value in vars(layer).items():
            if isinstance(value, np.random.Generator):
                states[f"{depth}.{name}"] = value.bit_generator.state
    return states


def set_env_generators(env: gym.Env, states: Mapping[str, Any]) -> None:
    """Put back the generator states of :func:`env_generators` into an environment built the same way."""
    env.action_space.np_random.bit_generator.state = states["action_space"]
    layers = _layers(env)
    for key, value in states.items():
        if key != "action_space":
            depth, name = key.split(".", 1)
            getattr(layers[int(depth)], name).bit_generator.state = value


class _Pickler(cloudpickle.Pickler):
    """cloudpickle (the learners' hooks are closures) with the training environment left out: a
    hook that holds the environment gets the resumed run's environment back, not a copy."""

    def __init__(self, file: io.BufferedIOBase, env: gym.Env):
        super().__init__(file)
        self.layers = {id(layer): f"env.{depth}" for depth, layer in enumerate(_layers(env))}

    def persistent_id(self, obj: Any) -> str | None:
        if isinstance(obj, gym.Env) and id(obj) not in self.layers:
            raise pickle.PicklingError(f"a learner holds an environment other than the training one: {obj}")
        return self.layers.get(id(obj))


class _Unpickler(pickle.Unpickler):
    def __init__(self, file: io.BufferedIOBase, env: gym.Env):
        super().__init__(file)
        self.layers = {f"env.{depth}": layer for depth, layer in enumerate(_layers(env))}

    def persistent_load(self, pid: str) -> Any:
        if pid not in self.layers:
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")
        return self.layers[pid]


def _layers(env: gym.Env) -> list[gym.Env]:
    """The wrappers of ``env``, outermost first, and the base environment last."""
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


#: fields a resumed run may change: the budget, and where and how often the run is saved and logged
#: (none of them changes what a step computes; a checkpoint copied to another path still resumes)
RESUMABLE_CHANGES = ("total_steps", "checkpoint", "checkpoint_every", "log_every")


def _resumable_config(config: Any) -> dict[str, Any]:
    return {k: v for k, v in dataclasses.asdict(config).items() if k not in RESUMABLE_CHANGES}


def save_checkpoint(config: SACTrainConfig, state: dict[str, Any], env: gym.Env, env_states: dict) -> None:
    """Write the loop's state to ``config.checkpoint`` (atomically: a stopped write leaves the last one)."""
    path = Path(config.checkpoint)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    globals_ = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    with open(tmp, "wb") as f:
        _Pickler(f, env).dump({"config": _resumable_config(config), "state": state, "env": env_states,
                               "globals": globals_})  # fmt: skip
    os.replace(tmp, path)


def load_checkpoint(config: SACTrainConfig, env: gym.Env) -> dict[str, Any]:
    """The loop's state from ``config.checkpoint``, with the global and environment generators put back
    as they were before the stopped run's last reset. Refuses a checkpoint of another config."""
    with open(config.checkpoint, "rb") as f:
        saved = _Unpickler(f, env).load()
    was = {k: v for k, v in saved["config"].items() if k not in RESUMABLE_CHANGES}  # older files kept them
    now = _resumable_config(config)
    if was != now:
        diff = sorted(k for k in was.keys() | now.keys() if was.get(k) != now.get(k))
        raise ValueError(f"{config.checkpoint} is a checkpoint of another run (fields differ: {diff}); "
                         "remove it or use the same config")  # fmt: skip
    if saved["state"]["step"] > config.total_steps:
        raise ValueError(f"{config.checkpoint} is at step {saved['state']['step']}, past total_steps")
    random.setstate(saved["globals"]["python"])
    np.random.set_state(saved["globals"]["numpy"])
    torch.set_rng_state(saved["globals"]["torch"])
    set_env_generators(env, saved["env"])
    return saved["state"]


def evaluate_returns(agent: SACAgent | ActorPolicy, env: gym.Env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the deterministic policy over ``episodes`` (seeds ``seed + i``)."""
    total = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(agent.act(obs, deterministic=True))
            ret += float(r)
            done = term or trunc
        total.append(ret)
    return float(np.mean(total))
