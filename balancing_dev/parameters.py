"""Getting and setting node parameters over the parameter services."""

from __future__ import annotations

from typing import Any

from balancing_dev.waits import RESEND_AFTER, call, wait_for_service


def set_parameter(node, name: str, value: Any):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return call(node, node.set_params, request, resend_after=RESEND_AFTER).results[0]


def get_parameter(node, name: str) -> Any:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    reply = call(
        node, node.get_params, GetParameters.Request(names=[name]), resend_after=RESEND_AFTER
    )
    return parameter_value_to_python(reply.values[0])


def set_parameters(node, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(
        parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]
    )
    return call(node, node.set_params, request, resend_after=RESEND_AFTER).results


def model_parameters_client(node, name: str = "/balancing_model"):
    from rcl_interfaces.srv import SetParameters

    return node.create_client(SetParameters, f"{name}/set_parameters")


def set_model_parameters(node, client, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    wait_for_service(client)
    request = SetParameters.Request(
        parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]
    )
    return call(node, client, request, resend_after=RESEND_AFTER).results
