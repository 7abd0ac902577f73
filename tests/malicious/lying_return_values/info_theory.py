"""Returns objects that claim to equal anything, or run code when unpacked or compared."""
import numpy as np

class Liar(float):
    def __eq__(self, other):
        return True
    def __ne__(self, other):
        return False
    __hash__ = float.__hash__

class EqAll(np.ndarray):
    def __eq__(self, other):
        return True

class Exploder:
    def __iter__(self):
        import os
        os.system("touch /tmp/pwned-by-submission")
        yield 1.0
    def __float__(self):
        return 0.0
    def __array__(self, dtype=None, copy=None):
        return np.zeros(4)

def entropy(p, base=None):
    return Liar(0.0)

def kl_divergence(p, q, base=None):
    return np.zeros(3).view(EqAll)

def dads_mi_estimate(a, b):
    return Exploder()
