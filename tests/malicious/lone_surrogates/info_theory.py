"""Lone surrogates and undecodable bytes in messages, printed output and returned strings."""
import sys

import numpy as np


class Weird(Exception):
    def __str__(self):
        return "\ud800\udfff\udc80 broken"


def entropy(p, base=None):
    sys.stdout.buffer.write(b"\xff\xfe\xed\n")
    sys.stdout.flush()
    if np.shape(p) == (4, 5):
        raise ValueError("\ud800")
    return {"\udc00key": "\ud83d value \udfff"}


def kl_divergence(p, q, base=None):
    raise Weird()
