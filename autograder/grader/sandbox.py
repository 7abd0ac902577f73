"""Run untrusted submission code in a child process, one fresh child per graded test.

What the child gets: a run folder with the submission's plain files (read by ``intake``, as the
package ``submission``), a copy of ``rlcourse``, the assignment's probes and this package's child
side (``child.py``, ``wire.py``, ``lockdown.py``), all read-only; and one empty work folder per
test, its working directory, ``HOME`` and ``TMPDIR``. What holds it there is the kernel
(``lockdown.py``): its own mount namespace (in a user namespace where the grader lacks
CAP_SYS_ADMIN or root) with a new root that holds only what it may read, hard rlimits, a dedicated
uid when the grader is root, Landlock, seccomp, no_new_privs and a parent-death signal, applied
after the pre-import and before any student byte runs. The grader adds what only it can:

- a wall-clock limit per test (SIGKILL), and every read and write on the child's pipes bounded by
  that deadline (non-blocking, ``select``); a cap on the reply's size, checked as bytes arrive, on
  its item count and on its strings, which are cleaned of control characters and surrogates;
- a bound on the bytes the child writes: a size-limited tmpfs (wherever the child has a mount
  namespace), and elsewhere a watchdog that kills a child whose work folder or open files grow
  past the bound, or that makes a folder the watchdog cannot measure;
- at the end of each test: SIGKILL, then every process of the test's uid (root) or carrying its
  token (otherwise) is killed, and the work folder removed without recursion (``remove_tree``).

Children are forked from a per-run :class:`ForkServer` that pre-imported the heavy libraries
(``RLGRADE_FORKSERVER=0``: exec a fresh interpreter per test instead). The verdict is never decided
in the child: the grader compares the plain data it returns with expected values that the child
never sees.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import secrets
import select
import shutil
import signal
import socket
import stat
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from autograder.child import lockdown, wire
from autograder.grader import intake, probeset

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parents[1]
CHILD = HERE / "child"
"""the child side: every module of this folder but ``__init__.py`` is copied into the run folder"""
STARTUP_S = 60.0
OUTPUT_TAIL = 4000
WATCH_S = 0.1
SYSTEM_READ = ["/usr/lib", "/usr/lib64", "/usr/local/lib", "/lib", "/lib64", "/usr/share/zoneinfo",
               "/etc/ld.so.cache", "/etc/localtime", "/sys/devices/system/cpu"]  # fmt: skip
DEVICES = ["/dev/null", "/dev/zero", "/dev/urandom", "/dev/random"]
VIEW_ROOT = ".root"


@dataclass(frozen=True)
class SandboxConfig:
    """Per-assignment limits of the child process."""

    preimport: tuple[str, ...] = ("numpy",)
    """modules the child imports before it locks itself down (lazy imports still work after)"""
    timeout_s: float = 20.0
    """default wall-clock budget of one test in the child, in seconds"""
    memory_mb: int = 3072
    """address-space limit of the child (RLIMIT_AS), in MiB"""
    output_mb: int = 16
    """largest file the child may write (RLIMIT_FSIZE), in MiB"""
    disk_mb: int = 64
    """total bytes the child may write into its work folder, in MiB"""
    reply_mb: int = 16
    """largest reply of one call (its JSON), in MiB"""
    open_files: int = 256
    """open file descriptors (RLIMIT_NOFILE)"""
    threads: int = 64
    """threads of the child (RLIMIT_NPROC when it runs under its own uid)"""
    child_files: tuple[str, ...] = ()
    """extra modules of ``autograder/`` (paths relative to it) copied beside the probes, importable by name"""


class Served(Protocol):
    """What answers a call's binary frames in the grader (``autograder.grader.served.ServedEnvironment``)."""

    def answer(self, payload: bytes) -> bytes:
        """The framed answer's payload (a status byte first, ``wire.SERVED_OK`` or ``SERVED_REFUSED``)."""
        ...

    def bind(self, digest: Callable[[], str], label: str) -> None:
        """Key the secrets it draws to the submission (``digest()``, asked once the child runs) and ``label``."""
        ...


class SandboxError(Exception):
    """The child could not answer: it timed out, died, exited, or sent something unreadable."""


class SecureModeError(Exception):
    """Secure mode refuses to grade: a sandbox layer cannot be applied here (one-line reason)."""


class StudentError(Exception):
    """The student's code raised an exception; ``kind`` is its type name."""

    def __init__(self, kind: str, message: str, where: str, target: str):
        self.kind, self.message, self.where, self.target = kind, message, where, target
        loc = f" (at {where})" if where else ""
        if kind == "OSError" and "File too large" in message:
            text = f"{target} wrote more output than allowed (an output flood, or a huge file?)"
        elif kind == "NotImplementedError" and "TODO(student)" in message:
            text = f"{target} is not implemented yet: {message}"
        elif kind == "SystemExit":
            text = f"{target}: {message}{loc}; grading needs your function to return"
        else:
            text = f"{target} raised {kind}: {message}{loc}"
        super().__init__(text)


def _function_name(msg: dict, where: str) -> str:
    """Who raised, in the student's terms: the called function, or for a probe (the grader's driver
    code) the student's function in which the error arose (``where`` is "file.py, line N, in f")."""
    if msg.get("op") != "probe":
        return str(msg["target"])
    m = re.fullmatch(r"(\w+)\.py, line \d+, in (\w+)", where or "")
    if m:
        return f"{m.group(1)}.{m.group(2)}"
    return "your code (run by this check)"


# ---- where the child may read ----------------------------------------------------------------------
def _under(path: str, root: str) -> bool:
    return path == root or path.startswith(root.rstrip("/") + "/")


def python_roots() -> list[str]:
    """The interpreter's own folders: stdlib, extension modules, site-packages (not ``sys.path``
    entries added at run time, such as the repository)."""
    import site  # noqa: PLC0415

    paths = {sys.prefix, sys.base_prefix, sys.exec_prefix, *site.getsitepackages()}
    paths |= {p for k, p in sysconfig.get_paths().items() if k in ("stdlib", "platstdlib", "purelib", "platlib")}
    roots = sorted({os.path.realpath(p) for p in paths if os.path.isdir(p)}, key=len)
    return [r for i, r in enumerate(roots) if not any(_under(r, o) for o in roots[:i])]  # outermost only


def read_roots(protected: list[str]) -> tuple[list[str], list[str]]:
    """Read-only roots for Landlock, and the roots dropped because they contain a protected path."""
    keep, dropped = [], []
    for root in python_roots() + SYSTEM_READ:
        if not os.path.exists(root):
            continue
        if any(_under(p, root) for p in protected):
            dropped.append(root)
        else:
            keep.append(root)
    return keep, dropped


def path_links() -> dict[str, str]:
    """The symbolic links on the way to the interpreter's folders as ``sys.path`` names them (a
    ``.venv`` that links to another checkout's), link path -> link text: the child's new root
    holds the links, so the names modules were imported by before the lock-down still resolve."""
    links: dict[str, str] = {}
    names = {sys.prefix, sys.exec_prefix, sys.base_prefix, *(p for p in sys.path if p and os.path.isabs(p))}
    for name in sorted(names):
        parts = os.path.normpath(name).strip("/").split("/")
        for i in range(1, len(parts) + 1):
            here = "/" + "/".join(parts[:i])
            if os.path.islink(here):
                links[here] = os.readlink(here)
                break
    return links


def editable_finders() -> list[str]:
    """Files of the interpreter's site-packages that name the repository (an editable install's
    ``.pth`` or import finder): a child that can read them learns where the reference lives."""
    found = []
    needles = {str(REPO).encode(), os.path.realpath(REPO).encode()}
    import site as site_module  # noqa: PLC0415

    paths = sysconfig.get_paths()
    for site in {paths["purelib"], paths["platlib"], *site_module.getsitepackages()}:
        try:
            names = [n for n in os.listdir(site) if n.endswith(".pth") or n.startswith("__editable__")]
        except OSError:
            continue
        for name in names:
            try:
                with open(os.path.join(site, name), "rb") as f:
                    text = f.read(1 << 16)
            except OSError:
                continue
            if any(n in text for n in needles):
                found.append(os.path.join(site, name))
    return sorted(set(found))


def _pick_uid() -> int:
    """A uid/gid no account uses, inside this user namespace's mapped range."""
    lo, hi = 0x5F000000, 0x5F000000 + (1 << 24)
    try:
        with open("/proc/self/uid_map") as f:
            ranges = [tuple(int(x) for x in line.split()) for line in f if line.strip()]
        if not any(a <= lo and hi <= a + n for a, _, n in ranges):
            a, _, n = max(ranges, key=lambda r: r[2])
            lo, hi = max(a + n // 2, 1000), a + n - 2
    except (OSError, ValueError):
        pass
    while True:
        uid = lo + secrets.randbelow(max(1, hi - lo))
        if uid != 65534:
            return uid


# ---- removing what a child built -----------------------------------------------------------------------
REMOVE_S = 30.0
"""how long removing one work or run folder may take (a child is capped at 20000 entries)"""
_LEFT_BEHIND: list[str] = []


def remove_tree(path: str | os.PathLike, budget_s: float = REMOVE_S) -> str | None:
    """Remove ``path`` and everything under it without recursion; None, or why it failed.

    The tree may have been built by a child: folders nested thousands deep (``shutil.rmtree``
    recurses, and a path past PATH_MAX cannot even be named), folders whose mode keeps their owner
    out (``mkdir(path, 0o300)``), any number of entries. So nothing is ever opened by a path below
    ``path``: each folder of the top level is opened through its parent's descriptor (never a
    link: ``O_NOFOLLOW``), its mode restored, its files unlinked and its sub-folders *moved up* into
    the top folder under fresh names, then removed. The depth walked is always one, the descriptors
    held are two, and the time is bounded by ``budget_s``.
    """
    path = os.fspath(path)
    deadline = time.monotonic() + budget_s
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"cannot read {path}: {exc.strerror}"
    try:
        if not stat.S_ISDIR(st.st_mode):
            os.unlink(path)
            return None
        if stat.S_IMODE(st.st_mode) & 0o700 != 0o700:
            os.chmod(path, 0o700)
        top = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as exc:
        return f"cannot remove {path}: {exc.strerror}"
    moved = 0
    try:
        while True:
            with os.scandir(top) as it:
                names = [e.name for e in it]
            if not names:
                break
            for name in names:
                if time.monotonic() > deadline:
                    return f"removing {path} took more than {budget_s:g} s"
                try:
                    st = os.lstat(name, dir_fd=top)
                    if not stat.S_ISDIR(st.st_mode):
                        os.unlink(name, dir_fd=top)
                        continue
                    if stat.S_IMODE(st.st_mode) & 0o700 != 0o700:
                        os.chmod(name, 0o700, dir_fd=top)  # a folder, not a link (lstat above)
                    sub = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=top)
                    try:
                        with os.scandir(sub) as it:
                            inner = [(e.name, e.is_dir(follow_symlinks=False)) for e in it]
                        for child, is_dir in inner:
                            if is_dir:  # moving a folder writes its "..": its owner's rights first
                                os.chmod(child, 0o700, dir_fd=sub)
                                moved += 1
                                os.rename(child, f".rm{moved}-{secrets.token_hex(4)}", src_dir_fd=sub, dst_dir_fd=top)
                            else:
                                os.unlink(child, dir_fd=sub)
                    finally:
                        os.close(sub)
                    os.rmdir(name, dir_fd=top)
                except FileNotFoundError:
                    continue
        os.rmdir(path)
    except OSError as exc:
        return f"cannot remove {path}: {exc.strerror} ({exc.filename or ''})"
    finally:
        os.close(top)
    return None


def remove_or_defer(path: str | os.PathLike) -> None:
    """:func:`remove_tree`; a folder that could not be removed is tried once more when the grader
    exits, after results.json is written, and reported on stderr then (never instead of a result)."""
    why = remove_tree(path)
    if why is not None:
        if not _LEFT_BEHIND:
            atexit.register(_report_left_behind)
        _LEFT_BEHIND.append(os.fspath(path))


def _report_left_behind() -> None:
    for path in _LEFT_BEHIND:
        why = remove_tree(path)
        if why is not None:
            print(f"autograder: clean-up failed: {why}", file=sys.stderr)
    _LEFT_BEHIND.clear()


# ---- the run folder ------------------------------------------------------------------------------------
class Run:
    """One grading run's read-only folder: the submission, rlcourse, probes and the child side."""

    def __init__(self, hw: str, config: SandboxConfig, snapshot: intake.Snapshot):
        self.hw, self.config = hw, config
        self.digest = snapshot.digest()
        """sha256 of the submission's files as read (what keys the grading's secrets: ``keyed``)"""
        self.dir = Path(tempfile.mkdtemp(prefix="rlgrade-"))
        try:
            os.chmod(self.dir, 0o755)
            for path in sorted(CHILD.glob("*.py")):
                if path.name != "__init__.py":
                    shutil.copy(path, self.dir / path.name)
            shutil.copytree(REPO / "rlcourse", self.dir / "rlcourse", ignore=shutil.ignore_patterns("__pycache__"))
            # the assignment's probes are not in the run folder: each test's child gets only the
            # probes its test names, in its plan (``probeset``); their shared helpers, probing.py, are in CHILD
            for rel in config.child_files:
                shutil.copy(HERE / rel, self.dir / Path(rel).name)
            sub = self.dir / "submission"
            sub.mkdir(mode=0o755)
            snapshot.write(sub)
            (sub / "__init__.py").touch()
            (self.dir / VIEW_ROOT).mkdir()  # where the child mounts its new root (``lockdown.build_view``)
            for p in [self.dir, *self.dir.rglob("*")]:
                os.chmod(p, 0o755 if p.is_dir() else 0o644)
        except BaseException:
            remove_or_defer(self.dir)
            raise
        self.is_root = os.geteuid() == 0
        protected = sorted({str(REPO), os.path.realpath(REPO)})
        self.read_only, self.dropped = read_roots(protected)
        self.read_only.insert(0, str(self.dir))
        # an unprivileged uid reads the interpreter directly, or (root with CAP_SYS_ADMIN) through
        # read-only bind mounts in the child's private mount namespace (``lockdown.expose``)
        self.expose = [r for r in self.read_only if self.is_root and lockdown.blocked_ancestor(r)]
        self.uid_ok = self.is_root and lockdown.can_drop_uid()
        self.sys_admin = bool(lockdown.cap_effective() & (1 << 21))
        if self.expose and not self.sys_admin and lockdown.userns_problem():  # no mount namespace at all
            self.uid_ok = False
        self.finders = editable_finders()

    def problems(self) -> list[str]:
        """What keeps secure mode from holding with this run's paths."""
        out = [f"the Python installation at {r} contains the repository" for r in self.dropped
               if r in python_roots()]  # fmt: skip
        out += [f"{f} in the Python installation names the repository (an editable install): grade from an "
                "environment that holds copies, not the repository" for f in self.finders]  # fmt: skip
        if self.is_root and not lockdown.can_drop_uid():
            out.append("root without CAP_SETUID/CAP_SETGID cannot run the child under an unprivileged uid")
        elif self.is_root and not self.uid_ok:
            out.append(f"an unprivileged uid cannot read {self.expose[0]} (a folder above it is not o+rx) and, "
                       f"without CAP_SYS_ADMIN, it cannot be exposed ({lockdown.userns_problem()}); install Python "
                       "where other users can read it")  # fmt: skip
        elif not self.is_root and (why := lockdown.userns_problem()):
            out.append(f"the grader is not root, so the child needs its own user namespace, and {why}")
        return out

    def close(self) -> None:
        remove_or_defer(self.dir)


def _child_env(work: str, token: str) -> dict[str, str]:
    return {
        "PATH": "/usr/bin:/bin",
        "HOME": work,
        "TMPDIR": os.path.join(work, "tmp"),
        "MPLBACKEND": "Agg",
        "MPLCONFIGDIR": os.path.join(work, "tmp"),
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "RLGRADE_TOKEN": token,
        **{k: v for k, v in os.environ.items() if k == "RLGRADE_TEST_MISSING_LAYER"},
    }


def _server_preexec() -> None:
    os.setsid()
    lockdown.apply_pdeathsig(os.getppid())


def _read_line(sock: socket.socket, buf: bytes, timeout: float, what: str) -> tuple[dict, bytes, list[int]]:
    """One JSON line from ``sock`` (and the descriptors passed with it), the rest of the buffer."""
    sock.settimeout(timeout)
    fds: list[int] = []
    try:
        while b"\n" not in buf:
            data, got, _, _ = socket.recv_fds(sock, 1 << 16, 4)
            fds += got
            if not data:
                raise SandboxError(f"{what} stopped")
            buf += data
    except (TimeoutError, OSError) as exc:
        for fd in fds:
            os.close(fd)
        raise SandboxError(f"{what} did not answer ({exc})") from None
    line, buf = buf.split(b"\n", 1)
    return json.loads(line), buf, fds


def interpreter_libraries(preimport: tuple[str, ...]) -> tuple[str, ...]:
    """The names of ``preimport`` whose package lies in the interpreter's own folders (numpy, torch,
    gymnasium, ...): what a :class:`Zygote` may import before it knows the run; ``rlcourse`` and
    anything else of the repository are imported by each run's server from its own run folder."""
    import importlib.util  # noqa: PLC0415

    roots = python_roots()
    out = []
    for name in preimport:
        try:
            spec = importlib.util.find_spec(name.split(".")[0])
        except (ImportError, ValueError):
            continue
        origin = getattr(spec, "origin", None)
        if origin and any(_under(os.path.realpath(origin), r) for r in roots):
            out.append(name)
    return tuple(out)


class Zygote:
    """A process that imported the interpreter's libraries of a pre-import list once and forks the
    fork server of each grading run from them (``child.zygote``), for a process that grades many
    submissions one after another (``grade_homework(..., zygotes=ZygotePool())``).

    Each server is what an exec'd one is: the same modules (it imports ``rlcourse``, ``wire``,
    ``lockdown`` and the rest of the pre-import list from its own run folder), the same working
    directory, environment, session and parent-death signal; each child still applies every layer
    itself. What the zygote holds is the libraries and the grader's requests (run folder paths,
    servers' environments), never a submission's byte, a probe or a result.
    """

    def __init__(self, libs: tuple[str, ...]):
        self.libs = tuple(libs)
        self.token = f"{os.environ.get('RLGRADE_RUN', 'run')}.{secrets.token_hex(8)}"
        self.servers: set[int] = set()
        self.dir = Path(tempfile.mkdtemp(prefix="rlgrade-zygote-"))
        try:
            os.chmod(self.dir, 0o755)
            shutil.copy(CHILD / "child.py", self.dir / "child.py")  # the zygote imports no other child file
            parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock = parent
            self.proc = subprocess.Popen(
                [sys.executable, "-s", "-P", "-B", "child.py", "--zygote", str(child.fileno()), json.dumps(self.libs)],
                cwd=self.dir, env=_child_env(str(self.dir), self.token), stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(child.fileno(),),
                preexec_fn=_server_preexec,
            )  # fmt: skip
            child.close()
        except BaseException:
            remove_or_defer(self.dir)
            raise
        self._buf = b""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def spawn(self, run_dir: str, cfg: dict, env: dict[str, str]) -> tuple[int, int, socket.socket]:
        """Fork a fork server for the run folder ``run_dir``: (pid, pidfd, its control socket)."""
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            line = json.dumps({"op": "spawn", "run": run_dir, "cfg": cfg, "env": env}) + "\n"
            socket.send_fds(self.sock, [line.encode()], [child.fileno()])
        except OSError as exc:
            parent.close()
            raise SandboxError(f"the zygote did not take the request ({exc})") from None
        finally:
            child.close()
        # the first request waits for the zygote's own imports
        reply, self._buf, fds = _read_line(self.sock, self._buf, STARTUP_S, "the zygote")
        if "pid" not in reply or len(fds) != 1:
            for fd in fds:
                os.close(fd)
            parent.close()
            raise SandboxError("the zygote did not start a fork server")
        pid = int(reply["pid"])
        self.servers.add(pid)
        return pid, fds[0], parent

    def released(self, pid: int) -> None:
        """A server of this zygote is gone: once none is left, every process that carries the
        zygote's token (the servers' and their children's environments are the zygote's) but
        the zygote itself is killed, as :meth:`ForkServer.close` kills by the server's token."""
        self.servers.discard(pid)
        if not self.servers:
            sweep(token=self.token, spare=self.proc.pid)

    def close(self) -> None:
        try:
            self.sock.close()
        finally:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except OSError:
                pass
            self.proc.wait(timeout=10)
            sweep(token=self.token)
            remove_or_defer(self.dir)


class ZygotePool:
    """The :class:`Zygote` of each library list, started on first use and kept until :meth:`close`."""

    def __init__(self) -> None:
        self._zygotes: dict[tuple[str, ...], Zygote] = {}
        self._failed: set[tuple[str, ...]] = set()

    def get(self, preimport: tuple[str, ...]) -> Zygote | None:
        """The zygote for ``preimport``'s libraries; None when it has none, or when it cannot start
        or has died (then each run's server imports the libraries itself, as without a pool)."""
        libs = interpreter_libraries(tuple(preimport))
        if not libs or libs in self._failed:
            return None
        z = self._zygotes.get(libs)
        if z is not None and not z.alive():
            self.failed(z)
            return None
        if z is None:
            try:
                z = Zygote(libs)
            except (OSError, ValueError):
                self._failed.add(libs)
                return None
            self._zygotes[libs] = z
        return z

    def failed(self, zygote: Zygote) -> None:
        """``zygote`` could not start a server: stop it and use none for its libraries again."""
        self._failed.add(zygote.libs)
        self._zygotes.pop(zygote.libs, None)
        zygote.close()

    def close(self) -> None:
        while self._zygotes:
            self._zygotes.popitem()[1].close()


class ForkServer:
    """A process that has imported numpy/torch/... once and forks a fresh child per graded test.

    Importing torch costs seconds; forking a process that already has it costs milliseconds. The
    server runs no student code; each child applies every layer itself before its first request,
    exactly as an exec'd child does. ``zygote``: fork the server from it instead of exec'ing one.
    """

    def __init__(self, run: Run, zygote: Zygote | None = None):
        self.run = run
        self.token = f"{os.environ.get('RLGRADE_RUN', 'run')}.{secrets.token_hex(8)}"
        cfg = {"preimport": list(run.config.preimport)}
        env = _child_env(str(run.dir), self.token)
        self.proc: subprocess.Popen | None = None
        self.zygote: Zygote | None = None
        self.pidfd: int | None = None
        self._buf = b""
        if zygote is not None:
            self.pid, self.pidfd, self.sock = zygote.spawn(str(run.dir), cfg, env)
            self.zygote = zygote
            return
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock = parent
        self.proc = subprocess.Popen(
            [sys.executable, "-s", "-P", "-B", "child.py", "--fork-server", str(child.fileno()), json.dumps(cfg)],
            cwd=run.dir, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(child.fileno(),), preexec_fn=_server_preexec,
        )  # fmt: skip
        self.pid = self.proc.pid
        child.close()

    def _reply(self, timeout: float) -> tuple[dict, list[int]]:
        reply, self._buf, fds = _read_line(self.sock, self._buf, timeout, "the fork server")
        return reply, fds

    def fork(self, plan: dict) -> tuple[int, int, int, int]:
        """Start a child for ``plan``; returns (pid, request fd, reply fd, output fd). The plan goes
        to the new child on its request pipe, never through the server: a server that had read one
        test's plan (its probes) would pass it, in memory, to every later test's child."""
        self.sock.sendall(b'{"op": "fork"}\n')
        reply, fds = self._reply(STARTUP_S)
        if len(fds) != 3:
            for fd in fds:
                os.close(fd)
            raise SandboxError("the fork server did not hand over the pipes")
        data = json.dumps(plan).encode()
        try:
            payload = memoryview(len(data).to_bytes(8, "big") + data)
            while payload:  # a blocking pipe: the new child reads its plan before anything else
                payload = payload[os.write(fds[0], payload) :]
        except OSError as exc:
            for fd in fds:
                os.close(fd)
            raise SandboxError(f"the sandbox did not take its plan ({exc})") from exc
        return int(reply["pid"]), fds[0], fds[1], fds[2]

    def wait(self, pid: int, timeout: float = 5.0) -> int | None:
        """Reap the child ``pid``; its exit code (negative: killed by that signal), None if still running."""
        self.sock.sendall((json.dumps({"op": "wait", "pid": pid, "timeout": timeout}) + "\n").encode())
        return self._reply(timeout + 10)[0]["status"]

    def alive(self) -> bool:
        if self.proc is not None:
            return self.proc.poll() is None
        return self.pidfd is not None and not select.select([self.pidfd], [], [], 0)[0]

    def close(self) -> None:
        try:
            self.sock.close()
        finally:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except OSError:
                pass
            if self.proc is not None:
                self.proc.wait(timeout=10)
            elif self.pidfd is not None:
                select.select([self.pidfd], [], [], 10)  # readable once it has exited (the zygote reaps it)
                os.close(self.pidfd)
                self.pidfd = None
            sweep(token=self.token)
            if self.zygote is not None:
                self.zygote.released(self.pid)
                self.zygote = None


def sweep(uid: int | None = None, token: str | None = None, spare: int | None = None) -> None:
    """SIGKILL every process of ``uid``, or whose environment carries ``token`` (but ``spare``):
    nothing a test started outlives it."""
    needle = f"RLGRADE_TOKEN={token}".encode() if token else None
    uid_line = f"Uid:\t{uid}\t".encode() if uid is not None else None
    me = os.getpid()
    for _ in range(5):
        found = False
        try:
            pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
        except OSError:
            return
        for pid in pids:
            if pid in (me, spare):
                continue
            try:
                if uid_line is not None:
                    with open(f"/proc/{pid}/status", "rb") as f:
                        hit = uid_line in f.read()
                else:
                    with open(f"/proc/{pid}/environ", "rb") as f:
                        hit = needle is not None and needle in f.read()
            except OSError:
                continue
            if hit:
                found = True
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        if not found:
            return
        time.sleep(0.02)


def _scan_restoring(folder: str) -> list[tuple[str, os.stat_result]]:
    """(path, lstat) of each entry of ``folder``, opened without following a link; a folder whose
    mode keeps the grader out (the child's ``mkdir(path, 0o300)`` where it shares the grader's
    uid) gets its owner's rights back first."""
    flags = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        fd = os.open(folder, flags)
    except PermissionError:
        pfd = os.open(folder, os.O_PATH | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            os.chmod(f"/proc/self/fd/{pfd}", stat.S_IMODE(os.fstat(pfd).st_mode) | 0o700)
        finally:
            os.close(pfd)
        fd = os.open(folder, flags)
    out = []
    try:
        with os.scandir(fd) as it:
            names = [e.name for e in it]
        for name in names:
            try:
                out.append((os.path.join(folder, name), os.lstat(name, dir_fd=fd)))
            except FileNotFoundError:
                continue  # removed by the child since the listing
    finally:
        os.close(fd)
    return out


def _tasks_of_uid(uid: int) -> int:
    n = 0
    line = f"Uid:\t{uid}\t".encode()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open(f"/proc/{pid}/status", "rb") as f:
                    text = f.read()
                if line in text:
                    n += int(text.split(b"Threads:", 1)[1].split()[0])
            except (OSError, IndexError, ValueError):
                pass
    return n


class Sandbox:
    """One child process serving calls for one graded test."""

    def __init__(
        self,
        submission: Path,
        hw: str,
        config: SandboxConfig,
        timeout_s: float | None = None,
        server: ForkServer | None = None,
        run: Run | None = None,
        secure: bool = False,
        probes: set[str] | None = None,
    ):
        self.submission, self.hw, self.config, self.server = Path(submission), hw, config, server
        self.secure = secure
        self.probes = None if probes is None else set(probes)
        """the probe functions this test's child receives (``None``: all of probes.py, for trusted tools)"""
        self._own_run = run is None
        self.run = run
        self.pid: int | None = None
        self.budget = float(timeout_s or config.timeout_s)
        self.deadline: float | None = None
        self.proc: subprocess.Popen | None = None
        self.work: Path | None = None
        self.uid: int | None = None
        self.layers: dict[str, str] = {}
        self.failed: str | None = None
        self._fds: list[int] = []
        self._out = bytearray()
        self._out_total = 0
        self._buf = bytearray()
        self._next_watch = 0.0
        # every process of this test carries the token; RLGRADE_RUN lets a caller find its own
        self.token = f"{os.environ.get('RLGRADE_RUN', 'run')}.{secrets.token_hex(8)}"

    # ---- set-up -------------------------------------------------------------------------------
    def _limits(self) -> dict[str, int]:
        cfg = self.config
        nproc = cfg.threads if self.uid is not None else _tasks_of_uid(os.getuid()) + cfg.threads
        return {
            "RLIMIT_AS": cfg.memory_mb << 20,
            "RLIMIT_CPU": int(self.budget) + 5,
            "RLIMIT_FSIZE": cfg.output_mb << 20,
            "RLIMIT_NOFILE": cfg.open_files,
            "RLIMIT_NPROC": nproc,
            "RLIMIT_CORE": 0,
        }

    def plan(self) -> dict:
        """What the child applies to itself (see ``lockdown.lock_down``)."""
        assert self.run is not None and self.work is not None
        return {
            "run": str(self.run.dir),
            "work": str(self.work),
            "read_only": self.run.read_only,
            "devices": DEVICES,
            "limits": self._limits(),
            "disk_mb": self.config.disk_mb,
            "uid": self.uid,
            "gid": self.uid,
            "uid_off": self.run.problems()[0] if self.run.is_root and self.uid is None and self.run.problems() else "",
            "expose": self.run.expose,
            "view_root": str(self.run.dir / VIEW_ROOT),
            "links": path_links(),
            "parent": os.getpid(),
            "secure": self.secure,
            "preimport": list(self.config.preimport),
            "probes": probeset.probes_source(HERE / self.hw, self.probes),
            "env": _child_env(str(self.work), self.token),
        }

    def start(self) -> None:
        if self.run is None:
            self.run = Run(self.hw, self.config, intake.read_submission(self.submission))
        if self.secure and self.run.problems():
            raise SecureModeError("secure mode: " + self.run.problems()[0])
        self.uid = _pick_uid() if self.run.uid_ok else None
        self.work = self.run.dir / f"t-{secrets.token_hex(6)}"
        self.work.mkdir(mode=0o700)
        if self.uid is not None:
            os.chown(self.work, self.uid, self.uid)
        plan = self.plan()
        if self.server is not None and self.server.alive():
            self.pid, self._req_w, self._resp_r, self._out_r = self.server.fork(plan)
        else:
            req_r, self._req_w = os.pipe()
            self._resp_r, resp_w = os.pipe()
            self._out_r, out_w = os.pipe()
            try:
                self.proc = subprocess.Popen(
                    [sys.executable, "-s", "-P", "-B", "child.py", str(req_r), str(resp_w), json.dumps(plan)],
                    cwd=self.run.dir, env=plan["env"], stdin=subprocess.DEVNULL, stdout=out_w,
                    stderr=subprocess.STDOUT, pass_fds=(req_r, resp_w), start_new_session=True,
                )  # fmt: skip
            finally:
                for fd in (req_r, resp_w, out_w):
                    os.close(fd)
            self.pid = self.proc.pid
        self._fds = [self._req_w, self._resp_r, self._out_r]
        for fd in self._fds:
            os.set_blocking(fd, False)
        self.deadline = time.monotonic() + STARTUP_S
        ready = self._read_reply("starting up (importing numpy/torch)")
        if isinstance(ready, dict) and "refused" in ready:
            self.close()
            raise SecureModeError(wire.clean_text(ready["refused"], 300))
        if not (isinstance(ready, dict) and ready.get("ready") is True):
            raise SandboxError("the sandbox did not start")
        self.layers = {str(k): str(v) for k, v in dict(ready.get("layers", {})).items()}
        if self.secure:
            off = [k for k in lockdown.REQUIRED if not self.layers.get(k, "").startswith("on")]
            if self.uid is not None and not self.layers.get("uid", "").startswith("on"):
                off.append("uid")
            if off:
                self.close()
                raise SecureModeError(f"secure mode: the {off[0]} layer is not on ({self.layers.get(off[0])})")
        self.deadline = time.monotonic() + self.budget

    def submission_digest(self) -> str:
        """sha256 of the submission's files (the child runs, so the run folder exists)."""
        if self.run is None:
            self.run = Run(self.hw, self.config, intake.read_submission(self.submission))
        return self.run.digest

    # ---- requests -------------------------------------------------------------------------------
    def request(self, msg: dict[str, Any], serve: Served | None = None) -> Any:
        """Send one call and return its plain-data result (one child per test: once the child
        has failed, every later call of the test fails at once with the same reason). With
        ``serve``, the call's binary frames (``wire.exchange``) are answered by ``serve.answer``."""
        if self.failed is not None:
            raise SandboxError(self.failed)
        try:
            return self._request(msg, serve)
        except SandboxError as exc:
            self.failed = str(exc)
            raise

    def _request(self, msg: dict[str, Any], serve: Served | None = None) -> Any:
        if self.pid is None:
            self.start()
        assert self.deadline is not None
        self._write_all((wire.dumps(wire.encode(msg)) + "\n").encode())
        reply = self._read_reply(None, serve)
        if not isinstance(reply, dict):
            raise SandboxError("sent a malformed reply")
        if "error" in reply:
            err = reply["error"] if isinstance(reply["error"], dict) else {}
            kind = wire.clean_text(err.get("kind", "Exception"), 100)
            message = wire.clean_text(err.get("message", ""), 2000)
            where = wire.clean_text(err.get("where", ""), 300)
            raise StudentError(kind, message, where, _function_name(msg, where))
        if "ok" not in reply:
            raise SandboxError("sent a malformed reply")
        return reply["ok"]

    def _timed_out(self, phase: str | None) -> SandboxError:
        self.close()
        if phase:
            return SandboxError(f"timed out {phase}")
        return SandboxError(f"timed out after {self.budget:g} s (an infinite loop, or far too slow?)")

    def _drain_output(self) -> None:
        while True:
            try:
                chunk = os.read(self._out_r, 1 << 16)
            except BlockingIOError:
                return
            except OSError:
                return
            if not chunk:
                return
            self._out_total += len(chunk)
            self._out += chunk
            if len(self._out) > 2 * OUTPUT_TAIL:
                del self._out[: len(self._out) - OUTPUT_TAIL]

    def _wait(self, want_write: bool, phase: str | None) -> tuple[bool, bool]:
        """Block until the reply pipe is readable (or the request pipe writable); drain output;
        run the disk watchdog; raise at the deadline."""
        assert self.deadline is not None
        while True:
            now = time.monotonic()
            left = self.deadline - now
            if left <= 0:
                raise self._timed_out(phase)
            if now >= self._next_watch:
                self._watchdog()
                self._next_watch = now + WATCH_S
            r, w, _ = select.select([self._resp_r, self._out_r], [self._req_w] if want_write else [], [],
                                    min(left, WATCH_S))  # fmt: skip
            if self._out_r in r:
                self._drain_output()
            if self._resp_r in r or w:
                return self._resp_r in r, bool(w)

    def _write_all(self, payload: bytes) -> None:
        view = memoryview(payload)
        while view:
            readable, writable = self._wait(True, None)
            if readable:
                self._read_available()  # the child talks while we write: keep its reply
            if writable:
                try:
                    n = os.write(self._req_w, view)
                except BlockingIOError:
                    continue
                except OSError:
                    raise SandboxError(self._death_reason()) from None
                view = view[n:]

    def _read_available(self) -> bool:
        """Read what the reply pipe has; True at end of file."""
        limit = self.config.reply_mb << 20
        while True:
            try:
                chunk = os.read(self._resp_r, 1 << 20)
            except BlockingIOError:
                return False
            except OSError:
                return True
            if not chunk:
                return True
            self._buf += chunk
            if len(self._buf) > limit and self._buf.find(b"\n", len(self._buf) - len(chunk)) < 0:
                self.close()
                raise SandboxError(f"returned more than {self.config.reply_mb} MiB of data")

    def _fill(self, n: int, phase: str | None) -> None:
        """Wait until the reply buffer holds at least ``n`` bytes."""
        while len(self._buf) < n:
            readable, _ = self._wait(False, phase)
            if readable and self._read_available() and len(self._buf) < n:
                self._drain_output()
                raise SandboxError(self._death_reason())

    def _serve_frame(self, serve: Served | None, phase: str | None) -> None:
        """Answer the binary frame at the start of the reply buffer (a served environment's request)."""
        if serve is None:
            self.close()
            raise SandboxError("sent an environment request to a call that is served none")
        self._fill(wire.FRAME_HEADER, phase)
        size = int.from_bytes(self._buf[1 : wire.FRAME_HEADER], "little")
        if size > wire.MAX_FRAME:
            self.close()
            raise SandboxError(f"sent an environment request of {size} bytes (more than {wire.MAX_FRAME})")
        self._fill(wire.FRAME_HEADER + size, phase)
        payload = bytes(self._buf[wire.FRAME_HEADER : wire.FRAME_HEADER + size])
        del self._buf[: wire.FRAME_HEADER + size]
        answer = wire.frame(serve.answer(payload))
        try:  # a frame is small and the child is waiting for it: the pipe has room, skip the select
            answer = answer[os.write(self._req_w, answer):]
        except BlockingIOError:
            pass
        except OSError:
            raise SandboxError(self._death_reason()) from None
        if answer:
            self._write_all(answer)

    def _read_reply(self, phase: str | None, serve: Served | None = None) -> Any:
        scanned = 0
        while True:
            if self._buf[:1] == wire.FRAME:  # frames come only between messages, never inside a JSON line
                self._serve_frame(serve, phase)
                scanned = 0
                continue
            if (nl := self._buf.find(b"\n", scanned)) >= 0:
                break
            scanned = len(self._buf)
            readable, _ = self._wait(False, phase)
            if readable and self._read_available() and self._buf.find(b"\n", scanned) < 0 \
                    and self._buf[:1] != wire.FRAME:
                self._drain_output()
                raise SandboxError(self._death_reason())
        if nl > self.config.reply_mb << 20:
            self.close()
            raise SandboxError(f"returned more than {self.config.reply_mb} MiB of data")
        line = bytes(self._buf[:nl])
        del self._buf[: nl + 1]
        try:
            return wire.loads_untrusted(line)
        except (ValueError, OverflowError, RecursionError, MemoryError) as exc:
            raise SandboxError(f"sent data the grader cannot read ({wire.clean_text(exc, 200)})") from None

    # ---- the disk watchdog ------------------------------------------------------------------------
    def _watchdog(self) -> None:
        """Kill the child when its work folder, or the files it holds open, pass ``disk_mb``."""
        if self.pid is None or self.work is None or self.layers.get("scratch", "").startswith("on"):
            return
        limit = self.config.disk_mb << 20
        used, entries, seen = 0, 0, set()
        stack = [str(self.work)]
        while stack:
            folder = stack.pop()
            try:
                for path, st in _scan_restoring(folder):
                    entries += 1
                    if entries > 20000:
                        self.close()
                        raise SandboxError("created more than 20000 files")
                    if stat.S_ISDIR(st.st_mode):
                        stack.append(path)
                    elif (st.st_dev, st.st_ino) not in seen:
                        seen.add((st.st_dev, st.st_ino))
                        used += st.st_blocks * 512
            except FileNotFoundError:
                continue  # removed by the child since its parent was listed
            except OSError as exc:  # every byte is counted, or the child stops: nothing hides from the scan
                self.close()
                raise SandboxError(f"made a folder the grader cannot measure ({exc.strerror}: nested too deep, "
                                   "or its permissions changed?)") from None
        try:
            for fd in os.listdir(f"/proc/{self.pid}/fd"):
                try:
                    st = os.stat(f"/proc/{self.pid}/fd/{fd}")
                except OSError:
                    continue
                if stat.S_ISREG(st.st_mode) and (st.st_dev, st.st_ino) not in seen:
                    seen.add((st.st_dev, st.st_ino))
                    used += st.st_blocks * 512 if st.st_nlink == 0 else 0
        except OSError:
            pass
        if used > limit:
            self.close()
            raise SandboxError(f"wrote more than {self.config.disk_mb} MiB to disk")

    # ---- the end ----------------------------------------------------------------------------------
    def _exit_code(self, timeout: float) -> int | None:
        if self.proc is not None:
            try:
                return self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                return None
        if self.server is not None and self.pid is not None:
            try:
                return self.server.wait(self.pid, timeout)
            except (OSError, SandboxError, ValueError):
                return None
        return None

    def _death_reason(self) -> str:
        code = self._exit_code(5)
        if code is None:
            self.close()
            return "stopped answering"
        tail = self.output_tail()
        if code < 0:
            sig = signal.Signals(-code).name
            why = {
                "SIGXCPU": "used up its CPU-time limit",
                "SIGXFSZ": "wrote more output than allowed (an output flood?)",
                "SIGKILL": "was killed (memory or time limit)",
                "SIGSEGV": "crashed (segmentation fault)",
                "SIGSYS": "made a system call the sandbox forbids",
            }.get(sig, f"was killed by {sig}")
            text = f"the process running your code {why}"
        elif code == 0:
            text = "the process running your code exited (os._exit or sys.exit at import time?)"
        else:
            text = f"the process running your code exited with status {code} (sys.exit or os._exit?)"
        if "MemoryError" in tail:
            text += "; it ran out of memory"
        return text

    def output_tail(self) -> str:
        """The last characters the child printed (stdout and stderr), cleaned."""
        if self._fds:
            self._drain_output()
        return wire.clean_text(bytes(self._out[-OUTPUT_TAIL:]).decode("utf-8", "replace"))

    def close(self) -> None:
        if self.pid is not None:
            pid, self.pid = self.pid, None
            for kill in (os.killpg, os.kill):
                try:
                    kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            self.pid = pid
            self._exit_code(5)  # reap it
            self.pid = None
            sweep(uid=self.uid) if self.uid is not None else sweep(token=self.token)
            if self.server is not None:
                sweep(token=self.token)
            self.proc = None
        if self._fds:
            self._drain_output()
            for fd in self._fds:
                try:
                    os.close(fd)
                except OSError:
                    pass
            self._fds = []
        if self.work is not None:
            remove_or_defer(self.work)
            self.work = None
        if self._own_run and self.run is not None:
            self.run.close()
            self.run = None


class Submission:
    """What a graded test sees of the student's code: calls that return plain data."""

    def __init__(self, sandbox: Sandbox):
        self._sandbox = sandbox

    def call(self, target: str, *args: Any, **kwargs: Any) -> Any:
        """Run ``submission.<module>.<function>(*args, **kwargs)`` in the child; plain data back."""
        return self._sandbox.request({"op": "call", "target": target, "args": list(args), "kwargs": kwargs})

    def probe(self, name: str, *args: Any, serve: Served | None = None, **kwargs: Any) -> Any:
        """Run the trusted ``probes.<name>(*args, **kwargs)`` in the child; plain data back. With
        ``serve``, the probe's ``wire.exchange`` frames are answered in the grader by ``serve.answer``
        (an environment that lives in the grader: ``autograder.grader.served``)."""
        named = self._sandbox.probes
        if named is not None and name not in named:  # the test author's mistake, not the student's
            raise ValueError(f"probe {name!r} is not named by this test (its child holds only {sorted(named)}): "
                             "name probes by string literals in the test or the code it reaches")
        if serve is not None:  # its secrets: the same for this submission at every grading (``keyed``)
            label = f"{self._sandbox.hw}/{name}/" + json.dumps([args, kwargs], sort_keys=True, default=repr)
            serve.bind(self._sandbox.submission_digest, label)
        return self._sandbox.request({"op": "probe", "target": name, "args": list(args), "kwargs": kwargs}, serve)

    def raises(self, target: str, *args: Any, **kwargs: Any) -> StudentError | None:
        """The ``StudentError`` that the call raised, or ``None`` when it returned."""
        try:
            self.call(target, *args, **kwargs)
        except StudentError as err:
            return err
        return None

    def output(self) -> str:
        """The tail of what the student's code printed in this test."""
        return self._sandbox.output_tail()
