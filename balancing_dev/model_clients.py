"""Model node clients for tests: a client node, evaluation requests, random designs."""

from __future__ import annotations

import numpy as np

from balancing_dev.waits import RESEND_AFTER, call, wait_for_service


def model_client_node(make_node, name: str, server):
    """A client node with clients of the model node's services (evaluate, describe, parameters),
    once they are served."""
    from balancing_interfaces.srv import DescribeModel, EvaluateDesigns
    from rcl_interfaces.srv import GetParameters, SetParameters

    node = make_node(name)
    node.server = server
    node.evaluate = node.create_client(EvaluateDesigns, "/balancing_model/evaluate")
    node.describe = node.create_client(DescribeModel, "/balancing_model/describe")
    node.set_params = node.create_client(SetParameters, "/balancing_model/set_parameters")
    node.get_params = node.create_client(GetParameters, "/balancing_model/get_parameters")
    wait_for_service(node.evaluate, server)
    wait_for_service(node.set_params, server)
    return node


def evaluate(node, model: str, case_id: int, designs, n_variables=None, loads=False):
    from balancing_interfaces.srv import EvaluateDesigns

    designs = np.asarray(designs, dtype=np.float64)
    request = EvaluateDesigns.Request(
        model=model,
        case_id=case_id,
        n_variables=designs.shape[-1] if n_variables is None else n_variables,
        designs=designs.ravel().tolist(),
        return_loads=loads,
    )
    return call(node, node.evaluate, request, resend_after=RESEND_AFTER)


def random_designs(model, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower_bounds, model.upper_bounds, size=(n, model.n_variables))
