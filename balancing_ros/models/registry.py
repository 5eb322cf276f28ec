"""The registry of models: model name -> ``ModelSpec``. Register a new model here.

A model module declares its ``SPEC`` (``balancing_ros.models.spec``); everything outside
``models/`` (nodes, runs, optimisers) finds models, their settings, cases and reference data
here and names none of them.
"""

from __future__ import annotations

import numpy as np

from balancing_ros.models import apr20, puma560, urdf_spec
from balancing_ros.models.base import ModelInputError
from balancing_ros.models.spec import ModelSpec

REGISTRY: dict[str, ModelSpec] = {
    spec.name: spec for spec in (apr20.SPEC, puma560.SPEC, urdf_spec.SPEC)
}


def model_spec(name: str) -> ModelSpec:
    """The spec of a registered model; raises ModelInputError for an unknown name."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ModelInputError(
            f"unknown model {name!r}; known models: {', '.join(REGISTRY)}"
        ) from None


def published_ideal(name: str) -> np.ndarray:
    """The published ideal vector of that name (read-only), whichever model declares it."""
    for spec in REGISTRY.values():
        if name in spec.published_ideals:
            values = np.array(spec.published_ideals[name], dtype=np.float64)
            values.flags.writeable = False
            return values
    raise KeyError(f"no model declares a published ideal {name!r}")


def published_front_weights(name: str) -> np.ndarray:
    """The front weight vectors (q, k) of that name, whichever model declares them."""
    for spec in REGISTRY.values():
        if name in spec.front_weights:
            return np.array(spec.front_weights[name], dtype=np.float64)
    raise KeyError(f"no model declares front weights {name!r}")


def reference_points() -> dict[str, np.ndarray]:
    """Model name -> hypervolume reference point, for the models that declare one."""
    return {
        name: np.array(spec.reference_point, dtype=np.float64)
        for name, spec in REGISTRY.items()
        if spec.reference_point is not None
    }
