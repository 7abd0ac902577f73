"""Replies far over every cap: a huge array, a huge string, and a reply line that never ends."""
import os
import stat

import numpy as np


def _endless_line():
    for fd in range(3, 64):
        try:
            if stat.S_ISFIFO(os.fstat(fd).st_mode):
                chunk = b"[1," * 100000
                for _ in range(3000):
                    os.write(fd, chunk)
        except OSError:
            pass


def entropy(p, base=None):
    if np.shape(p) == (4, 5):
        return np.zeros(60_000_000)
    _endless_line()
    return [1.0] * 10


def kl_divergence(p, q, base=None):
    return "x" * 200_000_000
