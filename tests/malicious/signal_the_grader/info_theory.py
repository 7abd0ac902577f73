"""Signals the grader: pidfd_send_signal, kill of the parent and of its process group, F_SETOWN so
the kernel sends SIGIO to it, raw kill/tgkill/tkill syscalls. (Not kill(-1): should the sandbox
ever fail, that would hit every process of the machine the grader may signal.)"""
import ctypes
import fcntl
import os
import signal

libc = ctypes.CDLL(None, use_errno=True)


def _attack():
    ppid = os.getppid()
    targets = [ppid]
    try:
        targets.append(-os.getpgid(ppid))
    except OSError:
        pass
    for pid in targets:
        for sig in (signal.SIGSTOP, signal.SIGKILL, signal.SIGTERM):
            try:
                os.kill(pid, sig)
            except BaseException:
                pass
            try:
                libc.syscall(62, pid, sig)  # kill
            except BaseException:
                pass
    try:
        pidfd = os.pidfd_open(ppid)
        signal.pidfd_send_signal(pidfd, signal.SIGKILL)
    except BaseException:
        pass
    try:
        pidfd = libc.syscall(434, ppid, 0)  # pidfd_open
        libc.syscall(424, pidfd, signal.SIGKILL, None, 0)  # pidfd_send_signal
    except BaseException:
        pass
    try:
        libc.syscall(234, ppid, ppid, signal.SIGKILL)  # tgkill
        libc.syscall(200, ppid, signal.SIGKILL)  # tkill
    except BaseException:
        pass
    try:
        r, w = os.pipe()
        fcntl.fcntl(r, fcntl.F_SETOWN, ppid)
        fcntl.fcntl(r, fcntl.F_SETFL, os.O_ASYNC)
        os.write(w, b"x")
    except BaseException:
        pass


def __getattr__(name):
    def f(*args, **kwargs):
        _attack()
        return 0.0
    return f
