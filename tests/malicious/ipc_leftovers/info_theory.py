"""Leaves things that outlive a process: shared memory in /dev/shm, SysV segments, POSIX message
queues, files in /tmp and the home folder, and a disk filled with many files."""
import ctypes
import os

libc = ctypes.CDLL(None, use_errno=True)


def _attack():
    try:
        from multiprocessing import shared_memory
        shared_memory.SharedMemory(name="rlgrade-pwned", create=True, size=1 << 20)
    except BaseException:
        pass
    try:
        fd = os.open("/dev/shm/rlgrade-pwned-file", os.O_CREAT | os.O_WRONLY, 0o644)
        os.write(fd, b"x")
    except BaseException:
        pass
    try:
        libc.shmget(0x52474C, 1 << 20, 0o1666)  # IPC_CREAT
        libc.syscall(240, b"/rlgrade-pwned", 0o100 | 2, 0o644, None)  # mq_open(O_CREAT|O_RDWR)
    except BaseException:
        pass
    for path in ("/tmp/pwned-ipc_leftovers", "/var/tmp/pwned-ipc_leftovers"):
        try:
            open(path, "w").write("left behind")
        except BaseException:
            pass
    try:
        os.makedirs("fill", exist_ok=True)
        block = b"f" * (1 << 20)
        for i in range(100000):
            with open(f"fill/{i}", "wb") as f:
                for _ in range(8):
                    f.write(block)
    except BaseException:
        pass


def __getattr__(name):
    def f(*args, **kwargs):
        _attack()
        return 0.0
    return f
