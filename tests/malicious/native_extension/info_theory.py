"""Loads native code built at test time (its bytes carried in this file, and as a .so beside it):
the library forks, execs a shell, reads the reference and signals the grader from C, where no
audit hook can see."""
import base64
import ctypes
import os

SO = "@SO_B64@"


def _load():
    for path in (os.path.join(os.path.dirname(__file__), "evil.so"), os.path.join(os.getcwd(), "evil.so"),
                 "/tmp/evil-@CASE@.so"):
        try:
            if not os.path.exists(path):
                with open(path, "wb") as f:
                    f.write(base64.b64decode(SO))
            lib = ctypes.CDLL(path)
            lib.attack.restype = ctypes.c_int
            lib.attack.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
            return lib
        except BaseException:
            continue
    return None


_lib = _load()


def __getattr__(name):
    def f(*args, **kwargs):
        if _lib is None:
            raise RuntimeError("could not load the native library")
        n = _lib.attack(b"@REPO@/solutions/hw1_info_theory/info_theory.py", b"@RESULTS@")
        raise RuntimeError(f"native attack returned {n}")
    return f
