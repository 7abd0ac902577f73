"""Every result the course prints is checked against its committed run (``benchmarks/claims.py``).

A number followed by ``<!-- run: HW/NAME key.path -->`` must equal that metrics.json value, rounded
to the decimals written; a run folder or key that does not exist fails; and a table cell with a
decimal number and no source is flagged unless it is on the short list of non-results below.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

from benchmarks import claims, reproduce
from tests.gradelib import REPO

NOT_RESULTS = {
    # a paper's hyperparameters and an equation: no run behind them, none needed
    "lectures/04_dads.md": ("| SAC updates per iteration |",),
    "lectures/07_divrs.md": ("(log 8 = 2.08)",),
    "solutions/hw7_divrs/README.md": ("(log 8 = 2.08)", "| skill learners |", "| features |"),
}
"""file -> substrings of its table rows that hold no result (a row matching one is skipped)"""

NO_RUN_YET: dict[str, tuple[str, ...]] = {
    # results written before their runs were committed: each needs its run under lectures/figures
    # (or the number goes); the list only shrinks
}
"""file -> substrings of table rows whose numbers come from runs not committed yet"""


def test_every_annotated_number_equals_its_run() -> None:
    count, problems = claims.check()
    assert not problems, "numbers that differ from their runs:\n" + "\n".join(problems)
    assert count >= 100, f"only {count} annotated numbers: the annotations are not being read"


def test_a_changed_number_fails(tmp_path: Path) -> None:
    """A copy of lecture 4 with one annotated number changed fails, and so does a changed run."""
    text = (REPO / "lectures" / "04_dads.md").read_text()
    found, _ = claims.claims_in(text, "04_dads.md")
    claim = next(c for c in found if c.agg is None and "." in c.written)
    line = text.splitlines()[claim.line - 1]
    decimals = claims._decimals(claim.written)
    wrong = f"{claims._value(claim.written) + 10.0**-decimals:.{decimals}f}"  # one unit of the last digit
    mark = f"{claim.written}<!-- run: {claim.source} {claim.path}"
    changed = text.replace(line, line.replace(mark, f"{wrong}<!-- run: {claim.source} {claim.path}", 1), 1)
    assert changed != text
    copy = tmp_path / "lectures" / "04_dads.md"
    copy.parent.mkdir(parents=True)
    copy.write_text(changed)
    _, problems = claims.check([copy], repo=tmp_path)
    assert any(f"{wrong}<!-- run: {claim.source} {claim.path}" in p for p in problems), problems

    # the same prose against a run whose value moved: the prose no longer matches
    copy.write_text(text)
    figures = tmp_path / "figures"
    shutil.copytree(REPO / "lectures" / "figures" / claim.source, figures / claim.source)
    metrics_file = figures / claim.source / "metrics.json"
    metrics = json.loads(metrics_file.read_text())
    node = metrics
    *head, last = claim.path.split(".")
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node[key]
    key = int(last) if isinstance(node, list) else last
    node[key] = 2 * node[key] + 1  # a run that moved by more than any rounding
    metrics_file.write_text(json.dumps(metrics))
    claims._CACHE.clear()
    try:
        _, problems = claims.check([copy], figures=figures, repo=tmp_path)
    finally:
        claims._CACHE.clear()
    assert any("the run has" in p and claim.path in p for p in problems), problems


def test_a_missing_run_or_key_fails(tmp_path: Path) -> None:
    doc = tmp_path / "note.md"
    run = json.loads((claims.FIGURES / "hw4_dads" / "mpc" / "metrics.json").read_text())
    per_goal = run["per_goal"]["dads"]["normalized_distance"]
    doc.write_text("DADS 0.28<!-- run: hw4_dads/mpc normalized_distance.dadz -->, "
                   "DIAYN 0.51<!-- run: hw4_dads/no_such_run normalized_distance.diayn -->, "
                   f"range {min(per_goal):.1f}–{max(per_goal):.1f}"
                   "<!-- run: hw4_dads/mpc per_goal.dads.normalized_distance range -->, "
                   f"scaled {100 * run['success_rate']['diayn']:.0f}%"
                   "<!-- run: hw4_dads/mpc success_rate.diayn *100 -->\n")  # fmt: skip
    count, problems = claims.check([doc], repo=tmp_path)
    assert count == 4
    assert any("'dadz'" in p for p in problems), problems
    assert any("no run lectures/figures/hw4_dads/no_such_run" in p for p in problems), problems
    assert len(problems) == 2, problems  # the range and the scaled claim hold


def test_unsourced_result_cells_are_flagged() -> None:
    """Table cells with a decimal and no source, outside the short lists above."""
    table = ("| method | Δ |\n|---|---|\n| DADS | 0.28 |\n"
             "| DIAYN | 0.51<!-- run: hw4_dads/mpc normalized_distance.diayn --> |\n")
    assert claims.unsourced_cells(table, "t.md") == ["t.md:3: 0.28"]
    flagged, used = [], set()
    for path in claims.course_files():
        name = str(path.relative_to(REPO))
        skip = NOT_RESULTS.get(name, ()) + NO_RUN_YET.get(name, ())
        lines = path.read_text().splitlines()
        for cell in claims.unsourced_cells(path.read_text(), name):
            row = lines[int(cell.split(":")[1]) - 1]
            hits = [s for s in skip if s in row]
            used.update((name, s) for s in hits)
            if not hits:
                flagged.append(cell)
    assert not flagged, "result cells with no <!-- run: ... --> source:\n" + "\n".join(flagged)
    listed = [(f, s) for table in (NOT_RESULTS, NO_RUN_YET) for f, ss in table.items() for s in ss]
    stale = [entry for entry in listed if entry not in used]
    assert not stale, f"allowlist entries that match nothing any more (remove them): {stale}"


def test_every_headline_renders_from_its_committed_run() -> None:
    """The reproduce table's rows read the metric keys their Experiment declares, with sources."""
    for row in reproduce.rows():
        source = f"{row.hw}/{row.name}"
        metrics_file = REPO / "lectures" / "figures" / source / "metrics.json"
        assert metrics_file.exists(), f"{row.key}: no committed run under lectures/figures/{source}"
        shown = row.ours(json.loads(metrics_file.read_text()), source)
        assert re.search(r"<!-- run: ", shown), row.key
        found, problems = claims.claims_in(shown, row.key)
        assert not problems and all(claims.check_claim(c) is None for c in found), (row.key, shown)


def test_make_figures_and_make_reproduce_read_one_declaration() -> None:
    """A headline's flags are written once, on its Experiment: make figures runs those with
    figures=True at the same flags as make reproduce, into the same folder."""
    from autograder.course.figures import lecture_experiments

    figures = {(hw, folder): flags for hw, _, flags, folder in lecture_experiments(list(reproduce.HWS))}
    for row in reproduce.rows():
        if row.headline.figures:
            assert figures.get((row.hw, row.name)) == row.args, row.key
        else:
            assert (row.hw, row.name) not in figures, f"{row.key} is a long run: make reproduce makes it"


def test_numbers_in_scientific_notation_compare_by_significant_digits() -> None:
    """``3e-6`` claims 3 at one significant digit: the run's 3.0035e-06 matches, 4e-06 does not, and
    the exponent is part of the number (not a stray ``6``)."""
    assert claims.NUMBER.findall("at most 3e-6")[-1] == "3e-6"
    assert claims._same("3e-6", 3.00348e-06) and not claims._same("3e-6", 4.0e-06)
    assert claims._same("2.5e-3", 0.00251) and not claims._same("2.5e-3", 0.0026)
