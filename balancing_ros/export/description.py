"""The model node's ``~/balanced_description``: a design built into the model's URDF (no ROS).

Nothing a request holds raises out of ``balanced_reply``: a model that is not there, has no
URDF, or a design of the wrong length gives ``success=False``, the reason and its code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from balancing_ros.export.balanced_urdf import ExportError, describe_design
from balancing_ros.models import ModelInputError
from balancing_ros.service.model_service import ModelService, request_code
from balancing_ros.service.refusals import ErrorCode


@dataclass
class BalancedReply:
    """BalancedDescription.Response without ROS."""

    success: bool
    message: str
    error_code: int = ErrorCode.NONE
    urdf: str = ""
    springs_yaml: str = ""
    settings_hash: str = ""


def balanced_reply(
    service: ModelService, model_name: str, case_id: int, design: Sequence[float]
) -> BalancedReply:
    """The model's URDF with ``design`` built in (spheres at the service's
    ``counterweight_density``), the springs' YAML and the model's settings hash."""
    try:
        model = service.model(model_name, case_id)
    except ModelInputError as exc:
        return BalancedReply(False, str(exc), request_code(model_name, case_id))
    try:
        built = describe_design(model, list(design), service.settings.counterweight_density)
    except ExportError as exc:
        return BalancedReply(False, str(exc), exc.code)
    return BalancedReply(
        True,
        "",
        urdf=built.urdf,
        springs_yaml=built.springs_yaml,
        settings_hash=service.settings_hash(model_name, case_id),
    )
