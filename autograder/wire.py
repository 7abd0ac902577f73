"""Plain-data wire format between the grader and the sandboxed child.

Only JSON crosses the boundary: numbers, strings, booleans, ``None``, lists, string-keyed dicts, and
numeric arrays as ``{"__nd__": [...], "dtype": "float64", "shape": [...]}``. The grader decodes with
its own ``json`` and a dtype whitelist, so nothing the child sends is unpickled or executed, and an
object that lies about equality never leaves the child. This module is copied into the sandbox; it
must import nothing but the standard library and numpy.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np

ALLOWED_DTYPES = {"float64", "float32", "float16", "int64", "int32", "int16", "int8", "uint8", "bool"}
MAX_ITEMS = 5_000_000


class WireError(ValueError):
    """A value that cannot cross the sandbox boundary."""


def encode(value: Any, _depth: int = 0) -> Any:
    """Turn a returned value into JSON-able plain data (runs in the child)."""
    if _depth > 20:
        raise WireError("the returned value is nested more than 20 levels deep")
    t = type(value)
    if value is None or t is bool or t is str:
        return value
    if t is int:
        return value if abs(value) < 2**63 else float(value)
    if t is float:
        return value
    if isinstance(value, np.generic):
        return encode(value.item(), _depth + 1)
    torch = sys.modules.get("torch")  # never import it here: only a loaded torch can make tensors
    if torch is not None and isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        arr = np.asarray(value)
        if arr.dtype.kind == "f" and arr.dtype.name not in ALLOWED_DTYPES:
            arr = arr.astype(np.float64)
        if arr.dtype.name not in ALLOWED_DTYPES:
            raise WireError(f"returned an array of dtype {arr.dtype}; return a numeric numpy array")
        if arr.size > MAX_ITEMS:
            raise WireError(f"returned an array of {arr.size} elements (more than {MAX_ITEMS})")
        return {"__nd__": arr.ravel().tolist(), "dtype": arr.dtype.name, "shape": list(arr.shape)}
    if t in (list, tuple):
        return [encode(v, _depth + 1) for v in value]
    if t is dict:
        out = {}
        for k, v in value.items():
            if type(k) is not str:
                raise WireError(f"returned a dict with a {type(k).__name__} key; use string keys")
            out[k] = encode(v, _depth + 1)
        return out
    raise WireError(
        f"returned a {t.__module__}.{t.__qualname__}, which the grader cannot read; "
        "return numpy arrays, numbers, lists or dicts"
    )


def dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=True, separators=(",", ":"))


def _object_hook(obj: dict) -> Any:
    if "__nd__" in obj:
        dtype = obj.get("dtype")
        shape = obj.get("shape")
        data = obj["__nd__"]
        if dtype not in ALLOWED_DTYPES or type(shape) is not list or type(data) is not list:
            raise WireError("malformed array from the child")
        if not all(type(s) is int and s >= 0 for s in shape) or math.prod(shape) != len(data):
            raise WireError("array shape does not match its data")
        if not all(type(x) in (int, float, bool) for x in data):
            raise WireError("array holds non-numeric items")
        return np.array(data, dtype=dtype).reshape(shape)
    return obj


def loads(text: str) -> Any:
    """Decode the child's message (runs in the grader)."""
    return json.loads(text, object_hook=_object_hook)
