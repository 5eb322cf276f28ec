"""Model node: answers batched force/torque evaluations for the APR 20 and PUMA-560 models.

Services: ``~/evaluate`` (balancing_interfaces/srv/EvaluateDesigns) and ``~/describe``
(DescribeModel). Parameters set the models' grid, constraints and fixed parameters; an update
that no model accepts is refused with the reason, and the old value stays.
"""

from __future__ import annotations

import dataclasses
import math
import sys

from balancing_interfaces.srv import DescribeModel, EvaluateDesigns
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from balancing_ros.model_service import (
    EvaluationReply,
    ModelService,
    ModelSettings,
    params_type,
)
from balancing_ros.models import ModelInputError
from balancing_ros.nodes.conversions import float_array, uint_array
from balancing_ros.nodes.runner import StartupError, run_node

NODE_NAME = "balancing_model"


def _descriptor(description: str, **ranges: object) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, **ranges)


class ModelNode(Node):
    """Serves ``~/evaluate`` and ``~/describe`` on whole batches of designs."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        defaults = ModelSettings()
        self.declare_parameter(
            "apr20.grid",
            defaults.apr20_grid,
            _descriptor(
                "APR 20 workspace points: 0 for the paper's 4 corners, n >= 2 for an n x n grid",
                integer_range=[IntegerRange(from_value=0, to_value=201, step=1)],
            ),
        )
        self.declare_parameter(
            "apr20.constraints",
            defaults.apr20_constraints,
            _descriptor("APR 20 constraint set: 'deflection' (spring deflection limits) or 'none'"),
        )
        self.declare_parameter(
            "puma560.step_deg",
            defaults.puma560_step_deg,
            _descriptor(
                "PUMA-560 joint-angle grid step in degrees (20 as in the paper's GA)",
                floating_point_range=[FloatingPointRange(from_value=0.25, to_value=60.0)],
            ),
        )
        self.declare_parameter(
            "puma560.variant",
            defaults.puma560_variant,
            _descriptor("PUMA-560 dynamics: 'exact' or 'koski1990' (literature reproduction)"),
        )
        self.declare_parameter(
            "max_designs",
            defaults.max_designs,
            _descriptor(
                "Largest number of designs accepted in one request",
                integer_range=[IntegerRange(from_value=1, to_value=10_000_000, step=1)],
            ),
        )
        self.declare_parameter(
            "max_load_values",
            defaults.max_load_values,
            _descriptor(
                "Largest number of per-point load values (designs x points x components) per reply",
                integer_range=[IntegerRange(from_value=1, to_value=500_000_000, step=1)],
            ),
        )
        for model_name in ("apr20", "puma560"):
            for field in dataclasses.fields(params_type(model_name)):
                case_default = field.default is None
                self.declare_parameter(
                    f"{model_name}.params.{field.name}",
                    math.nan if case_default else float(field.default),
                    _descriptor(
                        f"{model_name} fixed parameter {field.name} (SI units)"
                        + ("; NaN takes the value of the requested case" if case_default else "")
                    ),
                )
        self._service = ModelService()
        try:
            self._service.configure(self._settings_from({}))
        except ModelInputError as exc:
            raise StartupError(f"invalid model parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_service(EvaluateDesigns, "~/evaluate", self._on_evaluate)
        self.create_service(DescribeModel, "~/describe", self._on_describe)
        self.get_logger().info("serving ~/evaluate and ~/describe")

    def _settings_from(self, pending: dict[str, Parameter]) -> ModelSettings:
        def value(name: str) -> object:
            param = pending.get(name) or self.get_parameter(name)
            return param.value

        params: dict[str, dict[str, float]] = {}
        for model_name in ("apr20", "puma560"):
            params[model_name] = {}
            for f in dataclasses.fields(params_type(model_name)):
                number = float(value(f"{model_name}.params.{f.name}"))
                if not (f.default is None and math.isnan(number)):
                    params[model_name][f.name] = number
        return ModelSettings(
            apr20_grid=int(value("apr20.grid")),
            apr20_constraints=str(value("apr20.constraints")),
            puma560_step_deg=float(value("puma560.step_deg")),
            puma560_variant=str(value("puma560.variant")),
            apr20_params=params["apr20"],
            puma560_params=params["puma560"],
            max_designs=int(value("max_designs")),
            max_load_values=int(value("max_load_values")),
        )

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        pending = {p.name: p for p in params}
        for param in params:
            if param.type_ == ParameterType.PARAMETER_NOT_SET:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot be unset")
        try:
            settings = self._settings_from(pending)
            if settings.apr20_grid == 1:
                raise ModelInputError("apr20.grid must be 0 (corners) or at least 2")
            self._service.configure(settings)
        except (ModelInputError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_evaluate(
        self, request: EvaluateDesigns.Request, response: EvaluateDesigns.Response
    ) -> EvaluateDesigns.Response:
        try:
            reply = self._service.evaluate(
                request.model,
                request.case_id,
                request.n_variables,
                request.designs,
                request.return_loads,
            )
        except Exception as exc:  # the node keeps serving whatever a request holds
            self.get_logger().error(f"evaluate failed: {type(exc).__name__}: {exc}")
            reply = EvaluationReply(False, f"internal error: {type(exc).__name__}: {exc}")
        response.success = reply.success
        response.message = reply.message
        response.n_designs = reply.n_designs
        response.n_objectives = reply.n_objectives
        response.objectives = float_array(reply.objectives)
        response.objective_names = reply.objective_names
        response.violations = float_array(reply.violations)
        response.loads = float_array(reply.loads)
        response.loads_shape = uint_array(reply.loads_shape)
        response.load_names = reply.load_names
        return response

    def _on_describe(
        self, request: DescribeModel.Request, response: DescribeModel.Response
    ) -> DescribeModel.Response:
        reply = self._service.describe(request.model, request.case_id)
        for name, value in dataclasses.asdict(reply).items():
            setattr(response, name, value)
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(ModelNode, args)


if __name__ == "__main__":
    sys.exit(main())
