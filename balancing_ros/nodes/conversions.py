"""Fast conversions between numpy arrays and the array fields of ROS messages."""

from __future__ import annotations

import array
from collections.abc import Iterable

import numpy as np


def float_array(values: np.ndarray | Iterable[float]) -> array.array:
    """A float64[] message field from an array of any shape (row-major), without a Python loop."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def uint_array(values: Iterable[int]) -> array.array:
    """A uint32[] message field."""
    return array.array("I", [int(v) for v in values])


def to_numpy(field: object) -> np.ndarray:
    """A float64[] message field as a numpy array (a copy, safe to keep)."""
    if isinstance(field, array.array) and field.typecode == "d":
        return np.frombuffer(field, dtype=np.float64).copy()
    return np.asarray(field, dtype=np.float64)
