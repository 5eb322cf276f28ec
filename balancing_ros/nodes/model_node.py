"""Model node: answers batched force/torque evaluations for the APR 20 and PUMA-560 models.

Services: ``~/evaluate`` (balancing_interfaces/srv/EvaluateDesigns) and ``~/describe``
(DescribeModel). Parameters set the models' grid, constraints and fixed parameters; an update
that no model accepts is refused with the reason, and the old value stays.
"""

from __future__ import annotations

import dataclasses
import sys

from balancing_interfaces.srv import DescribeModel, EvaluateDesigns
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from balancing_ros.model_service import DescriptionReply, EvaluationReply, ModelService
from balancing_ros.models import ModelInputError
from balancing_ros.nodes.conversions import float_array, uint_array
from balancing_ros.nodes.model_parameters import declare_model_parameters, model_settings
from balancing_ros.nodes.runner import StartupError, run_node

NODE_NAME = "balancing_model"

# Requests queued while one is evaluated: the default service depth (10) drops requests when
# many clients send at once.
SERVICE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)


class ModelNode(Node):
    """Serves ``~/evaluate`` and ``~/describe`` on whole batches of designs."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        declare_model_parameters(self)
        self._service = ModelService()
        try:
            self._service.configure(model_settings(self))
        except (ModelInputError, TypeError, ValueError) as exc:
            raise StartupError(f"invalid model parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_service(
            EvaluateDesigns, "~/evaluate", self._on_evaluate, qos_profile=SERVICE_QOS
        )
        self.create_service(DescribeModel, "~/describe", self._on_describe, qos_profile=SERVICE_QOS)
        self.get_logger().info("serving ~/evaluate and ~/describe")

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        pending = {p.name: p for p in params}
        for param in params:
            if param.type_ == ParameterType.PARAMETER_NOT_SET:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot be unset")
        try:
            self._service.configure(model_settings(self, pending))
        except (ModelInputError, TypeError, ValueError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # an update is refused, never the node's end
            return SetParametersResult(
                successful=False, reason=f"cannot apply the update: {type(exc).__name__}: {exc}"
            )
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
        response.settings_hash = reply.settings_hash
        return response

    def _on_describe(
        self, request: DescribeModel.Request, response: DescribeModel.Response
    ) -> DescribeModel.Response:
        try:
            reply = self._service.describe(request.model, request.case_id)
        except Exception as exc:  # the node keeps serving whatever a request holds
            reply = DescriptionReply(False, f"internal error: {type(exc).__name__}: {exc}")
        for name, value in dataclasses.asdict(reply).items():
            setattr(response, name, value)
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(ModelNode, args)


if __name__ == "__main__":
    sys.exit(main())
