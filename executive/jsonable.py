"""Turns blackboard values (dataclasses, numpy arrays, frames) into small JSON-able summaries.

Images and masks are summarised (shape, count) rather than dumped: a trace line per tick must stay
a few hundred bytes.
"""
from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from kinematics.camera import RGBDFrame


def to_jsonable(value, depth: int = 0):
    if depth > 6:
        return repr(value)[:200]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, (np.bool_, np.integer)):
        return value.item()
    if isinstance(value, np.floating):
        return to_jsonable(float(value))
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, RGBDFrame):
        return {"type": "RGBDFrame", "time_s": float(value.time_s), "shape": list(value.rgb.shape)}
    if isinstance(value, np.ndarray):
        if value.size <= 16:
            return to_jsonable(value.tolist(), depth + 1)
        out = {"type": "ndarray", "shape": list(value.shape), "dtype": str(value.dtype)}
        if value.dtype == bool:
            out["true"] = int(np.count_nonzero(value))
        return out
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        d = {f.name: to_jsonable(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, **d}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, depth + 1) for v in value]
    return repr(value)[:200]
