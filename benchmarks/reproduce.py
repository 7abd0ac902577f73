"""Reproduce every assignment's headline result with the reference solutions, in one command.

    python -m benchmarks.reproduce [--quick] [--out DIR] [--only hw3_diayn:pointmass,...] [--runs DIR]
                                   [--force] [--workers N]
    make reproduce                      # the same, full size

Each row runs one headline of an experiment of ``solutions/HW/experiment.py`` (its ``headlines``:
the flags, the quick flags, the paper's claim and the metric keys it reports are declared there,
once) at its documented seed and flags (``--quick``: a small budget that checks the pipeline, not the claim), writes its
``metrics.json`` and figures under ``--runs`` (default ``runs/reproduce``), and becomes a row of
``DIR/REPRODUCTION.md`` (default: the repository root): the paper, the figure or table it
reproduces, the paper's number or claim, ours, the wall-clock, and a link to the figure.

A re-run resumes: a row whose folder already holds a ``metrics.json`` made with the same flags is read
back (``--force`` runs it again), so ``--runs lectures/figures`` reuses the lecture figures' runs.
The rows run in ``--workers`` processes at once (default: one per core), each on one thread, the
longest first (by their last run in ``--runs``); the table keeps the order of :data:`ROWS`.
With ``--runs lectures/figures`` (the committed runs) every number of a row carries its source,
``<!-- run: HW/NAME key.path -->``, which ``tests/test_claims.py`` checks against the metrics.json.
With ``--only``, the rows not asked for stay in the table when ``--runs`` holds a run with their flags
(read back, as above), so one new row can be added to the committed table without running the others.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rlcourse.config import config_from_namespace
from rlcourse.experiment import Headline, build_parser, last_wall_seconds, render, run_experiment, run_in_parallel
from rlcourse.logger import to_jsonable

REPO = Path(__file__).resolve().parent.parent
FIGURES = REPO / "lectures" / "figures"
RUN_BY_DEFAULT = False  # an hour at full size: run it by name


HWS = ("hw1_info_theory", "hw2_soft_q", "hw3_diayn", "hw4_dads", "hw5_option_critic", "hw6_her", "hw7_divrs")


@dataclass(frozen=True)
class Row:
    """One headline result: an experiment of an assignment and its :class:`~rlcourse.experiment.Headline`.

    Everything about the row (flags, quick flags, the paper's claim, the metric keys it reports) is
    declared once, on the ``Experiment`` in ``solutions/HW/experiment.py``.
    """

    hw: str
    experiment: str
    headline: Headline

    @property
    def key(self) -> str:
        return f"{self.hw}:{self.name}"

    @property
    def name(self) -> str:
        """the row's name and its run's folder"""
        return self.headline.name or self.experiment

    @property
    def args(self) -> tuple[str, ...]:
        return self.headline.args

    @property
    def quick_args(self) -> tuple[str, ...]:
        return self.headline.quick_args

    @property
    def paper(self) -> str:
        return self.headline.paper

    @property
    def reproduces(self) -> str:
        return self.headline.reproduces

    @property
    def claim(self) -> str:
        return self.headline.claim

    @property
    def figure(self) -> str:
        return self.headline.figure

    def ours(self, metrics: dict, source: str | None = None) -> str:
        """What the run reports, from its metrics (annotated with ``source`` for the claims check)."""
        return render(self.headline.ours, metrics, source)


def rows() -> list[Row]:
    """Every headline of every assignment, in the order of the assignments and their EXPERIMENTS."""
    found = []
    for hw in HWS:
        for exp in importlib.import_module(f"solutions.{hw}.experiment").EXPERIMENTS:
            found += [Row(hw, exp.name, h) for h in exp.headlines]
    return found


def __getattr__(name: str) -> object:
    if name == "ROWS":  # read from the declarations when asked (importing every assignment takes seconds)
        return rows()
    raise AttributeError(name)


def run_row(row: Row, runs: Path, quick: bool, force: bool = False) -> tuple[dict, float, Path, bool]:
    """Run one row's experiment with the reference solution (or read back a finished run with the same
    flags unless ``force``); returns (metrics, seconds, output folder, whether it was read back)."""
    exp, config = row_config(row, quick)
    out = runs / row.hw / row.name
    done = previous_run(out, config)
    if done is not None and not force:
        return done, float(done.get("wall_seconds", 0.0)), out, True
    metrics = run_experiment(exp, config, out)
    return metrics, float(metrics["wall_seconds"]), out, False


def row_config(row: Row, quick: bool) -> tuple[object, object]:
    """The row's experiment and its config, parsed from the row's flags (or its quick flags)."""
    module = importlib.import_module(f"solutions.{row.hw}.experiment")
    exp = next(e for e in module.EXPERIMENTS if e.name == row.experiment)
    argv = [row.experiment, *(row.quick_args if quick else row.args)]
    return exp, config_from_namespace(exp.config, build_parser([exp]).parse_args(argv))


def read_back_row(row: Row, runs: Path, quick: bool) -> tuple[dict, float, Path, bool] | None:
    """A row that was not asked for, read back from ``runs`` when a run with its flags is there (else None)."""
    out = runs / row.hw / row.name
    done = previous_run(out, row_config(row, quick)[1])
    return None if done is None else (done, float(done.get("wall_seconds", 0.0)), out, True)


def previous_run(out: Path, config: object) -> dict | None:
    """The metrics of a finished run in ``out`` with exactly this configuration, else None.

    A re-run of ``reproduce`` resumes: rows already run with the same flags are read back, not run again.
    ``--runs lectures/figures`` reuses the lecture figures' runs (the same folder layout) where their flags
    are the same as the row's."""
    try:
        metrics = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    wanted = json.loads(json.dumps(to_jsonable(dataclasses.asdict(config))))
    saved = metrics.get("config")
    if isinstance(saved, dict):  # a field added since that run, left at its default, computes what it computed
        wanted = {k: v for k, v in wanted.items() if k in saved or not _at_default(config, k, v)}
    same = _identity(saved) == _identity(wanted)
    return metrics if same else None


def _at_default(config: object, name: str, value: object) -> bool:
    """Whether ``value`` (as JSON) is the default of the config's field ``name`` (fields are added with
    defaults that keep the old behaviour: the convention of every config in the course)."""
    field = next((f for f in dataclasses.fields(config) if f.name == name), None)  # type: ignore[arg-type]
    if field is None:
        return False
    if field.default is not dataclasses.MISSING:
        default = field.default
    elif field.default_factory is not dataclasses.MISSING:
        default = field.default_factory()
    else:
        return False
    if dataclasses.is_dataclass(default):
        default = dataclasses.asdict(default)
    return json.loads(json.dumps(to_jsonable(default))) == value


#: config fields that say where a run keeps its state, not what it computes (a resumed run is the same run)
NOT_IDENTITY = ("checkpoint", "checkpoint_every", "checkpoint_dir", "workers")


def _identity(config: object) -> object:
    return {k: v for k, v in config.items() if k not in NOT_IDENTITY} if isinstance(config, dict) else config


def table(
    results: list[tuple[Row, str, float, Path | None, bool]],
    doc: Path,
    quick: bool,
    elapsed: float | None = None,
    workers: int = 1,
    annotated: bool = False,
) -> str:
    """The REPRODUCTION.md text: one row per headline result (``annotated``: the runs are the committed
    ones, and each wall-clock names its metrics.json like the row's numbers)."""
    lines = [
        "# Reproductions of the course's headline results",
        "",
        "Made by `python -m benchmarks.reproduce" + (" --quick" if quick else "")
        + (" --runs lectures/figures" if annotated else "") + "` (the reference solutions, "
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
        source = f"<!-- run: {row.hw}/{row.name} wall_seconds /60 -->" if annotated and out is not None else ""
        when = f"{seconds / 60:.1f}{source} min" + (" (earlier run)" if old else "")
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
    return run_row(next(r for r in rows() if r.key == key), runs, quick, force)


def last_seconds(row: Row, runs: Path) -> float:
    """How long the row took when it last ran in ``runs`` (0 if it never did): longest rows start first.

    A fresh ``--runs`` folder keeps the order of :data:`ROWS`, on purpose: measured on 2 cores, that
    order took 33 min for the whole table and the lecture figures' times 36.5 min, because those
    start the Ant DIAYN row beside the forward/reverse row, which runs its own two seed processes.
    """
    return last_wall_seconds(runs / row.hw / row.name)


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
    every = rows()
    chosen = every if not args.only else [r for r in every if r.key in set(args.only.split(","))]
    os.environ.setdefault("RLCOURSE_PROGRESS", "plain")
    results: dict[str, tuple[Row, str, float, Path | None, bool]] = {}
    table_rows: dict[str, tuple[Row, str, float, Path | None, bool]] = {}
    # the committed runs: every number in the table names its source (checked by tests/test_claims.py)
    annotated = not args.quick and args.runs.resolve() == FIGURES.resolve()
    start = time.perf_counter()

    def done(_: int, job: tuple, result: object) -> None:
        row = next(r for r in chosen if r.key == job[0])
        try:
            if isinstance(result, BaseException):
                raise result
            metrics, seconds, out, old = result  # type: ignore[misc]
            ours = row.ours(metrics)
            shown = row.ours(metrics, f"{row.hw}/{row.name}") if annotated else ours
        except Exception as exc:  # noqa: BLE001  (one broken row must not hide the others)
            seconds, out, old, ours = 0.0, None, False, f"failed: {type(exc).__name__}: {exc}"
            shown = ours
        results[row.key] = (row, ours, seconds, out, old)
        table_rows[row.key] = (row, shown, seconds, out, old)
        print(f"[{len(results)}/{len(chosen)}] {row.key}: {ours} ({seconds / 60:.1f} min; "
              f"{(time.perf_counter() - start) / 60:.1f} min so far)", flush=True)  # fmt: skip

    jobs = [(r.key, args.runs, args.quick, args.force) for r in chosen]
    workers = max(1, min(args.workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:  # in this process, with each run's own progress bar
        for i, job in enumerate(jobs):
            print(f"[{i + 1}/{len(chosen)}] {job[0]} ...", flush=True)
            try:
                result: object = run_row(chosen[i], args.runs, args.quick, args.force)
            except Exception as exc:  # noqa: BLE001
                result = exc
            done(i, job, result)
    else:
        jobs.sort(key=lambda j: -last_seconds(next(r for r in chosen if r.key == j[0]), args.runs))
        print(f"{len(jobs)} rows in {workers} processes, longest first", flush=True)
        run_in_parallel(_run_key, jobs, workers, done)
    if args.only:  # the rows not asked for stay in the table where --runs holds a run with their flags
        for row in every:
            if row.key not in table_rows and (back := read_back_row(row, args.runs, args.quick)) is not None:
                metrics, seconds, out, old = back
                shown = row.ours(metrics, f"{row.hw}/{row.name}") if annotated else row.ours(metrics)
                table_rows[row.key] = (row, shown, seconds, out, old)
    ordered = [table_rows[r.key] for r in every if r.key in table_rows]  # the table keeps the order of ROWS
    doc = args.out / "REPRODUCTION.md"
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(table(ordered, doc, args.quick, time.perf_counter() - start, workers, annotated))
    print(f"wrote {doc}")
    return {key: {"ours": ours, "seconds": seconds, "read_back": old} for key, (_, ours, seconds, _, old) in
            results.items()}  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
