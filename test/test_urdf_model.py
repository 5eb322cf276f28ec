"""The urdf model: PUMA-560 from its URDF, RNEA check, closed-form maxima, real arms, inputs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from balancing_dev.urdf_models import example_robot_urdf, puma_settings, ur5_model
from balancing_ros.models import ModelInputError, get_model
from balancing_ros.models.grid import GridTooLarge
from balancing_ros.models.urdf import (
    Counterweight,
    UrdfInputError,
    UrdfModel,
    settings_from_parameters,
)
from balancing_ros.optimizers import METHODS, REGISTRY, minimize
from balancing_ros.service.refusals import ErrorCode

GENERAL_METHODS = [m for m in METHODS if REGISTRY[m].general]
"""The methods that run on every model (``exact`` takes static counterweight problems only)."""

ROOT = Path(__file__).resolve().parent.parent
PUMA_URDF = ROOT / "config" / "puma560_two_link.urdf"


def reference_loads(
    model: UrdfModel, design: np.ndarray, angles_deg: np.ndarray, dq: np.ndarray, ddq: np.ndarray
) -> np.ndarray:
    """Pinocchio's RNEA on the URDF with the payload and counterweights added as bodies:
    (m, 4 n_b) = balanced torques, then each balanced joint's force in its frame."""
    robot = pin.buildModelFromXML(model.description)
    robot.gravity = pin.Motion(model.gravity, np.zeros(3))
    c = len(model.counterweights)
    masses = [(w.link, w.origin + design[k] * np.array(w.direction), design[c + k])
              for k, w in enumerate(model.counterweights)]  # fmt: skip
    if model.payload_mass:
        masses.append((model.payload_frame, np.zeros(3), model.payload_mass))
    for frame_name, point, mass in masses:
        frame = robot.frames[robot.getFrameId(frame_name)]
        body = pin.Inertia(mass, frame.placement.act(np.asarray(point)), np.zeros((3, 3)))
        robot.inertias[frame.parentJoint] = robot.inertias[frame.parentJoint] + body
    data = robot.createData()
    ids = [robot.getJointId(j) for j in model.balanced_joints]
    out = []
    for angles, rates, accelerations in zip(angles_deg, dq, ddq, strict=True):
        q = pin.neutral(robot)
        for joint, value in model.held.items():
            q[robot.idx_qs[robot.getJointId(joint)]] = value
        v, a = np.zeros(robot.nv), np.zeros(robot.nv)
        for k, j in enumerate(ids):
            q[robot.idx_qs[j]] = np.radians(angles[k])
            v[robot.idx_vs[j]], a[robot.idx_vs[j]] = rates[k], accelerations[k]
        tau = pin.rnea(robot, data, q, v, a)
        forces = [data.f[j].linear for j in ids]
        out.append(np.concatenate([[tau[robot.idx_vs[j]] for j in ids], *forces]))
    return np.array(out)


# --- PUMA-560 from its URDF equals the built-in model ------------------------------------------


@pytest.mark.parametrize("step_deg", [20.0, 1.0])
def test_puma560_urdf_gives_the_builtin_objectives(step_deg):
    urdf = get_model("urdf", **puma_settings(step_deg))
    builtin = get_model("puma560", step_deg=step_deg, variant="exact")
    assert urdf.n_variables == 4 and urdf.units == ("m", "m", "kg", "kg")
    np.testing.assert_array_equal(urdf.lower_bounds, builtin.lower_bounds)
    np.testing.assert_array_equal(urdf.upper_bounds, builtin.upper_bounds)
    assert urdf.n_points == builtin.n_points
    rng = np.random.default_rng(int(step_deg))
    x = rng.uniform(builtin.lower_bounds, builtin.upper_bounds, (300, 4))
    x = np.vstack([x, np.zeros(4), builtin.upper_bounds, [0.3, 0.25, 40.0, 20.0]])
    ours, theirs = urdf.evaluate(x), builtin.evaluate(x)
    np.testing.assert_allclose(ours.objectives, theirs.objectives, rtol=1e-9)
    np.testing.assert_array_equal(ours.violations, theirs.violations)


def test_puma560_urdf_with_all_phases_and_from_xml_text():
    """The 81-state profile, and the URDF given as text (as /robot_description carries it)."""
    settings = puma_settings(10.0) | {"profile": "trapezoidal_phases"}
    settings |= {"file": None, "description": PUMA_URDF.read_text()}
    urdf = get_model("urdf", **settings)
    builtin = get_model("puma560", step_deg=10.0, profile="trapezoidal_phases")
    x = np.random.default_rng(4).uniform(builtin.lower_bounds, builtin.upper_bounds, (200, 4))
    np.testing.assert_allclose(
        urdf.evaluate(x).objectives, builtin.evaluate(x).objectives, rtol=1e-9
    )


def test_puma560_urdf_per_point_loads_equal_the_builtin_ones():
    urdf = get_model("urdf", **puma_settings(20.0))
    builtin = get_model("puma560", step_deg=20.0)
    np.testing.assert_allclose(urdf.points, builtin.points, rtol=0, atol=1e-9)
    x = np.random.default_rng(3).uniform(builtin.lower_bounds, builtin.upper_bounds, (5, 4))
    ours = urdf.evaluate(x, return_loads=True).loads
    theirs = builtin.evaluate(x, return_loads=True).loads
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max())


@pytest.mark.parametrize("reaction_forces", [False, True])
def test_balanced_torques_and_a_point_are_the_loads_columns_and_the_points_row(reaction_forces):
    urdf = get_model("urdf", **{**puma_settings(20.0), "reaction_forces": reaction_forces})
    x = np.random.default_rng(4).uniform(urdf.lower_bounds, urdf.upper_bounds, (3, 4))
    loads = urdf.evaluate(x, return_loads=True).loads
    for design, design_loads in zip(x, loads, strict=True):
        np.testing.assert_allclose(
            urdf.balanced_torques(design), design_loads[:, :2], rtol=1e-12, atol=1e-12
        )
    points = urdf.points
    for index in [0, 1, len(points) // 3, len(points) - 1]:
        np.testing.assert_array_equal(urdf.point(index), points[index])


@pytest.mark.parametrize("method", GENERAL_METHODS)
def test_every_method_optimises_the_urdf_model(method):
    urdf = get_model("urdf", **puma_settings(20.0))
    builtin = get_model("puma560", step_deg=20.0)
    result = minimize(
        urdf, method, seed=2, max_evaluations=300, weights=[0.25] * 4, criterion="minmax"
    )
    assert result.nfev <= 300 and np.isfinite(result.fun)
    np.testing.assert_allclose(
        result.objectives, builtin.evaluate(result.x).objectives[0], rtol=1e-9
    )


# --- dynamics against Pinocchio's RNEA ----------------------------------------------------------


@pytest.mark.parametrize("arm", ["puma560", "ur5", "panda"])
def test_joint_loads_match_rnea_with_counterweights_as_bodies(arm):
    if arm == "puma560":
        model = get_model("urdf", **puma_settings(20.0))
    elif arm == "panda":
        model = UrdfModel(
            file=example_robot_urdf("panda.urdf"),
            balanced_joints=["panda_joint2", "panda_joint4"],
            counterweights=[
                Counterweight("panda_link2", (0.0, 0.0, 0.02), (0, 1, 0), (0, 0.3), (0, 20)),
                Counterweight("panda_link4", (0, 0, 0), (0.0825, -0.384, 0), (0, 0.25), (0, 10)),
            ],
            held={"panda_joint1": 0.3, "panda_joint3": -0.5, "panda_finger_joint1": 0.02},
            payload_mass=3.0,
            payload_frame="panda_hand_tcp",
            gravity=(0.5, -0.3, -9.7),
        )
    else:
        model = ur5_model(
            balanced_joints=["shoulder_lift_joint", "elbow_joint", "wrist_1_joint"],
            counterweights=[
                Counterweight(
                    "upper_arm_link", (0.01, 0.02, 0.0), (0.2, 0.1, -1), (0, 0.3), (0, 20)
                ),
                Counterweight("forearm_link", (0.0, -0.03, 0.05), (0, 0.3, -1), (0, 0.25), (0, 10)),
                Counterweight("wrist_1_link", (0.02, 0.0, 0.0), (1, 0, 0), (0, 0.1), (0, 2)),
            ],
            held={"shoulder_pan_joint": 0.4, "wrist_2_joint": -0.7, "wrist_3_joint": 1.1},
            lower_deg=[-180.0, -180.0, -180.0],
            upper_deg=[0.0, 180.0, 180.0],
            step_deg=60.0,
        )
    rng = np.random.default_rng(11)
    n_b, m = len(model.balanced_joints), 12
    angles = rng.uniform(-200.0, 200.0, (m, n_b))
    dq, ddq = rng.normal(0.0, 3.0, (m, n_b)), rng.normal(0.0, 15.0, (m, n_b))
    designs = rng.uniform(model.lower_bounds, model.upper_bounds * 1.2, (6, model.n_variables))
    designs[0] = 0.0
    ours = model.joint_loads(designs, angles, dq, ddq)
    for i, design in enumerate(designs):
        reference = reference_loads(model, design, angles, dq, ddq)
        # torques one by one, each joint's force as a vector (a component may be 0 exactly)
        groups = [[k] for k in range(n_b)] + [list(range(n_b + 3 * b, n_b + 3 * b + 3))
                                              for b in range(n_b)]  # fmt: skip
        for cols in groups:
            scale = np.abs(reference[:, cols]).max()
            np.testing.assert_allclose(
                ours[i][:, cols], reference[:, cols], rtol=1e-9, atol=1e-9 * scale
            )


def test_objectives_equal_the_brute_force_max_over_points_and_states():
    """Closed-form max over the root joint and the reduced states = max over every load row."""
    model = ur5_model(
        step_deg=20.0,
        max_speed=[1.5, 2.5],
        max_acceleration=[4.0, 8.0],
        profile="trapezoidal_phases",
        reaction_forces=True,
        held={"wrist_1_joint": -1.2, "wrist_2_joint": 0.6},
    )
    x = np.random.default_rng(5).uniform(model.lower_bounds, model.upper_bounds, (7, 4))
    evaluation = model.evaluate(x, return_loads=True)
    assert evaluation.loads.shape == (7, model.n_points, 4)
    np.testing.assert_allclose(
        evaluation.objectives, np.abs(evaluation.loads).max(axis=1), rtol=1e-12
    )
    rows = np.random.default_rng(6).choice(model.n_points, 40, replace=False)
    pts = model.points[rows]
    direct = model.joint_loads(x, pts[:, :2], pts[:, 2:4], pts[:, 4:6])
    forces = np.linalg.norm(direct[..., 2:].reshape(7, 40, 2, 3), axis=-1)
    expected = np.concatenate([direct[..., :2], forces], axis=-1)
    np.testing.assert_allclose(evaluation.loads[:, rows], expected, rtol=1e-9, atol=1e-9)


def test_root_joint_need_not_be_listed_first():
    here = ur5_model()
    swapped = ur5_model(
        balanced_joints=["elbow_joint", "shoulder_lift_joint"],
        lower_deg=[-180.0, -180.0],
        upper_deg=[180.0, 0.0],
    )
    x = np.random.default_rng(8).uniform(here.lower_bounds, here.upper_bounds, (20, 4))
    np.testing.assert_allclose(
        swapped.evaluate(x).objectives, here.evaluate(x).objectives[:, ::-1], rtol=1e-12
    )


# --- a real arm: counterweights reduce the gravity torques --------------------------------------


def test_ur5_counterweights_reduce_the_max_gravity_torques():
    """Statics of the arm alone: a counterweight behind each joint cancels nearly all of the
    gravity torque (what is left comes from the wrist's offsets from the links' axes)."""
    model = ur5_model(payload_mass=0.0)
    unbalanced = model.evaluate(np.zeros(4)).objectives[0]
    assert unbalanced[0] > 50.0 and unbalanced[1] > 10.0  # N m
    result = minimize(
        model, "tlbo", seed=3, max_evaluations=2000, weights=[0.5, 0.5], criterion="minmax"
    )
    assert result.violation == 0.0
    balanced = model.evaluate(result.x).objectives[0]
    assert np.all(balanced < 0.05 * unbalanced), (balanced, unbalanced)
    again = minimize(
        model, "tlbo", seed=3, max_evaluations=2000, weights=[0.5, 0.5], criterion="minmax"
    )
    np.testing.assert_array_equal(again.x, result.x)


# --- bad input ----------------------------------------------------------------------------------


def puma_with(**changes: object) -> UrdfModel:
    return UrdfModel(**(puma_settings(20.0) | changes))


def cw(**changes: object) -> Counterweight:
    base = Counterweight("link1", (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.2), (0.0, 35.0))
    return dataclasses.replace(base, **changes)


PUMA_XML = PUMA_URDF.read_text()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"file": "no/such/arm.urdf"}, "does not exist"),
        ({"file": None, "description": "<robot name='x'><link name='a'>"}, "not well-formed"),
        ({"file": None, "description": "<arm/>"}, "root element must be <robot>"),
        ({"file": None, "description": None}, "exactly one of file"),
        ({"description": PUMA_XML}, "exactly one of file"),
        ({"balanced_joints": ["joint1", "elbow"]}, "unknown joint 'elbow'"),
        ({"balanced_joints": ["joint1", "tool_joint"]}, "'tool_joint' is 'fixed'"),
        ({"balanced_joints": []}, "balanced_joints is empty"),
        ({"counterweights": [cw(link="link9")]}, "unknown link 'link9'"),
        ({"counterweights": [cw(direction=(0.0, 0.0, 0.0))]}, "zero length"),
        ({"counterweights": [cw(mass_bounds=(35.0, 0.0))]}, "mass_bounds upside down"),
        ({"counterweights": [cw(position_bounds=(0.2, 0.0))]}, "position_bounds upside down"),
        ({"counterweights": [cw(mass_bounds=(-1.0, 3.0))]}, "mass_bounds must be >= 0"),
        ({"counterweights": [cw(origin=(0.0, float("nan"), 0.0))]}, "must be finite"),
        ({"counterweights": []}, "no counterweights"),
        ({"counterweights": [cw(link="base_link")]}, "changes none of the balanced loads"),
        ({"lower_deg": [10.0, -140.0], "upper_deg": [0.0, 140.0]}, "upside down"),
        ({"lower_deg": [-180.0, -140.0], "upper_deg": [180.0, 140.0]}, "less than 360"),
        ({"lower_deg": [0.0]}, "lower_deg must be 2 numbers"),
        ({"max_speed": [2.0, -4.0]}, "max_speed must be >= 0"),
        ({"step_deg": 0.0}, "step_deg must be a finite positive"),
        ({"profile": "bang_bang"}, "unknown profile"),
        ({"payload_frame": "gripper"}, "unknown payload_frame"),
        ({"held": {"joint1": 0.3}}, "cannot also be held"),
        ({"held": {"wrist": 0.3}}, "unknown joint 'wrist'"),
        ({"gravity": [0.0, -9.81]}, "gravity must be 3 numbers"),
        ({"balanced_joints": "joint1"}, "balanced_joints has the wrong type"),
        ({"reaction_forces": "yes"}, "reaction_forces has the wrong type"),
        ({"payload_mass": "heavy"}, "payload_mass must be a number"),
        (
            {"file": None, "description": PUMA_XML.replace('link="link2"/>', 'link="link7"/>')},
            "link 'link7' is not a <link> of the URDF",
        ),
    ],
)
def test_bad_input_is_refused_with_a_clear_error(changes, message):
    with pytest.raises(UrdfInputError, match=message):
        puma_with(**changes)


def test_a_grid_too_large_is_refused_before_any_regressor_is_built():
    joints = ["shoulder_lift_joint", "elbow_joint", "wrist_1_joint"]
    limits = {"lower_deg": [-180.0, -180.0, -180.0], "upper_deg": [0.0, 180.0, 180.0]}
    with pytest.raises(GridTooLarge, match=r"181 x 361 x 361 = 2.36e\+07 grid points") as error:
        ur5_model(balanced_joints=joints, step_deg=1.0, **limits)
    assert error.value.code == ErrorCode.TOO_LARGE
    assert isinstance(error.value, ModelInputError)
    # within the grid limit, but too many points of the non-root joint for the regressors
    with pytest.raises(GridTooLarge, match="2401 grid points of the non-root"):
        ur5_model(step_deg=0.15)


def test_urdf_without_inertials_is_refused():
    bare = PUMA_XML
    while "<inertial>" in bare:
        start, end = bare.index("<inertial>"), bare.index("</inertial>") + len("</inertial>")
        bare = bare[:start] + bare[end:]
    with pytest.raises(UrdfInputError, match="no inertials"):
        puma_with(file=None, description=bare)


def test_a_held_continuous_joint_is_held_like_a_revolute_one():
    """joint2 continuous (two configuration entries in Pinocchio) held at 0.7 rad gives the
    loads of joint2 revolute held there."""
    settings = puma_settings(10.0) | {
        "balanced_joints": ["joint1"],
        "counterweights": [cw()],
        "held": {"joint2": 0.7},
        "max_speed": [2.0],
        "max_acceleration": [10.0],
    }
    revolute = UrdfModel(**settings)
    xml = PUMA_XML.replace(
        '<joint name="joint2" type="revolute">', '<joint name="joint2" type="continuous">'
    )
    continuous = UrdfModel(**(settings | {"file": None, "description": xml}))
    x = np.random.default_rng(9).uniform(revolute.lower_bounds, revolute.upper_bounds, (30, 2))
    np.testing.assert_allclose(
        continuous.evaluate(x).objectives, revolute.evaluate(x).objectives, rtol=1e-12
    )
    unheld = UrdfModel(**(settings | {"held": {}}))
    assert not np.allclose(unheld.evaluate(x).objectives, revolute.evaluate(x).objectives)


def test_a_prismatic_joint_cannot_be_balanced():
    with pytest.raises(UrdfInputError, match="'panda_finger_joint1' is 'prismatic'"):
        UrdfModel(
            file=example_robot_urdf("panda.urdf"),
            balanced_joints=["panda_joint2", "panda_finger_joint1"],
            counterweights=[cw(link="panda_link2")],
        )


def test_flat_parameters_must_come_in_whole_counterweights():
    flat = {"counterweight_links": ["link1"], "counterweight_origins": [0.0, 0.0]}
    with pytest.raises(UrdfInputError, match="counterweight_origins needs 3 numbers"):
        settings_from_parameters(flat)
    with pytest.raises(UrdfInputError, match="held_positions"):
        settings_from_parameters({"held_joints": ["a"], "held_positions": []})


def test_errors_are_model_input_errors_and_designs_are_validated():
    assert issubclass(UrdfInputError, ModelInputError)
    model = get_model("urdf", **puma_settings(20.0))
    with pytest.raises(ModelInputError, match="shape"):
        model.evaluate(np.zeros((2, 3)))
