"""Zero-shot planning in skill space with a learned skill-dynamics model (Sharma et al. 2020: MPPI over skills).

A skill z held for H_Z steps is a *primitive*. A plan is a sequence of H_P primitives; the
planner scores candidate plans by simulating them in the skill-dynamics model, never in the
environment, and improves its plan by model-predictive path integral control (MPPI):

    for R refinements:
        K candidate plans z_k ~ N(mu, sigma^2 I), clipped to [-1, 1]^D, each smoothed over its
        primitives by z_t <- beta z_{t-1} + (1 - beta) z_t
        R_k = sum of the task reward along the model's prediction of plan k (H_P * H_Z steps)
        mu_i = sum_k exp(gamma R_k) z_{k,i} / sum_p exp(gamma R_p)
    execute the first primitive mu_1 for H_Z steps in the environment, with the skill policy;
    shift the plan by one primitive (a fresh prior mean at the end) and plan again.

The defaults follow ``eval_mppi`` of the official ``dads_off.py`` (K = 50, R = 10, gamma = 10,
beta = 0.9, sigma^2 = 1.5, fresh means ~ N(0, I)). Discrete skills are few enough to try them all:
``choose_discrete_skill`` simulates every skill and keeps the best (``eval_planning``).

Success is measured by the paper's normalised distance to the goal,
Delta = (1/H) sum_{t=1..H} ||g - u_t|| / ||g - u_0||, u_t the x-y position at step t: 1 for standing
still, 0 for being at the goal at every step; it is averaged over goals drawn uniformly from a box.

A model here is any ``predict(o, z) -> o'`` on numpy batches (``dads.make_predictor`` wraps the
learned network; the tests use known dynamics). You implement: ``mppi_weights``, ``mppi_mean``,
``smooth_sequences``, ``rollout_returns``, ``plan_skills``, ``shift_plan``, ``mpc_episode``,
``choose_discrete_skill`` and ``normalized_distance``. The harness at the end is given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

Predictor = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``predict(o, z) -> o'`` on batches: o (N, d), z (N, D) -> (N, d)"""
RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``reward(o, o_next) -> (N,)``: the task reward of a batch of (simulated) steps"""
Executor = Callable[[np.ndarray], np.ndarray]
"""``execute(z) -> (H_Z, d)``: run the skill policy with z for H_Z environment steps, o(s) after each"""
ExecuteFactory = Callable[[np.ndarray, int], tuple[np.ndarray, Executor]]
"""``factory(goal, seed) -> (start o(s) (d,), execute)``: reset the environment for one episode"""
Controller = Callable[[np.ndarray, int], np.ndarray]
"""``control(goal, seed) -> positions (H + 1, 2)``: one goal-reaching episode"""


@dataclass
class MPCConfig:
    """Zero-shot goal reaching by planning in skill space (MPPI over primitives)."""

    seed: int = 0
    """random seed of the planner and of the goals"""
    planning_horizon: int = 1
    """H_P: primitives per plan"""
    primitive_horizon: int = 5
    """H_Z: environment steps each primitive's skill is held"""
    num_candidates: int = 50
    """K: candidate plans per refinement"""
    refine_steps: int = 10
    """R: MPPI refinements before a primitive is executed"""
    mppi_gamma: float = 10.0
    """MPPI temperature gamma of the mean's update (0: average the candidates; large: keep the best)"""
    smoothing_beta: float = 0.9
    """beta of the smoothing z_t <- beta z_{t-1} + (1 - beta) z_t across a plan's primitives"""
    noise_std: float = 1.5**0.5
    """standard deviation of the candidates around the plan's mean (the official variance 1.5)"""
    episode_length: int = 50
    """H: environment steps of one goal-reaching episode (a multiple of primitive_horizon)"""
    num_goals: int = 20
    """goals per evaluation"""
    goal_low: float = -3.0
    """goals are uniform in the box [goal_low, goal_high]^2 ..."""
    goal_high: float = 3.0
    """... (upper corner of the goal box)"""
    min_goal_distance: float = 1.0
    """... redrawn while closer than this to the start"""
    success_radius: float = 0.5
    """an episode succeeds when its final position is this close to the goal"""


# ---------------------------------------------------------------------------------------------
# what you implement: MPPI


def mppi_weights(returns: np.ndarray, gamma: float) -> np.ndarray:
    """The MPPI weights exp(gamma R_k) / sum_p exp(gamma R_p) of the mean's update: (K,) float64, summing to 1.

    ``returns`` (K,) are the candidates' model returns (higher is better); ``gamma`` >= 0 (finite).
    Compute it stably: the weights do not change when a constant is added to every return, so
    subtract the largest before exp() (returns of -1e4 or +1e4 must not give NaN). gamma = 0 gives
    uniform weights; gamma -> infinity puts all the weight on the best candidate.
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1 or returns.size == 0 or not np.all(np.isfinite(returns)):
        raise ValueError(f"returns must be a non-empty finite (K,) array, got shape {returns.shape}")
    if not (np.isfinite(gamma) and gamma >= 0):
        raise ValueError(f"gamma must be finite and >= 0, got {gamma}")
    w = np.exp(gamma * (returns - returns.max()))
    return w / w.sum()


def mppi_mean(candidates: np.ndarray, returns: np.ndarray, gamma: float) -> np.ndarray:
    """The new plan mean mu = sum_k w_k z_k: candidates (K, H_P, D), returns (K,) -> (H_P, D)."""
    candidates = np.asarray(candidates, dtype=np.float64)
    if candidates.ndim != 3 or candidates.shape[0] != np.shape(returns)[0]:
        raise ValueError(f"candidates must be (K, H_P, D) with K = len(returns), got {candidates.shape}")
    return np.tensordot(mppi_weights(returns, gamma), candidates, axes=1)


def smooth_sequences(sequences: np.ndarray, beta: float) -> np.ndarray:
    """Smooth each candidate plan across its primitives: z_1 stays, z_t <- beta z_{t-1} + (1 - beta) z_t.

    ``sequences`` (K, H_P, D); z_{t-1} is the already *smoothed* previous primitive (an exponential
    moving average along the plan, as in the official code). Returns a new array; the input is not
    modified. beta = 0: no smoothing; beta = 1: every primitive equals the first.
    """
    sequences = np.asarray(sequences, dtype=np.float64)
    if sequences.ndim != 3:
        raise ValueError(f"sequences must be (K, H_P, D), got shape {sequences.shape}")
    out = sequences.copy()
    for t in range(1, out.shape[1]):
        out[:, t] = beta * out[:, t - 1] + (1.0 - beta) * out[:, t]
    return out


def rollout_returns(
    predict: Predictor, start: np.ndarray, sequences: np.ndarray, primitive_horizon: int, reward_fn: RewardFn
) -> np.ndarray:
    """Simulate K plans in the model from ``start`` and return their task returns (K,) float64.

    ``start`` (d,) is o(s) now; ``sequences`` (K, H_P, D). Plan k holds z_{k,1} for H_Z =
    ``primitive_horizon`` model steps, then z_{k,2}, ...: H_P * H_Z steps of
    o' = predict(o, z), all K plans in one batch per step, summing ``reward_fn(o, o')``.
    """
    sequences = np.asarray(sequences, dtype=np.float64)
    start = np.asarray(start, dtype=np.float64)
    if sequences.ndim != 3 or start.ndim != 1:
        raise ValueError(f"need sequences (K, H_P, D) and start (d,), got {sequences.shape}, {start.shape}")
    o = np.repeat(start[None], sequences.shape[0], axis=0)
    returns = np.zeros(sequences.shape[0])
    for h in range(sequences.shape[1]):
        for _ in range(primitive_horizon):
            o_next = np.asarray(predict(o, sequences[:, h]), dtype=np.float64)
            returns += reward_fn(o, o_next)
            o = o_next
    return returns


def plan_skills(
    predict: Predictor,
    start: np.ndarray,
    mean: np.ndarray,
    rng: np.random.Generator,
    reward_fn: RewardFn,
    *,
    primitive_horizon: int,
    num_candidates: int = 50,
    refine_steps: int = 10,
    mppi_gamma: float = 10.0,
    smoothing_beta: float = 0.9,
    noise_std: float = 1.5**0.5,
) -> np.ndarray:
    """Refine a plan mean (H_P, D) by ``refine_steps`` MPPI iterations (the planner's inner loop).

    Each iteration: K = ``num_candidates`` plans mean + noise_std * N(0, I) drawn with ``rng``,
    clipped to [-1, 1]; ``smooth_sequences``; ``rollout_returns`` from ``start``; the new mean is
    ``mppi_mean``. Returns the final mean (H_P, D) float64; the input ``mean`` is not modified.
    """
    mean = np.array(mean, dtype=np.float64)
    if mean.ndim != 2:
        raise ValueError(f"mean must be (H_P, D), got shape {mean.shape}")
    for _ in range(refine_steps):
        noise = rng.standard_normal((num_candidates, *mean.shape))
        candidates = smooth_sequences(np.clip(mean + noise_std * noise, -1.0, 1.0), smoothing_beta)
        returns = rollout_returns(predict, start, candidates, primitive_horizon, reward_fn)
        mean = mppi_mean(candidates, returns, mppi_gamma)
    return mean


def shift_plan(mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """After executing the first primitive: drop it, move the others forward, and append a fresh
    prior mean ~ N(0, I) (drawn with ``rng``) as the last. (H_P, D) -> (H_P, D)."""
    mean = np.asarray(mean, dtype=np.float64)
    if mean.ndim != 2:
        raise ValueError(f"mean must be (H_P, D), got shape {mean.shape}")
    return np.concatenate([mean[1:], rng.standard_normal((1, mean.shape[1]))])


def mpc_episode(
    plan: Callable[[np.ndarray, np.ndarray], np.ndarray],
    execute: Executor,
    start: np.ndarray,
    mean: np.ndarray,
    rng: np.random.Generator,
    num_primitives: int,
) -> dict[str, np.ndarray]:
    """Model-predictive control in skill space (the planner's outer loop) for ``num_primitives`` decisions.

    Args:
        plan: ``plan(o, mean) -> refined mean (H_P, D)`` (e.g. ``plan_skills`` with its settings).
        execute: ``execute(z) -> (H_Z, d)``: runs the skill policy with z for H_Z steps in the
            environment and returns o(s) after each step.
        start: (d,) o(s) at the start; mean: (H_P, D) the initial plan; rng: for ``shift_plan``.

    Each decision: refine the plan from the current o, execute its *first* primitive, continue
    from the last o it reached, and ``shift_plan``. Returns ``skills`` (num_primitives, D), the
    executed z's, and ``trajectory`` (num_primitives * H_Z + 1, d), o from the start on.
    """
    start = np.asarray(start, dtype=np.float64)
    o, skills, path = start, [], [start[None]]
    for _ in range(num_primitives):
        mean = np.asarray(plan(o, mean), dtype=np.float64)
        z = mean[0].copy()
        steps = np.asarray(execute(z), dtype=np.float64).reshape(-1, start.shape[0])
        skills.append(z)
        path.append(steps)
        o = steps[-1]
        mean = shift_plan(mean, rng)
    return {"skills": np.array(skills), "trajectory": np.concatenate(path)}


def choose_discrete_skill(
    predict: Predictor, start: np.ndarray, num_skills: int, horizon: int, reward_fn: RewardFn
) -> int:
    """The discrete planner: simulate every one-hot skill for ``horizon`` model steps from
    ``start`` (d,) and return the index of the one with the highest summed reward (ties: lowest)."""
    if num_skills < 1 or horizon < 1:
        raise ValueError(f"need num_skills >= 1 and horizon >= 1, got {num_skills}, {horizon}")
    plans = np.eye(num_skills)[:, None, :]
    return int(np.argmax(rollout_returns(predict, start, plans, horizon, reward_fn)))


def normalized_distance(positions: np.ndarray, goal: np.ndarray) -> float:
    """The paper's normalised distance Delta = (1/H) sum_{t=1..H} ||g - u_t|| / ||g - u_0||.

    ``positions`` (H + 1, 2) are the x-y positions u_0 (the start) .. u_H; ``goal`` (2,). The
    start is not one of the H terms; the normaliser is the start's distance, so standing still
    scores 1 whatever the goal.
    """
    positions = np.asarray(positions, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[0] < 2 or goal.shape != positions.shape[1:]:
        raise ValueError(f"need positions (H + 1, d) with H >= 1 and goal (d,), got {positions.shape}, {goal.shape}")
    if np.linalg.norm(goal - positions[0]) == 0:
        raise ValueError("the goal is the start: the normalised distance is undefined")
    dist = np.linalg.norm(goal - positions, axis=1)
    return float(dist[1:].mean() / dist[0])


# ---------------------------------------------------------------------------------------------
# ---- given: the evaluation harness ----


def goal_reward(goal: np.ndarray) -> RewardFn:
    """The dense goal-reaching reward -||u' - g|| of the official Ant goal task, u' = o'[:, :2]
    (o(s) starts with the x-y position)."""
    goal = np.asarray(goal, dtype=np.float64)

    def reward(o: np.ndarray, o_next: np.ndarray) -> np.ndarray:
        return -np.linalg.norm(np.asarray(o_next)[:, :2] - goal, axis=1)

    return reward


def initial_plan(rng: np.random.Generator, planning_horizon: int, skill_dim: int) -> np.ndarray:
    """The first plan mean: H_P fresh prior means ~ N(0, I), as ``shift_plan`` appends them."""
    return rng.standard_normal((planning_horizon, skill_dim))


def sample_goals(
    rng: np.random.Generator, n: int, low: float, high: float, start: np.ndarray, min_distance: float
) -> np.ndarray:
    """``n`` goals uniform in the box [low, high]^2, each redrawn while within ``min_distance`` of
    ``start`` (2,) (so that the normalised distance is well defined): (n, 2)."""
    goals = []
    while len(goals) < n:
        g = rng.uniform(low, high, size=2)
        if np.linalg.norm(g - np.asarray(start)[:2]) >= min_distance:
            goals.append(g)
    return np.array(goals).reshape(n, 2)


def mppi_controller(
    predict: Predictor, execute_factory: ExecuteFactory, config: MPCConfig, skill_dim: int
) -> Controller:
    """A controller for ``evaluate_controllers`` that plans continuous skills with MPPI.

    ``execute_factory(goal, seed) -> (start (d,), execute)`` resets the environment for one
    episode (``execute`` as in ``mpc_episode``).
    """

    def control(goal: np.ndarray, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        start, execute = execute_factory(goal, seed)
        reward_fn = goal_reward(goal)

        settings = {
            "primitive_horizon": config.primitive_horizon,
            "num_candidates": config.num_candidates,
            "refine_steps": config.refine_steps,
            "mppi_gamma": config.mppi_gamma,
            "smoothing_beta": config.smoothing_beta,
            "noise_std": config.noise_std,
        }

        def plan(o: np.ndarray, mean: np.ndarray) -> np.ndarray:
            return plan_skills(predict, o, mean, rng, reward_fn, **settings)

        mean = initial_plan(rng, config.planning_horizon, skill_dim)
        out = mpc_episode(plan, execute, start, mean, rng, config.episode_length // config.primitive_horizon)
        return out["trajectory"][:, :2]

    return control


def discrete_controller(
    predict: Predictor, execute_factory: ExecuteFactory, config: MPCConfig, num_skills: int
) -> Controller:
    """A controller that re-chooses the best discrete skill every H_Z steps (``choose_discrete_skill``)."""

    def control(goal: np.ndarray, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        start, execute = execute_factory(goal, seed)
        reward_fn = goal_reward(goal)
        eye = np.eye(num_skills)

        def plan(o: np.ndarray, mean: np.ndarray) -> np.ndarray:
            k = choose_discrete_skill(predict, o, num_skills, config.primitive_horizon, reward_fn)
            return eye[k][None]

        out = mpc_episode(plan, execute, start, eye[:1], rng, config.episode_length // config.primitive_horizon)
        return out["trajectory"][:, :2]

    return control


def evaluate_controllers(
    controllers: dict[str, Controller],
    goals: np.ndarray,
    seed: int,
    success_radius: float,
) -> dict[str, dict]:
    """Run every controller on every goal and tabulate the comparison (the ``mpc`` metrics).

    ``controllers[name](goal, seed) -> positions (H + 1, 2)``; goal j of every controller runs
    with seed ``seed + j``, so all of them meet the same goals and environment seeds. Returns
    ``normalized_distance``, ``final_distance`` and ``success_rate``, each ``{name: mean over goals}``,
    ``per_goal``: ``{name: {"normalized_distance": [...], "final_distance": [...]}}``, and ``paths``:
    ``{name: [positions (H + 1, 2) per goal]}``.
    """
    table: dict[str, dict] = {"normalized_distance": {}, "final_distance": {}, "success_rate": {}, "per_goal": {},
                              "paths": {}}  # fmt: skip
    for name, control in controllers.items():
        nd, fd, paths = [], [], []
        for j, goal in enumerate(np.asarray(goals, dtype=np.float64)):
            positions = np.asarray(control(goal, seed + j), dtype=np.float64)
            paths.append(positions)
            nd.append(normalized_distance(positions, goal))
            fd.append(float(np.linalg.norm(positions[-1] - goal)))
        table["normalized_distance"][name] = float(np.mean(nd))
        table["final_distance"][name] = float(np.mean(fd))
        table["success_rate"][name] = float(np.mean(np.array(fd) <= success_radius))
        table["per_goal"][name] = {"normalized_distance": nd, "final_distance": fd}
        table["paths"][name] = paths
    return table


class SkillPolicy(Protocol):
    """A skill-conditioned policy on full observations (state, v(z)): ``dads.PolicyView``, numpy in and out."""

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray: ...


def env_executor(
    policy: SkillPolicy, make_env: Callable[[], Any], obs_dims: Sequence[int], primitive_horizon: int,
    deterministic: bool = True,
) -> ExecuteFactory:
    """The real environment as the planner's executor: ``factory(goal, seed) -> (o(s_0), execute)``.

    ``make_env()`` builds a skill-conditioned environment (a ``rlcourse.skills.SkillWrapper``);
    each episode starts from ``reset(seed=seed)``. ``execute(z)`` switches the skill to ``z``
    (continuous: clipped to [-1, 1]^D; discrete: a one-hot or an index), runs the policy for
    ``primitive_horizon`` steps (its mean action by default, as a planner executes a skill) and
    returns o(s) after each step. The goal is not shown to the policy: skills know no task.
    """
    dims = [int(i) for i in obs_dims]

    def factory(goal: np.ndarray, seed: int) -> tuple[np.ndarray, Executor]:
        env = make_env()
        d = env.skill_dim
        obs, _ = env.reset(seed=int(seed))
        current = {"obs": np.asarray(obs, dtype=np.float32)}

        def execute(z: np.ndarray) -> np.ndarray:
            z = np.asarray(z, dtype=np.float64).reshape(-1)
            skill = int(np.argmax(z)) if env.discrete else np.clip(z, -1.0, 1.0).astype(np.float32)
            env.skill = env._check(skill)
            obs = np.concatenate([current["obs"][:-d], env.skill_vector(env.skill)])
            out = []
            for _ in range(primitive_horizon):
                obs, _, _, _, _ = env.step(policy.act(obs, deterministic=deterministic))
                out.append(np.asarray(obs[:-d], dtype=np.float64)[dims])
            current["obs"] = np.asarray(obs, dtype=np.float32)
            return np.array(out)

        return np.asarray(obs[:-d], dtype=np.float64)[dims], execute

    return factory


def random_skill_controller(
    execute_factory: ExecuteFactory, config: MPCConfig, sample: Callable[[np.random.Generator], np.ndarray]
) -> Controller:
    """A baseline that knows no model: a fresh prior skill ``sample(rng)`` every primitive."""

    def control(goal: np.ndarray, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        start, execute = execute_factory(goal, seed)
        steps = [execute(sample(rng)) for _ in range(config.episode_length // config.primitive_horizon)]
        return np.concatenate([start[None], *steps])[:, :2]

    return control


def best_fixed_controller(execute_factory: ExecuteFactory, config: MPCConfig, skills: np.ndarray) -> Controller:
    """An oracle without a model: every candidate skill of ``skills`` (N, D) is held for the whole
    episode *in the environment*, and the one with the lowest normalised distance is kept. It
    needs N real episodes per goal where the planner needs one."""
    skills = np.asarray(skills, dtype=np.float64)

    def control(goal: np.ndarray, seed: int) -> np.ndarray:
        best, best_nd = None, np.inf
        for z in skills:
            start, execute = execute_factory(goal, seed)
            steps = [execute(z) for _ in range(config.episode_length // config.primitive_horizon)]
            path = np.concatenate([start[None], *steps])[:, :2]
            nd = normalized_distance(path, goal)
            if nd < best_nd:
                best, best_nd = path, nd
        return best

    return control
