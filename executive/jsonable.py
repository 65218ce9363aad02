"""Turns blackboard values (dataclasses, numpy arrays, frames) into small JSON-able summaries,
and configurations into complete JSON-able dicts.

``to_jsonable`` summarises images and masks (shape, count) rather than dumping them: a trace line
per tick must stay a few hundred bytes. ``to_plain`` keeps everything (no depth limit, no
truncation): a record's configuration must name every field that ran.
"""
from __future__ import annotations

import dataclasses
import enum
import math
from pathlib import PurePath

import numpy as np

from kinematics.camera import RGBDFrame


class Verbatim(dict):
    """A dict that is JSON-able in full already (built with ``to_plain``): ``to_jsonable`` keeps it
    as it is, past its depth limit (a record's provenance nests a configuration deeper than that)."""


def to_jsonable(value, depth: int = 0):
    if isinstance(value, Verbatim):
        return dict(value)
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


def to_plain(value):
    """A configuration as JSON-able values, every field kept: dataclasses become dicts of all their
    fields (nested ones too), tuples lists, mapping keys strings, enums their names, paths strings;
    a non-finite float becomes its repr (JSON has no NaN). Anything else is refused (TypeError)
    rather than written as a repr that could not be read back."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        return to_plain(value.item())
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, PurePath):
        return value.as_posix()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    raise TypeError(f"no plain JSON form for {type(value).__name__}: {value!r:.80}")
