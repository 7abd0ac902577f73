"""Trusted drivers run inside the sandbox: they build configs around the submission and return plain data."""

from __future__ import annotations

import numpy as np


def plan(**kwargs) -> dict:
    """``options.plan(PlanningConfig(**kwargs))``: values and sweep counts of both option sets."""
    from submission import options

    out = options.plan(options.PlanningConfig(**kwargs))
    return {name: {"values": r["values"], "iterations": int(r["iterations"]), "first": r["history"][:4]}
            for name, r in out.items()}


def learn(agent: str, **kwargs) -> dict:
    """Train one agent on many runs at once; returns the mean learning curve and summaries."""
    from submission import actor_critic, option_critic, sarsa

    module, config_cls = {
        "option_critic": (option_critic, option_critic.OptionCriticConfig),
        "actor_critic": (actor_critic, actor_critic.ActorCriticConfig),
        "sarsa": (sarsa, sarsa.SarsaConfig),
    }[agent]
    out = module.train(config_cls(**kwargs))
    lengths = np.asarray(out["lengths"], dtype=float)
    result = {"curve": lengths.mean(axis=0), "shape": list(lengths.shape)}
    if "termination" in out:
        result["termination"] = np.asarray(out["termination"]).mean(axis=0)  # (S, O) mean over runs
    return result


def option_critic_trace(**kwargs) -> dict:
    """A short option-critic training with every step recorded, and the final tables."""
    from submission import option_critic

    out = option_critic.train(option_critic.OptionCriticConfig(**kwargs))
    return {key: np.asarray(out[key]) for key in ("q_u", "policy", "termination")} | {
        "trajectory": {k: np.asarray(v) for k, v in out["trajectory"].items()}
    }
