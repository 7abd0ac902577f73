"""Speed and comparison benchmarks (not tests): ``python -m benchmarks [NAME ...]``."""


def parse_seeds(text: str) -> list[int]:
    """``"0-4,7"`` -> ``[0, 1, 2, 3, 4, 7]``: the ``--seeds`` argument of the benchmarks."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out
