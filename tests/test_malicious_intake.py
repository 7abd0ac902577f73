"""Hostile submissions against intake and batch grading: a zip that names tens of thousands of
folders, a folder chain 1,500 deep, names that a spreadsheet would run as formulas. Each is
refused before anything is unpacked (or read within the caps), gets its row with a reason, and
leaves nothing behind; the batch goes on."""

from __future__ import annotations

import csv
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest

from autograder.course import batch
from autograder.course.batch import Column, IntakeLimit, Record, safe_unzip, write_csv
from autograder.grader import intake, keyed
from autograder.grader.sandbox import remove_tree
from tests.gradelib import REPO, root_only, run_as_nobody
from tests.test_malicious import IS_ROOT, NO_SYS_ADMIN, world_readable_copy

HW = "hw1_info_theory"
FORMULAS = ["=HYPERLINK(\"http://x\",\"y\")", "+1+1", "-2+3", "@SUM(A1)", "\tTAB", "\rCR"]


def _folder_bomb(path: Path, files: int) -> None:
    """A small zip whose ``files`` files' paths imply seven times as many folders."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for i in range(files):
            zf.writestr(f"f{i}/1/2/3/4/5/6/x.txt", "")


def _deep_chain(root: Path, depth: int) -> None:
    fd = os.open(root, os.O_RDONLY)
    try:
        for _ in range(depth):
            os.mkdir("deep_folder", 0o755, dir_fd=fd)
            nxt = os.open("deep_folder", os.O_RDONLY, dir_fd=fd)
            os.close(fd)
            fd = nxt
    finally:
        os.close(fd)


def test_zip_caps_hold_before_anything_is_unpacked(tmp_path):
    bomb = tmp_path / "bomb.zip"
    _folder_bomb(bomb, 3000)
    start = time.monotonic()
    with pytest.raises(IntakeLimit, match="folders"):
        safe_unzip(bomb, tmp_path / "out", batch.SUBMISSION_MAX_FILES, intake.MAX_BYTES, batch.SUBMISSION_MAX_FOLDERS)
    assert time.monotonic() - start < 5 and not (tmp_path / "out").exists()
    many = tmp_path / "many.zip"
    with zipfile.ZipFile(many, "w") as zf:
        for i in range(50):
            zf.writestr(f"e{i}.txt", "")
    with pytest.raises(IntakeLimit, match="entries"):
        safe_unzip(many, tmp_path / "out2", 10, 1000, max_entries=20)
    deep = tmp_path / "deep.zip"
    with zipfile.ZipFile(deep, "w") as zf:
        zf.writestr("d/" * 1500 + "info_theory.py", "x = 1\n")
        zf.writestr("ok/info_theory.py", "x = 1\n")
        zf.writestr("big.txt", "a" * 100)
        zf.writestr("big2.txt", "a" * 100)
    notes = safe_unzip(deep, tmp_path / "out3", 10, 150)
    assert sorted(p.name for p in (tmp_path / "out3").iterdir()) == ["big.txt", "ok"]
    assert "nested more than" in " ".join(notes) and "total of" in " ".join(notes), notes
    with pytest.raises(IntakeLimit, match="took more than"):
        safe_unzip(many, tmp_path / "out4", 100, 1000, budget_s=0)


def test_single_intake_counts_folders_and_entries(tmp_path):
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "info_theory.py").write_text("x = 1\n")
    for i in range(intake.MAX_FOLDERS + 50):
        (sub / f"d{i:04d}").mkdir()
    _deep_chain(sub / "d0000", 1500)
    try:
        start = time.monotonic()
        snap = intake.read_submission(sub)
        assert time.monotonic() - start < 5
        assert list(snap.files) == ["info_theory.py"]
        text = " ".join(snap.notes)
        assert "folders beyond the first" in text and "nested more than" in text, snap.notes
        assert batch.fingerprint(sub) == batch.fingerprint(sub)  # bounded, iterative, deterministic
    finally:
        assert remove_tree(sub) is None  # pytest's own clean-up of tmp_path recurses


def test_csv_cells_that_begin_like_a_formula_are_text(tmp_path):
    cols = [Column("1", "test_x", "a test", 1.0, "visible", 1.0)]
    recs = [Record(f"k{i}", "", [{"name": f, "sid": f, "email": f}], "not graded", f, 0.0, 1.0, [0.0], [], "", "",
                   True, 0.0) for i, f in enumerate(FORMULAS)]  # fmt: skip
    write_csv(tmp_path / "grades.csv", cols, recs)
    with open(tmp_path / "grades.csv", newline="") as f:
        rows = list(csv.reader(f))
    cells = [c for row in rows[1:] for c in row]
    assert not [c for c in cells if c[:1] in ("=", "+", "-", "@", "\t", "\r")], cells
    assert sum(c.startswith("'") for c in cells) == 5 * len(FORMULAS)  # student, name, sid, email, reason


@pytest.mark.parametrize("mode", ["root", "root-nocap", "nobody"])
def test_a_hostile_class_gets_its_rows_and_leaves_nothing(mode):
    """A folder bomb, a 1,500-deep folder, formula names: every row written with its reason, exit 0,
    nothing left in the temp folder; in secure mode as root, as root without CAP_SYS_ADMIN and as a
    TA (uid 65534), as ``batch`` runs where courses run it."""
    if not IS_ROOT:
        root_only("the modes need root (the unprivileged one is started by root)")
    work = Path(tempfile.mkdtemp(prefix="rlintake-"))
    repo = world_readable_copy(HW) if mode == "nobody" else REPO
    subs, out, tmp = work / "subs", work / "out", work / "tmp"
    try:
        os.chmod(work, 0o755)
        for d in (subs, out, tmp):
            d.mkdir()
        os.chmod(out, 0o777)
        os.chmod(tmp, 0o777)
        _folder_bomb(subs / "bomb.zip", 3000)
        (subs / "deep").mkdir()
        _deep_chain(subs / "deep", 1500)
        (subs / "deep" / "notes.txt").write_text("no code")
        (subs / "+1+1").mkdir()
        (subs / "@SUM(A1)").mkdir()
        with zipfile.ZipFile(subs / "deepzip.zip", "w") as zf:
            zf.writestr("d/" * 1500 + "info_theory.py", "x = 1\n")
        for q in subs.iterdir():
            os.chmod(q, 0o755 if q.is_dir() else 0o644)
        argv = ["-m", "autograder", "batch", HW, str(subs), "--out", str(out), "--workers", "2", "--secure"]
        env = {**os.environ, "TMPDIR": str(tmp), "RLCOURSE_PROGRESS": "off",
               keyed.KEY_ENV: secrets.token_hex(keyed.KEY_BYTES)}  # fmt: skip
        start = time.monotonic()
        try:
            if mode == "nobody":
                proc = run_as_nobody(argv, cwd=repo, env=env, timeout=300)
            else:
                pre = NO_SYS_ADMIN if mode == "root-nocap" else []
                proc = subprocess.run([*pre, sys.executable, *argv], cwd=repo, capture_output=True, text=True,
                                      timeout=300, env=env)  # fmt: skip
        finally:
            assert remove_tree(subs / "deep") is None
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        assert time.monotonic() - start < 120
        with open(out / "grades.csv", newline="") as f:
            rows = {r["submission"]: r for r in csv.DictReader(f)}
        assert "folders" in rows["bomb"]["reason"], rows["bomb"]
        assert rows["deep"]["status"] == "not graded" and "info_theory.py" in rows["deep"]["reason"], rows["deep"]
        assert rows["deepzip"]["status"] == "not graded", rows["deepzip"]
        assert {r["student"] for r in rows.values()} >= {"'+1+1", "'@SUM_A1"}, rows.keys()
        assert "clean-up failed" not in proc.stderr
        assert not list(tmp.iterdir()), list(tmp.iterdir())
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if repo != REPO:
            shutil.rmtree(repo.parent, ignore_errors=True)
