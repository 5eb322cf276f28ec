"""An ``exact`` run through the optimiser node's ``~/start``: its RunResult and reports carry the
programme's bound, at gap 0 (a real process over DDS)."""

from __future__ import annotations

import numpy as np
import yaml

from balancing_dev.runs import optimizer_client_node, ros_args, run_complete, start_run
from balancing_dev.urdf_models import example_robot_urdf, ur5_model
from balancing_dev.waits import EVENT_TIMEOUT, spin_until, subscriptions_matched, wait_for_service


def test_an_exact_run_reports_its_lower_bound_and_a_zero_gap(processes, make_node, tmp_path):
    from balancing_ros.optimizers import minimize

    urdf = {
        "file": example_robot_urdf("ur5_robot.urdf"),
        "balanced_joints": ["shoulder_lift_joint", "elbow_joint"],
        "lower_deg": [-180.0, -180.0],
        "upper_deg": [0.0, 180.0],
        "step_deg": 15.0,
        "payload_mass": 5.0,
        "payload_frame": "tool0",
        "counterweight_names": ["ua", "fa"],
        "counterweight_links": ["upper_arm_link", "forearm_link"],
        "counterweight_origins": [0.0] * 6,
        "counterweight_directions": [0.0, 0.0, -1.0, 0.0, 0.0, -1.0],
        "counterweight_position_bounds": [0.0, 0.3, 0.0, 0.25],
        "counterweight_mass_bounds": [0.0, 30.0, 0.0, 10.0],
    }
    run = {"model": "urdf", "case_id": 0, "algorithm": "exact", "criterion": "minmax",
           "weights": [0.5, 0.5], "population_size": 0, "generations": 1, "seed": 0}  # fmt: skip
    params = tmp_path / "exact.yaml"
    params.write_text(
        yaml.safe_dump(
            {
                "/**": {"ros__parameters": {"urdf": urdf}},
                "balancing_optimizer": {"ros__parameters": run},
            }
        )
    )
    server = processes.start("balancing-optimizer-node", *ros_args("--params-file", str(params)))
    node = optimizer_client_node(make_node, "exact_test_client")
    wait_for_service(node.start, server)
    assert spin_until(node, lambda: subscriptions_matched(node), EVENT_TIMEOUT)
    run_id = start_run(node, node.start)
    assert spin_until(node, lambda: run_complete(node, run_id), 120.0)
    result = next(r for r in node.results if r.run_id == run_id)
    reports = [r for r in node.reports if r.run_id == run_id]

    assert result.status == "succeeded", result.message
    assert result.lower_bound_source == "lp"
    assert abs(result.gap) < 1e-9
    assert result.lower_bound <= result.best_fitness + 1e-12
    assert result.evaluations == 1
    assert [r.generation for r in reports] == [0]
    assert reports[0].lower_bound_source == "lp"
    assert reports[0].lower_bound == result.lower_bound
    local = minimize(ur5_model(), "exact", seed=0, weights=[0.5, 0.5], criterion="minmax")
    assert result.best_fitness == local.fun
    np.testing.assert_array_equal(np.asarray(result.best_parameters), local.x)
