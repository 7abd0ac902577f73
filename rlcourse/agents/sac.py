"""Soft actor-critic (Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and Applications"): the
course's one implementation for continuous actions, and its one training loop.

API in one screen::

    from rlcourse.agents.sac import Learner, SACAgent, SACConfig, SACTrainConfig, make_agent, train

    agent = SACAgent(obs_dim, act_dim, SACConfig(hidden=(256, 256)), action_low=env.action_space.low,
                     action_high=env.action_space.high)
    a = agent.act(obs)                           # numpy in, numpy out; obs (obs_dim,) or (n, obs_dim)
    a = agent.act(obs, deterministic=True)       # tanh(mean): for evaluation
    info = agent.update(batch)                   # dict[str, float]: losses, alpha, q, entropy

    out = train(SACTrainConfig(env_id="Pendulum-v1", total_steps=10_000))     # the loop, plain SAC

    def make_learner(config, env):               # called by train after seeding and the first reset
        agent = make_agent(config, env)
        return Learner(agent, update=partial(my_update, agent), extra_fields={"skill": ((), np.int64)},
                       extras=lambda step: {"skill": step.info["skill"]})
    out = train(config, make_learner, env=env)

- ``update(batch)`` takes a dict of tensors (or numpy arrays) with keys ``obs`` (B, obs_dim),
  ``action`` (B, act_dim) in the *environment's* action units, ``reward`` (B,), ``next_obs``
  (B, obs_dim), ``terminated`` (B,) in {0, 1}; other keys are ignored. A caller that relabels
  rewards (DIAYN's pseudo-reward, DADS's intrinsic reward, HER's relabelled goals) overwrites
  ``reward`` (and ``obs``, ``next_obs``) in the dict before calling ``update``.
- One ``update`` call does one critic step, one actor step (every ``actor_every`` calls), one
  temperature step (when ``learn_alpha``) and one Polyak step of the target critics with ``tau``.
- Internally the policy lives in [-1, 1]^act_dim (a tanh-squashed Gaussian); ``act`` rescales to
  ``[action_low, action_high]`` and ``update`` maps stored actions back, so the critics always see
  actions in [-1, 1] and ``log_prob`` is the density of the squashed action (Eq. 21 of the paper).
- ``alpha`` is the entropy temperature (``learn_alpha=False``: fixed at ``SACConfig.alpha``;
  otherwise tuned towards ``target_entropy``, default ``-act_dim``, Eq. 18).
- Pure math lives in module-level functions (``tanh_gaussian_log_prob``, ``soft_q_target``,
  ``critic_loss``, ``actor_loss``, ``temperature_loss``) so they can be tested and reused alone.
- Speed: the twin critics are one batched ensemble (:class:`EnsembleQ`: one forward and one
  backward for both); the actor's and the critics' parameters each live in one flat buffer
  (:class:`FlatAdam`), so zeroing their gradients, their Adam step and the Polyak step of the
  target critics are one operation each; the loop samples batches straight into preallocated
  tensors. Small networks are fastest on one CPU thread: ``seed_everything(seed, torch_threads=1)``,
  which :func:`train` calls.
- :func:`train` is the loop every continuous-control assignment uses (hw3 DIAYN and SMERL, hw4
  DADS, hw6 HER, hw7 DIVRS); what a variant changes comes in through the :class:`Learner` its
  factory builds. A policy that sees less than the environment's observation (HER's flattened
  goal, DADS's state without x-y) acts through an :class:`AgentView`, the one mechanism for it.
- Learned policies leave a process as plain data: :func:`actor_weights` gives the actor's weights
  as numpy arrays and :meth:`ActorPolicy.from_weights` rebuilds an evaluable policy from them.

The rooms (this module re-exports their public names):

- :mod:`rlcourse.agents.core`: the networks and the losses (the paper's equations), weight I/O;
- :mod:`rlcourse.agents.optim`: ``FlatAdam``, ``ScalarAdam`` and the fused-kernel check;
- :mod:`rlcourse.agents.agent`: ``SACConfig``, ``SACAgent``, the numpy ``ActorPolicy``, ``AgentView``;
- :mod:`rlcourse.agents.loop`: ``SACTrainConfig``, ``Learner``, the replay and ``train``.
"""

from rlcourse.agents.agent import (
    ActorPolicy,
    AgentView,
    ColumnView,
    SACAgent,
    SACConfig,
    actor_weights,
    make_agent,
)
from rlcourse.agents.core import (
    INPUT_CLIP,
    EnsembleLinear,
    EnsembleQ,
    TanhGaussianActor,
    actor_loss,
    critic_loss,
    load_weights,
    module_weights,
    sample_tanh_gaussian,
    soft_q_target,
    tanh_gaussian_log_prob,
    tanh_log_det_jacobian,
    temperature_loss,
)
from rlcourse.agents.loop import (
    DeferredReplay,
    Learner,
    Replay,
    SACTrainConfig,
    Step,
    TransitionReplay,
    as_float32,
    evaluate_returns,
    make_env,
    sac_learner,
    train,
)
from rlcourse.agents.optim import FlatAdam, ScalarAdam, flatten_parameters

__all__ = [
    "INPUT_CLIP", "ActorPolicy", "AgentView", "ColumnView", "DeferredReplay", "EnsembleLinear", "EnsembleQ",
    "FlatAdam", "Learner", "Replay", "SACAgent", "SACConfig", "SACTrainConfig", "ScalarAdam", "Step",
    "TanhGaussianActor", "TransitionReplay", "actor_loss", "actor_weights", "as_float32", "critic_loss",
    "evaluate_returns", "flatten_parameters", "load_weights", "make_agent", "make_env", "module_weights",
    "sac_learner", "sample_tanh_gaussian", "soft_q_target", "tanh_gaussian_log_prob", "tanh_log_det_jacobian",
    "temperature_loss", "train",
]  # fmt: skip
