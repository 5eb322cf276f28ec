"""Built models kept by what decides them, so that a check and a use share one build (no ROS).

The key is (model name, case, canonical setting values); a setting naming a file adds the
file's size and modification time, so an edited file is built again. Only models that built and
passed ``build_model``'s checks are kept; the least recently used one goes first.
"""

from __future__ import annotations

import json
import math
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping

from balancing_ros.models import BalancingModel

DEFAULT_CAPACITY = 8
_MAX_PATH = 4096

Key = tuple[str, int, str]


def canonical_values(values: Mapping[str, object]) -> dict[str, object]:
    """Setting values as plain JSON values: tuples as lists, a NaN ("from the case") left out."""

    def plain(value: object) -> object:
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, float) and math.isnan(value):
            return None
        return value

    return {k: plain(v) for k, v in sorted(values.items()) if plain(v) is not None}


def _file_stamps(values: Mapping[str, object]) -> list[list[object]]:
    """[path, size, mtime_ns] of each string value that names an existing file."""
    stamps: list[list[object]] = []
    for value in values.values():
        if not isinstance(value, str) or not value or len(value) > _MAX_PATH or "\n" in value:
            continue
        try:
            status = os.stat(value)
        except (OSError, ValueError):
            continue
        stamps.append([value, status.st_size, status.st_mtime_ns])
    return stamps


def cache_key(model_name: str, case: int, values: Mapping[str, object]) -> Key:
    """The key of a model built from these values (see the module's docstring)."""
    text = json.dumps(
        [canonical_values(values), _file_stamps(values)], sort_keys=True, allow_nan=True
    )
    return (model_name, int(case), text)


class ModelCache:
    """A small thread-safe store of built models: ``get(key, build)`` builds once per key."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        self.capacity = capacity
        self.builds = 0
        self._models: OrderedDict[Key, BalancingModel] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Key, build: Callable[[], BalancingModel]) -> BalancingModel:
        """The model kept for key, else ``build()`` kept (an exception keeps nothing)."""
        with self._lock:
            if key in self._models:
                self._models.move_to_end(key)
                return self._models[key]
            model = build()
            self.builds += 1
            self._models[key] = model
            while len(self._models) > self.capacity:
                self._models.popitem(last=False)
            return model

    def clear(self) -> None:
        with self._lock:
            self._models.clear()

    def __len__(self) -> int:
        return len(self._models)


MODEL_CACHE = ModelCache()
"""The process's cache: ``build_model`` uses it unless given another."""
