"""Run untrusted submission code in a child process, one fresh child per graded test.

What the child gets: a copy of the submission (as the package ``submission``), a copy of
``rlcourse``, the probe module of the assignment, and nothing else of the repository. What it is
held to:

- a wall-clock limit enforced by the grader (SIGKILL, so ignoring SIGTERM does not help), RLIMIT_CPU,
  RLIMIT_AS (memory), RLIMIT_FSIZE (output floods and huge files), RLIMIT_CORE = 0;
- its own session and process group, and an environment token: every process of the test's session
  or carrying the token is killed when the test ends, so nothing outlives it;
- children are forked from a per-run :class:`ForkServer` that pre-imported the heavy libraries
  (``RLGRADE_FORKSERVER=0``: exec a fresh interpreter per test instead); either way the limits,
  namespace and hook are in place before the first request;
- an audit hook (see ``_runner.py``): no subprocesses, forks, ctypes, sockets or signals; no reads of
  the repository (solutions, tests, expected values) and no writes outside the sandbox;
- when the grader runs as root (the grading container), a private mount namespace in which the
  repository's solutions, autograder, tests and git data are covered by empty read-only mounts
  and the file system is read-only except for the sandbox.

The verdict is never decided in the child: the grader compares the plain data it returns with
expected values that the child never sees.
"""

from __future__ import annotations

import json
import os
import resource
import secrets
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autograder import wire
from autograder._runner import hide_repository

REPO = Path(__file__).resolve().parent.parent
RUNNER = Path(__file__).with_name("_runner.py")
WIRE = Path(__file__).with_name("wire.py")
MAX_RESPONSE = 64 << 20
STARTUP_S = 60.0
OUTPUT_TAIL = 2000


@dataclass(frozen=True)
class SandboxConfig:
    """Per-assignment limits of the child process."""

    preimport: tuple[str, ...] = ("numpy",)
    """modules the child imports before the student's code (and before the audit hook)"""
    timeout_s: float = 20.0
    """default wall-clock budget of one test in the child, in seconds"""
    memory_mb: int = 3072
    """address-space limit of the child (RLIMIT_AS), in MiB"""
    output_mb: int = 16
    """largest file the child may write (RLIMIT_FSIZE), which also caps its stdout, in MiB"""


class SandboxError(Exception):
    """The child could not answer: it timed out, died, exited, or sent something unreadable."""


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


class ForkServer:
    """A process that has imported numpy/torch/... once and forks a fresh child per graded test.

    Importing torch costs seconds; forking a process that already has it costs milliseconds. The
    server runs no student code; each child sets up its limits, namespace and audit hook before
    the first request, exactly as an exec'd child would.
    """

    def __init__(self, config: SandboxConfig):
        self.config = config
        self.dir = Path(tempfile.mkdtemp(prefix="rlgrade-server-"))
        shutil.copy(RUNNER, self.dir / "_runner.py")
        shutil.copy(WIRE, self.dir / "wire.py")
        shutil.copytree(REPO / "rlcourse", self.dir / "rlcourse", ignore=shutil.ignore_patterns("__pycache__"))
        self.token = f"{os.environ.get('RLGRADE_RUN', 'run')}.{secrets.token_hex(8)}"
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock = parent
        cfg = {"preimport": list(config.preimport)}
        self.proc = subprocess.Popen(
            [sys.executable, "-s", "-P", "-B", "_runner.py", "--fork-server", str(child.fileno()), json.dumps(cfg)],
            cwd=self.dir,
            env={**_child_env(self.dir, self.token)},
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(child.fileno(),),
            start_new_session=True,
        )
        child.close()
        self._buf = b""

    def _reply(self, timeout: float) -> tuple[dict, list[int]]:
        self.sock.settimeout(timeout)
        fds: list[int] = []
        while b"\n" not in self._buf:
            data, got, _, _ = socket.recv_fds(self.sock, 1 << 16, 4)
            fds += got
            if not data:
                raise SandboxError("the fork server stopped")
            self._buf += data
        line, self._buf = self._buf.split(b"\n", 1)
        return json.loads(line), fds

    def fork(self, msg: dict) -> tuple[int, int, int]:
        """Start a child for ``msg`` (see ``_runner._child``); returns (pid, request fd, response fd)."""
        self.sock.sendall((json.dumps({"op": "fork", **msg}) + "\n").encode())
        reply, fds = self._reply(STARTUP_S)
        if len(fds) != 2:
            raise SandboxError("the fork server did not hand over the pipes")
        return int(reply["pid"]), fds[0], fds[1]

    def wait(self, pid: int, timeout: float = 5.0) -> int | None:
        """Reap the child ``pid``; its exit code (negative: killed by that signal), None if still running."""
        self.sock.sendall((json.dumps({"op": "wait", "pid": pid, "timeout": timeout}) + "\n").encode())
        return self._reply(timeout + 10)[0]["status"]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        try:
            self.sock.close()
        finally:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except OSError:
                pass
            self.proc.wait(timeout=10)
            _kill_token_holders(self.token)
            shutil.rmtree(self.dir, ignore_errors=True)


def _child_env(sandbox: Path, token: str) -> dict[str, str]:
    return {
        "PATH": "/usr/bin:/bin",
        "HOME": str(sandbox),
        "TMPDIR": str(sandbox / "tmp"),
        "MPLBACKEND": "Agg",
        "MPLCONFIGDIR": str(sandbox / "tmp"),
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "RLGRADE_TOKEN": token,
    }


def _kill_token_holders(token: str, session: int | None = None) -> None:
    """SIGKILL every process whose environment carries ``token`` (or, given ``session``, every
    process of that session): nothing a test started outlives it."""
    needle = f"RLGRADE_TOKEN={token}".encode()
    for _ in range(5):
        found = False
        for pid in os.listdir("/proc") if os.path.isdir("/proc") else []:
            if not pid.isdigit() or int(pid) == os.getpid():
                continue
            try:
                if session is not None:
                    with open(f"/proc/{pid}/stat", "rb") as f:
                        fields = f.read().rsplit(b")", 1)[1].split()
                    hit = int(fields[3]) == session  # field 6 of stat: the session id
                else:
                    with open(f"/proc/{pid}/environ", "rb") as f:
                        hit = needle in f.read()
            except (OSError, IndexError, ValueError):
                continue
            if hit:
                found = True
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except OSError:
                    pass
        if not found:
            return
        time.sleep(0.05)


class Sandbox:
    """One child process serving calls for one graded test."""

    def __init__(
        self,
        submission: Path,
        hw: str,
        config: SandboxConfig,
        timeout_s: float | None = None,
        server: ForkServer | None = None,
    ):
        self.submission, self.hw, self.config, self.server = Path(submission), hw, config, server
        self.pid: int | None = None
        self.budget = float(timeout_s or config.timeout_s)
        self.deadline: float | None = None
        self.proc: subprocess.Popen | None = None
        self.dir: Path | None = None
        # every process of this test carries the token; RLGRADE_RUN lets a caller find its own
        self.token = f"{os.environ.get('RLGRADE_RUN', 'run')}.{secrets.token_hex(8)}"

    # ---- set-up -------------------------------------------------------------------------------
    def _prepare(self) -> Path:
        root = Path(tempfile.mkdtemp(prefix="rlgrade-"))
        sub = root / "submission"
        shutil.copytree(self.submission, sub, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        (sub / "__init__.py").touch()
        shutil.copytree(REPO / "rlcourse", root / "rlcourse", ignore=shutil.ignore_patterns("__pycache__"))
        shutil.copy(RUNNER, root / "_runner.py")
        shutil.copy(WIRE, root / "wire.py")
        probes = REPO / "autograder" / self.hw / "probes.py"
        if probes.exists():
            shutil.copy(probes, root / "_probes.py")
            shutil.copy(Path(__file__).with_name("probing.py"), root / "probing.py")
        (root / "tmp").mkdir()
        return root

    def _preexec(self, hidden: list[str], is_root: bool) -> None:
        os.setsid()
        for name, val in self._limits().items():
            resource.setrlimit(getattr(resource, name), (val, val))
        if is_root:
            hide_repository(str(self.dir), hidden)

    def _limits(self) -> dict[str, int]:
        return {
            "RLIMIT_AS": self.config.memory_mb << 20,
            "RLIMIT_CPU": int(self.budget) + 5,
            "RLIMIT_FSIZE": self.config.output_mb << 20,
            "RLIMIT_CORE": 0,
        }

    def start(self) -> None:
        self.dir = self._prepare()
        self.out_path = self.dir / "output.log"
        repo = str(REPO)
        cfg = {
            "preimport": list(self.config.preimport),
            "deny_roots": sorted({repo, os.path.realpath(repo), str(self.submission.resolve())}),
            "allow_roots": sorted({os.path.realpath(sys.prefix), os.path.realpath(sys.base_prefix)}),
        }
        hidden = [str(REPO / d) for d in ("solutions", "autograder", "tests", "assignments", ".git")]
        hidden = [h for h in hidden if not str(self.dir).startswith(h)]
        is_root = hasattr(os, "geteuid") and os.geteuid() == 0
        self._buf = b""
        if self.server is not None and self.server.alive():
            env = _child_env(self.dir, self.token)
            msg = {**cfg, "sandbox": str(self.dir), "env": env, "limits": self._limits(), "hidden": hidden,
                   "is_root": is_root}  # fmt: skip
            self.pid, self._req_w, self._resp_r = self.server.fork(msg)
        else:
            req_r, self._req_w = os.pipe()
            self._resp_r, resp_w = os.pipe()
            out = open(self.out_path, "wb")  # noqa: SIM115  (handed to the child)
            self.proc = subprocess.Popen(
                [sys.executable, "-s", "-P", "-B", "_runner.py", str(req_r), str(resp_w), json.dumps(cfg)],
                cwd=self.dir,
                env=_child_env(self.dir, self.token),
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                pass_fds=(req_r, resp_w),
                preexec_fn=lambda: self._preexec(hidden, is_root),
            )
            self.pid = self.proc.pid
            out.close()
            os.close(req_r)
            os.close(resp_w)
        self.deadline = time.monotonic() + STARTUP_S
        ready = self._read_reply("starting up (importing numpy/torch)")
        if ready != {"ready": True}:
            raise SandboxError("the sandbox did not start")
        self.deadline = time.monotonic() + self.budget

    # ---- requests -------------------------------------------------------------------------------
    def request(self, msg: dict[str, Any]) -> Any:
        if self.pid is None:
            self.start()
        assert self.deadline is not None
        try:
            os.write(self._req_w, (wire.dumps(wire.encode(msg)) + "\n").encode())
        except (BrokenPipeError, OSError):
            raise SandboxError(self._death_reason()) from None
        reply = self._read_reply(None)
        if not isinstance(reply, dict):
            raise SandboxError("sent a malformed reply")
        if "error" in reply:
            err = reply["error"] if isinstance(reply["error"], dict) else {}
            kind = str(err.get("kind", "Exception"))
            message, where = str(err.get("message", "")), str(err.get("where", ""))
            raise StudentError(kind, message, where, msg["target"])
        if "ok" not in reply:
            raise SandboxError("sent a malformed reply")
        return reply["ok"]

    def _read_reply(self, phase: str | None) -> Any:
        assert self.deadline is not None
        while b"\n" not in self._buf:
            left = self.deadline - time.monotonic()
            if left <= 0:
                self.close()
                if phase:
                    raise SandboxError(f"timed out {phase}")
                raise SandboxError(f"timed out after {self.budget:g} s (an infinite loop, or far too slow?)")
            ready, _, _ = select.select([self._resp_r], [], [], min(left, 1.0))
            if not ready:
                continue
            chunk = os.read(self._resp_r, 1 << 20)
            if not chunk:
                raise SandboxError(self._death_reason())
            self._buf += chunk
            if len(self._buf) > MAX_RESPONSE:
                self.close()
                raise SandboxError("returned more than 64 MiB of data")
        line, self._buf = self._buf.split(b"\n", 1)
        try:
            return wire.loads(line.decode("utf-8", "replace"))
        except (ValueError, OverflowError, RecursionError) as exc:
            raise SandboxError(f"sent data the grader cannot read ({exc})") from None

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
        try:
            with open(self.out_path, "rb") as f:
                f.seek(0, os.SEEK_END)
                size = f.tell()
                f.seek(max(0, size - OUTPUT_TAIL))
                return f.read().decode("utf-8", "replace")
        except (OSError, AttributeError):
            return ""

    # ---- tear-down ------------------------------------------------------------------------------
    def close(self) -> None:
        if self.pid is not None:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except OSError:
                pass
            self._exit_code(5)  # reap it
            _kill_token_holders(self.token)
            if self.server is not None:
                _kill_token_holders(self.token, session=self.pid)
            for fd in (self._req_w, self._resp_r):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self.pid = None
            self.proc = None
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None


class Submission:
    """What a graded test sees of the student's code: calls that return plain data."""

    def __init__(self, sandbox: Sandbox):
        self._sandbox = sandbox

    def call(self, target: str, *args: Any, **kwargs: Any) -> Any:
        """Run ``submission.<module>.<function>(*args, **kwargs)`` in the child; plain data back."""
        return self._sandbox.request({"op": "call", "target": target, "args": list(args), "kwargs": kwargs})

    def probe(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Run the trusted ``probes.<name>(*args, **kwargs)`` in the child; plain data back."""
        return self._sandbox.request({"op": "probe", "target": name, "args": list(args), "kwargs": kwargs})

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
