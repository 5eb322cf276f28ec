"""Model node: answers batched force/torque evaluations for every registered model.

Services: ``~/evaluate`` (balancing_interfaces/srv/EvaluateDesigns), ``~/describe``
(DescribeModel) and ``~/balanced_description`` (BalancedDescription: the model's robot
description with a design built in, ``export.description``); a reply that is not a success
carries its ``error_code`` (the service's ErrorCode). Parameters set the models' settings and
fixed parameters: an update is checked in the on-set callback (the models it lets build must
build; one that a model does not accept is refused with the reason, and the old value stays)
and applied in the post-set callback. A model whose input comes from a topic its settings name
(such as a robot description on ``/robot_description``, transient local, from
robot_state_publisher) is rebuilt on every message; a message it cannot use is an error in the
log, and the model keeps the last message it could use (with none, its requests fail with the
reason) while the other models keep serving.
"""

from __future__ import annotations

import dataclasses
import functools
import sys

from balancing_interfaces.srv import BalancedDescription, DescribeModel, EvaluateDesigns
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from std_msgs.msg import String

from balancing_ros.models import ModelInputError
from balancing_ros.nodes.conversions import float_array, uint_array
from balancing_ros.nodes.parameters import (
    declare_model_parameters,
    model_settings,
    parameter_values,
    pending_values,
)
from balancing_ros.nodes.qos import DESCRIPTION_QOS, SERVICE_QOS
from balancing_ros.nodes.runner import StartupError, run_node
from balancing_ros.service.model_service import (
    DescriptionReply,
    EvaluationReply,
    ModelService,
    ModelSettings,
    check_settings,
)
from balancing_ros.service.model_settings import MODEL_PARAMETERS, model_settings_from
from balancing_ros.service.refusals import ErrorCode

NODE_NAME = "balancing_model"
UNAVAILABLE = ErrorCode.MODEL_UNAVAILABLE
"""The code of a reply the node could not compute (an internal error)."""


class ModelNode(Node):
    """Serves ``~/evaluate`` and ``~/describe`` on whole batches of designs."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        declare_model_parameters(self)
        self._service = ModelService()
        self._topics: dict[str, tuple[str, Subscription]] = {}
        try:
            self._service.configure(model_settings(self))
        except (ModelInputError, TypeError, ValueError) as exc:
            raise StartupError(f"invalid model parameters: {exc}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._follow_topics()
        self.create_service(
            EvaluateDesigns, "~/evaluate", self._on_evaluate, qos_profile=SERVICE_QOS
        )
        self.create_service(DescribeModel, "~/describe", self._on_describe, qos_profile=SERVICE_QOS)
        self.create_service(
            BalancedDescription,
            "~/balanced_description",
            self._on_balanced_description,
            qos_profile=SERVICE_QOS,
        )
        self.get_logger().info("serving ~/evaluate, ~/describe and ~/balanced_description")

    # Settings ---------------------------------------------------------------------------------

    def _updated(self, params: list[Parameter]) -> ModelSettings:
        """The model settings with an update's values."""
        return model_settings_from({**parameter_values(self), **pending_values(params)})

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Check an update: every model that its settings let build must build."""
        for param in params:
            if param.type_ == ParameterType.PARAMETER_NOT_SET:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot be unset")
        try:
            if any(p.name in MODEL_PARAMETERS for p in params):
                check_settings(self._updated(params))
            else:
                self._updated(params)  # the batch limits: typed and in range
        except (ModelInputError, TypeError, ValueError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # an update is refused, never the node's end
            return SetParametersResult(
                successful=False, reason=f"cannot apply the update: {type(exc).__name__}: {exc}"
            )
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, _: list[Parameter]) -> None:
        """Apply a checked update: the service's settings, then the topics they name."""
        self._service.configure(model_settings(self))
        self._follow_topics()

    def _follow_topics(self) -> None:
        """Subscribe to each topic the models' settings name (and leave those no longer named)."""
        wanted = self._service.topics()
        for name, (topic, subscription) in list(self._topics.items()):
            if wanted.get(name) != topic:
                self.destroy_subscription(subscription)
                del self._topics[name]
        for name, topic in wanted.items():
            if name not in self._topics:
                subscription = self.create_subscription(
                    String, topic, functools.partial(self._on_fed, name), DESCRIPTION_QOS
                )
                self._topics[name] = (topic, subscription)
                self.get_logger().info(f"{name}: waiting for its input on {topic}")

    def _on_fed(self, model_name: str, msg: String) -> None:
        """New text on a model's topic: rebuild the model from it; a text it cannot use is an
        error in the log, and the last good text stays in use."""
        topic = self._topics[model_name][0]
        try:
            self._service.feed(model_name, str(msg.data))
        except Exception as exc:  # any text is input, never the node's end
            self.get_logger().error(
                f"{model_name}: the text on {topic} cannot be used, the last good one stays: "
                f"{type(exc).__name__}: {exc}"
            )
            return
        self.get_logger().info(f"{model_name}: built from the text on {topic}")

    # Services ---------------------------------------------------------------------------------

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
            reply = EvaluationReply(
                False, f"internal error: {type(exc).__name__}: {exc}", error_code=UNAVAILABLE
            )
        response.success = reply.success
        response.message = reply.message
        response.error_code = int(reply.error_code)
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
            reply = DescriptionReply(
                False, f"internal error: {type(exc).__name__}: {exc}", error_code=UNAVAILABLE
            )
        for name, value in dataclasses.asdict(reply).items():
            setattr(response, name, value)
        return response

    def _on_balanced_description(
        self, request: BalancedDescription.Request, response: BalancedDescription.Response
    ) -> BalancedDescription.Response:
        # imported on first use: the node starts without Pinocchio
        from balancing_ros.export.description import BalancedReply, balanced_reply

        try:
            reply = balanced_reply(
                self._service, request.model, request.case_id, list(request.design)
            )
        except Exception as exc:  # the node keeps serving whatever a request holds
            reply = BalancedReply(
                False, f"internal error: {type(exc).__name__}: {exc}", error_code=UNAVAILABLE
            )
        for name, value in dataclasses.asdict(reply).items():
            setattr(response, name, value)
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(ModelNode, args)


if __name__ == "__main__":
    sys.exit(main())
