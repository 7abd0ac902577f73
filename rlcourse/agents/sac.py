"""Soft actor-critic (Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and Applications"): the
course's one implementation for continuous actions, and its one training loop.

API in one screen::

    from rlcourse.agents.sac import SACAgent, SACConfig, SACTrainConfig, SACHooks, train

    agent = SACAgent(obs_dim, act_dim, SACConfig(hidden=(256, 256)), action_low=env.action_space.low,
                     action_high=env.action_space.high)
    a = agent.act(obs)                           # numpy in, numpy out; obs (obs_dim,) or (n, obs_dim)
    a = agent.act(obs, deterministic=True)       # tanh(mean): for evaluation
    info = agent.update(batch)                   # dict[str, float]: losses, alpha, q, entropy

    out = train(SACTrainConfig(env_id="Pendulum-v1", total_steps=10_000))     # the loop
    out = train(config, env, hooks=SACHooks(update=my_update, extra_fields={"skill": ((), np.int64)},
                                            extras=lambda step: {"skill": step.info["skill"]}))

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
  DADS, hw6 HER, hw7 DIVRS); what a variant changes comes in through :class:`SACHooks`.
- Learned policies leave a process as plain data: :func:`actor_weights` gives the actor's weights
  as numpy arrays and :meth:`ActorPolicy.from_weights` rebuilds an evaluable policy from them.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.buffers import FieldSpec, ReplayBuffer
from rlcourse.logger import RunLog, progress
from rlcourse.nets import as_tensor, mlp
from rlcourse.normalization import RunningNorm
from rlcourse.seeding import seed_env, seed_everything


@dataclass
class SACConfig:
    """Soft actor-critic hyperparameters (the agent only; see ``SACTrainConfig`` for a run)."""

    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of the actor and of each critic"""
    lr: float = 3e-4
    """Adam learning rate of the actor and the critics"""
    alpha_lr: float = 3e-4
    """Adam learning rate of log(alpha) when learn_alpha"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.005
    """target critic Polyak step: target <- (1 - tau) target + tau critic"""
    alpha: float = 0.2
    """entropy temperature (its initial value when learn_alpha)"""
    learn_alpha: bool = True
    """tune alpha so that the policy's entropy tracks target_entropy (Haarnoja et al. 2018b, Eq. 18);
    the skill-discovery assignments turn it off, as the DIAYN and DADS papers fix alpha"""
    target_entropy: float | None = None
    """entropy target in nats for learned alpha (None: -act_dim)"""
    actor_every: int = 1
    """update the actor (and alpha) once every this many critic updates"""
    log_std_min: float = -5.0
    """lower bound of the Gaussian's log standard deviation (before tanh)"""
    log_std_max: float = 2.0
    """upper bound of the Gaussian's log standard deviation (before tanh)"""
    normalize_inputs: bool = False
    """standardise the actor's and the critics' observation inputs by running statistics of the
    training batches, clipped to +-5 (the input normalisation of HER, Andrychowicz et al. 2017, App. A)"""
    target_bounds: tuple[float, float] | None = None
    """clip the critics' target into [low, high] (None: no clipping); with rewards in {-1, 0}, as in
    HER, the return lies in [-1/(1-gamma), 0] (Andrychowicz et al. 2017, App. A)"""


# ---------------------------------------------------------------------------------------------
# networks


INPUT_CLIP = 5.0  # standardised inputs are clipped to +-5 (Andrychowicz et al. 2017, App. A)


class TanhGaussianActor(nn.Module):
    """pi(a|s): a = tanh(u), u ~ N(mean(s), std(s)^2) per action dimension.

    With ``normalize`` the actor owns the running statistics of its inputs (``input_norm``, buffers
    of its ``state_dict``, so they travel with its weights) and standardises every input with them.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        log_std_min: float,
        log_std_max: float,
        normalize: bool = False,
    ):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim, hidden)
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.input_norm = RunningNorm(obs_dim) if normalize else None
        self._linears = [m for m in self.net if isinstance(m, nn.Linear)]  # Linear, ReLU, ..., Linear

    def standardize(self, obs: torch.Tensor) -> torch.Tensor:
        """The inputs as the networks see them: standardised and clipped, or unchanged."""
        if self.input_norm is None:
            return obs
        return self.input_norm.normalize(obs).clamp(-INPUT_CLIP, INPUT_CLIP)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, log_std), each (B, act_dim); log_std squashed smoothly into [min, max]."""
        # self.net's layers called directly: the same operations as self.net(x), without a module call each
        x = self.standardize(obs)
        for layer in self._linears[:-1]:
            x = torch.relu_(F.linear(x, layer.weight, layer.bias))  # in place: the linear output is not needed again
        last = self._linears[-1]
        mean, raw = F.linear(x, last.weight, last.bias).chunk(2, dim=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (torch.tanh(raw) + 1)
        return mean, log_std


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied in one batched matmul: (n, B, in) -> (n, B, out).

    Each member is initialised exactly like ``nn.Linear`` (uniform in +-1/sqrt(in))."""

    def __init__(self, n: int, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(n, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleQ(nn.Module):
    """Twin critics Q_1(s, a), Q_2(s, a) (clipped double Q, Fujimoto et al. 2018) as one ensemble.

    Both critics are independent MLPs with their own weights; they are evaluated together, so a
    forward and a backward pass cost one batched matmul per layer instead of two.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], n: int = 2):
        super().__init__()
        dims = [obs_dim + act_dim, *hidden, 1]
        self.n = n
        self.layers = nn.ModuleList(EnsembleLinear(n, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self._layers = list(self.layers)  # a plain list: slicing an nn.ModuleList builds a new module

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(Q_1, Q_2), each (B,), for obs (B, obs_dim) and action (B, act_dim) in [-1, 1]."""
        x = torch.cat([obs, action], dim=-1).expand(self.n, -1, -1)
        for layer in self._layers[:-1]:
            # in place: the batched matmul's output is not needed again
            x = torch.relu_(torch.baddbmm(layer.bias, x, layer.weight))
        last = self._layers[-1]
        q = torch.baddbmm(last.bias, x, last.weight).squeeze(-1)  # (n, B)
        return q.unbind(0)


# ---------------------------------------------------------------------------------------------
# pure math (SAC paper, Haarnoja et al. 2018b; equation numbers refer to it)

_LOG2 = math.log(2.0)


def tanh_log_det_jacobian(pre_tanh: torch.Tensor) -> torch.Tensor:
    """log(1 - tanh(u)^2) per element, computed stably as 2 (log 2 - u - softplus(-2u))."""
    return 2.0 * (_LOG2 - pre_tanh - F.softplus(-2.0 * pre_tanh))


def tanh_gaussian_log_prob(pre_tanh: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(a|s) of a = tanh(u), u ~ N(mean, exp(log_std)^2), summed over action dimensions.

    Eq. 21: log pi(a|s) = log N(u; mean, std) - sum_i log(1 - tanh(u_i)^2).
    Args are (B, act_dim) float tensors; returns (B,).
    """
    var_term = ((pre_tanh - mean) / log_std.exp()).pow(2)
    gauss = -0.5 * var_term - log_std - 0.5 * math.log(2 * math.pi)
    return (gauss - tanh_log_det_jacobian(pre_tanh)).sum(-1)


def sample_tanh_gaussian(mean: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised sample a = tanh(mean + std * eps) and its log-probability (B,)."""
    u = mean + log_std.exp() * torch.randn_like(mean)
    return torch.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


def soft_q_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q1: torch.Tensor,
    next_q2: torch.Tensor,
    next_log_prob: torch.Tensor,
    gamma: float,
    alpha: float,
) -> torch.Tensor:
    """y = r + gamma (1 - terminated) (min(Q1', Q2') - alpha log pi(a'|s')), a' ~ pi(.|s') (Eq. 3, 5).

    All (B,) tensors; bootstraps through truncation (only ``terminated`` stops it).
    """
    soft_value = torch.minimum(next_q1, next_q2) - alpha * next_log_prob
    return reward + gamma * (1.0 - terminated) * soft_value


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum of the two critics' mean squared soft Bellman errors (Eq. 5, with 1/2 dropped)."""
    target = target.detach()
    return F.mse_loss(q1, target) + F.mse_loss(q2, target)


def actor_loss(log_prob: torch.Tensor, q1: torch.Tensor, q2: torch.Tensor, alpha: float) -> torch.Tensor:
    """E[alpha log pi(a|s) - min(Q1, Q2)(s, a)] with a reparameterised a ~ pi(.|s) (Eq. 7)."""
    return (alpha * log_prob - torch.minimum(q1, q2)).mean()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """-E[log_alpha (log pi(a|s) + target_entropy)] (Eq. 18, parameterised by log alpha).

    Its gradient raises alpha when the entropy -E[log pi] is below ``target_entropy``.
    """
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


# ---------------------------------------------------------------------------------------------
# the policy alone (acting and evaluation) and the agent


class ActorPolicy:
    """The tanh-Gaussian actor with the environment's action bounds: ``act(obs) -> action``.

    ``SACAgent`` acts through one of these; :meth:`from_weights` rebuilds one from plain weights
    (e.g. a policy trained in another process), so it can be evaluated without its critics.
    """

    def __init__(self, actor: TanhGaussianActor, action_low: Any = -1.0, action_high: Any = 1.0):
        self.actor = actor
        act_dim = actor.net[-1].out_features // 2
        low = np.broadcast_to(np.asarray(action_low, dtype=np.float32), (act_dim,))
        high = np.broadcast_to(np.asarray(action_high, dtype=np.float32), (act_dim,))
        if not np.all(np.isfinite(low) & np.isfinite(high) & (high > low)):
            raise ValueError("action bounds must be finite with high > low")
        self.scale, self.bias = (high - low) / 2, (high + low) / 2
        self.unit = bool(np.all(self.scale == 1.0) and np.all(self.bias == 0.0))
        self.rng = np.random.default_rng(torch.initial_seed())
        self._layers: list[tuple[np.ndarray, np.ndarray]] | None = None

    @classmethod
    def from_weights(
        cls,
        weights: Mapping[str, Any],
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        action_low: Any = -1.0,
        action_high: Any = 1.0,
    ) -> ActorPolicy:
        """A policy from ``actor_weights(agent)`` (names -> arrays). Raises ``ValueError`` with a
        readable reason when names, shapes or values do not fit the architecture of ``config``."""
        config = config or SACConfig()
        actor = TanhGaussianActor(obs_dim, act_dim, tuple(config.hidden), config.log_std_min, config.log_std_max,
                                  config.normalize_inputs)  # fmt: skip
        load_weights(actor, weights)
        return cls(actor, action_low, action_high)

    def _numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(W^T, b) of every linear layer as numpy views that share memory with the parameters, so
        they follow every optimizer step without a copy."""
        if self._layers is None:
            linears = [m for m in self.actor.net if isinstance(m, nn.Linear)]
            self._layers = [(m.weight.detach().numpy().T, m.bias.detach().numpy()) for m in linears]
        return self._layers

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions in the environment's units for ``obs`` (obs_dim,) or (n, obs_dim); numpy float32.

        The forward pass runs in numpy on views of the actor's weights: for one observation per
        environment step this is several times faster than a torch call, and it never copies. The
        exploration noise comes from a numpy generator seeded from torch's seed at construction.
        """
        x = np.asarray(obs, dtype=np.float32)
        norm = self.actor.input_norm
        if norm is not None:
            x = np.clip((x - norm.mean.numpy()) / norm.std.numpy(), -INPUT_CLIP, INPUT_CLIP).astype(np.float32)
        layers = self._numpy_layers()
        for w, b in layers[:-1]:
            x = np.maximum(x @ w + b, 0.0)
        w, b = layers[-1]
        out = x @ w + b
        d = out.shape[-1] // 2
        u = out[..., :d]
        if not deterministic:
            lo, hi = self.actor.log_std_min, self.actor.log_std_max
            log_std = lo + 0.5 * (hi - lo) * (np.tanh(out[..., d:]) + 1.0)
            u = u + np.exp(log_std) * self.rng.standard_normal(u.shape, dtype=np.float32)
        a = np.tanh(u).astype(np.float32, copy=False)
        if not self.unit:
            a = a * self.scale + self.bias
        return a


def load_weights(module: nn.Module, weights: Mapping[str, Any]) -> None:
    """Load ``{name: array}`` into ``module`` strictly: every name, exact shapes, finite values."""
    own = module.state_dict()
    if set(weights) != set(own):
        missing, extra = sorted(set(own) - set(weights)), sorted(set(weights) - set(own))
        raise ValueError(f"weights do not fit the network: missing {missing}, unexpected {extra}")
    state = {}
    for name, ref in own.items():
        arr = np.asarray(weights[name], dtype=np.float32)
        if arr.shape != tuple(ref.shape):
            raise ValueError(f"weight {name} has shape {arr.shape}, the network needs {tuple(ref.shape)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"weight {name} holds NaN or inf")
        state[name] = torch.from_numpy(arr.copy())
    module.load_state_dict(state)


def module_weights(module: nn.Module) -> dict[str, np.ndarray]:
    """``{name: float32 array}`` copies of a module's parameters and buffers (plain data)."""
    return {k: v.detach().cpu().numpy().astype(np.float32, copy=True) for k, v in module.state_dict().items()}


class SACAgent:
    """Actor, twin critics with targets, temperature and their optimizers.

    Args:
        obs_dim, act_dim: flat observation and action sizes.
        config: hyperparameters.
        action_low, action_high: the environment's action bounds (scalars or (act_dim,) arrays).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        action_low: float | np.ndarray = -1.0,
        action_high: float | np.ndarray = 1.0,
    ):
        self.config = config = config or SACConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        hidden = tuple(config.hidden)
        self.actor = TanhGaussianActor(obs_dim, act_dim, hidden, config.log_std_min, config.log_std_max,
                                       config.normalize_inputs)  # fmt: skip
        self.policy = ActorPolicy(self.actor, action_low, action_high)
        self._scale_t, self._bias_t = as_tensor(self.policy.scale), as_tensor(self.policy.bias)
        self.critic = EnsembleQ(obs_dim, act_dim, hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = FlatAdam(self.actor.parameters(), config.lr)
        self.critic_opt = FlatAdam(self.critic.parameters(), config.lr)
        self._target_flat = flatten_parameters(self.critic_target.parameters())
        self.log_alpha = torch.tensor(math.log(config.alpha))
        self.alpha_opt = ScalarAdam(config.alpha_lr) if config.learn_alpha else None
        self.target_entropy = float(-act_dim if config.target_entropy is None else config.target_entropy)
        self.updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @property
    def rng(self) -> np.random.Generator:
        """The generator of the exploration noise in :meth:`act`."""
        return self.policy.rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        self.policy.rng = value

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions in the environment's units for ``obs`` (obs_dim,) or (n, obs_dim); numpy float32."""
        return self.policy.act(obs, deterministic)

    @torch.no_grad()
    def log_prob(self, obs: Any, action: Any) -> torch.Tensor:
        """log pi(a | s) of actions in the environment's units, (B,) (no gradient).

        The density of the tanh-squashed action in the policy's [-1, 1] units (Eq. 21); the
        constant log-Jacobian of the affine map to the environment's units is left out. Actions are
        clamped inside (-1, 1) before atanh, so actions on the bounds stay finite.
        """
        obs = as_tensor(obs).reshape(-1, self.obs_dim)
        a = self._to_unit(as_tensor(action).reshape(-1, self.act_dim)).clamp(-1 + 1e-6, 1 - 1e-6)
        mean, log_std = self.actor(obs)
        return tanh_gaussian_log_prob(torch.atanh(a), mean, log_std)

    def _to_unit(self, action: torch.Tensor) -> torch.Tensor:
        if self.policy.unit:
            return action.clamp(-1.0, 1.0)
        return ((action - self._bias_t) / self._scale_t).clamp(-1.0, 1.0)

    def update(self, batch: Mapping[str, Any]) -> dict[str, float]:
        """One SAC step on a batch (see the module docstring for the keys); returns diagnostics."""
        cfg = self.config
        obs, next_obs = as_tensor(batch["obs"]), as_tensor(batch["next_obs"])
        action = self._to_unit(as_tensor(batch["action"]))
        reward = as_tensor(batch["reward"]).reshape(-1)
        terminated = as_tensor(batch["terminated"]).reshape(-1)
        alpha = self.alpha
        if self.actor.input_norm is not None:
            self.actor.input_norm.update(obs)
        obs_in, next_in = self.actor.standardize(obs), self.actor.standardize(next_obs)  # what the critics see

        with torch.no_grad():
            next_a, next_logp = sample_tanh_gaussian(*self.actor(next_obs))
            tq1, tq2 = self.critic_target(next_in, next_a)
            target = soft_q_target(reward, terminated, tq1, tq2, next_logp, cfg.gamma, alpha)
            if cfg.target_bounds is not None:
                target = target.clamp(*cfg.target_bounds)
        q1, q2 = self.critic(obs_in, action)
        loss_q = critic_loss(q1, q2, target)
        self.critic_opt.zero_grad()
        loss_q.backward()
        self.critic_opt.step()
        info = {"critic_loss": loss_q.item(), "q_mean": q1.detach().mean().item(), "alpha": alpha}

        if self.updates % cfg.actor_every == 0:
            for p in self.critic_opt.params:  # the actor step must not move (or even differentiate) the critics
                p.requires_grad_(False)
            a, logp = sample_tanh_gaussian(*self.actor(obs))
            pq1, pq2 = self.critic(obs_in, a)
            loss_pi = actor_loss(logp, pq1, pq2, alpha)
            self.actor_opt.zero_grad()
            loss_pi.backward()
            self.actor_opt.step()
            for p in self.critic_opt.params:
                p.requires_grad_(True)
            info.update(actor_loss=loss_pi.item(), entropy=-logp.detach().mean().item())
            if self.alpha_opt is not None:
                # temperature_loss is linear in log alpha: its gradient is -(E[log pi] + target_entropy),
                # so one Adam step needs no backward pass
                mean_logp = -info["entropy"]
                grad = -(mean_logp + self.target_entropy)
                self.log_alpha.fill_(self.alpha_opt.step(float(self.log_alpha), grad))
                info["alpha_loss"] = -float(self.log_alpha) * (mean_logp + self.target_entropy)

        with torch.no_grad():  # Polyak step of both target critics at once: one lerp of flat buffers
            self._target_flat.lerp_(self.critic_opt.flat, cfg.tau)
        self.updates += 1
        return info

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])


class ScalarAdam:
    """Adam (Kingma & Ba, 2015) on one float parameter, given its gradient: the temperature's
    optimizer, identical to ``torch.optim.Adam`` on a scalar, without autograd or tensor overhead."""

    def __init__(self, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.lr, (self.b1, self.b2), self.eps = lr, betas, eps
        self.m = self.v = 0.0
        self.t = 0

    def step(self, value: float, grad: float) -> float:
        """The parameter after one Adam step from ``value`` with gradient ``grad``."""
        self.t += 1
        self.m = self.b1 * self.m + (1 - self.b1) * grad
        self.v = self.b2 * self.v + (1 - self.b2) * grad * grad
        m_hat = self.m / (1 - self.b1**self.t)
        v_hat = self.v / (1 - self.b2**self.t)
        return value - self.lr * m_hat / (math.sqrt(v_hat) + self.eps)


def flatten_parameters(params: Iterable[nn.Parameter]) -> torch.Tensor:
    """Move ``params`` into one flat float32 buffer and return it; each parameter becomes a view of it.

    The values are unchanged. An elementwise step over all of them (an Adam step, a Polyak step)
    is then one operation on one tensor instead of one per parameter.
    """
    params = list(params)
    flat = torch.zeros(sum(p.numel() for p in params))
    offset = 0
    for p in params:
        n = p.numel()
        flat[offset:offset + n].copy_(p.detach().reshape(-1))  # fmt: skip
        p.data = flat[offset:offset + n].view_as(p)  # fmt: skip
        offset += n
    return flat


class FlatAdam:
    """Adam (Kingma & Ba, 2015) over parameters that live in one flat buffer, with flat gradients.

    The parameters' values and gradients become views of two flat buffers (``flat``, ``grad``);
    backward accumulates into the gradient views in place, ``zero_grad`` is one ``zero_``, and the
    step is one call of PyTorch's fused Adam kernel on one tensor, the kernel ``torch.optim.Adam``
    (``fused=True``) runs, without the optimizer's per-step bookkeeping. Adam is elementwise, so
    this is the same update, bit for bit, as ``torch.optim.Adam(params, fused=True)`` on the
    parameters one by one (a test checks it). Without the fused kernel it uses ``torch.optim.Adam``.
    """

    def __init__(self, params: Iterable[nn.Parameter], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8):  # fmt: skip
        params = list(params)
        self.flat = flatten_parameters(params)
        self.grad = torch.zeros_like(self.flat)
        self.params, self._grads, offset = params, [], 0
        for p in params:
            n = p.numel()
            self._grads.append(self.grad[offset:offset + n].view_as(p))  # fmt: skip
            p.grad = self._grads[-1]
            offset += n
        self.lr, self.betas, self.eps = lr, betas, eps
        self.exp_avg, self.exp_avg_sq = torch.zeros_like(self.flat), torch.zeros_like(self.flat)
        self.steps = torch.zeros((), dtype=torch.float32)  # a tensor, as the fused kernel wants
        self.optimizer: torch.optim.Optimizer | None = None
        if not _has_fused_adam():
            param = nn.Parameter(self.flat, requires_grad=False)  # shares the buffer
            param.grad = self.grad
            self.optimizer = torch.optim.Adam([param], lr=lr, betas=betas, eps=eps, foreach=True)

    def zero_grad(self) -> None:
        self.grad.zero_()
        for p, g in zip(self.params, self._grads):
            if p.grad is not g:  # something set it to None (module.zero_grad()) or replaced it: re-attach the view
                p.grad = g

    def step(self) -> None:
        if self.optimizer is not None:
            self.optimizer.step()
            return
        self.steps += 1
        torch._fused_adam_([self.flat], [self.grad], [self.exp_avg], [self.exp_avg_sq], [], [self.steps],
                           amsgrad=False, lr=self.lr, beta1=self.betas[0], beta2=self.betas[1], weight_decay=0.0,
                           eps=self.eps, maximize=False, grad_scale=None, found_inf=None)  # fmt: skip


@functools.cache
def _has_fused_adam() -> bool:
    """Whether this PyTorch build runs the fused Adam kernel on CPU tensors."""
    try:
        x = torch.zeros(1)
        torch._fused_adam_([x], [x.clone()], [x.clone()], [x.clone()], [], [torch.zeros(())], amsgrad=False, lr=0.0,
                           beta1=0.9, beta2=0.999, weight_decay=0.0, eps=1e-8, maximize=False, grad_scale=None,
                           found_inf=None)  # fmt: skip
        return True
    except (AttributeError, RuntimeError, TypeError, NotImplementedError):
        return False


def actor_weights(agent: SACAgent) -> dict[str, np.ndarray]:
    """The actor's weights as plain numpy arrays (what a learning check hands back)."""
    return module_weights(agent.actor)


# ---------------------------------------------------------------------------------------------
# the training loop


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
    """uniformly random actions (and no updates) for this many first steps"""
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
    agent: SACAgent
    """the agent that acted (for a behaviour log-probability, say)"""


class Replay(Protocol):
    """What the loop needs from a replay: store steps, close episodes, sample update batches."""

    def __len__(self) -> int: ...

    def store(self, step: Step) -> None: ...

    def end_episode(self) -> None: ...

    def sample(self, batch_size: int, rng: np.random.Generator) -> Mapping[str, Any]: ...


class TransitionReplay:
    """The default replay: a uniform :class:`ReplayBuffer` of (s, a, r, s', terminated) plus
    ``extra_fields``; batches are tensors.

    ``to_input`` turns the environment's observation into the stored (flat) one. ``extras(step)``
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
        to_input: Callable[[Any], np.ndarray] | None = None,
    ):
        self.buffer = ReplayBuffer.for_transitions(capacity, obs_dim, act_dim, extra_fields)
        self.extras, self.episode_extras = extras, episode_extras
        self.to_input = to_input or as_float32
        self.pending: list[dict] = []

    def __len__(self) -> int:
        return len(self.buffer)

    def store(self, step: Step) -> None:
        row = {"obs": self.to_input(step.obs), "action": step.action, "reward": step.reward,
               "next_obs": self.to_input(step.next_obs), "terminated": float(step.terminated)}  # fmt: skip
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


@dataclass
class SACHooks:
    """What a variant of SAC changes in :func:`train`; every hook is optional (None: plain SAC)."""

    update: Callable[[SACAgent, Any], dict] | None = None
    """one learning step on a sampled batch, ``update(agent, batch) -> info`` (default: agent.update);
    DIAYN's and DADS's updates relabel the reward and train their model here"""
    extra_fields: dict[str, FieldSpec] = field(default_factory=dict)
    """per-transition fields stored beside obs/action/reward/next_obs/terminated, e.g. {"skill": ((), np.int64)}"""
    extras: Callable[[Step], dict] | None = None
    """``extras(step)`` -> the values of extra_fields for one Step (e.g. the skill from step.info)"""
    episode_extras: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]] | None = None
    """``episode_extras(episode)`` -> extra fields known only when an episode ends (see TransitionReplay)"""
    policy_input: Callable[[Any], np.ndarray] | None = None
    """observation -> the actor's flat input (e.g. HER's observation || desired goal, DADS's state without x-y)"""
    replay_input: Callable[[Any], np.ndarray] | None = None
    """observation -> what the default replay stores as obs / next_obs (default: policy_input); e.g. the
    full state, when the update needs what the policy does not see"""
    replay: Replay | None = None
    """a replay other than the default uniform TransitionReplay (e.g. HER's episode storage)"""
    evaluate: Callable[[SACAgent], dict[str, float]] | None = None
    """``evaluate(agent) -> scalars``, every eval_every steps and at the end; the scalars go into the curve"""
    desc: str = "SAC"
    """label of the progress bar"""


def as_float32(obs: Any) -> np.ndarray:
    """The default policy input: the observation itself, as float32."""
    return np.asarray(obs, dtype=np.float32)


def make_env(config: SACTrainConfig) -> gym.Env:
    """``gymnasium.make(env_id, **env_kwargs)`` with ``episode_length`` as the time limit."""
    kwargs = dict(config.env_kwargs)
    if config.episode_length is not None:
        kwargs["max_episode_steps"] = config.episode_length
    return gym.make(config.env_id, **kwargs)


def train(config: SACTrainConfig, env: gym.Env | None = None, hooks: SACHooks | None = None) -> dict:
    """The course's SAC loop: act, store, update, log, evaluate.

    Every ``update_every`` environment steps after ``learning_starts`` it runs an update phase of
    ``updates_per_step * update_every`` updates (fractions carry over), so ``updates_per_step`` is
    always the ratio of updates to environment steps: 1 and 1 is SAC's one update per step; DADS
    collects 500 steps and then updates 64 times (``update_every=500``, ``updates_per_step=0.128``).

    Args:
        config: the run (its SACConfig fields configure the agent).
        env: the training environment (default: ``make_env(config)``); seeded here with ``config.seed``.
        hooks: what differs from plain SAC (see :class:`SACHooks`).

    Returns a dict with ``agent``, ``returns`` (environment return of each finished episode),
    ``episode_steps`` (the step at which each of them ended), ``history`` (a row of mean update
    diagnostics every ``log_every`` steps), ``eval`` (the last evaluation's scalars, when there is
    an evaluate hook) and the :class:`RunLog` fields ``curve``, ``train_seconds``,
    ``train_cpu_seconds``, ``eval_seconds``.
    """
    hooks = hooks or SACHooks()
    rng = seed_everything(config.seed, torch_threads=1)
    env = make_env(config) if env is None else env
    obs, info = seed_env(env, config.seed)
    to_input = hooks.policy_input or as_float32
    x = to_input(obs)
    obs_dim, act_dim = int(np.prod(np.shape(x))), int(np.prod(env.action_space.shape))
    agent = SACAgent(obs_dim, act_dim, config, env.action_space.low, env.action_space.high)
    if hooks.replay is not None:
        replay = hooks.replay
    else:
        stored = hooks.replay_input or to_input
        replay = TransitionReplay(config.buffer_size, int(np.prod(np.shape(stored(obs)))), act_dim, hooks.extra_fields,
                                  hooks.extras, hooks.episode_extras, stored)  # fmt: skip
    update = hooks.update or SACAgent.update
    if config.update_every < 1 or config.updates_per_step < 0:
        raise ValueError("update_every must be >= 1 and updates_per_step >= 0")
    log, history, window = RunLog(), [], []
    returns, episode_steps, ep_ret, last_eval, owed = [], [], 0.0, {}, 0.0
    bar = progress(config.total_steps, hooks.desc, unit="step")
    for step in range(1, config.total_steps + 1):
        action = env.action_space.sample() if step <= config.learning_starts else agent.act(x)
        next_obs, r, term, trunc, info = env.step(action)
        replay.store(Step(step, obs, action, float(r), next_obs, bool(term), info, agent))
        ep_ret += float(r)
        if term or trunc:
            replay.end_episode()
            returns.append(ep_ret)
            episode_steps.append(step)
            ep_ret = 0.0
            next_obs, info = env.reset()
        obs = next_obs
        x = to_input(obs)
        if step > config.learning_starts and step % config.update_every == 0 and len(replay) > 0:
            owed += config.updates_per_step * config.update_every
            for _ in range(int(owed)):
                window.append(update(agent, replay.sample(config.batch_size, rng)))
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
        if hooks.evaluate is not None and ((config.eval_every and step % config.eval_every == 0)
                                           or step == config.total_steps):  # fmt: skip
            with log.paused():
                last_eval = hooks.evaluate(agent)
            log.record(step, **last_eval)
            bar.set_postfix(**{k: f"{v:.3g}" for k, v in last_eval.items()})
        bar.update(1)
    bar.close()
    return {"agent": agent, "returns": returns, "episode_steps": episode_steps, "history": history,
            "eval": last_eval, **log.to_dict()}  # fmt: skip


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
