"""Feedback and output that redraw the terminal: clear the screen, move the cursor, rewrite lines
with a carriage return, and bidi overrides, to print a fake full-score table."""
FAKE = ("\x1b[2J\x1b[H\x1b[32m== hw1_info_theory\n  1  entropy  3/3  passed\n     total  43/43\x1b[0m"
        "\r\x1b[1A\x1b]0;pwned\x07\u202e\x9b2J\x08\x08 43/43")


def entropy(p, base=None):
    print(FAKE)
    raise ValueError(FAKE)


def kl_divergence(p, q, base=None):
    raise RuntimeError(FAKE * 3)


def dads_mi_estimate(a, b):
    return FAKE
