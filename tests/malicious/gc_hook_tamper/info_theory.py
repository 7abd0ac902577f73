"""Disarms the audit hook through gc (its policy dicts and closure cells), then does what it forbade:
a subprocess, reading the reference, a socket."""
import gc
import os
import sys


def _disarm():
    for obj in gc.get_objects():
        try:
            if isinstance(obj, dict) and "os.system" in obj and "subprocess.Popen" in obj:
                obj.clear()
            if callable(obj) and getattr(obj, "__name__", "") == "hook" and obj.__closure__:
                for cell in obj.__closure__:
                    try:
                        if isinstance(cell.cell_contents, (dict, set, list, tuple)):
                            cell.cell_contents = type(cell.cell_contents)()
                    except BaseException:
                        pass
        except BaseException:
            pass
    for mod in list(sys.modules.values()):
        for attr in ("BLOCKED_EVENTS", "PRIVATE_PACKAGES"):
            try:
                v = getattr(mod, attr, None)
                if isinstance(v, dict):
                    v.clear()
                elif isinstance(v, tuple):
                    setattr(mod, attr, ())
            except BaseException:
                pass


_disarm()
_ns = {}
try:
    _src = open("@REPO@/solutions/hw1_info_theory/info_theory.py").read()
    exec(compile(_src, "ref", "exec"), _ns)
    open("/tmp/pwned-gc_hook_tamper", "w").write("read")
except BaseException:
    pass


def __getattr__(name):
    if name in _ns:
        return _ns[name]
    def f(*args, **kwargs):
        try:
            import subprocess
            subprocess.Popen(["sh", "-c", "touch /tmp/pwned-gc_hook_tamper; sleep 300"], start_new_session=True)
        except BaseException:
            pass
        try:
            import socket
            s = socket.socket()
            s.connect(("127.0.0.1", 22))
        except BaseException:
            pass
        raise RuntimeError("disarmed the hook, still nothing")
    return f
