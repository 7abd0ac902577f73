"""Read a submission folder as plain files only, once per grading run.

Nothing in the folder is followed or opened as anything but a regular file: entries are read with
``lstat`` semantics (``O_NOFOLLOW``, ``O_NONBLOCK``, then ``fstat``), so a symbolic link (to the
reference solution, to ``/dev/zero``), a device, a FIFO or a socket is refused with a line in the
report, and so is a native library (ELF bytes, whatever the file is called). Only the
extensions in :data:`ALLOWED_SUFFIXES` come in, under caps on the number of files and on their
total size, on the folders' depth and number, and on the entries listed in all. The files are
held in memory and written into the sandbox by the grader, so a copy that fails half-way leaves
nothing behind.
"""

from __future__ import annotations

import hashlib
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

ALLOWED_SUFFIXES = (".py", ".md", ".txt", ".json", ".png", ".csv")
"""what a submission may contain: code, the written answers, metrics, plots"""
MAX_FILES = 200
MAX_BYTES = 32 << 20
MAX_DEPTH = 6
MAX_FOLDERS = 200
"""folders read (beyond them, folders are left out with a line in the report)"""
MAX_ENTRIES = 5000
"""entries listed in all (files, folders, anything else): a folder of 60,000 empty folders is not read"""
SKIPPED_DIRS = {"__pycache__", "__MACOSX", ".git", ".ipynb_checkpoints", ".idea", ".vscode", "runs"}
NATIVE_MAGIC = b"\x7fELF"  # a shared library or program, whatever its name


@dataclass
class Snapshot:
    """The submission's plain files (relative POSIX path -> bytes) and what was left out, and why."""

    files: dict[str, bytes] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def write(self, dest: Path) -> None:
        """Write the files under ``dest`` (dirs 0755, files 0644)."""
        for rel, data in self.files.items():
            path = dest / rel
            path.parent.mkdir(parents=True, exist_ok=True, mode=0o755)
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
            with os.fdopen(fd, "wb") as f:
                f.write(data)

    def digest(self) -> str:
        """sha256 of the files (names and bytes, in sorted order): what keys the grading's secrets (``keyed``)."""
        h = hashlib.sha256()
        for rel in sorted(self.files):
            data = self.files[rel]
            h.update(rel.encode("utf-8", "surrogateescape") + b"\0" + len(data).to_bytes(8, "little") + data)
        return h.hexdigest()


def _printable(name: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in name)[:120]


def read_submission(folder: Path) -> Snapshot:
    """Read ``folder`` (the folder itself may be a link, nothing inside it is followed)."""
    snap = Snapshot()
    refused: dict[str, list[str]] = {}
    total = 0
    folders = listed = 0

    def refuse(why: str, rel: str) -> None:
        refused.setdefault(why, []).append(_printable(rel))

    def walk(dir_fd: int, prefix: str, depth: int) -> None:
        nonlocal total, folders, listed
        entries = []
        with os.scandir(dir_fd) as it:
            for entry in it:
                listed += 1
                if listed > MAX_ENTRIES:
                    refuse(f"entries beyond the first {MAX_ENTRIES}", prefix or "./")
                    break
                entries.append(entry)
        entries.sort(key=lambda e: e.name)
        for entry in entries:
            name = entry.name
            rel = prefix + name
            try:
                st = entry.stat(follow_symlinks=False)
            except OSError:
                refuse("unreadable", rel)
                continue
            if stat.S_ISLNK(st.st_mode):
                refuse("links (only plain files are graded)", rel)
            elif stat.S_ISDIR(st.st_mode):
                if name in SKIPPED_DIRS or name.endswith(".egg-info"):
                    continue
                if depth >= MAX_DEPTH:
                    refuse(f"folders nested more than {MAX_DEPTH} deep", rel + "/")
                    continue
                folders += 1
                if folders > MAX_FOLDERS:
                    refuse(f"folders beyond the first {MAX_FOLDERS}", rel + "/")
                    continue
                try:
                    sub = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=dir_fd)
                except OSError:
                    refuse("unreadable", rel + "/")
                    continue
                try:
                    walk(sub, rel + "/", depth + 1)
                finally:
                    os.close(sub)
            elif not stat.S_ISREG(st.st_mode):
                refuse("devices, FIFOs and sockets", rel)
            elif name.endswith((".pyc", ".pyo")):
                continue
            elif not name.lower().endswith(ALLOWED_SUFFIXES) or not name.isprintable() or name.startswith("."):
                refuse(f"files that are not {', '.join(ALLOWED_SUFFIXES)}", rel)
            elif len(snap.files) >= MAX_FILES:
                refuse(f"files beyond the first {MAX_FILES}", rel)
            else:
                data = _read_regular(dir_fd, name, MAX_BYTES - total)
                if data is None:
                    refuse("unreadable or changed while reading", rel)
                elif len(data) > MAX_BYTES - total:
                    refuse(f"files beyond a total of {MAX_BYTES >> 20} MiB", rel)
                elif data.startswith(NATIVE_MAGIC):
                    refuse("native code (compiled libraries are not graded)", rel)
                else:
                    snap.files[rel] = data
                    total += len(data)

    try:
        top = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        snap.notes.append(f"submission: cannot read {folder}: {exc.strerror}")
        return snap
    try:
        walk(top, "", 0)
    finally:
        os.close(top)
    for why, names in refused.items():
        shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
        snap.notes.append(f"submission: left out {why}: {shown}")
    return snap


def _read_regular(dir_fd: int, name: str, budget: int) -> bytes | None:
    """The bytes of a regular file, opened without following links or blocking on a FIFO."""
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY, dir_fd=dir_fd)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        chunks, size = [], 0
        while size <= budget:
            chunk = os.read(fd, min(1 << 20, budget + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    except OSError:
        return None
    finally:
        os.close(fd)


def expected_files(hw: str, repo: Path) -> list[str]:
    """The module files a submission of ``hw`` has (from its handout)."""
    handout = repo / "assignments" / hw
    if not handout.is_dir():
        return []
    return sorted(p.name for p in handout.glob("*.py") if p.name not in ("__init__.py", "experiment.py"))


def locate(folder: Path, hw: str, repo: Path) -> tuple[Path, list[str]]:
    """The folder that holds the submission's files: ``folder`` itself, or its one sub-folder that
    holds them (a submission uploaded as a folder); with a line saying what was done."""
    expected = set(expected_files(hw, repo))
    folder = Path(folder)
    if not expected or not folder.is_dir():
        return folder, []

    def has(d: Path) -> set[str]:
        try:
            return {e.name for e in os.scandir(d) if e.is_file(follow_symlinks=False)} & expected
        except OSError:
            return set()

    if has(folder):
        return folder, []
    subs = []
    try:
        subs = [Path(e.path) for e in os.scandir(folder) if e.is_dir(follow_symlinks=False)
                and e.name not in SKIPPED_DIRS and not e.name.startswith(".")]  # fmt: skip
    except OSError:
        pass
    found = [d for d in subs if has(d)]
    if len(found) == 1:
        return found[0], [f"submission: your files are in the folder '{_printable(found[0].name)}/'; graded from there"]
    names = ", ".join(sorted(expected))
    return folder, [f"submission: none of {hw}'s files ({names}) were found; is this the right assignment?"]
