"""DIVRS phase 1: value-relevant features by policy evaluation, then distillation (Parts 1-2).

Smith, Luketina, Hartikainen, Igl and Whiteson, "Learning Skills Diverse in Value-Relevant Features"
(CoLLAs 2022), Algorithms 1-3. A fixed *coverage policy* mu (uniformly random here; the paper's
reported runs used PPO, Sec. 4.1 and App. D) is evaluated on a few source tasks with one value
network whose features are shared by all tasks:

    V(s, i) = f(psi(s) ⊙ w(e_i))                                          (Sec. 3.1; App. F.1)

``psi`` embeds the state, ``w`` embeds the one-hot task index ``e_i`` and ``f`` is a small head;
the elementwise product ``⊙`` makes ``psi`` the part that every task's value is built from. It is
trained by semi-gradient TD(0) on transitions of mu (Alg. 2): the target
``r + gamma * (1 - terminated) * V(s', i)`` is held fixed while the prediction ``V(s, i)`` moves.
A time-limit truncation is not a terminal state, so the target bootstraps through it.

The learned ``psi`` is then *distilled* (Alg. 3, App. F.2) into an encoder ``psi_bar = e(s)`` with
a narrow bottleneck and a linear decoder ``d``, minimising

    || d(e(s)) - psi(s) ||^2 + lambda_1 || e(s) ||_1      (+ weight decay on e and d)

on coverage states, with ``psi`` frozen (detached): only the distilled network learns. (Alg. 3
prints ``d_z(psi_omega(s))`` inside the loss; the decoder reads the bottleneck ``psi_bar(s)``.)
``psi_bar`` is what the skill discriminator sees in phase 2 (``skills.py``).

On the shadow grid (``rlcourse/ShadowGrid-v0``) the source tasks are "reach the north-west
corner" and "reach the north-east corner"; the shadows never change a value, so good features
ignore them.

You implement: ``td_target``, ``factored_value``, ``policy_evaluation_loss`` and
``distillation_loss``. The networks and ``train`` are given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from rlcourse.envs.shadow_grid import (
    N_ACTIONS,
    SOURCE_GOALS,
    ShadowGridBatch,
    cell_index,
    observation_features,
    state_table,
    transition_table,
)
from rlcourse.logger import progress
from rlcourse.nets import mlp
from rlcourse.seeding import seed_everything


@dataclass
class FeatureConfig:
    """DIVRS phase 1 (policy evaluation of a random policy on source tasks) and distillation."""

    seed: int = 0
    """random seed for python, numpy, torch and the environments"""
    levels: int = 3
    """shadow levels per wall of the shadow grid"""
    goals: tuple[int, ...] = (*SOURCE_GOALS[0], *SOURCE_GOALS[1])
    """source-task goal cells as a flat list x1 y1 x2 y2 ... (default: the north-west and north-east corners)"""
    gamma: float = 0.95
    """discount factor of the source tasks"""
    episode_length: int = 100
    """time limit of a coverage episode (a truncation: the TD target bootstraps through it)"""
    num_envs: int = 512
    """coverage environments stepped together; each step is one TD batch of num_envs transitions"""
    total_steps: int = 512_000
    """environment transitions of policy evaluation (num_envs per TD step)"""
    lr: float = 1e-2
    """initial AdamW learning rate of the value network (it decays linearly to 0 over training)"""
    weight_decay: float = 1e-5
    """decoupled weight decay of the value network (AdamW)"""
    embed_dim: int = 8
    """width of psi(s) and w(e_i)"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layers of psi and of the distilled encoder"""
    head_hidden: tuple[int, ...] = (32,)
    """hidden layers of the value head f"""
    bottleneck: int = 4
    """width of the distilled features psi_bar = e(s)"""
    distill_steps: int = 800
    """gradient steps of distillation (one batch of num_envs coverage states each)"""
    distill_lr: float = 3e-3
    """initial AdamW learning rate of the distilled encoder and decoder (decays linearly to 0)"""
    l1: float = 1e-3
    """lambda_1: weight of the L1 penalty on the bottleneck activations e(s)"""
    distill_weight_decay: float = 1e-4
    """decoupled weight decay of the encoder and decoder (AdamW)"""


# ---------------------------------------------------------------------------------------------
# environment factory (given)


def goal_cells(config: FeatureConfig) -> list[tuple[int, int]]:
    """The source tasks' goal cells ``[(x, y), ...]`` from the flat ``config.goals``."""
    g = tuple(int(v) for v in config.goals)
    if len(g) < 2 or len(g) % 2:
        raise ValueError(f"goals must be a flat list x1 y1 x2 y2 ..., got {config.goals}")
    return [(g[i], g[i + 1]) for i in range(0, len(g), 2)]


def make_task_batch(config: FeatureConfig, rng: np.random.Generator) -> tuple[ShadowGridBatch, np.ndarray]:
    """``num_envs`` coverage environments with random starts; environment ``j`` runs task ``j % n_tasks``.

    Returns the batch and the ``(num_envs,)`` task index of each environment.
    """
    goals = goal_cells(config)
    task = np.arange(config.num_envs) % len(goals)
    cells = np.array([int(cell_index(*goals[i])) for i in task])
    env = ShadowGridBatch(
        config.num_envs, rng, levels=config.levels, goal_cells=cells, episode_length=config.episode_length,
        random_start=True,
    )
    return env, task


# ---------------------------------------------------------------------------------------------
# networks (given)


class FactoredValue(nn.Module):
    """``V(s, i) = f(psi(s) ⊙ w(e_i))``: shared state features, a task embedding, a small head.

    ``psi``: MLP ``obs_dim -> hidden -> embed_dim``; ``task``: linear ``n_tasks -> embed_dim`` on the
    one-hot task (so ``w(e_i)`` is column ``i`` of its weight plus the bias); ``head``: MLP
    ``embed_dim -> head_hidden -> 1``.
    """

    def __init__(self, obs_dim: int, n_tasks: int, embed_dim: int = 8, hidden=(64, 64), head_hidden=(32,)):
        super().__init__()
        self.n_tasks = n_tasks
        self.psi = mlp(obs_dim, embed_dim, hidden)
        self.task = nn.Linear(n_tasks, embed_dim)
        self.head = mlp(embed_dim, 1, head_hidden)

    def forward(self, obs: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """``(B, obs_dim)`` float observations and ``(B,)`` int64 task indices -> ``(B,)`` values."""
        onehot = nn.functional.one_hot(task.long(), self.n_tasks).to(obs.dtype)
        return factored_value(self.psi(obs), self.task(onehot), self.head)


class Distilled(nn.Module):
    """The distilled features ``psi_bar = e(s)`` (MLP ``obs_dim -> hidden -> bottleneck``) and the
    linear decoder ``d: bottleneck -> embed_dim`` that reconstructs ``psi(s)`` from them."""

    def __init__(self, obs_dim: int, embed_dim: int = 8, bottleneck: int = 4, hidden=(64, 64)):
        super().__init__()
        self.encoder = mlp(obs_dim, bottleneck, hidden)
        self.decoder = nn.Linear(bottleneck, embed_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``(B, obs_dim)`` -> ``(B, bottleneck)`` distilled features ``psi_bar(s)``."""
        return self.encoder(obs)


# ---------------------------------------------------------------------------------------------
# what you implement


def td_target(
    reward: torch.Tensor, next_value: torch.Tensor, terminated: torch.Tensor, truncated: torch.Tensor, gamma: float
) -> torch.Tensor:
    """The TD(0) target ``r + gamma * (1 - terminated) * V(s', i)`` of each transition (Alg. 2, line 2).

    Args:
        reward: ``(B,)`` float rewards.
        next_value: ``(B,)`` float ``V(s', i)``.
        terminated: ``(B,)`` float or bool, 1 where ``s'`` is terminal: the future is worth 0 there.
        truncated: ``(B,)`` float or bool, 1 where the time limit ended the episode at ``s'``. A time
            limit is not part of the task (``s'`` is an ordinary state), so the target still
            bootstraps: ``truncated`` must not change it. It is an argument so that you decide.
        gamma: discount factor.

    Returns:
        ``(B,)`` float targets.
    """
    if reward.shape != next_value.shape or reward.shape != terminated.shape:
        raise ValueError(f"reward, next_value and terminated must share one shape, got {reward.shape}, "
                         f"{next_value.shape}, {terminated.shape}")
    # BEGIN SOLUTION: reward + gamma * (1 - terminated) * next_value; truncated plays no part
    return reward + gamma * (1.0 - terminated.to(reward.dtype)) * next_value
    # END SOLUTION


def factored_value(psi: torch.Tensor, task_embedding: torch.Tensor, head: nn.Module) -> torch.Tensor:
    """The factored value ``V(s, i) = f(psi(s) ⊙ w(e_i))`` (Sec. 4.1; App. F.1).

    Args:
        psi: ``(B, d)`` float state features ``psi(s)``.
        task_embedding: ``(B, d)`` float task embeddings ``w(e_i)`` (one row per transition).
        head: the value head ``f``, a module mapping ``(B, d)`` to ``(B, 1)``.

    Returns:
        ``(B,)`` float values. The features and the task meet by an elementwise product, not a
        concatenation: every task then reads the same features, each with its own weights, which is
        what makes ``psi`` shared by all tasks.
    """
    if psi.shape != task_embedding.shape:
        raise ValueError(f"psi {tuple(psi.shape)} and task_embedding {tuple(task_embedding.shape)} must match")
    return head(psi * task_embedding).squeeze(-1)  # SOLUTION: the head applied to the elementwise product, as (B,)


def policy_evaluation_loss(
    net: FactoredValue,
    obs: torch.Tensor,
    task: torch.Tensor,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """The semi-gradient TD(0) loss of one batch: ``mean(0.5 * (V(s, i) - y)^2)`` (Alg. 2).

    ``y = td_target(r, V(s', i), terminated, truncated, gamma)`` is a *fixed* target: no gradient
    flows through ``V(s', i)``, so the gradient of the loss is ``mean(delta * grad V(s, i))`` with
    ``delta = V(s, i) - y``, the update of Alg. 2 (lines 3-5) for psi, w and f at once.

    Args:
        net: the value network (``net(obs, task)`` gives ``(B,)`` values).
        obs, next_obs: ``(B, obs_dim)`` float observations of ``s`` and ``s'``.
        task: ``(B,)`` int64 task indices ``i``.
        reward, terminated, truncated: ``(B,)`` float.
        gamma: discount factor.

    Returns:
        A scalar tensor whose gradient is the semi-gradient TD update.
    """
    # BEGIN SOLUTION: V(s, i) with grad; V(s', i) without (torch.no_grad); 0.5 * mean((V - td_target)^2)
    value = net(obs, task)
    with torch.no_grad():
        target = td_target(reward, net(next_obs, task), terminated, truncated, gamma)
    return 0.5 * ((value - target) ** 2).mean()
    # END SOLUTION


def distillation_loss(distilled: Distilled, psi_net: nn.Module, obs: torch.Tensor, l1: float) -> torch.Tensor:
    """The distillation loss of Alg. 3 / App. F.2 on a batch of coverage states.

    ``mean_b [ || d(e(s_b)) - psi(s_b) ||^2 + l1 * || e(s_b) ||_1 ]``: the squared error summed over
    the ``embed_dim`` outputs and the L1 norm summed over the ``bottleneck`` features, both averaged
    over the batch. ``psi`` is the *target*: it must receive no gradient (detach it, or compute it
    under ``torch.no_grad()``), or the teacher would drift towards the student. Weight decay is the
    optimiser's job (AdamW), not this loss's.

    Args:
        distilled: the encoder ``e`` (``distilled.encoder``) and linear decoder ``d`` (``distilled.decoder``).
        psi_net: the trained phase-1 features ``psi`` (``FactoredValue.psi``).
        obs: ``(B, obs_dim)`` float coverage observations.
        l1: ``lambda_1 >= 0``.

    Returns:
        A scalar tensor.
    """
    # BEGIN SOLUTION: psi under no_grad; code = encoder(obs); (sum of squared errors + l1 * sum |code|), batch mean
    with torch.no_grad():
        psi = psi_net(obs)
    code = distilled.encoder(obs)
    recon = distilled.decoder(code)
    return (((recon - psi) ** 2).sum(-1) + l1 * code.abs().sum(-1)).mean()
    # END SOLUTION


# ---------------------------------------------------------------------------------------------
# ---- given: do not edit below ----


def coverage_values(levels: int, goals: list[tuple[int, int]], gamma: float, tol: float = 1e-12) -> np.ndarray:
    """``(n_tasks, S)`` exact values ``V_i^mu(s)`` of the uniformly random policy, by iterating the
    Bellman equation on the exact transition table (0 on each task's goal cell, where it has ended)."""
    nxt = transition_table(levels)
    cell = cell_index(*state_table(levels)[:, :2].T)
    out = np.zeros((len(goals), len(cell)))
    for i, g in enumerate(goals):
        ends = cell[nxt] == cell_index(*g)
        v = np.zeros(len(cell))
        for _ in range(100_000):
            new = np.where(ends, 1.0, gamma * v[nxt]).mean(axis=1)
            if np.max(np.abs(new - v)) < tol:
                v = new
                break
            v = new
        v[cell == cell_index(*g)] = 0.0
        out[i] = v
    return out


def value_r2(net: FactoredValue, config: FeatureConfig, exact: np.ndarray | None = None) -> list[float]:
    """R^2 of the learned ``V(s, i)`` against the exact values, per task, over non-terminal states."""
    goals = goal_cells(config)
    exact = coverage_values(config.levels, goals, config.gamma) if exact is None else exact
    table = state_table(config.levels)
    x = torch.as_tensor(observation_features(table, config.levels))
    cell = cell_index(*table[:, :2].T)
    out = []
    with torch.no_grad():
        for i, g in enumerate(goals):
            v = net(x, torch.full((len(x),), i, dtype=torch.long)).double().numpy()
            live = cell != cell_index(*g)
            err = ((v[live] - exact[i, live]) ** 2).sum()
            out.append(float(1.0 - err / ((exact[i, live] - exact[i, live].mean()) ** 2).sum()))
    return out


def train(config: FeatureConfig) -> dict:
    """Phase 1 (Alg. 1-2) then distillation (Alg. 3) on the shadow grid, with the uniform random policy.

    Returns ``value_net`` (:class:`FactoredValue`), ``distilled`` (:class:`Distilled`, whose
    ``encoder`` is ``psi_bar``), ``history`` (TD and distillation losses every 50 steps) and
    ``seconds``.
    """
    import time

    rng = seed_everything(config.seed, torch_threads=1)
    start, cpu_start = time.perf_counter(), time.process_time()
    env, task = make_task_batch(config, rng)
    table = torch.as_tensor(env.observation_table())  # the input of every state id env.step returns
    obs_dim = table.shape[1]
    n_tasks = len(goal_cells(config))
    net = FactoredValue(obs_dim, n_tasks, config.embed_dim, config.hidden, config.head_hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    iterations = max(1, config.total_steps // config.num_envs)
    # TD targets move with the network: at a constant step size the fit keeps oscillating (R^2 of
    # 0.4-0.95 from one check to the next), a linear decay to 0 lets the last steps settle
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1.0 - i / iterations)
    task_t = torch.as_tensor(task, dtype=torch.long)
    bar = progress(iterations + config.distill_steps, "DIVRS features")
    history: list[dict] = []
    s = env.reset()
    for it in range(iterations):
        a = rng.integers(N_ACTIONS, size=config.num_envs)  # the coverage policy mu: uniformly random
        s2, r, term, trunc = env.step(a)
        loss = policy_evaluation_loss(
            net, table[s], task_t, torch.as_tensor(r, dtype=torch.float32), table[s2],
            torch.as_tensor(term, dtype=torch.float32), torch.as_tensor(trunc, dtype=torch.float32), config.gamma,
        )  # fmt: skip
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        env.end_episodes(term | trunc)
        s = env.state.copy()
        if (it + 1) % 50 == 0:
            history.append({"phase": "td", "step": (it + 1) * config.num_envs, "loss": loss.item()})
        bar.update(1)
    # distillation on coverage states: keep rolling the random policy and regress on what it visits
    distilled = Distilled(obs_dim, config.embed_dim, config.bottleneck, config.hidden)
    dopt = torch.optim.AdamW(distilled.parameters(), lr=config.distill_lr, weight_decay=config.distill_weight_decay)
    dsched = torch.optim.lr_scheduler.LambdaLR(dopt, lambda i: 1.0 - i / config.distill_steps)
    for it in range(config.distill_steps):
        s2, _, term, trunc = env.step(rng.integers(N_ACTIONS, size=config.num_envs))
        env.end_episodes(term | trunc)
        loss = distillation_loss(distilled, net.psi, table[s2], config.l1)
        dopt.zero_grad(set_to_none=True)
        loss.backward()
        dopt.step()
        dsched.step()
        if (it + 1) % 50 == 0:
            history.append({"phase": "distill", "step": it + 1, "loss": loss.item()})
        bar.update(1)
    bar.close()
    return {"value_net": net, "distilled": distilled, "history": history,
            "train_seconds": time.perf_counter() - start, "train_cpu_seconds": time.process_time() - cpu_start}
