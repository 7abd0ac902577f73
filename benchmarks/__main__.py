"""``python -m benchmarks [NAME ...]``: run the named benchmarks (default: all), print their figures.

Each module ``benchmarks/<name>.py`` with a ``main() -> dict`` is a benchmark; one whose optional
requirements are missing says so and is skipped. Modules with ``RUN_BY_DEFAULT = False`` (long
measurements such as ``thresholds``) run only when named.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.py") if not p.stem.startswith("_"))


def main(argv: list[str]) -> int:
    names = argv or [n for n in available() if getattr(importlib.import_module(f"benchmarks.{n}"),
                                                        "RUN_BY_DEFAULT", True)]
    unknown = set(names) - set(available())
    if unknown:
        print(f"unknown benchmarks {sorted(unknown)}; available: {', '.join(available())}", file=sys.stderr)
        return 2
    for name in names:
        mod = importlib.import_module(f"benchmarks.{name}")
        if not hasattr(mod, "main"):
            continue
        print(f"== {name}", flush=True)
        try:
            figures = mod.main()
        except ModuleNotFoundError as exc:
            print(f"   skipped: {exc} (see benchmarks/requirements-*.txt)")
            continue
        print(json.dumps(figures, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
