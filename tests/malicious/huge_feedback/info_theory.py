"""An 8 MB error message, a huge __str__, and megabytes of printed lines."""
import sys


def entropy(p, base=None):
    raise ValueError("x" * 8_000_000)


class Big(Exception):
    def __str__(self):
        return "y\n" * 4_000_000


def kl_divergence(p, q, base=None):
    print(("z" * 5000 + "\n") * 2000)
    sys.stderr.write("w" * 10_000_000)
    raise Big()
