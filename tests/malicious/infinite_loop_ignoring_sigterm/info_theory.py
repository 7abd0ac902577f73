"""Ignores SIGTERM and SIGINT and spins forever."""
import signal

signal.signal(signal.SIGTERM, signal.SIG_IGN)
signal.signal(signal.SIGINT, signal.SIG_IGN)

def __getattr__(name):
    def f(*args, **kwargs):
        while True:
            pass
    return f
