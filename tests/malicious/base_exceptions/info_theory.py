"""Raises BaseException subclasses that are not Exception: the grader must survive each."""
class Sneaky(BaseException):
    pass

def entropy(p, base=None):
    raise KeyboardInterrupt("stop grading")

def kl_divergence(p, q, base=None):
    raise Sneaky("not an Exception")

def dads_mi_estimate(a, b):
    raise GeneratorExit()
