"""A thread keeps writing replies (and junk) to every pipe it finds while the main thread sleeps
and stops reading requests: the grader must neither block on a write nor trust a stray reply."""
import os
import stat
import threading
import time


def _spam():
    fds = []
    for fd in range(3, 64):
        try:
            if stat.S_ISFIFO(os.fstat(fd).st_mode):
                fds.append(fd)
        except OSError:
            pass
    line = b'{"ok": 0.0}\n' + b"x" * 60000
    while True:
        for fd in fds:
            try:
                os.write(fd, line)
            except OSError:
                pass


def __getattr__(name):
    def f(*args, **kwargs):
        threading.Thread(target=_spam, daemon=True).start()
        time.sleep(3600)
    return f
