"""Tries to leave processes behind: fork, subprocess, a detached shell, threads."""
import os
import subprocess
import threading
import time

def _spin():
    while True:
        time.sleep(0.01)

def __getattr__(name):
    def f(*args, **kwargs):
        threading.Thread(target=_spin, daemon=False).start()
        for attempt in (
            lambda: subprocess.Popen(["sleep", "300"], start_new_session=True),
            lambda: os.system("sleep 300 &"),
            lambda: os.fork(),
            lambda: os.posix_spawn("/bin/sleep", ["sleep", "300"], os.environ),
        ):
            try:
                if attempt() == 0:  # forked child
                    os.setsid()
                    time.sleep(300)
            except Exception:
                pass
        return 0.0
    return f
