"""The grading's secrets are keyed to the installation and the submission (``autograder/grader/keyed.py``)."""

from __future__ import annotations

import dataclasses
import stat

import pytest

from autograder.course import bundle
from autograder.grader import intake, keyed, sandbox
from autograder.grader.plugin import sandbox_config
from tests.gradelib import REPO


def test_the_key_file_is_made_once_private_and_then_reused(tmp_path, monkeypatch):
    monkeypatch.delenv(keyed.KEY_ENV, raising=False)
    path = tmp_path / ".grader-key"
    first = keyed.key(path)
    assert len(first) == keyed.KEY_BYTES
    assert stat.S_IMODE(path.stat().st_mode) == 0o600, "the key file must be readable by its owner only"
    assert keyed.key(path) == first
    other = tmp_path / "other"
    assert keyed.key(other) != first, "two installations must not share a key"


def test_the_environment_variable_overrides_the_file_and_is_checked(tmp_path, monkeypatch):
    monkeypatch.setenv(keyed.KEY_ENV, "0f" * 32)
    assert keyed.key(tmp_path / "unused") == bytes.fromhex("0f" * 32)
    assert not (tmp_path / "unused").exists()
    for bad in ("not hex", "ab" * 4):
        monkeypatch.setenv(keyed.KEY_ENV, bad)
        with pytest.raises(ValueError, match=keyed.KEY_ENV):
            keyed.key()


def test_the_generator_depends_on_key_submission_and_check():
    def draw(key: bytes, digest: str, label: str) -> list[int]:
        return keyed.generator(digest, label, key).integers(2**62, size=4).tolist()

    k1, k2 = b"k" * 32, b"K" * 32
    assert draw(k1, "d", "hw6/x") == draw(k1, "d", "hw6/x"), "the same submission must meet the same secret"
    others = [draw(k2, "d", "hw6/x"), draw(k1, "e", "hw6/x"), draw(k1, "d", "hw6/y")]
    assert all(o != draw(k1, "d", "hw6/x") for o in others), "key, digest and label must all change the secret"
    # the separator keeps (digest, label) pairs apart that would concatenate alike
    assert draw(k1, "ab", "c") != draw(k1, "a", "bc")


def test_the_digest_changes_with_any_byte_or_name(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    first = intake.read_submission(tmp_path).digest()
    assert intake.read_submission(tmp_path).digest() == first
    (tmp_path / "b.py").write_text("y = 3\n")
    changed = intake.read_submission(tmp_path).digest()
    (tmp_path / "b.py").rename(tmp_path / "c.py")
    renamed = intake.read_submission(tmp_path).digest()
    assert len({first, changed, renamed}) == 3


class _Recorder:
    """A served environment's interface, recording how the submission bound it."""

    def __init__(self):
        self.bound: tuple | None = None

    def answer(self, payload: bytes) -> bytes:
        raise AssertionError("this probe asks nothing of the grader")

    def bind(self, digest, label):
        self.bound = (digest, label)


def test_a_probe_s_served_environment_is_bound_to_the_submission_s_digest(tmp_path):
    hw = "hw6_her"
    folder = REPO / "solutions" / hw
    config = sandbox_config(hw)
    run = sandbox.Run(hw, config, intake.read_submission(folder))
    box = sandbox.Sandbox(folder, hw, config, timeout_s=60, run=run)
    serve = _Recorder()
    try:
        out = sandbox.Submission(box).probe("transition_indices", [3, 4], 5, seed=0, serve=serve)
        assert len(out) == 2
    finally:
        box.close()
        run.close()
    assert serve.bound is not None, "Submission.probe must bind the environment it serves"
    digest, label = serve.bound
    assert digest() == intake.read_submission(folder).digest()
    assert label.startswith("hw6_her/transition_indices/") and '"seed": 0' in label


def test_the_key_never_reaches_a_child_a_release_or_a_bundle(monkeypatch):
    monkeypatch.setenv(keyed.KEY_ENV, "ab" * 32)
    env = sandbox._child_env("/tmp/w", "tok")
    assert keyed.KEY_ENV not in env and not any("ab" * 32 in v for v in env.values())
    shipped = {p.name for p in bundle._files("hw6_her")}
    assert keyed.KEY_FILE.name not in shipped
    assert keyed.KEY_FILE.parent == REPO and keyed.KEY_FILE.name in (REPO / ".gitignore").read_text()
    assert "keyed.key()" in bundle.SETUP_SH, "a bundle's image makes its own key when it is built"


def test_served_bitflip_secrets_repeat_for_one_submission(monkeypatch):
    from autograder.hw6_her.environment import ServedBitFlip

    monkeypatch.setenv(keyed.KEY_ENV, "12" * 32)
    draws = []
    for digest in ("same", "same", "other"):
        env = ServedBitFlip(10, 1, 3)
        env.bind(lambda d=digest: d, "hw6_her/train_bitflip/[seed=3]")
        env.answer(b"H")
        draws.append((tuple(env.flips), tuple(env.mask)))
    assert draws[0] == draws[1], "a submission graded again must meet the same permutation and mask"
    assert draws[0] != draws[2]



@pytest.mark.integration
def test_the_same_submission_graded_twice_measures_the_same_learning(monkeypatch):
    """hw6's measured success depends on the secret permutation (one seed gave [0.880, 0.945] over eight
    draws); keyed to the submission, two gradings of one submission measure the same success."""
    from autograder.api import Grade
    from autograder.hw6_her.test_dqn import CHECKS

    monkeypatch.setenv(keyed.KEY_ENV, "5a" * 32)
    hw = "hw6_her"
    folder = REPO / "solutions" / hw
    config = sandbox_config(hw)
    run = sandbox.Run(hw, config, intake.read_submission(folder))
    rates, secrets = [], []
    try:
        for _ in range(2):
            box = sandbox.Sandbox(folder, hw, config, timeout_s=120, run=run)
            seen = []
            make = CHECKS["bitflip_her"].environment

            def spy(seed, make=make, seen=seen):
                seen.append(make(seed))
                return seen[-1]

            check = dataclasses.replace(CHECKS["bitflip_her"], environment=spy)
            try:
                rates.append(check.run(sandbox.Submission(box), Grade(4))["success"])
            finally:
                box.close()
            secrets.append((tuple(seen[0].flips), tuple(seen[0].mask)))
    finally:
        run.close()
    assert secrets[0] == secrets[1], "one submission must meet one secret"
    assert rates[0] == rates[1] >= 0.6, rates


def test_graders_starting_together_share_one_whole_key(tmp_path, monkeypatch):
    """Batch workers may make the key at once: each reads a whole key, and all read the same."""
    import concurrent.futures

    monkeypatch.delenv(keyed.KEY_ENV, raising=False)
    path = tmp_path / ".grader-key"
    with concurrent.futures.ThreadPoolExecutor(8) as pool:
        keys = list(pool.map(lambda _: keyed.key(path), range(32)))
    assert len(set(keys)) == 1 and len(keys[0]) == keyed.KEY_BYTES
    assert [p.name for p in tmp_path.iterdir()] == [".grader-key"], "no temporary file may stay behind"
