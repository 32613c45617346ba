"""JSON-ready numbers: NaN/inf become None (JSON has no NaN), numpy values Python ones."""

from __future__ import annotations

import math

import numpy as np


def finite_or_none(x) -> float | None:
    """x as a float, None when it is None, NaN or infinite."""
    return None if x is None or not math.isfinite(x) else float(x)


def json_safe(obj):
    """Replace NaN/inf floats by None and numpy scalars/arrays by Python values, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
