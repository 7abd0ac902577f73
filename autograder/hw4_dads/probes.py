"""Trusted drivers that run inside the sandbox around the student's hw4 code.

They seed Generators, build small models with known architectures, recording agents, known
dynamics and fake planners, call the submission, and return plain data. No expected values live
here: the graded tests compute them from independent references (torch.distributions in float64,
brute-force loops, grid search) in the grader.
"""

from __future__ import annotations

import numpy as np
import torch
from pointmass_proxy import serving
from probing import submission, submission_function, to_numpy
from torch import distributions as td
from torch import nn

from rlcourse.agents.sac import actor_weights, module_weights


def _np(x):
    """``probing.to_numpy``, also through dicts."""
    if isinstance(x, dict):
        return {str(k): _np(v) for k, v in x.items()}
    return to_numpy(x)


def call_typed(target: str, *args, dtype: str = "float64", **kwargs):
    """Call ``submission.<target>`` with every numpy array as a tensor of ``dtype`` (``None``
    arguments stay ``None``); returns the result as float64 numpy and the dtype it came in."""
    tdtype = getattr(torch, dtype)
    conv = [torch.as_tensor(a, dtype=tdtype) if isinstance(a, np.ndarray) else a for a in args]
    kw = {k: torch.as_tensor(v, dtype=tdtype) if isinstance(v, np.ndarray) else v for k, v in kwargs.items()}
    out = submission_function(target)(*conv, **kw)
    if isinstance(out, torch.Tensor):
        return {"value": _np(out), "dtype": str(out.dtype).replace("torch.", "")}
    return {"value": _np(out), "dtype": type(out).__name__}


# ---------------------------------------------------------------------------------------------
# the skill prior


def sample_skills(n: int, skill_dim: int, discrete: bool, seed: int) -> dict:
    """``sample_skills`` twice from Generators seeded with ``seed`` (determinism), once with ``seed + 1``."""
    fn = submission_function("dads.sample_skills")
    a = fn(np.random.default_rng(seed), n, skill_dim, discrete)
    b = fn(np.random.default_rng(seed), n, skill_dim, discrete)
    c = fn(np.random.default_rng(seed + 1), n, skill_dim, discrete)
    return {"a": np.asarray(a), "b": np.asarray(b), "c": np.asarray(c), "dtype": str(np.asarray(a).dtype)}


def alternative_skills(skill: np.ndarray, discrete: bool, num_samples: int, seed: int) -> dict:
    fn = submission_function("dads.alternative_skills")
    a = fn(np.random.default_rng(seed), np.asarray(skill, dtype=np.float32), discrete, num_samples)
    b = fn(np.random.default_rng(seed), np.asarray(skill, dtype=np.float32), discrete, num_samples)
    return {"a": np.asarray(a, dtype=np.float64), "b": np.asarray(b, dtype=np.float64)}


# ---------------------------------------------------------------------------------------------
# a skill-dynamics model with a known architecture and a trusted log-density


class ProbeDynamics(nn.Module):
    """Linear(n_in + D, H) -> tanh -> Linear(H, C (1 + d)), fixed standardisation constants.

    It has the interface the student's code uses (``forward``, ``normalize_target``, ``log_prob``),
    its log-density comes from ``torch.distributions`` (so a bug in the student's
    ``mixture_log_prob`` does not leak into the tests of the other functions), and it records
    every (s~, z) it is evaluated on.
    """

    def __init__(self, n_in: int, skill_dim: int, d: int, components: int, hidden: int, norms: dict, seed: int):
        super().__init__()
        torch.manual_seed(seed)
        self.n_in, self.skill_dim, self.d, self.c = n_in, skill_dim, d, components
        self.l1 = nn.Linear(n_in + skill_dim, hidden)
        self.l2 = nn.Linear(hidden, components * (1 + d))
        with torch.no_grad():  # spread the outputs so that the skills' likelihoods differ clearly
            self.l2.weight.mul_(3.0)
        self.in_mean = torch.as_tensor(norms["in_mean"], dtype=torch.float32).reshape(n_in)
        self.in_std = torch.as_tensor(norms["in_std"], dtype=torch.float32).reshape(n_in)
        self.out_mean = torch.as_tensor(norms["out_mean"], dtype=torch.float32).reshape(d)
        self.out_std = torch.as_tensor(norms["out_std"], dtype=torch.float32).reshape(d)
        self.calls: list[list[np.ndarray]] = []

    def weights(self) -> list[np.ndarray]:
        params = (self.l1.weight, self.l1.bias, self.l2.weight, self.l2.bias)
        return [p.detach().double().numpy().copy() for p in params]

    def forward(self, s_tilde: torch.Tensor, z: torch.Tensor):
        if s_tilde.shape[-1] != self.n_in:
            raise ValueError(
                f"the skill-dynamics model takes s~ with {self.n_in} columns, got {s_tilde.shape[-1]} "
                "(are the global coordinates or z still in s~?)"
            )
        if z.shape[-1] != self.skill_dim:
            raise ValueError(f"the skill-dynamics model takes z with {self.skill_dim} columns, got {z.shape[-1]}")
        self.calls.append([_np(s_tilde), _np(z)])
        x = torch.cat([(s_tilde.float() - self.in_mean) / self.in_std, z.float()], dim=-1)
        out = self.l2(torch.tanh(self.l1(x)))
        return out[..., : self.c], out[..., self.c :].reshape(*out.shape[:-1], self.c, self.d)

    def normalize_target(self, delta: torch.Tensor) -> torch.Tensor:
        return (delta.float() - self.out_mean) / self.out_std

    def log_prob(self, s_tilde: torch.Tensor, z: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        if delta.shape[-1] != self.d:
            raise ValueError(f"the skill-dynamics model predicts Delta with {self.d} columns, got {delta.shape[-1]}")
        logits, means = self(s_tilde, z)
        mix = td.MixtureSameFamily(
            td.Categorical(logits=logits), td.Independent(td.Normal(means, torch.ones_like(means)), 1)
        )
        return mix.log_prob(self.normalize_target(delta))


def _model(spec: dict) -> ProbeDynamics:
    return ProbeDynamics(
        spec["n_in"], spec["skill_dim"], spec["d"], spec["components"], spec["hidden"], spec["norms"], spec["seed"]
    )


def compute_reward_case(spec: dict, s_tilde, z, delta, discrete: bool, num_samples: int, seed: int) -> dict:
    """``compute_dads_reward`` on a ``ProbeDynamics``; returns the reward, the model's weights and
    every (s~, z) it was evaluated on."""
    model = _model(spec)
    args = [torch.as_tensor(np.asarray(x), dtype=torch.float32) for x in (s_tilde, z, delta)]
    fn = submission_function("dads.compute_dads_reward")
    reward = fn(model, *args, np.random.default_rng(seed), discrete, num_samples)
    return {"reward": _np(torch.as_tensor(reward)), "weights": model.weights(), "calls": model.calls}


class RecordingAgent:
    """Stands in for SACAgent: remembers every batch it is asked to learn from; ``log_prob`` is a
    known function of (obs, action), recorded too."""

    def __init__(self):
        self.batches: list[dict] = []
        self.log_prob_calls: list[list[np.ndarray]] = []

    def update(self, batch: dict) -> dict:
        self.batches.append({k: _np(v if isinstance(v, torch.Tensor) else torch.as_tensor(np.asarray(v)))
                             for k, v in batch.items()})
        return {"critic_loss": 0.25}

    def log_prob(self, obs, action) -> torch.Tensor:
        obs = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        action = torch.as_tensor(np.asarray(action), dtype=torch.float32)
        self.log_prob_calls.append([_np(obs), _np(action)])
        return -0.5 * (action - 0.3 * obs[:, : action.shape[1]]).pow(2).sum(-1) * 4.0


def dads_update_case(spec: dict, batch: dict, kwargs: dict, lr: float, seed: int) -> dict:
    """One ``dads_update`` with a recording agent, a ``ProbeDynamics`` and plain SGD.

    Returns the model's weights before and after, what the agent received (and how often), the
    returned info, every (s~, z) the model was evaluated on and the agent's ``log_prob`` calls.
    """
    model = _model(spec)
    before = model.weights()
    opt = torch.optim.SGD(model.parameters(), lr=lr)
    agent = RecordingAgent()
    batch = {k: np.asarray(v) for k, v in batch.items()}
    sent = {k: v.copy() for k, v in batch.items()}
    info = submission_function("dads.dads_update")(agent, model, opt, sent, np.random.default_rng(seed), **kwargs)
    return {
        "before": before,
        "after": model.weights(),
        "updates": len(agent.batches),
        "received": agent.batches[0] if agent.batches else {},
        "info": {k: float(v) for k, v in dict(info or {}).items()},
        "calls": model.calls,
        "log_prob_calls": agent.log_prob_calls,
        "batch_unchanged": all(np.array_equal(sent[k], batch[k]) for k in batch),
    }


# ---------------------------------------------------------------------------------------------
# planning


def _known_model(name: str):
    """Dynamics the grader knows: ``linear`` o' = o + 0.1 clip(z, -1, 1); ``wavy`` adds 0.05 sin(3 o)."""
    if name == "linear":
        return lambda o, z: np.asarray(o) + 0.1 * np.clip(np.asarray(z), -1, 1)
    if name == "wavy":
        return lambda o, z: np.asarray(o) + 0.1 * np.clip(np.asarray(z), -1, 1) + 0.05 * np.sin(3 * np.asarray(o))
    raise ValueError(name)


def _goal_reward(goal):
    goal = np.asarray(goal, dtype=np.float64)
    return lambda o, o2: -np.linalg.norm(np.asarray(o2)[:, :2] - goal, axis=1)


def rollout_case(model: str, start, sequences, primitive_horizon: int, goal) -> dict:
    """``rollout_returns`` on known dynamics with the goal reward; also counts model calls and batch sizes."""
    calls = []
    base = _known_model(model)

    def predict(o, z):
        calls.append(int(np.shape(o)[0]))
        return base(o, z)

    start, sequences = np.asarray(start, dtype=np.float64), np.asarray(sequences, dtype=np.float64)
    fn = submission_function("planning.rollout_returns")
    out = fn(predict, start, sequences, primitive_horizon, _goal_reward(goal))
    return {"returns": np.asarray(out, dtype=np.float64), "calls": calls}


def plan_case(model: str, start, mean, goal, seed: int, kwargs: dict) -> dict:
    """``plan_skills`` on known dynamics with the goal reward, from a Generator seeded with ``seed``."""
    start, mean = np.asarray(start, dtype=np.float64), np.asarray(mean, dtype=np.float64)
    rng = np.random.default_rng(seed)
    fn = submission_function("planning.plan_skills")
    out = fn(_known_model(model), start, mean, rng, _goal_reward(goal), **kwargs)
    return {"mean": np.asarray(out, dtype=np.float64)}


def shift_case(mean, seed: int, repeats: int) -> dict:
    """``shift_plan`` once on ``mean``, then ``repeats`` times on a (1, D) plan (the fresh rows)."""
    fn = submission_function("planning.shift_plan")
    rng = np.random.default_rng(seed)
    mean = np.asarray(mean, dtype=np.float64)
    once = np.asarray(fn(mean.copy(), rng), dtype=np.float64)
    fresh = [np.asarray(fn(np.zeros((1, mean.shape[1])), rng), dtype=np.float64).reshape(-1) for _ in range(repeats)]
    return {"once": once, "fresh": np.array(fresh)}


def mpc_case(start, init_mean, refined, paths, seed: int) -> dict:
    """``mpc_episode`` with a fake planner and a fake executor.

    The planner's i-th call returns ``refined[i]`` and records what it was given; the executor's
    i-th call returns ``paths[i]`` and records its z.
    """
    seen_plan: list[list] = []
    seen_exec: list = []
    refined = [np.asarray(r, dtype=np.float64) for r in refined]
    paths = [np.asarray(p, dtype=np.float64) for p in paths]

    def plan(o, mean):
        i = len(seen_plan)
        seen_plan.append([np.array(o, dtype=np.float64, copy=True), np.array(mean, dtype=np.float64, copy=True)])
        return refined[min(i, len(refined) - 1)].copy()

    def execute(z):
        i = len(seen_exec)
        seen_exec.append(np.array(z, dtype=np.float64, copy=True))
        return paths[min(i, len(paths) - 1)].copy()

    start, init_mean = np.asarray(start, dtype=np.float64), np.asarray(init_mean, dtype=np.float64)
    fn = submission_function("planning.mpc_episode")
    out = fn(plan, execute, start, init_mean, np.random.default_rng(seed), len(refined))
    return {
        "skills": np.asarray(out["skills"], dtype=np.float64),
        "trajectory": np.asarray(out["trajectory"], dtype=np.float64),
        "plan_o": [o for o, _ in seen_plan],
        "plan_mean": [m for _, m in seen_plan],
        "executed": seen_exec,
    }


def choose_case(table, start, horizon: int, goal, curl: float) -> dict:
    """``choose_discrete_skill`` with a fake model: skill k moves by ``table[k]`` per step, plus a
    rotation of the position by ``curl`` (so that skills' paths bend)."""
    table = np.asarray(table, dtype=np.float64)
    calls = []

    def predict(o, z):
        o, z = np.asarray(o, dtype=np.float64), np.asarray(z, dtype=np.float64)
        calls.append(int(o.shape[0]))
        rot = np.array([[np.cos(curl), -np.sin(curl)], [np.sin(curl), np.cos(curl)]])
        return o @ rot.T + z @ table

    k = submission_function("planning.choose_discrete_skill")(
        predict, np.asarray(start, dtype=np.float64), len(table), horizon, _goal_reward(goal)
    )
    return {"skill": k if isinstance(k, (int, np.integer)) else np.asarray(k), "calls": calls}


# ---------------------------------------------------------------------------------------------
# the learning check


def dads_learning_run(
    seed: int,
    num_skills: int,
    total_steps: int,
    learning_starts: int,
    updates_per_step: float,
    hidden: tuple[int, ...],
    dynamics_hidden: tuple[int, ...],
) -> dict:
    """The student's ``train`` on the grader's 20-wide PointMass (``pointmass_proxy.serving``: the
    proxy where the given ``make_env`` calls ``make_skill_env``) with K discrete skills, small and
    seeded; returns only the learned skill-dynamics model's and actor's weights (plain arrays). The
    grader rebuilds both from the given code and evaluates them with its own rollouts and planner,
    in the environment it served."""
    d = submission("dads")
    cfg = d.DADSConfig(
        seed=seed, discrete=True, skill_dim=num_skills, total_steps=total_steps, learning_starts=learning_starts,
        updates_per_step=updates_per_step, hidden=tuple(hidden), dynamics_hidden=tuple(dynamics_hidden),
        env_kwargs={"size": 10.0}, episode_length=50,
    )  # fmt: skip
    with serving(d):
        out = d.train(cfg)
    return {"model": module_weights(out["model"]), "actor": actor_weights(out["agent"])}
