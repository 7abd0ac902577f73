"""Trusted drivers run inside the sandbox: they build configs around the submission and return plain data.

Learning checks return the learned tables only; the grader rolls them out itself."""

from __future__ import annotations

import numpy as np
from probing import submission


def plan(**kwargs) -> dict:
    """``options.plan(PlanningConfig(**kwargs))``: values and sweep counts of both option sets."""
    options = submission("options")
    out = options.plan(options.PlanningConfig(**kwargs))
    return {name: {"values": r["values"], "iterations": int(r["iterations"]), "first": r["history"][:4]}
            for name, r in out.items()}


#: what each agent's train() hands back for the grader's rollouts
TABLES = {
    "option_critic": ("q_omega", "policy", "termination"),
    "actor_critic": ("policy",),
    "sarsa": ("q",),
}


def learn(agent: str, **kwargs) -> dict:
    """Train one agent on many runs at once; returns its learned tables (no statistics of its own)."""
    module = submission(agent)
    config_cls = {"option_critic": "OptionCriticConfig", "actor_critic": "ActorCriticConfig", "sarsa": "SarsaConfig"}
    out = module.train(getattr(module, config_cls[agent])(**kwargs))
    return {key: np.asarray(out[key], dtype=np.float64) for key in TABLES[agent]}


def option_critic_trace(**kwargs) -> dict:
    """A short option-critic training with every step recorded, and the final tables."""
    option_critic = submission("option_critic")
    out = option_critic.train(option_critic.OptionCriticConfig(**kwargs))
    return {key: np.asarray(out[key]) for key in ("q_u", "policy", "termination")} | {
        "trajectory": {k: np.asarray(v) for k, v in out["trajectory"].items()}
    }
