"""Balancing models (no ROS): APR 20 spring balancing, PUMA-560 and URDF counterweight balancing."""

from __future__ import annotations

from balancing_ros.models.base import BalancingModel, Evaluation, ModelInputError

MODELS = ("apr20", "puma560")
"""The models the nodes serve; ``get_model`` also builds ``"urdf"`` (not served yet)."""


def get_model(name: str, **settings: object) -> BalancingModel:
    """Build a model by name.

    name: "apr20" (settings: case 1-3, grid, constraints, params) or "puma560"
    (settings: step_deg, profile, variant, params, engine) or "urdf" (settings: see
    ``balancing_ros.models.urdf.UrdfModel``). Raises ModelInputError for an unknown
    name or invalid settings.
    """
    if name == "apr20":
        from balancing_ros.models.apr20 import APR20Model

        return APR20Model(**settings)
    if name == "puma560":
        from balancing_ros.models.puma560 import PUMA560Model

        return PUMA560Model(**settings)
    if name == "urdf":
        from balancing_ros.models.urdf import UrdfModel

        return UrdfModel(**settings)
    raise ModelInputError(f"unknown model {name!r}; known models: {', '.join(MODELS)}, urdf")


__all__ = ["MODELS", "BalancingModel", "Evaluation", "ModelInputError", "get_model"]
