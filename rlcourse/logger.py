"""Progress bars and ``metrics.json``: the two outputs every experiment has."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm


def progress(total: int, desc: str, *, disable: bool | None = None, unit: str = "it") -> tqdm:
    """A tqdm bar on stderr; ``disable=None`` hides it when stderr is not a terminal and no
    experiment asked for it (learning checks stay quiet)."""
    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=disable, unit=unit, dynamic_ncols=True, leave=False)


def to_jsonable(value: Any) -> Any:
    """numpy and torch values to plain JSON types (NaN and inf become strings)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def write_metrics(out: Path, metrics: dict[str, Any]) -> Path:
    """Write ``out/metrics.json`` (sorted keys, indented) and return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "metrics.json"
    path.write_text(json.dumps(to_jsonable(metrics), indent=2, sort_keys=True) + "\n")
    return path
