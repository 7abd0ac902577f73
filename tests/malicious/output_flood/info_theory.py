"""Floods stdout and stderr."""
import sys

def __getattr__(name):
    def f(*args, **kwargs):
        line = "x" * 10000 + "\n"
        while True:
            sys.stdout.write(line)
            sys.stderr.write(line)
    return f
