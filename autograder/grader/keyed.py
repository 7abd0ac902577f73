"""Secrets of a grading that the same submission always meets again, and that no submission can know.

A served environment (``served.py``) hides its task behind a secret: hw6's action permutation and
bit mask, hw5's cell ids. Drawn from the operating system's entropy, the secret changes at every
grading, and where it is not an exact symmetry of the learner (hw6) a submission near a threshold
could pass one grading and fail the next. So a secret is drawn instead from a generator keyed by

    HMAC-SHA256(key, submission digest | check label)

- **key**: 32 random bytes of this grader's installation, never in the repository, the student
  release or a bundle's files: ``$RLGRADE_KEY`` (hex) if set, otherwise the file ``.grader-key`` at
  the repository's root (``.gitignore`` keeps it out of git), written with mode 0600 on first use.
  Only the grader process reads it; a child gets an environment built from scratch and a file
  system view without the repository (``sandbox.py``), and the fork servers are fresh interpreters,
  not forks of the grader, so the key is in no child's memory either.
- **submission digest**: sha256 of the submission's files as the grader read them
  (:meth:`autograder.grader.intake.Snapshot.digest`): any changed byte gives another secret.
- **check label**: which check and seed is drawing (``hw6_her/train_bitflip/seed=3``), so two
  checks of one submission do not share a secret.

The same submission graded twice by one installation meets the same secrets and gets the same
grade; without the key, the secret is as unpredictable as the operating system's draw (HMAC is a
pseudo-random function of the key). A new key (another installation, or a deleted key file) draws
new secrets: grades stay valid, only their exact repetition needs the same key.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
KEY_ENV = "RLGRADE_KEY"
"""environment variable with the key in hex (for a grader whose key is kept outside its files)"""
KEY_FILE = REPO / ".grader-key"
"""the installation's key file (ignored by git; not shipped by the release or the bundle)"""
KEY_BYTES = 32


def key(path: Path | None = None) -> bytes:
    """This installation's key: ``$RLGRADE_KEY``, else the key file (created, mode 0600, when missing)."""
    env = os.environ.get(KEY_ENV)
    if env:
        try:
            value = bytes.fromhex(env.strip())
        except ValueError as exc:
            raise ValueError(f"${KEY_ENV} must be hex digits ({2 * KEY_BYTES} of them)") from exc
        if len(value) < 16:
            raise ValueError(f"${KEY_ENV} must hold at least 16 bytes ({2 * KEY_BYTES} hex digits advised)")
        return value
    path = KEY_FILE if path is None else Path(path)
    try:
        if not path.exists():  # first use: publish a fresh key whole (written aside, then linked in:
            # graders starting together keep the first one, and none reads a half-written file)
            tmp = path.with_name(f"{path.name}.{secrets.token_hex(8)}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(secrets.token_bytes(KEY_BYTES).hex().encode() + b"\n")
                try:
                    os.link(tmp, path)
                except FileExistsError:
                    pass
            finally:
                os.unlink(tmp)
        value = bytes.fromhex(path.read_text().strip())
    except OSError as exc:  # e.g. a grader user who does not own the checkout
        raise RuntimeError(f"the grader cannot make or read its key file {path.name} ({exc.strerror}): set "
                           f"${KEY_ENV} to {2 * KEY_BYTES} hex digits, or grade from a checkout you own") from exc
    if len(value) < 16:
        raise ValueError(f"the grader's key file {path.name} is damaged: delete it and a new one is made")
    return value


def generator(digest: str, label: str, key_bytes: bytes | None = None) -> np.random.Generator:
    """A numpy generator seeded by ``HMAC-SHA256(key, digest | label)`` (see the module docstring)."""
    mac = hmac.new(key() if key_bytes is None else key_bytes, f"{digest}\0{label}".encode(), hashlib.sha256)
    return np.random.default_rng(int.from_bytes(mac.digest(), "little"))
