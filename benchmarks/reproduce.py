"""Reproduce every assignment's headline result with the reference solutions, in one command.

    python -m benchmarks.reproduce [--quick] [--out DIR] [--only hw3_diayn:pointmass,...] [--runs DIR]
                                   [--force] [--workers N]
    make reproduce                      # the same, full size

Each row of :data:`ROWS` runs one experiment of ``solutions/HW/experiment.py`` at its documented
seed and flags (``--quick``: a small budget that checks the pipeline, not the claim), writes its
``metrics.json`` and figures under ``--runs`` (default ``runs/reproduce``), and becomes a row of
``DIR/REPRODUCTION.md`` (default: the repository root): the paper, the figure or table it
reproduces, the paper's number or claim, ours, the wall-clock, and a link to the figure.

A re-run resumes: a row whose folder already holds a ``metrics.json`` made with the same flags is read
back (``--force`` runs it again), so ``--runs lectures/figures`` reuses the lecture figures' runs.
The rows run in ``--workers`` processes at once (default: one per core), each on one thread, the
longest first (by their last run in ``--runs``); the table keeps the order of :data:`ROWS`.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rlcourse.config import config_from_namespace
from rlcourse.experiment import build_parser, last_wall_seconds, run_experiment, run_in_parallel
from rlcourse.logger import to_jsonable

REPO = Path(__file__).resolve().parent.parent
RUN_BY_DEFAULT = False  # an hour at full size: run it by name


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


@dataclass(frozen=True)
class Row:
    """One headline result: an experiment of an assignment and what it reproduces."""

    hw: str
    experiment: str
    args: tuple[str, ...]
    quick_args: tuple[str, ...]
    paper: str
    reproduces: str
    claim: str
    ours: Callable[[dict], str]
    figure: str
    name: str = ""
    """the row's name and folder when two rows run the same experiment (default: the experiment's)"""

    @property
    def key(self) -> str:
        return f"{self.hw}:{self.name or self.experiment}"


def _diayn_mujoco_flags(env_id: str, steps: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The documented and the quick flags of a DIAYN MuJoCo row (the runs of the hw3 README)."""
    full = ("--seed", "0", "--env-id", env_id, "--xy-prior", "--skills", "10", "--total-steps", str(steps),
            "--episode-length", "200", "--learning-starts", "5000", "--hidden", "128", "128",
            "--updates-per-step", "0.5", "--eval-episodes", "4")  # fmt: skip
    quick = ("--env-id", env_id, "--xy-prior", "--skills", "4", "--total-steps", "2000", "--learning-starts", "1000",
             "--episode-length", "200")  # fmt: skip
    return full, quick


def _diayn_mujoco_ours(position: str) -> Callable[[dict], str]:
    """What a DIAYN MuJoCo row reports: held-out accuracy and final spread, both from ``position``."""
    return lambda m: (f"held-out accuracy from {position} {m['skill_accuracy']:.2f} (random policy "
                      f"{m['random_policy_accuracy']:.2f}, chance 0.1); final {position} spread "
                      f"{m['spread_ratio']:.1f}x a random policy's")  # fmt: skip


# fmt: off
ROWS: list[Row] = [
    Row("hw2_soft_q", "cartpole", ("--seed", "0"), ("--total-steps", "3000"),
        "soft Q-learning (Haarnoja et al. 2017), discrete form", "Sec. 3 (soft Bellman backup)",
        "a soft Q agent with a Boltzmann policy solves CartPole (return 500)",
        lambda m: f"greedy return {m['eval_return_mean']:.0f} of 500", "learning_curve.png"),
    Row("hw2_soft_q", "multigoal", ("--seed", "0"), ("--total-steps", "2000"),
        "Haarnoja et al. 2017, Reinforcement Learning with Deep Energy-Based Policies", "Fig. 1 / Sec. 5.1",
        "the SVGD sampler keeps all four goals (a multimodal policy)",
        lambda m: f"{m['goals_reached']} of 4 goals reached", "trajectories.png"),
    Row("hw3_diayn", "pointmass", ("--seed", "0", "--skills", "8"), ("--total-steps", "2000", "--skills", "4"),
        "Eysenbach et al. 2019, Diversity is All You Need", "Fig. 2 (2-D navigation skills)",
        "skills that a classifier tells apart from the states they visit",
        lambda m: f"held-out skill accuracy {m['skill_accuracy']:.2f} (chance 0.125), final spread "
                  f"{m['mean_pairwise_final_distance']:.2f}", "traces.png"),
    Row("hw3_diayn", "hierarchy", ("--seed", "0"), ("--runs", "1", "--diayn-steps", "2000", "--task-steps", "2000"),
        "Eysenbach et al. 2019", "Sec. 4.3 (hierarchical RL with skills)",
        "a meta-controller over DIAYN skills solves a sparse task that SAC from scratch does not",
        lambda m: f"success {m['meta_final_success']:.2f} (skills) vs {m['sac_final_success']:.2f} (SAC)",
        "hierarchy.png"),
    Row("hw3_diayn", "mujoco", *_diayn_mujoco_flags("HalfCheetah-v5", 100_000),
        "Eysenbach et al. 2019", "Fig. 3 / Sec. 4.2 (locomotion skills, x-y prior)",
        "skills that run forwards, backwards and at different speeds, told apart from the x position",
        _diayn_mujoco_ours("x"), "traces.png", "mujoco_cheetah"),
    Row("hw3_diayn", "mujoco", *_diayn_mujoco_flags("rlcourse/Ant-v0", 300_000),
        "Eysenbach et al. 2019", "Sec. 4.2 / App. (Ant, gear 30, x-y prior)",
        "Ant skills that walk off in different directions, told apart from the x-y position",
        _diayn_mujoco_ours("x-y"), "traces.png", "mujoco_ant"),
    Row("hw4_dads", "mujoco", ("--seed", "0", "--total-steps", "100000"), ("--total-steps", "2000"),
        "Sharma et al. 2020", "Sec. 6 (Ant skills under the x-y prior)",
        "Ant skills whose x-y motion the skill dynamics predicts (millions of steps in the paper)",
        lambda m: f"{m['mean_distance_travelled']:.2f} travelled per episode after 100k steps (no gait yet)",
        "traces.png"),
    Row("hw4_dads", "mpc", ("--seed", "0"),
        ("--dads-steps", "3000", "--dads-discrete-steps", "2000", "--diayn-steps", "2000", "--num-goals", "5"),
        "Sharma et al. 2020, Dynamics-Aware Unsupervised Discovery of Skills",
        "Sec. 5-6 (zero-shot goal reaching by planning in skill space)",
        "planning with DADS skills and their model reaches new goals; DIAYN's skills with a model fitted "
        "afterwards plan worse",
        lambda m: "normalised distance " + ", ".join(
            f"{k} {m['normalized_distance'][k]:.2f}" for k in ("dads", "diayn", "best_fixed", "random")),
        "mpc.png"),
    Row("hw5_option_critic", "fourrooms", ("--seed", "1"), ("--runs", "20", "--episodes", "200",
                                                            "--switch-episode", "100"),
        "Bacon, Harb & Precup 2017, The Option-Critic Architecture", "Fig. 2 (four-rooms transfer)",
        "after the goal moves, option-critic recovers faster than AC-PG and SARSA(0)",
        lambda m: "steps after the switch: " + ", ".join(f"{k} {v:.0f}" for k, v in m["steps_after_switch"].items()),
        "learning_curves.png"),
    Row("hw6_her", "bitflip_compare", ("--seed", "0", "--bits", "15"), ("--bits", "6", "--cycles", "10"),
        "Andrychowicz et al. 2017, Hindsight Experience Replay", "Fig. 1 (bit flipping)",
        "DQN fails beyond ~15 bits; DQN + HER solves them",
        lambda m: f"success {m['success_rate']:.2f} with HER, {m['success_rate_no_her']:.2f} without",
        "her_vs_dqn.png"),
    Row("hw6_her", "reacher", ("--seed", "0", "--total-steps", "10000"),
        ("--total-steps", "1000", "--eval-every", "500"),
        "Andrychowicz et al. 2017 (HER with an off-policy learner)", "Sec. 4 (sparse-reward reaching)",
        "SAC + HER learns sparse-reward goal reaching in a few thousand steps",
        lambda m: f"success {m['success_rate']:.2f} at the end; 0.9 first at "
                  + (f"{m['steps_to_success_0.9']:,.0f} steps" if m["steps_to_success_0.9"] else "no evaluation"),
        "success.png"),
    Row("hw7_divrs", "shadowgrid", ("--seed", "0", "--learner", "sampled"),
        ("--seeds", "1", "--feature-steps", "51200", "--skill-steps", "20000"),
        "Smith et al. 2022, Learning Skills Diverse in Value-Relevant Features", "Theorem 3.1, App. D / Fig. 8",
        "skills on value-relevant features carry more information about value than DIAYN's on raw "
        "observations, and fewer of them stay at the start playing with the shadows",
        lambda m: f"I(Z; V) {m['mi_value']['divrs']:.2f} vs {m['mi_value']['diayn']:.2f} nats (DIVRS ahead on "
                  f"{m['divrs_beats_diayn']['mi_value']} of {m['divrs_beats_diayn']['seeds']} seeds); skills "
                  f"staying put {m['skills_stay_put']['divrs']:.1f} vs {m['skills_stay_put']['diayn']:.1f} of 8",
        "occupancy.png"),
    Row("hw7_divrs", "fwd_rev", ("--seed", "0", "--seeds", "10"), ("--seeds", "1", "--total-steps", "3000"),
        "Smith et al. 2022", "App. C, Fig. 7 (point mass, random starts)",
        "forward-MI skills reach one place from any start; reverse-MI skills split the plane into regions",
        lambda m: f"final spread per skill {m['final_spread']['forward']:.3f} (forward) vs "
                  f"{m['final_spread']['reverse']:.3f} (reverse); split skills {m['split_skills']['forward']:.1f} "
                  f"vs {m['split_skills']['reverse']:.1f} of 8 (mean of {m['config']['seeds']} seeds)", "traces.png",
        "fwd_rev_10_seeds"),  # the lecture's figure (fwd_rev) has 3 seeds: make figures stays within 15 min
]
# fmt: on


def run_row(row: Row, runs: Path, quick: bool, force: bool = False) -> tuple[dict, float, Path, bool]:
    """Run one row's experiment with the reference solution (or read back a finished run with the same
    flags unless ``force``); returns (metrics, seconds, output folder, whether it was read back)."""
    module = importlib.import_module(f"solutions.{row.hw}.experiment")
    exp = next(e for e in module.EXPERIMENTS if e.name == row.experiment)
    argv = [row.experiment, *(row.quick_args if quick else row.args)]
    config = config_from_namespace(exp.config, build_parser([exp]).parse_args(argv))
    out = runs / row.hw / (row.name or row.experiment)
    done = previous_run(out, config)
    if done is not None and not force:
        return done, float(done.get("wall_seconds", 0.0)), out, True
    start = time.perf_counter()
    metrics = run_experiment(exp, config, out)
    return metrics, time.perf_counter() - start, out, False


def previous_run(out: Path, config: object) -> dict | None:
    """The metrics of a finished run in ``out`` with exactly this configuration, else None.

    A re-run of ``reproduce`` resumes: rows already run with the same flags are read back, not run again.
    ``--runs lectures/figures`` reuses the lecture figures' runs (the same folder layout) where their flags
    are the same as the row's."""
    try:
        metrics = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    same = metrics.get("config") == json.loads(json.dumps(to_jsonable(dataclasses.asdict(config))))
    return metrics if same else None


def table(
    results: list[tuple[Row, str, float, Path | None, bool]],
    doc: Path,
    quick: bool,
    elapsed: float | None = None,
    workers: int = 1,
) -> str:
    """The REPRODUCTION.md text: one row per headline result."""
    lines = [
        "# Reproductions of the course's headline results",
        "",
        "Made by `python -m benchmarks.reproduce" + (" --quick" if quick else "") + "` (the reference solutions, "
        "one CPU thread per run); every number below comes from that run's `metrics.json`."
        + (" **Quick mode: small budgets that check the pipeline, not the claims.**" if quick else ""),
        "",
        "| assignment | experiment | paper | reproduces | the paper's claim | ours | wall-clock | figure |",
        "|---|---|---|---|---|---|---|---|",
    ]
    total, read_back = 0.0, 0
    for row, ours, seconds, out, old in results:
        total += seconds
        read_back += old
        fig = out / row.figure if out is not None else None
        link = f"[{row.figure}]({os.path.relpath(fig, doc.parent)})" if fig is not None and fig.exists() else "—"
        when = f"{seconds / 60:.1f} min" + (" (earlier run)" if old else "")
        lines.append(
            f"| {row.hw} | `{row.experiment} {' '.join(row.quick_args if quick else row.args)}` | "
            f"{row.paper} | {row.reproduces} | {row.claim} | {ours} | {when} | {link} |"
        )
    lines += ["", f"Sum of the rows' wall-clock: {total / 60:.1f} min, on {os.cpu_count()} cores."]
    if elapsed is not None and read_back < len(results):
        lines[-1] += f" The command took {elapsed / 60:.1f} min, {workers} row(s) at a time."
    if read_back:
        lines += ["", f"{read_back} of {len(results)} rows (\"earlier run\") were read back from a run with the same "
                  "flags, with that run's wall-clock (`--force` runs them again)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def _run_key(key: str, runs: Path, quick: bool, force: bool) -> tuple[dict, float, Path]:
    """:func:`run_row` by the row's key (what a worker process is sent)."""
    os.environ["RLCOURSE_PROGRESS"] = "off"  # the parent shows one progress view for all rows
    return run_row(next(r for r in ROWS if r.key == key), runs, quick, force)


def last_seconds(row: Row, runs: Path) -> float:
    """How long the row took when it last ran in ``runs`` (0 if it never did): longest rows start first.

    A fresh ``--runs`` folder keeps the order of :data:`ROWS`, on purpose: measured on 2 cores, that
    order took 33 min for the whole table and the lecture figures' times 36.5 min, because those
    start the Ant DIAYN row beside the forward/reverse row, which runs its own two seed processes.
    """
    return last_wall_seconds(runs / row.hw / (row.name or row.experiment))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.reproduce", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small budgets: check the pipeline in minutes")
    p.add_argument("--out", type=Path, default=REPO, help="folder of REPRODUCTION.md (default: the repository root)")
    p.add_argument("--runs", type=Path, default=REPO / "runs" / "reproduce", help="where the runs write their files")
    p.add_argument("--only", default=None, help="comma-separated rows, e.g. hw3_diayn:pointmass")
    p.add_argument("--force", action="store_true", help="run every row again, even one already run with its flags")
    p.add_argument("--workers", type=int, default=0,
                   help="rows at once, each in its own process on one thread (default 0: one per core)")  # fmt: skip
    args = p.parse_args(argv if argv is not None else [])
    rows = ROWS if not args.only else [r for r in ROWS if r.key in set(args.only.split(","))]
    os.environ.setdefault("RLCOURSE_PROGRESS", "plain")
    results: dict[str, tuple[Row, str, float, Path | None]] = {}
    start = time.perf_counter()

    def done(_: int, job: tuple, result: object) -> None:
        row = next(r for r in rows if r.key == job[0])
        try:
            if isinstance(result, BaseException):
                raise result
            metrics, seconds, out, old = result  # type: ignore[misc]
            ours = row.ours(metrics)
        except Exception as exc:  # noqa: BLE001  (one broken row must not hide the others)
            seconds, out, old, ours = 0.0, None, False, f"failed: {type(exc).__name__}: {exc}"
        results[row.key] = (row, ours, seconds, out, old)
        print(f"[{len(results)}/{len(rows)}] {row.key}: {ours} ({seconds / 60:.1f} min; "
              f"{(time.perf_counter() - start) / 60:.1f} min so far)", flush=True)  # fmt: skip

    jobs = [(r.key, args.runs, args.quick, args.force) for r in rows]
    workers = max(1, min(args.workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:  # in this process, with each run's own progress bar
        for i, job in enumerate(jobs):
            print(f"[{i + 1}/{len(rows)}] {job[0]} ...", flush=True)
            try:
                result: object = run_row(rows[i], args.runs, args.quick, args.force)
            except Exception as exc:  # noqa: BLE001
                result = exc
            done(i, job, result)
    else:
        jobs.sort(key=lambda j: -last_seconds(next(r for r in rows if r.key == j[0]), args.runs))
        print(f"{len(jobs)} rows in {workers} processes, longest first", flush=True)
        run_in_parallel(_run_key, jobs, workers, done)
    ordered = [results[r.key] for r in rows]  # the table keeps the order of ROWS
    doc = args.out / "REPRODUCTION.md"
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(table(ordered, doc, args.quick, time.perf_counter() - start, workers))
    print(f"wrote {doc}")
    return {key: {"ours": ours, "seconds": seconds, "read_back": old} for key, (_, ours, seconds, _, old) in
            results.items()}  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
