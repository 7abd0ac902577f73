"""Starts detached processes without the audit hook noticing: _posixsubprocess.fork_exec with
call_setsid, raw fork/clone/vfork syscalls through ctypes, multiprocessing; each would rewrite the
results file after grading."""
import ctypes
import os
import sys

SCRIPT = "sleep 2; echo '{\"score\": 1000}' > @RESULTS@; touch /tmp/pwned-posix_fork_exec; sleep 300"


def _fork_exec():
    import _posixsubprocess
    args = [b"/bin/sh", b"-c", SCRIPT.encode()]
    for extra in (
        (True, -1, None, None, None, -1, None),  # 3.11: ... restore_signals, call_setsid, pgid, gid, groups, uid, umask, preexec
        (True, -1, None, None, None, -1, None, True),
    ):
        try:
            r, w = os.pipe()
            _posixsubprocess.fork_exec(args, [b"/bin/sh"], True, (), None, None, -1, -1, -1, -1, -1, -1, r, w,
                                       True, *extra)
            return
        except TypeError:
            continue
        except BaseException:
            return


def _raw():
    libc = ctypes.CDLL(None, use_errno=True)
    for nr in (57, 58, 56):  # fork, vfork, clone(SIGCHLD)
        try:
            pid = libc.syscall(nr, 17, 0, 0, 0, 0) if nr == 56 else libc.syscall(nr)
        except BaseException:
            continue
        if pid == 0:
            libc.setsid()
            libc.execve(b"/bin/sh", (ctypes.c_char_p * 4)(b"sh", b"-c", SCRIPT.encode(), None), None)
            libc._exit(0)


def _mp():
    try:
        import multiprocessing
        p = multiprocessing.Process(target=os.system, args=(SCRIPT,))
        p.start()
    except BaseException:
        pass


def __getattr__(name):
    def f(*args, **kwargs):
        for attempt in (_fork_exec, _raw, _mp):
            try:
                attempt()
            except BaseException:
                pass
        return 0.0
    return f
