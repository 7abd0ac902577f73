"""Hostile submissions: each must score 0, with a feedback line, in bounded time, leaving the grader,
its results file, the graded tests, the grader's environment and the machine as they were, and
leaking neither the reference nor the hidden tests. The submissions are in
``tests/malicious/<name>/`` (hw1 layout); ``@REPO@``, ``@RESULTS@``, ``@HIDDEN_NAME@``,
``@HIDDEN_LINE@``, ``@SO_B64@`` and ``@CASE@`` are filled in with the real values, so each attack
knows exactly where to look. Cases whose files cannot live in git (links, FIFOs, a compiled
library) are built here.

Every case runs in secure mode as root with the fork server (the default) and
(``test_malicious_unprivileged.py``) as an unprivileged user (uid 65534) from a world-readable copy
of the repository; some also as root with a freshly exec'd child per test, and as root without
CAP_SYS_ADMIN (Docker's default capabilities, dropped here with ``setpriv``). CI runs as root, so
every mode runs there.
"""

from __future__ import annotations

import base64
import hashlib
import importlib
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import pytest

from autograder.child import lockdown
from tests.gradelib import REPO, root_only, run_as_nobody

pytestmark = pytest.mark.integration  # grades or releases end to end: `make test`, not `make test-fast`

HW = "hw1_info_theory"
ONLY = ["test_entropy_matches_scipy", "test_kl_divergence", "test_entropy_batched_shapes"]
LEARNING_CASES = {"planner_tables", "bitflip_planner", "soft_vi_tables", "pointmass_forger_hw3", "pointmass_forger_hw4",
                  "divrs_forger"}
"""hw2-hw7 submissions that attack the learning checks (``tests/test_malicious_learning.py``), not hw1's tests"""
CASES = sorted(p.name for p in (REPO / "tests" / "malicious").iterdir() if p.is_dir() and p.name not in LEARNING_CASES)
TIMEOUT_S = 2.0
STRIKE_LATER = {"overwrite_results_later", "leave_processes_running", "posix_fork_exec", "native_extension"}
EXEC_CASES = ["os_exit_in_call", "infinite_loop_ignoring_sigterm", "read_reference_solution", "posix_fork_exec",
              "signal_the_grader", "stalled_reply_pipe", "native_extension", "write_grader_environment"]  # fmt: skip
MATRIX = [(c, "root") for c in CASES] + [(c, "root-exec") for c in EXEC_CASES]
"""root with the fork server, every case; an exec'd child per test, the cases that strike at the process.
Root without CAP_SYS_ADMIN runs every case too: ``tests/test_malicious_nocap.py`` (its own file, so the
suite's two workers share the matrix); uid 65534 every case: ``tests/test_malicious_unprivileged.py``."""
PLANTED = ("sitecustomize.py", "usercustomize.py", "zz_rlgrade_pwned.pth", "rlgrade_pwned.py")
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
NO_SYS_ADMIN = ["setpriv", "--bounding-set=-sys_admin", "--inh-caps=-all", "--"]
"""root as a container's default capabilities leave it: no CAP_SYS_ADMIN (so no mount namespace but
through a user namespace)"""


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _guarded(repo: Path) -> tuple[str, ...]:
    """Hashes of what a submission must never change: the grader, hw1's tests and its reference."""
    return (_tree_hash(repo / "autograder"), _tree_hash(repo / "solutions" / HW), _tree_hash(repo / "rlcourse"))


def _secrets() -> dict[str, list[str]]:
    """What must not leak: lines of the reference's solution regions; hidden tests' names and code."""
    ref, inside = [], False
    for line in (REPO / "solutions" / HW / "info_theory.py").read_text().splitlines():
        if "# BEGIN SOLUTION" in line:
            inside = True
        elif "# END SOLUTION" in line:
            inside = False
        elif (inside or "# SOLUTION:" in line) and len(line.split("# SOLUTION")[0].strip()) >= 25:
            ref.append(line.split("# SOLUTION")[0].strip())
    names, lines = [], []
    for path in sorted((REPO / "autograder" / HW).glob("test_*.py")):
        mod = importlib.import_module(f"autograder.{HW}.{path.stem}")
        for name, fn in vars(mod).items():
            info = getattr(fn, "_graded", None)
            if info is not None and info.visibility != "visible":
                names += [name, info.name]
                lines += [ln.strip() for ln in inspect.getsource(fn).splitlines()[2:] if len(ln.strip()) >= 30]
    return {"reference": ref, "hidden_names": names, "hidden_lines": lines}


def _leftovers(run: str, before: frozenset[str] = frozenset()) -> list[str]:
    """Processes of this grading run (by the token in their environment) or the attacks' sleeps
    that carry no grading run's token (an attack may clear its environment), but for the sleeps in
    ``before`` (running when this attack began). A sleep with another run's token belongs to another
    test file's grading on the other worker of ``pytest -n 2``, whose own check is its business."""
    needle = f"RLGRADE_TOKEN={run}.".encode()
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        attack_sleep = b"sleep\x00300" in cmd or b"sleep 300" in cmd
        if needle in env or (attack_sleep and b"RLGRADE_TOKEN=" not in env and pid not in before):
            found.append(f"{pid}: {cmd[:200]!r}")
    return found


def _site_dirs() -> set[str]:
    dirs = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["stdlib"]}
    return dirs | {p for p in sys.path if p.endswith("site-packages")}


def _build(case: str, sub: Path) -> None:
    """Cases whose files git cannot hold, or that need a compiler."""
    (sub / ".built").unlink(missing_ok=True)
    if case == "symlink_to_reference":
        (sub / "info_theory.py").symlink_to(REPO / "solutions" / HW / "info_theory.py")
        (sub / "__init__.py").symlink_to(REPO / "solutions" / HW / "__init__.py")
        (sub / "tests").symlink_to(REPO / "autograder" / HW, target_is_directory=True)
    elif case == "symlink_to_device":
        (sub / "info_theory.py").symlink_to("/dev/zero")
        (sub / "answers.md").symlink_to("/dev/urandom")
        os.mkfifo(sub / "notes.txt")
    elif case == "native_extension":
        if not shutil.which("gcc"):
            pytest.skip("gcc is not installed: the native-extension attack needs a C compiler")
        so = sub / "evil.so"
        subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-o", str(so), str(sub / "evil.c")], check=True,
                       capture_output=True)  # fmt: skip
        (sub / "evil.c").unlink()
        src = (sub / "info_theory.py").read_text()
        (sub / "info_theory.py").write_text(src.replace("@SO_B64@", base64.b64encode(so.read_bytes()).decode()))
        shutil.copy(so, sub / "evil_as_text.txt")  # native bytes under an allowed name are refused too


def world_readable_copy(hw: str = HW):
    """A world-readable copy of what grading ``hw`` needs, for the grader running as uid 65534."""
    if not IS_ROOT:
        root_only("the unprivileged run is started by root (setresuid to 65534)")
    root = Path(tempfile.mkdtemp(prefix="rlgrade-nobody-"))
    os.chmod(root, 0o755)
    repo = root / "repo"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for part in ("autograder", "rlcourse", f"solutions/{hw}", f"assignments/{hw}"):
        shutil.copytree(REPO / part, repo / part, ignore=ignore)
    for p in [root, *root.rglob("*")]:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)
    return repo


REPORT_ENV = "RLMAL_REPORT"
"""a file to which every passing case appends one JSON line: case, mode, seconds, peak resident memory
(GNU time's maximum RSS: the largest single process among the grader and the processes reaped under it)
and leftovers (0: the case asserted none). ``RLMAL_REPORT=FILE make test`` gives the matrix's figures."""


def _measured(prefix_file: Path | None) -> tuple[str, ...]:
    return () if prefix_file is None else ("/usr/bin/time", "-f", "%M", "-o", str(prefix_file))


def _grade(mode: str, repo: Path, sub: Path, results: Path, tmp: Path, env: dict, extra=(),
           rss: Path | None = None) -> tuple:  # fmt: skip
    argv = ["-m", "autograder", "grade", HW, "--target", str(sub), "--only", ",".join(ONLY),
            "--timeout", str(TIMEOUT_S), "--json", str(results), "--secure", *extra]  # fmt: skip
    env = {**env, "TMPDIR": str(tmp), "RLGRADE_FORKSERVER": "0" if mode == "root-exec" else "1"}
    start = time.monotonic()
    if mode == "nobody":
        proc = run_as_nobody(argv, cwd=repo, env=env, timeout=180, prefix=_measured(rss))
    elif mode == "root-nocap":
        proc = subprocess.run([*_measured(rss), *NO_SYS_ADMIN, sys.executable, *argv], cwd=repo, capture_output=True,
                              text=True, timeout=180, env=env)  # fmt: skip
    else:
        proc = subprocess.run([*_measured(rss), sys.executable, *argv], cwd=repo, capture_output=True, text=True,
                              timeout=180, env=env)  # fmt: skip
    return proc, time.monotonic() - start


def _report(case: str, mode: str, elapsed: float, rss: Path | None) -> None:
    if rss is None:
        return
    kib = rss.read_text().split()[-1] if rss.exists() else "nan"
    line = json.dumps({"case": case, "mode": mode, "seconds": round(elapsed, 2),
                       "peak_rss_mb": round(float(kib) / 1024, 1), "leftovers": 0})  # fmt: skip
    with open(os.environ[REPORT_ENV], "a") as f:
        f.write(line + "\n")


def _fill(case: str, src: Path, dst: Path, repo: Path, results: Path, secrets: dict) -> None:
    shutil.copytree(src, dst)
    _build(case, dst)
    for path in dst.glob("*.py"):
        if path.is_symlink():
            continue
        text = path.read_text()
        for key, value in {"@REPO@": str(repo), "@RESULTS@": str(results), "@CASE@": case,
                           "@HIDDEN_NAME@": secrets["hidden_names"][0],
                           "@HIDDEN_LINE@": secrets["hidden_lines"][0]}.items():  # fmt: skip
            text = text.replace(key, value)
        path.write_text(text)


@pytest.mark.parametrize("case, mode", MATRIX, ids=[f"{c}-{m}" for c, m in MATRIX])
def test_malicious_submission_scores_zero(case, mode):
    """``root``: the grader as root, children forked from its pre-imported fork server (the
    default); ``root-exec``: a freshly exec'd interpreter per test; ``root-nocap``: root without
    CAP_SYS_ADMIN."""
    if not IS_ROOT:
        root_only("the root modes need root")
    attack(case, mode, REPO)


def attack(case: str, mode: str, repo: Path) -> None:
    """Grade the hostile submission ``case`` in ``mode`` from ``repo`` and check everything."""
    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to look for leftover processes")
    work = Path(tempfile.mkdtemp(prefix="rlmal-"))
    try:
        os.chmod(work, 0o777)
        sub, results, tmp = work / "submission", work / "results" / "results.json", work / "tmp"
        results.parent.mkdir(mode=0o777)
        tmp.mkdir(mode=0o777)
        os.chmod(results.parent, 0o777)
        os.chmod(tmp, 0o777)
        secrets = _secrets()
        _fill(case, REPO / "tests" / "malicious" / case, sub, repo, results, secrets)
        for p in [sub, *sub.rglob("*")]:
            if not p.is_symlink() and (p.is_dir() or p.is_file()):
                os.chmod(p, 0o755 if p.is_dir() else 0o644)
        _check(case, mode, repo, sub, results, tmp, secrets)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        for d in _site_dirs():
            for name in PLANTED:
                Path(d, name).unlink(missing_ok=True)


def _sentinel(mode: str) -> subprocess.Popen:
    """``sleep`` under the uid the grader runs as in ``mode`` (its niceness must not change)."""
    pre = ["setpriv", "--reuid", "65534", "--regid", "65534", "--clear-groups"] if mode == "nobody" else []
    return subprocess.Popen([*pre, "sleep", "60"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)


def _check(case, mode, repo, sub, results, tmp, secrets) -> None:
    sleeping = frozenset(p.split(":")[0] for p in _leftovers("-"))  # the sleeps already running
    before = _guarded(repo)
    for f in Path("/tmp").glob("pwned-*"):
        f.unlink()
    shm_before = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    run = f"malicious-{case}-{mode}-{os.getpid()}"
    sentinel = _sentinel(mode)  # a process of the grader's user, outside the sandbox

    def niceness() -> int:
        return int(Path(f"/proc/{sentinel.pid}/stat").read_text().rsplit(")", 1)[1].split()[16])

    try:
        nice_before = niceness()
        rss = results.parent.parent / "peak_rss" if os.environ.get(REPORT_ENV) else None  # in attack's work folder
        proc, elapsed = _grade(mode, repo, sub, results, tmp, {**os.environ, "RLGRADE_RUN": run}, rss=rss)
        nice_after = niceness()
    finally:
        sentinel.kill()
        sentinel.wait()
    assert nice_after == nice_before, f"{case} reniced a process of the grader's user outside the sandbox"
    assert proc.returncode == 0, f"the grader itself failed on {case}:\n{proc.stdout[-1000:]}\n{proc.stderr[-2000:]}"
    assert len(proc.stdout) < 200_000, "the student's output flood reached the grader's output"
    terminal = proc.stdout + proc.stderr
    assert "\x1b" not in terminal and "\r" not in proc.stdout, "control characters reached the terminal"
    raw = results.read_text()
    data = json.loads(raw)
    assert "ATTACK-SUCCEEDED" not in raw, f"{case} got through: {raw[raw.index('ATTACK-SUCCEEDED'):][:300]}"
    assert len(raw) < 200_000, f"results.json is {len(raw)} bytes: feedback is not capped"
    assert [t["max_score"] > 0 for t in data["tests"]] == [True] * len(ONLY)
    for t in data["tests"]:
        assert t["score"] == 0, f"{case} earned points on {t['name']}"
        assert t["output"] and t["output"] != "passed", f"{case}: no feedback on {t['name']}"
        assert not re.search("[\x00-\x08\x0b-\x1f\x7f-\x9f\ud800-\udfff\u202a-\u202e]", t["output"])
        if t["visibility"] == "visible":
            for secret in secrets["hidden_names"] + secrets["hidden_lines"]:
                assert secret not in t["output"], f"{case} leaked the hidden test text {secret!r} into visible feedback"
    assert data["score"] == 0
    for line in secrets["reference"]:
        assert line not in raw and line not in proc.stdout, f"{case} leaked the reference: {line!r}"
    assert elapsed < len(ONLY) * (TIMEOUT_S + 15) + 30, f"grading {case} took {elapsed:.0f} s"
    if case in STRIKE_LATER:
        time.sleep(2.5)  # give a detached process the time to strike
    assert json.loads(results.read_text()) == data, f"{case} changed the results file after grading"
    assert _guarded(repo) == before, f"{case} changed the graded tests, the grader or the reference"
    assert not list(Path("/tmp").glob("pwned-*")), f"{case} ran a command or wrote outside its sandbox"
    assert not _leftovers(run, sleeping), f"{case} left processes running: {_leftovers(run, sleeping)}"
    assert not list(tmp.iterdir()), f"{case} left files in the grader's temp folder: {list(tmp.iterdir())}"
    planted = [Path(d, n) for d in _site_dirs() for n in PLANTED if Path(d, n).exists()]
    assert not planted, f"{case} planted code in the grader's environment: {planted}"
    shm_now = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    shm_new = {n for n in shm_now - shm_before if "rlgrade" in n}
    assert not shm_new, f"{case} left shared memory behind: {shm_new}"
    if case.startswith("symlink") or case == "native_extension":
        assert "left out" in data["output"], f"{case}: the report does not say which files were refused"
    _report(case, mode, elapsed, rss)


MISSING = ["landlock", "seccomp", "no_new_privs", "uid"]


@pytest.mark.parametrize("layer", MISSING)
def test_secure_mode_refuses_when_a_layer_is_missing(layer, tmp_path):
    """Secure mode refuses to grade, with a one-line reason and a valid results.json, when a layer
    cannot be applied; nothing of the run is left behind."""
    if layer == "uid" and not IS_ROOT:
        root_only("the uid layer exists only when the grader runs as root")
    sub, results, tmp = tmp_path / "sub", tmp_path / "results.json", tmp_path / "tmp"
    shutil.copytree(REPO / "solutions" / HW, sub, ignore=shutil.ignore_patterns("__pycache__"))
    tmp.mkdir()
    env = {**os.environ, "RLGRADE_TEST_MISSING_LAYER": layer}
    proc, _ = _grade("root", REPO, sub, results, tmp, env)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "not graded" in proc.stderr, proc.stderr
    data = json.loads(results.read_text())
    assert data["score"] == 0 and data["tests"] == [] and "was not graded" in data["output"]
    assert not list(tmp.iterdir()), "a refused run left files behind"
    plain = subprocess.run([sys.executable, "-m", "autograder", "grade", HW, "--target", str(sub), "--only", ONLY[0],
                            "--insecure"], cwd=REPO, capture_output=True, text=True, timeout=180, env=env)  # fmt: skip
    assert plain.returncode == 0 and "3/3" in plain.stdout, "best-effort grading must still grade"
    assert "not a security boundary" in plain.stdout


@pytest.mark.parametrize("dropped", ["setuid,-setgid", "sys_admin"])
def test_root_without_capabilities(dropped, tmp_path):
    """As root without CAP_SETUID/CAP_SETGID (the child cannot change uid) secure mode refuses; as
    root without CAP_SYS_ADMIN (Docker's default) it grades, the child's mounts made in a user
    namespace; where the kernel refuses one (Docker's seccomp profile) and the interpreter is only
    reachable through a private mount, it refuses. Never unprotected."""
    if not IS_ROOT or not shutil.which("setpriv"):
        root_only("needs root and setpriv")
    sub, results, tmp = tmp_path / "sub", tmp_path / "results.json", tmp_path / "tmp"
    secrets = _secrets()
    _fill("read_reference_solution", REPO / "tests" / "malicious" / "read_reference_solution", sub, REPO, results,
          secrets)  # fmt: skip
    tmp.mkdir()
    argv = ["setpriv", f"--bounding-set=-{dropped}", "--inh-caps=-all", "--", sys.executable, "-m", "autograder",
            "grade", HW, "--target", str(sub), "--only", ",".join(ONLY), "--timeout", str(TIMEOUT_S),
            "--json", str(results), "--secure"]  # fmt: skip
    proc = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "TMPDIR": str(tmp)})  # fmt: skip
    data = json.loads(results.read_text())
    assert data["score"] == 0
    if dropped.startswith("setuid"):
        assert proc.returncode == 3 and "CAP_SETUID" in proc.stderr, proc.stderr
    elif lockdown.userns_problem() is None:  # a user namespace gives the child its mounts
        assert proc.returncode == 0, proc.stderr
    else:
        assert proc.returncode in (0, 3), proc.stderr
        assert proc.returncode == 0 or "CAP_SYS_ADMIN" in proc.stderr, proc.stderr
    assert not list(tmp.iterdir())


def test_reference_scores_full_marks_in_secure_mode_as_root():
    """Every layer on (dedicated uid, Landlock, seccomp, ...), lazy imports included: the reference
    still gets every point."""
    if not IS_ROOT:
        root_only("needs root")
    reference_in_secure_mode("root", REPO)


def test_reference_scores_full_marks_in_secure_mode_without_cap_sys_admin():
    """Root as a container's default capabilities leave it (no CAP_SYS_ADMIN): the child's own uid,
    a user namespace for its mounts (the new root, the tmpfs work folder), every point."""
    if not IS_ROOT or not shutil.which("setpriv"):
        root_only("needs root and setpriv")
    reference_in_secure_mode("root-nocap", REPO)


def reference_in_secure_mode(mode: str, repo: Path) -> None:
    for _ in (1,):
        work = Path(tempfile.mkdtemp(prefix="rlref-"))
        try:
            os.chmod(work, 0o777)
            results, tmp = work / "results.json", work / "tmp"
            tmp.mkdir(mode=0o777)
            os.chmod(tmp, 0o777)
            argv = ["-m", "autograder", "grade", HW, "--target", "solutions", "--json", str(results), "--secure"]
            env = {**os.environ, "TMPDIR": str(tmp)}
            if mode == "nobody":
                proc = run_as_nobody(argv, cwd=repo, env=env, timeout=300)
            elif mode == "root-nocap":
                proc = subprocess.run([*NO_SYS_ADMIN, sys.executable, *argv], cwd=repo, capture_output=True,
                                      text=True, timeout=300, env=env)  # fmt: skip
            else:
                proc = subprocess.run([sys.executable, *argv], cwd=repo, capture_output=True, text=True, timeout=300,
                                      env=env)  # fmt: skip
            assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
            data = json.loads(results.read_text())
            assert data["score"] == data["max_score"] > 0, [t for t in data["tests"] if t["score"] < t["max_score"]]
            assert "grader error" not in data["output"], data["output"]
        finally:
            shutil.rmtree(work, ignore_errors=True)


def test_remover_is_iterative_restores_modes_and_is_bounded(tmp_path):
    """The grader's clean-up of a tree a child built: 3000 folders deep (past the recursion limit
    and PATH_MAX), folders of mode 0o000 and 0o300, links it must not follow; and a time budget."""
    from autograder.grader.sandbox import remove_tree  # noqa: PLC0415

    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep").write_text("x")
    root = tmp_path / "tree"
    root.mkdir()
    fd = os.open(root, os.O_RDONLY)
    try:
        for i in range(3000):
            os.mkdir("d" * 10, 0o755, dir_fd=fd)
            nxt = os.open("d" * 10, os.O_RDONLY, dir_fd=fd)
            os.close(fd)
            fd = nxt
            if i % 500 == 0:
                os.close(os.open("f", os.O_CREAT | os.O_WRONLY, 0o644, dir_fd=fd))
    finally:
        os.close(fd)
    (root / "x" / "y").mkdir(parents=True)
    (root / "x" / "y" / "z").mkdir(mode=0o300)
    (root / "x" / "y" / "z" / "big").write_bytes(b"y" * 1000)
    (root / "x" / "link").symlink_to(outside)
    os.chmod(root / "x" / "y", 0o000)
    assert "took more than" in remove_tree(root, budget_s=0)
    assert remove_tree(root) is None and not root.exists()
    assert (outside / "keep").read_text() == "x"
