"""CPU seconds per 1,000 Ant skill steps: DIAYN (hw3), DADS (hw4) and DIVRS's skill phase (hw7).

One figure is the process CPU time (``time.process_time``, one torch thread) of a window of
environment steps after a warm-up, divided by the window: collection and updates together, as a
long run pays them. The warm-up covers each config's random first steps (``learning_starts``) and
a few update phases, so the window sees the steady state; the window is a whole number of
``update_every`` phases. Each method runs its "before" config (the Ant rows as they stood before
the fast loop) and its "after" config (the flag sets a long run uses, ``*_ANT_FLAGS`` in each
assignment's experiment module), in one process, one after the other.

``--levers`` adds the levers one at a time on top of the "before" DADS config (each row changes
one thing), so each lever's share is measured, not guessed.

    python -m benchmarks.ant_throughput --out DIR [--window 3000] [--warmup 1000] [--levers]

writes ``DIR/results.json``: ``cpu_s_per_1k`` (``diayn``, ``dads``, ``divrs``: the "after" configs),
``before`` and ``after`` (the same per method), ``ant_steps_per_step`` (both as multiples of the Ant
step alone in the same run: what carries across machines), ``levers`` (with ``--levers``), the
windows and the flags of every case. ``benchmarks/results/ant_throughput.json`` is one such run on an otherwise idle
two-core machine (``--out benchmarks/results``, then renamed), the numbers the Ant rows' costs are
compared with.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlcourse.agents import sac
from rlcourse.config import parse_config
from rlcourse.seeding import seed_everything

METHODS = ("diayn", "dads", "divrs")


class StepClock(gym.Wrapper):
    """Records the process CPU time when the environment is about to take step ``mark + 1``, for each
    mark: after the loop's update phase of step ``mark``, so a window between two marks holds the
    collection and the updates of its steps."""

    def __init__(self, env: gym.Env, marks: Sequence[int]):
        super().__init__(env)
        self.marks, self.count, self.times = set(marks), 0, {}

    def step(self, action: Any):
        if self.count in self.marks:
            self.times[self.count] = time.process_time()
        self.count += 1
        return self.env.step(action)


# ---------------------------------------------------------------------------------------------
# the cases: each builds its config for a number of steps and runs it with a wrapped environment


def _diayn(flags: Sequence[str]) -> Callable[[int, Callable[[gym.Env], gym.Env]], None]:
    from solutions.hw3_diayn import diayn

    def run(steps: int, wrap: Callable[[gym.Env], gym.Env]) -> None:
        config = replace(parse_config(diayn.DIAYNConfig, list(flags)), total_steps=steps, log_every=10**9)
        sac.train(config, diayn.diayn_learner, env=wrap(diayn.make_env(config)))  # as diayn.train, env wrapped

    return run


def _dads(flags: Sequence[str], cls: type | None = None) -> Callable[[int, Callable[[gym.Env], gym.Env]], None]:
    from solutions.hw4_dads import dads

    def run(steps: int, wrap: Callable[[gym.Env], gym.Env]) -> None:
        config = replace(parse_config(cls or dads.DADSAntConfig, list(flags)), total_steps=steps, log_every=10**9)
        sac.train(config, dads.dads_learner, env=wrap(dads.make_env(config)))  # as dads.train, env wrapped

    return run


def _divrs(flags: Sequence[str]) -> Callable[[int, Callable[[gym.Env], gym.Env]], None]:
    """The skill phase of hw7's Ant pipeline (``ant.skill_config``, forward MI on the distilled
    features): an untrained encoder of the distilled shape stands in for phase 1's, which costs
    the same per step."""
    from solutions.hw7_divrs import ant, continuous
    from solutions.hw7_divrs.features import Distilled

    def run(steps: int, wrap: Callable[[gym.Env], gym.Env]) -> None:
        base = parse_config(ant.AntConfig, list(flags))
        config = replace(ant.skill_config(base, "forward"), total_steps=steps, log_every=10**9)
        seed_everything(base.seed, torch_threads=1)
        state_dim = 29  # rlcourse/Ant-v0: qpos (15) and qvel (14)
        encoder = nn.Sequential(
            ant.Standardise(np.zeros(state_dim), np.ones(state_dim)),
            Distilled(state_dim, base.embed_dim, base.bottleneck, tuple(base.hidden)).encoder,
        ).requires_grad_(False)
        fmap = continuous.FeatureMap(encoder).standardise(torch.randn(2000, state_dim), False)
        continuous.train(config, fmap, env=wrap(continuous.make_env(config)))

    return run


def _env_only(steps: int, wrap: Callable[[gym.Env], gym.Env]) -> None:
    """The Ant step alone (``rlcourse/Ant-v0``, uniformly random actions): the floor of every method."""
    from rlcourse.seeding import seed_env

    env = wrap(gym.make("rlcourse/Ant-v0", max_episode_steps=200))
    seed_env(env, 0)
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()


def before_flags() -> dict[str, tuple[str, ...]]:
    """Each method's Ant config before the fast loop: hw3's Ant reproduce row, hw4's ``DADSAntConfig``
    (the ``mujoco`` experiment), hw7's ``AntConfig`` skill phase."""
    from solutions.hw3_diayn.experiment import _mujoco_flags

    return {"diayn": _mujoco_flags("rlcourse/Ant-v0", 300_000)[0], "dads": ("--seed", "0"),
            "divrs": ("--seed", "0")}  # fmt: skip


def after_flags() -> dict[str, tuple[str, ...]]:
    """The flag sets of the long Ant runs (each assignment's experiment module)."""
    from solutions.hw3_diayn.experiment import DIAYN_ANT_FLAGS
    from solutions.hw4_dads.experiment import DADS_ANT_FLAGS
    from solutions.hw7_divrs.experiment import DIVRS_ANT_FLAGS

    return {"diayn": DIAYN_ANT_FLAGS, "dads": DADS_ANT_FLAGS, "divrs": DIVRS_ANT_FLAGS}


def _config(method: str, flags: Sequence[str], after: bool) -> Any:
    from solutions.hw3_diayn.diayn import DIAYNConfig
    from solutions.hw4_dads.dads import DADSAntConfig
    from solutions.hw4_dads.experiment import AntDADSConfig
    from solutions.hw7_divrs.ant import AntConfig

    cls = {"diayn": DIAYNConfig, "dads": AntDADSConfig if after else DADSAntConfig, "divrs": AntConfig}[method]
    return parse_config(cls, list(flags))


def _schedule(cfg: Any) -> tuple[int, int]:
    """(update_every, learning_starts) of a method's config: its own, or its SAC's (hw7's ``AntConfig.sac``)."""
    sac_cfg = getattr(cfg, "sac", cfg)
    return int(sac_cfg.update_every), int(sac_cfg.learning_starts)


def _runner(method: str, flags: Sequence[str], after: bool) -> Callable:
    if method == "diayn":
        return _diayn(flags)
    if method == "dads":
        from solutions.hw4_dads.experiment import AntDADSConfig

        return _dads(flags, AntDADSConfig if after else None)
    return _divrs(flags)


#: the levers, each one change to a method's "before" config (flags appended: the last one wins; the
#: "before" group is their baseline)
LEVERS: dict[str, tuple[str, tuple[str, ...]]] = {
    "dads: collection only (no updates)": ("dads", ("--updates-per-step", "0")),
    "dads: shared prior draws": ("dads", ("--shared-prior-draws",)),
    "dads: shared draws, actor/critics 128": ("dads", ("--shared-prior-draws", "--hidden", "128", "128")),
    "dads: shared draws, official 512 units": ("dads", ("--shared-prior-draws", "--hidden", "512", "512",
                                                         "--dynamics-hidden", "512", "512")),
    "diayn: collection only (no updates)": ("diayn", ("--updates-per-step", "0")),
    "diayn: 0.25 updates per step": ("diayn", ("--updates-per-step", "0.25")),
    "diayn: 64 updates per 500 steps": ("diayn", ("--updates-per-step", "0.128", "--update-every", "500")),
    "divrs: collection only (no updates)": ("divrs", ("--sac.updates-per-step", "0")),
    "divrs: 0.25 updates per step": ("divrs", ("--sac.updates-per-step", "0.25")),
    "divrs: 64 updates per 500 steps": ("divrs", ("--sac.updates-per-step", "0.128", "--sac.update-every", "500")),
    "divrs: 128 units, 0.25 updates per step": ("divrs", ("--sac.updates-per-step", "0.25", "--sac.hidden", "128",
                                                           "128")),
}


def cases(levers: bool = False) -> dict[str, dict[str, tuple[Callable, tuple[str, ...], int, int]]]:
    """``{group: {name: (run, flags, update_every, learning_starts)}}``: the Ant step alone, each
    method's "before" and "after" config and, with ``levers``, the levers one at a time."""
    out: dict[str, dict[str, tuple[Callable, tuple[str, ...], int, int]]] = {"env": {"ant_step": (_env_only, (), 1, 0)}}
    for group, table, after in (("before", before_flags(), False), ("after", after_flags(), True)):
        out[group] = {}
        for method in METHODS:
            cfg = _config(method, table[method], after)
            out[group][method] = (_runner(method, table[method], after), table[method], *_schedule(cfg))
    if levers:
        out["levers"] = {}
        base = before_flags()
        for name, (method, extra) in LEVERS.items():
            flags = (*base[method], *extra)
            cfg = _config(method, flags, False)
            out["levers"][name] = (_runner(method, flags, False), flags, *_schedule(cfg))
    return out


def measure_case(run: Callable, update_every: int, warmup: int, window: int, learning_starts: int = 0) -> float:
    """CPU seconds per 1,000 steps of ``run`` over ``window`` steps after ``learning_starts + warmup``
    (both rounded up to whole update phases)."""

    def whole(n: int) -> int:
        return -(-n // update_every) * update_every

    start = whole(learning_starts + warmup)
    stop = start + whole(window)
    clock: dict[str, StepClock] = {}

    def wrap(env: gym.Env) -> gym.Env:
        clock["env"] = StepClock(env, (start, stop))
        return clock["env"]

    run(stop + 1, wrap)
    times = clock["env"].times
    return 1000.0 * (times[stop] - times[start]) / (stop - start)


def measure(warmup: int = 1000, window: int = 3000, levers: bool = False,
            log: Callable[[str], None] | None = None) -> dict:
    """Every case once, one after the other; returns the results' dict (see the module docstring)."""
    threads = torch.get_num_threads()
    results: dict[str, Any] = {"warmup_steps": warmup, "window_steps": window, "flags": {}}
    try:
        for group, group_cases in cases(levers).items():
            results[group] = {}
            for name, (run, flags, every, learning_starts) in group_cases.items():
                cpu = measure_case(run, every, warmup, window, learning_starts)
                results[group][name] = cpu
                results["flags"][f"{group}/{name}"] = list(flags)
                if log:
                    log(f"{group:>6}  {name:<44} {cpu:6.2f} CPU-s per 1,000 steps")
    finally:
        torch.set_num_threads(threads)
    results["cpu_s_per_1k"] = {m: results["after"][m] for m in METHODS}
    results["ant_steps_per_step"] = in_ant_steps(results)
    return results


def in_ant_steps(results: dict) -> dict[str, dict[str, float]]:
    """Each "before" and "after" figure as a multiple of the Ant step alone measured in the same run.

    The CPU second of a shared machine is not a fixed unit: the same code and window have measured
    1.5-1.8x apart on different days, the Ant step alone with them. The ratio is what carries from
    one machine to another (the target of 1.8 CPU-s per 1,000 steps over an Ant step of about 0.3 is 6).
    """
    step = results["env"]["ant_step"]
    return {group: {m: results[group][m] / step for m in METHODS} for group in ("before", "after")}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.ant_throughput", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=None, help="folder of results.json (default: print only)")
    p.add_argument("--warmup", type=int, default=1000, help="steps after learning_starts before the window")
    p.add_argument("--window", type=int, default=3000, help="measured steps per case")
    p.add_argument("--levers", action="store_true", help="also DADS's levers one at a time")
    args = p.parse_args(argv or [])
    os.environ.setdefault("RLCOURSE_PROGRESS", "off")  # the loops' progress bars would interleave with the table
    results = measure(args.warmup, args.window, args.levers, log=lambda s: print(s, flush=True))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return {"cpu_s_per_1k": results["cpu_s_per_1k"], "before": results["before"]}


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
