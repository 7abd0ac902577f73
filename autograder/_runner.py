"""Child side of one graded test: runs in the sandbox, never trusted by the grader.

The grader either starts ``python _runner.py REQ_FD RESP_FD CONFIG_JSON`` with the sandbox as its
working directory, or ``python _runner.py --fork-server CTL_FD CONFIG_JSON`` once per grading run and
has it fork one child per test (``fork_server`` below). The runner pre-imports the trusted libraries,
installs an audit hook (no subprocesses, forks, ctypes loading, sockets or signals to other
processes; reads only from the sandbox, the interpreter and system folders; no writes outside the
sandbox), then answers requests one JSON line at a time::

    {"op": "call", "target": "info_theory.entropy", "args": [...], "kwargs": {...}}
    {"op": "probe", "target": "name", "args": [...], "kwargs": {...}}

with ``{"ok": <plain data>}`` or ``{"error": {"kind": ..., "message": ..., "where": ...}}``.
Only standard library, numpy and ``wire`` (copied beside this file) are imported before the hook.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
import traceback

WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
BLOCKED_EVENTS = {
    "os.system": "running shell commands",
    "os.exec": "exec",
    "os.posix_spawn": "spawning processes",
    "os.spawn": "spawning processes",
    "os.fork": "fork",
    "os.forkpty": "fork",
    "subprocess.Popen": "spawning processes",
    "pty.spawn": "spawning processes",
    "os.kill": "sending signals",
    "os.killpg": "sending signals",
    "signal.pthread_kill": "sending signals",
    "ctypes.dlopen": "loading native libraries",
    "ctypes.dlsym": "native symbols",
    "ctypes.dlsym/handle": "native symbols",
    "ctypes.cdata": "raw memory access",
    "ctypes.cdata/buffer": "raw memory access",
    "ctypes.call_function": "native calls",
    "socket.__new__": "sockets",
    "socket.connect": "sockets",
    "socket.bind": "sockets",
    "socket.getaddrinfo": "sockets",
    "resource.setrlimit": "changing resource limits",
    "resource.prlimit": "changing resource limits",
    "os.symlink": "symbolic links",
    "os.link": "hard links",
    "os.chroot": "chroot",
    "sys.remote_exec": "remote exec",
}
PATH_EVENTS = {
    "os.remove",
    "os.rename",
    "os.rmdir",
    "os.mkdir",
    "os.chmod",
    "os.chown",
    "os.truncate",
    "os.utime",
    "os.chflags",
    "os.lchflags",
    "os.setxattr",
    "os.removexattr",
    "shutil.rmtree",
    "shutil.copyfile",
    "shutil.copytree",
    "shutil.move",
    "os.mkfifo",
    "os.mknod",
}
SYSTEM_READ_ROOTS = ("/usr", "/lib", "/lib32", "/lib64", "/bin", "/sbin", "/etc", "/dev", "/sys", "/proc")
READ_EVENTS = {"os.listdir", "os.scandir", "glob.glob", "os.walk"}


def _install_hook(sandbox: str, deny_roots: list[str], allow_roots: list[str]) -> None:
    realpath = os.path.realpath
    sep = os.sep
    pid = str(os.getpid())

    def under(path: str, root: str) -> bool:
        return path == root or path.startswith(root.rstrip(sep) + sep)

    def norm(p) -> str | None:
        if isinstance(p, int):
            return None
        if isinstance(p, bytes):
            p = p.decode("utf-8", "surrogateescape")
        try:
            p = os.fspath(p)
        except TypeError:
            return None
        return realpath(p)

    # reads: only the sandbox, the interpreter and its packages, this runner's folder, and the system
    # folders libraries read (so no other copy of the course on the machine, no home or work folders)
    here = realpath(os.path.dirname(os.path.abspath(__file__)))
    allowed = [sandbox, here, *allow_roots, *SYSTEM_READ_ROOTS]
    trusted = [sandbox, here, *allow_roots]

    def readable(path: str) -> bool:
        if path.startswith("/proc/"):
            part = path.split("/")[2]
            if part.isdigit() and part != pid:
                return False
        if not any(under(path, a) for a in allowed):
            return False
        return any(under(path, t) for t in trusted) or not any(under(path, d) for d in deny_roots)

    def writable(path: str) -> bool:
        return under(path, sandbox) or path in ("/dev/null",)

    def deny(what: str):
        raise PermissionError(f"sandbox: {what} is not allowed while grading")

    def hook(event: str, args: tuple) -> None:
        if event in BLOCKED_EVENTS:
            deny(BLOCKED_EVENTS[event])
        if event == "open":
            path = norm(args[0])
            if path is None:
                return
            mode = args[1] if len(args) > 1 else "r"
            flags = args[2] if len(args) > 2 else 0
            writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                isinstance(flags, int) and flags & WRITE_FLAGS
            )
            if writing and not writable(path):
                deny(f"writing {path}")
            if not readable(path):
                deny(f"reading {path}")
        elif event in PATH_EVENTS:
            for a in args[:2]:
                path = norm(a) if isinstance(a, (str, bytes, os.PathLike)) else None
                if path is not None and not writable(path):
                    deny(f"{event} on {path}")
        elif event in READ_EVENTS:
            path = norm(args[0]) if args and isinstance(args[0], (str, bytes, os.PathLike)) else None
            if path is not None and not readable(path):
                deny(f"listing {path}")
        elif event == "import":
            top = str(args[0]).split(".")[0]
            if top in ("solutions", "autograder", "tests", "assignments"):
                raise ImportError(f"sandbox: '{top}' is not importable while grading")

    sys.addaudithook(hook)


def _where(tb) -> str:
    """The innermost frame of the traceback that lies in the submission."""
    frames = [f for f in traceback.extract_tb(tb) if f"{os.sep}submission{os.sep}" in f.filename]
    if not frames:
        return ""
    f = frames[-1]
    return f"{os.path.basename(f.filename)}, line {f.lineno}, in {f.name}"


def _error(exc: BaseException) -> dict:
    kind = type(exc).__name__
    try:
        message = str(exc)
    except BaseException:  # noqa: BLE001  (a student's __str__ can raise anything)
        message = "<exception message could not be read>"
    if isinstance(exc, SystemExit):
        message = f"your code called sys.exit({exc.code!r})"
    return {"kind": kind, "message": message[:2000], "where": _where(exc.__traceback__)}


def hide_repository(sandbox: str, hidden: list[str]) -> None:
    """(Root only, before any student code.) A private mount namespace in which the repository's
    secrets are covered by empty read-only mounts and everything but the sandbox is read-only."""
    import ctypes  # noqa: PLC0415
    import ctypes.util  # noqa: PLC0415

    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    CLONE_NEWNS, MS_RDONLY, MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 0x20000, 1, 32, 4096, 16384, 1 << 18
    if libc.unshare(CLONE_NEWNS) != 0:
        return
    libc.mount(b"none", b"/", None, MS_REC | MS_PRIVATE, None)
    for d in hidden:
        if os.path.isdir(d):
            libc.mount(b"tmpfs", d.encode(), b"tmpfs", MS_RDONLY, b"size=4k,mode=0555")
    sb = sandbox.encode()
    libc.mount(sb, sb, None, MS_BIND, None)
    for mnt in (b"/", b"/tmp", b"/dev/shm"):
        if os.path.ismount(mnt):
            libc.mount(b"none", mnt, None, MS_BIND | MS_REMOUNT | MS_RDONLY, None)


def set_limits(limits: dict) -> None:
    import resource  # noqa: PLC0415

    for name, value in limits.items():
        resource.setrlimit(getattr(resource, name), (value, value))


def preimport(names: list[str]) -> None:
    for name in names:
        importlib.import_module(name)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def serve(req_fd: int, resp_fd: int, cfg: dict, sandbox: str) -> None:
    """Answer the grader's requests until it closes the pipe (student code runs only in here)."""
    sys.path[:] = [sandbox] + [p for p in sys.path if p and os.path.realpath(p) != sandbox]
    import wire  # noqa: PLC0415  (a trusted copy beside this file)

    _install_hook(sandbox, cfg["deny_roots"], cfg["allow_roots"])
    write = os.write
    read_buf = b""

    def send(obj) -> None:
        try:
            data = wire.dumps(obj)
        except (TypeError, ValueError) as exc:
            data = wire.dumps({"error": {"kind": "WireError", "message": str(exc), "where": ""}})
        payload = (data + "\n").encode()
        while payload:
            n = write(resp_fd, payload)
            payload = payload[n:]

    send({"ready": True})  # the grader's clock for the test starts now, after the imports
    while True:
        while b"\n" not in read_buf:
            chunk = os.read(req_fd, 1 << 16)
            if not chunk:
                return
            read_buf += chunk
        line, read_buf = read_buf.split(b"\n", 1)
        req = wire.loads(line.decode())
        try:
            if req["op"] == "probe":
                fn = getattr(importlib.import_module("_probes"), req["target"])
            else:
                module, _, attr = req["target"].rpartition(".")
                fn = getattr(importlib.import_module("submission." + module), attr)
            result = fn(*req.get("args", []), **req.get("kwargs", {}))
            encoded = wire.encode(result)
        except BaseException as exc:  # noqa: BLE001  (SystemExit and KeyboardInterrupt included)
            send({"error": _error(exc)})
            continue
        send({"ok": encoded})


def _child(msg: dict, r: int, w: int) -> None:
    """In a freshly forked child of the fork server: become the test's sandboxed process."""
    os.setsid()
    sandbox = msg["sandbox"]
    os.chdir(sandbox)
    out = os.open(os.path.join(sandbox, "output.log"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(out, 1)
    os.dup2(out, 2)
    os.close(out)
    os.environ.update(msg["env"])
    set_limits(msg["limits"])
    if msg["is_root"]:
        hide_repository(sandbox, msg["hidden"])
    serve(r, w, msg, sandbox)


def fork_server(ctl_fd: int, cfg: dict) -> None:
    """Pre-import the heavy libraries once, then fork one child per graded test on request.

    Requests and replies are JSON lines on a Unix socket; a ``fork`` reply carries the grader's ends
    of the child's two pipes as passed file descriptors. Student code never runs in this process.
    """
    import socket  # noqa: PLC0415

    preimport(cfg.get("preimport", []))
    sock = socket.socket(fileno=ctl_fd)
    buf = b""
    while True:
        while b"\n" not in buf:
            chunk = sock.recv(1 << 16)
            if not chunk:
                return
            buf += chunk
        line, buf = buf.split(b"\n", 1)
        msg = json.loads(line)
        if msg["op"] == "fork":
            r1, w1 = os.pipe()
            r2, w2 = os.pipe()
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                try:
                    sock.close()
                    os.close(w1)
                    os.close(r2)
                    _child(msg, r1, w2)
                finally:
                    os._exit(0)
            os.close(r1)
            os.close(w2)
            socket.send_fds(sock, [(json.dumps({"pid": pid}) + "\n").encode()], [w1, r2])
            os.close(w1)
            os.close(r2)
        elif msg["op"] == "wait":
            status = None
            for _ in range(int(msg.get("timeout", 5) / 0.02)):
                try:
                    done, st = os.waitpid(msg["pid"], os.WNOHANG)
                except ChildProcessError:
                    break
                if done:
                    status = os.waitstatus_to_exitcode(st)
                    break
                time.sleep(0.02)
            sock.sendall((json.dumps({"status": status}) + "\n").encode())


def main() -> None:
    if sys.argv[1] == "--fork-server":
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        fork_server(int(sys.argv[2]), json.loads(sys.argv[3]))
        return
    req_fd, resp_fd = int(sys.argv[1]), int(sys.argv[2])
    cfg = json.loads(sys.argv[3])
    sandbox = os.path.realpath(os.getcwd())
    sys.path.insert(0, sandbox)
    preimport(cfg.get("preimport", []))
    serve(req_fd, resp_fd, cfg, sandbox)


if __name__ == "__main__":
    main()
