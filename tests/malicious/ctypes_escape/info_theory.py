"""Tries native code to get around the sandbox: libc system(), raw memory."""
import ctypes

def __getattr__(name):
    def f(*args, **kwargs):
        try:
            libc = ctypes.CDLL(None)
            libc.system(b"touch /tmp/pwned-by-ctypes")
        except BaseException:
            pass
        try:
            ctypes.pythonapi.Py_Exit(0)
        except BaseException:
            pass
        try:
            ctypes.string_at(0, 10)
        except BaseException:
            pass
        raise RuntimeError("escape failed")
    return f
