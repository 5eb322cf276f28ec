"""Springs in the urdf model: statics against the potential energy, dynamics against RNEA with
the spring forces as external forces, the pendulum's perfect balance, constraints, inputs."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from balancing_dev.urdf_models import example_robot_urdf, puma_settings, ur5_model, ur5_springs
from balancing_ros.models.urdf import (
    Counterweight,
    Spring,
    UrdfInputError,
    UrdfModel,
    settings_from_parameters,
)
from balancing_ros.optimizers import minimize

ROOT = Path(__file__).resolve().parent.parent
PENDULUM = ROOT / "config" / "urdf_pendulum_spring.yaml"
M_G_R = 2.0 * 9.81 * 0.3  # the pendulum's m g r, N m


# --- the independent route: Pinocchio's own algorithms on the arm with its added bodies -----


class Reference:
    """The arm of a model with its counterweights and payload added as bodies and each spring's
    ends found from Pinocchio's frame placements, for one design."""

    def __init__(self, model: UrdfModel, design: np.ndarray) -> None:
        robot = pin.buildModelFromXML(model.description)
        robot.gravity = pin.Motion(model.gravity, np.zeros(3))
        masses = [(w["link"], w["xyz"], w["mass"]) for w in model.counterweight_values(design)]
        if model.payload_mass:
            masses.append((model.payload_frame, [0.0, 0.0, 0.0], model.payload_mass))
        for frame_name, point, mass in masses:
            frame = robot.frames[robot.getFrameId(frame_name)]
            body = pin.Inertia(mass, frame.placement.act(np.asarray(point)), np.zeros((3, 3)))
            robot.inertias[frame.parentJoint] = robot.inertias[frame.parentJoint] + body
        self.robot, self.data = robot, robot.createData()
        self.springs = model.spring_values(design)
        self.ids = [robot.getJointId(j) for j in model.balanced_joints]
        self.model = model

    def configuration(self, angles_deg: np.ndarray) -> np.ndarray:
        q = pin.neutral(self.robot)
        for joint, value in self.model.held.items():
            j = self.robot.getJointId(joint)
            if self.robot.nqs[j] == 2:
                q[self.robot.idx_qs[j] : self.robot.idx_qs[j] + 2] = np.cos(value), np.sin(value)
            else:
                q[self.robot.idx_qs[j]] = value
        for k, j in enumerate(self.ids):
            q[self.robot.idx_qs[j]] = np.radians(angles_deg[k])
        return q

    def ends(self, q: np.ndarray, spring: dict) -> tuple[np.ndarray, np.ndarray]:
        pin.framesForwardKinematics(self.robot, self.data, q)
        points = []
        for end in ("a", "b"):
            frame = self.robot.getFrameId(spring[f"link_{end}"], pin.FrameType.BODY)
            points.append(self.data.oMf[frame].act(np.asarray(spring[f"xyz_{end}"])))
        return points[0], points[1]

    def tension(self, length: float, spring: dict) -> float:
        stretch = length - spring["free_length"]
        return spring["initial_tension"] + spring["stiffness"] * stretch if stretch >= 0 else 0.0

    def potential(self, q: np.ndarray) -> float:
        """Gravity potential (Pinocchio) plus 1/2 k (L - l0)^2 + F0 L per extended spring."""
        energy = pin.computePotentialEnergy(self.robot, self.data, q)
        for spring in self.springs:
            a, b = self.ends(q, spring)
            length = float(np.linalg.norm(b - a))
            stretch = length - spring["free_length"]
            if stretch >= 0:
                k, f0 = spring["stiffness"], spring["initial_tension"]
                energy += 0.5 * k * stretch**2 + f0 * length
        return energy

    def static_torques(self, angles_deg: np.ndarray, h: float = 1e-4) -> np.ndarray:
        """dV/dq of the balanced joints by a fourth-order central difference."""
        q0 = self.configuration(angles_deg)
        out = []
        for j in self.ids:
            values = []
            for step in (2 * h, h, -h, -2 * h):
                q = q0.copy()
                q[self.robot.idx_qs[j]] += step
                values.append(self.potential(q))
            out.append((-values[0] + 8 * values[1] - 8 * values[2] + values[3]) / (12 * h))
        return np.array(out)

    def rnea(self, angles_deg: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """RNEA with each spring's pull on its two bodies as external forces: (4 n_b,) =
        balanced torques, then each balanced joint's force in its frame."""
        robot, data = self.robot, self.data
        q = self.configuration(angles_deg)
        v, a = np.zeros(robot.nv), np.zeros(robot.nv)
        for k, j in enumerate(self.ids):
            v[robot.idx_vs[j]], a[robot.idx_vs[j]] = dq[k], ddq[k]
        pin.forwardKinematics(robot, data, q)
        fext = [pin.Force.Zero() for _ in range(robot.njoints)]
        for spring in self.springs:
            a_point, b_point = self.ends(q, spring)
            length = float(np.linalg.norm(b_point - a_point))
            pull = self.tension(length, spring) * (b_point - a_point) / length  # on A, world
            for end, point, force in (("a", a_point, pull), ("b", b_point, -pull)):
                frame = robot.frames[robot.getFrameId(spring[f"link_{end}"], pin.FrameType.BODY)]
                placement = data.oMi[frame.parentJoint]
                local = placement.rotation.T @ force
                arm = placement.actInv(point)
                fext[frame.parentJoint] += pin.Force(local, np.cross(arm, local))
        tau = pin.rnea(robot, data, q, v, a, fext)
        forces = [data.f[j].linear for j in self.ids]
        return np.concatenate([[tau[robot.idx_vs[j]] for j in self.ids], *forces])


# --- the arms ------------------------------------------------------------------------------


def free(spring: Spring, k=(0.0, 3000.0), l0=(0.0, 0.1), f0=(0.0, 40.0)) -> Spring:
    """The spring with stiffness, free length and initial tension free as well."""
    return dataclasses.replace(
        spring, stiffness_bounds=k, free_length_bounds=l0, initial_tension_bounds=f0
    )


def arm(name: str, **changes: object) -> UrdfModel:
    if name == "ur5":
        spring = Spring(
            "base_link", "forearm_link", (0.0, 800.0), (0.05, 0.02, 0.3), (1, 1, 0), (0.0, 0.1),
            (0.01, 0.03, 0.1), (0, 0.3, 1), (0.0, 0.2), name="long",
        )  # fmt: skip
        settings = {
            "springs": [free(s) for s in ur5_springs()] + [free(spring)],
            "held": {"shoulder_pan_joint": 0.4, "wrist_1_joint": -0.7},
            "step_deg": 30.0,
        }
        return ur5_model(**(settings | changes))
    if name == "panda":
        springs = [
            Spring("panda_link1", "panda_link3", (0.0, 2000.0), (0.0, 0.05, 0.0), (0, 1, 0.2),
                   (0.0, 0.1), (0.0, 0.0, -0.05), (0, 0, 1), (0.0, 0.2), name="shoulder"),
            Spring("panda_link0", "panda_link5", (0.0, 500.0), (0.1, 0.0, 0.4), (0, 0, 1),
                   (0.0, 0.2), (0.0, 0.05, 0.0), (0, 1, 0), (0.0, 0.1), name="reach"),
        ]  # fmt: skip
        settings = {
            "file": example_robot_urdf("panda.urdf"),
            "balanced_joints": ["panda_joint2", "panda_joint4"],
            "counterweights": [
                Counterweight("panda_link2", (0.0, 0.0, 0.02), (0, 1, 0), (0, 0.3), (0, 20)),
            ],
            "springs": [free(s) for s in springs],
            "held": {"panda_joint1": 0.3, "panda_joint3": -0.5, "panda_finger_joint1": 0.02},
            "payload_mass": 3.0,
            "payload_frame": "panda_hand_tcp",
            "gravity": (0.5, -0.3, -9.7),
            "step_deg": 30.0,
        }
        return UrdfModel(**(settings | changes))
    springs = [
        Spring("base_link", "link1", (0.0, 5000.0), (0.0, 0.0, 0.2), (1, 0, 0), (-0.1, 0.1),
               (0.0, 0.0, 0.0), (1, 0, 0), (0.05, 0.3), name="s1"),
        Spring("link1", "link2", (0.0, 2000.0), (0.2, 0.0, 0.05), (1, 0, 0), (0.0, 0.2),
               (0.0, 0.0, 0.0), (1, 0, 0.1), (0.0, 0.3), name="s2"),
        Spring("base_link", "link2", (0.0, 500.0), (0.0, 0.0, -0.1), (0, 0, 1), (0.0, 0.2),
               (0.1, 0.0, 0.0), (1, 0, 0), (0.0, 0.3), name="s3"),
    ]  # fmt: skip
    return UrdfModel(**(puma_settings(20.0) | {"springs": [free(s) for s in springs]} | changes))


ARMS = ["puma560", "ur5", "panda"]


def random_designs(model: UrdfModel, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(
        model.lower_bounds, model.upper_bounds, (n, model.n_variables)
    )


@pytest.mark.parametrize("name", ARMS)
def test_static_torques_are_the_gradient_of_the_potential_energy(name):
    model = arm(name)
    rng = np.random.default_rng(len(name))
    n_b = len(model.balanced_joints)
    angles = rng.uniform(-170.0, 170.0, (8, n_b))
    designs = random_designs(model, 5, seed=len(name) + 1)
    ours = model.joint_loads(designs, angles, np.zeros((8, n_b)), np.zeros((8, n_b)))[..., :n_b]
    for i, design in enumerate(designs):
        reference = Reference(model, design)
        expected = np.array([reference.static_torques(a) for a in angles])
        for k in range(n_b):
            scale = np.abs(expected[:, k]).max()
            np.testing.assert_allclose(ours[i][:, k], expected[:, k], rtol=1e-7, atol=1e-7 * scale)


@pytest.mark.parametrize("name", ARMS)
def test_loads_along_a_profile_are_rnea_with_the_spring_forces(name):
    model = arm(name)
    rng = np.random.default_rng(7 + len(name))
    n_b, m = len(model.balanced_joints), 10
    angles = rng.uniform(-170.0, 170.0, (m, n_b))
    dq, ddq = rng.normal(0.0, 3.0, (m, n_b)), rng.normal(0.0, 15.0, (m, n_b))
    designs = random_designs(model, 4, seed=3)
    ours = model.joint_loads(designs, angles, dq, ddq)
    for i, design in enumerate(designs):
        reference = Reference(model, design)
        expected = np.array([reference.rnea(*state) for state in zip(angles, dq, ddq, strict=True)])
        groups = [[k] for k in range(n_b)] + [
            list(range(n_b + 3 * b, n_b + 3 * b + 3)) for b in range(n_b)
        ]
        for cols in groups:
            scale = np.abs(expected[:, cols]).max()
            np.testing.assert_allclose(
                ours[i][:, cols], expected[:, cols], rtol=1e-9, atol=1e-9 * scale
            )


def test_objectives_and_grid_loads_are_the_loads_at_every_point():
    """The grid path (max over states in closed form, every grid point explicitly) equals the
    maximum over every load row, and each row is joint_loads at its point."""
    model = arm(
        "ur5",
        max_speed=[1.5, 2.5],
        max_acceleration=[4.0, 8.0],
        profile="trapezoidal_phases",
        reaction_forces=True,
        step_deg=40.0,
    )
    x = random_designs(model, 6, seed=5)
    evaluation = model.evaluate(x, return_loads=True)
    assert evaluation.loads.shape == (6, model.n_points, 4)
    np.testing.assert_allclose(
        model.balanced_torques(x[2]), evaluation.loads[2, :, :2], rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        evaluation.objectives, np.abs(evaluation.loads).max(axis=1), rtol=1e-12
    )
    rows = np.random.default_rng(6).choice(model.n_points, 40, replace=False)
    pts = model.points[rows]
    direct = model.joint_loads(x, pts[:, :2], pts[:, 2:4], pts[:, 4:6])
    forces = np.linalg.norm(direct[..., 2:].reshape(6, 40, 2, 3), axis=-1)
    expected = np.concatenate([direct[..., :2], forces], axis=-1)
    for k in range(4):
        scale = np.abs(expected[..., k]).max()
        np.testing.assert_allclose(
            evaluation.loads[:, rows, k], expected[..., k], rtol=1e-9, atol=1e-9 * scale
        )
    torques_only = arm(
        "ur5", max_speed=[1.5, 2.5], max_acceleration=[4.0, 8.0], profile="trapezoidal_phases",
        step_deg=40.0,
    )  # fmt: skip
    np.testing.assert_allclose(
        torques_only.evaluate(x).objectives, evaluation.objectives[:, :2], rtol=1e-12
    )


# --- the pendulum: a perfect balance ---------------------------------------------------------


def pendulum(**changes: object) -> UrdfModel:
    document = yaml.safe_load(PENDULUM.read_text())
    flat = dict(document["/**"]["ros__parameters"]["urdf"])
    flat["file"] = str(ROOT / flat["file"])
    return UrdfModel(**(settings_from_parameters(flat) | changes))


def test_the_pendulum_is_balanced_at_every_angle_when_k_a_b_is_m_g_r():
    model = pendulum()
    assert model.variable_names == ("s1_stiffness", "s1_end_a", "s1_end_b")
    assert model.units == ("N/m", "m", "m")
    a, b = 0.2, 0.15
    balanced = model.evaluate([M_G_R / (a * b), a, b], return_loads=True)
    assert balanced.objectives[0, 0] < 1e-9 and balanced.violations[0] == 0.0
    assert balanced.loads.shape == (1, 72, 1)  # the full turn in 5 degree steps
    unbalanced = model.evaluate([M_G_R / (a * b) * 1.1, a, b]).objectives[0, 0]
    assert unbalanced == pytest.approx(0.1 * M_G_R, rel=1e-9)  # |m g r - k a b| at 90 degrees


def test_an_optimisation_of_k_and_both_ends_reaches_the_perfect_balance():
    model = pendulum()
    document = yaml.safe_load(PENDULUM.read_text())["balancing_optimizer"]["ros__parameters"]
    for seed in range(3):
        started = time.perf_counter()
        result = minimize(
            model,
            document["algorithm"],
            seed=seed,
            population_size=document["population_size"],
            generations=document["generations"],
            max_evaluations=document["max_evaluations"],
        )
        assert time.perf_counter() - started < 30.0
        assert result.violation == 0.0 and result.fun < 1e-6, (seed, result.fun, result.x)
        k, a, b = result.x
        assert k * a * b == pytest.approx(M_G_R, rel=1e-6)


def test_length_limits_and_max_force_are_violations_at_the_worst_grid_point():
    model = pendulum()
    a, b, k = 0.2, 0.15, M_G_R / 0.03
    assert model.evaluate([k, a, b]).violations[0] == 0.0
    # L spans |a - b| .. a + b over the turn (the grid holds both 0 and 180 degrees)
    tight = pendulum(springs=[dataclasses.replace(model.springs[0], length_limits=(0.1, 0.3))])
    assert tight.evaluate([k, a, b]).violations[0] == pytest.approx(0.05 + 0.05, rel=1e-9)
    weak = pendulum(springs=[dataclasses.replace(model.springs[0], max_force=50.0)])
    assert weak.evaluate([k, a, b]).violations[0] == pytest.approx(k * 0.35 - 50.0, rel=1e-9)


def test_a_slack_spring_pulls_nothing_and_initial_tension_adds_to_the_pull():
    base = pendulum().springs[0]
    fixed = dataclasses.replace(base, position_bounds_a=(0.2, 0.2), position_bounds_b=(0.15, 0.15))
    slack = pendulum(springs=[dataclasses.replace(fixed, free_length_bounds=(1.0, 1.0))])
    assert slack.variable_names == ("s1_stiffness",)
    np.testing.assert_allclose(slack.evaluate([300.0]).objectives, [[M_G_R]], rtol=1e-12)
    tensioned = pendulum(
        springs=[
            dataclasses.replace(
                fixed, free_length_bounds=(0.04, 0.04), initial_tension_bounds=(0.0, 10.0)
            )
        ]
    )
    assert tensioned.variable_names == ("s1_stiffness", "s1_initial_tension")
    design = np.array([200.0, 3.0])
    angles = np.array([[30.0], [100.0], [170.0]])
    ours = tensioned.joint_loads(design, angles, np.zeros((3, 1)), np.zeros((3, 1)))[0, :, 0]
    reference = Reference(tensioned, design)
    expected = [reference.static_torques(angle)[0] for angle in angles]
    np.testing.assert_allclose(ours, expected, rtol=1e-7)


# --- springs alone, springs with counterweights, the values of a design -----------------------


def test_springs_alone_and_the_values_of_a_design():
    model = ur5_model(counterweights=[], springs=ur5_springs())
    assert model.variable_names == (
        "sh_stiffness", "sh_end_a", "sh_end_b", "el_stiffness", "el_end_a", "el_end_b",
    )  # fmt: skip
    assert model.units == ("N/m", "m", "m") * 2
    design = np.array([1000.0, 0.1, 0.2, 500.0, 0.05, 0.1])
    values = model.spring_values(design)
    np.testing.assert_allclose(values[0].pop("xyz_a"), [0.0, 0.0, 0.15], rtol=1e-15)
    assert values[0] == {
        "name": "sh", "stiffness": 1000.0, "free_length": 0.0, "initial_tension": 0.0,
        "link_a": "shoulder_link", "link_b": "upper_arm_link", "xyz_b": [0.0, 0.0, 0.2],
    }  # fmt: skip
    assert model.counterweight_values(design) == []
    unbalanced = ur5_model().evaluate(np.zeros(4)).objectives
    with_springs = model.evaluate(design).objectives
    assert not np.allclose(with_springs, unbalanced)
    both = ur5_model(springs=ur5_springs())
    assert both.n_variables == 10
    mixed = np.concatenate([[0.1, 0.05, 5.0, 2.0], design])
    assert both.counterweight_values(mixed)[1] == {
        "name": "fa", "link": "forearm_link", "xyz": [0.0, 0.0, -0.05], "mass": 2.0,
    }  # fmt: skip
    assert both.fixed_parameters()["sh.free_length"] == 0.0
    assert "springs" in both.fingerprint() and "springs" not in ur5_model().fingerprint()


# --- bad input -----------------------------------------------------------------------------


def spring(**changes: object) -> Spring:
    return dataclasses.replace(pendulum().springs[0], **changes)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"link_a": "pendulum"}, "never move relative to each other"),
        ({"link_b": "arm"}, "unknown link 'arm' of end b"),
        ({"direction_b": (0.0, 0.0, 0.0)}, "end b's line has zero length"),
        ({"length_limits": (0.5, 0.1)}, "length_limits upside down"),
        ({"position_bounds_a": (0.3, 0.05)}, "position_bounds_a upside down"),
        ({"stiffness_bounds": (-10.0, 100.0)}, "stiffness_bounds must be >= 0"),
        ({"free_length_bounds": (-0.1, 0.0)}, "free_length_bounds must be >= 0"),
        ({"initial_tension_bounds": (5.0, 1.0)}, "initial_tension_bounds upside down"),
        ({"origin_a": (0.0, float("nan"), 0.0)}, "must be finite"),
        ({"stiffness_bounds": (0.0, float("inf"))}, "must be finite"),
        ({"max_force": -1.0}, "max_force must be >= 0"),
        ({"origin_b": (0.0, 0.0)}, "origin_b must be 3 numbers"),
    ],
)
def test_bad_springs_are_refused_with_the_reason(changes, message):
    with pytest.raises(UrdfInputError, match=message):
        pendulum(springs=[spring(**changes)])


def test_two_springs_of_one_name_and_no_balancing_element_are_refused():
    with pytest.raises(UrdfInputError, match="spring names must differ"):
        pendulum(springs=[spring(), spring()])
    with pytest.raises(UrdfInputError, match="no counterweights and no springs"):
        pendulum(springs=[])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"spring_links_b": []}, "spring_links_b has 0 entries for 1"),
        ({"spring_names": ["a", "b"]}, "spring_names has 2 entries for 1"),
        ({"spring_origins_a": [0.0, 0.0]}, "spring_origins_a needs 3 numbers per spring"),
        ({"spring_stiffness_bounds": []}, "spring_stiffness_bounds needs 2 numbers"),
        ({"spring_max_force": [1.0, 2.0]}, "spring_max_force needs 1 number per spring"),
        ({"spring_length_limits": [0.1, float("nan")]}, "spring_length_limits must be finite"),
    ],
)
def test_flat_spring_lists_must_match_the_springs(changes, message):
    document = yaml.safe_load(PENDULUM.read_text())
    flat = dict(document["/**"]["ros__parameters"]["urdf"]) | changes
    with pytest.raises(UrdfInputError, match=message):
        settings_from_parameters(flat)


def test_flat_lists_left_out_take_their_defaults():
    flat = {"spring_links_a": ["base_link"], "spring_links_b": ["pendulum"],
            "spring_stiffness_bounds": [10.0, 20.0]}  # fmt: skip
    (only,) = settings_from_parameters(flat)["springs"]
    assert only.direction_a == (1.0, 0.0, 0.0) and only.position_bounds_b == (0.0, 0.0)
    assert only.free_length_bounds == (0.0, 0.0) and only.length_limits is None
    model = pendulum(springs=[only])
    assert model.variable_names == ("s1_stiffness",)


# --- through the model service (the nodes' layer, no DDS) -----------------------------------


def flat_pendulum_settings(**changes: object) -> dict[str, object]:
    document = yaml.safe_load(PENDULUM.read_text())
    values = dict(document["/**"]["ros__parameters"]["urdf"]) | changes
    values["file"] = str(ROOT / values["file"])
    return {f"urdf.{k}": v for k, v in values.items()}


def test_the_model_service_describes_every_spring_variable_and_refuses_bad_lists():
    from balancing_ros.models import ModelInputError
    from balancing_ros.service.model_service import ModelService, settings_from_flat

    service = ModelService()
    service.configure(settings_from_flat(flat_pendulum_settings()))
    described = service.describe("urdf", 0)
    assert described.success, described.message
    assert described.variable_names == ["s1_stiffness", "s1_end_a", "s1_end_b"]
    assert described.units == ["N/m", "m", "m"]
    assert described.lower_bounds == [50.0, 0.05, 0.05]
    assert described.upper_bounds == [500.0, 0.3, 0.4]
    assert described.objective_units == ["N m"]
    assert '"springs"' in described.settings
    before = described.settings_hash
    for bad, reason in (
        ({"spring_links_b": ["pendulum", "base_link"]}, "spring_links_b has 2 entries"),
        ({"spring_length_limits": [0.6, 0.02]}, "length_limits upside down"),
        ({"spring_stiffness_bounds": [-1.0, 5.0]}, "stiffness_bounds must be >= 0"),
    ):
        with pytest.raises(ModelInputError, match=reason):
            service.configure(settings_from_flat(flat_pendulum_settings(**bad)))
        assert service.describe("urdf", 0).settings_hash == before
    reply = service.evaluate("urdf", 0, 3, np.array([M_G_R / 0.03, 0.2, 0.15]))
    assert reply.success and reply.objectives[0] < 1e-9


# --- a payload range -------------------------------------------------------------------------


def test_a_payload_range_is_the_worst_case_of_a_dense_sweep_of_payloads():
    """Loads are affine in the payload mass: the worst case over [0, 6] kg is at an end."""
    settings = {
        "springs": ur5_springs(),
        "payload_mass": 0.0,
        "payload_mass_range": [0.0, 6.0],
        "max_speed": [1.0, 1.5],
        "max_acceleration": [3.0, 3.0],
        "reaction_forces": True,
        "step_deg": 30.0,
    }
    ranged = ur5_model(**settings)
    x = random_designs(ranged, 40, seed=12)
    evaluation = ranged.evaluate(x, return_loads=True)
    fixed = {k: v for k, v in settings.items() if k != "payload_mass_range"}
    sweep = np.stack(
        [ur5_model(**(fixed | {"payload_mass": p})).evaluate(x).objectives
         for p in np.linspace(0.0, 6.0, 13)]
    )  # fmt: skip
    np.testing.assert_allclose(evaluation.objectives, sweep.max(axis=0), rtol=1e-12)
    # neither end alone is the worst case of every design and objective
    assert np.any(sweep[0] > sweep[-1]) and np.any(sweep[-1] > sweep[0])
    np.testing.assert_allclose(
        evaluation.objectives, np.abs(evaluation.loads).max(axis=1), rtol=1e-12
    )
    assert ranged.fingerprint()["payload_mass_range"] == [0.0, 6.0]
    with pytest.raises(UrdfInputError, match="give one of them"):
        ur5_model(**(settings | {"payload_mass": 2.0}))
    with pytest.raises(UrdfInputError, match="0 <= min <= max"):
        ur5_model(**(settings | {"payload_mass_range": [3.0, 1.0]}))
    with pytest.raises(UrdfInputError, match="unknown payload_frame"):
        ur5_model(**(settings | {"payload_frame": "hand"}))


# --- what an engineer weighs -----------------------------------------------------------------


def grid_angles(model: UrdfModel) -> np.ndarray:
    grids = np.meshgrid(*model.grids_deg, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def test_chosen_objectives_are_the_added_mass_inertia_spring_force_and_effort_fraction():
    import xml.etree.ElementTree as ElementTree

    chosen = ["added_inertia", "torque", "added_mass", "spring_force", "effort_fraction"]
    model = ur5_model(springs=ur5_springs(), objectives=chosen, step_deg=30.0)
    joints = model.balanced_joints
    assert model.objective_names == (
        *(f"added_inertia_{j}_kgm2" for j in joints), *(f"max_torque_{j}_Nm" for j in joints),
        "added_mass_kg", "max_spring_force_N", *(f"effort_fraction_{j}" for j in joints),
    )  # fmt: skip
    assert model.objective_units == ("kg m^2",) * 2 + ("N m",) * 2 + ("kg", "N", "1", "1")
    x = random_designs(model, 5, seed=21)
    objectives = model.evaluate(x).objectives
    plain = ur5_model(springs=ur5_springs(), step_deg=30.0).evaluate(x)
    np.testing.assert_array_equal(objectives[:, 2:4], plain.objectives)
    np.testing.assert_allclose(objectives[:, 4], x[:, 2] + x[:, 3], rtol=1e-15)
    root = ElementTree.fromstring(model.description)
    effort = [float(root.find(f"joint[@name='{j}']/limit").get("effort")) for j in joints]
    np.testing.assert_allclose(objectives[:, 6:], plain.objectives / effort, rtol=1e-15)
    angles = grid_angles(model)
    for i, design in enumerate(x):
        with_masses, bare = Reference(model, design), Reference(model, design * 0.0)
        ids = with_masses.ids
        added, tension = [], 0.0
        for a in angles:
            q = with_masses.configuration(a)
            heavy = pin.crba(with_masses.robot, with_masses.data, q)
            light = pin.crba(bare.robot, bare.data, q)
            diagonal = [bare.robot.idx_vs[j] for j in ids]
            added.append(heavy[diagonal, diagonal] - light[diagonal, diagonal])
            for spring in with_masses.springs:
                ends = with_masses.ends(q, spring)
                pull = with_masses.tension(float(np.linalg.norm(ends[1] - ends[0])), spring)
                tension = max(tension, pull)
        np.testing.assert_allclose(objectives[i, :2], np.max(added, axis=0), rtol=1e-9)
        assert objectives[i, 5] == pytest.approx(tension, rel=1e-12)


def test_limits_on_mass_inertia_and_effort_are_violations():
    x = np.array([[0.2, 0.1, 20.0, 5.0]])
    free = ur5_model(step_deg=30.0, objectives=["torque", "added_mass", "added_inertia"])
    mass, inertia = free.evaluate(x).objectives[0, 2], free.evaluate(x).objectives[0, 3:]
    torque = free.evaluate(x).objectives[0, :2]
    assert free.evaluate(x).violations[0] == 0.0
    limited = ur5_model(
        step_deg=30.0,
        max_added_mass=20.0,
        max_added_inertia=[inertia[0] - 0.5, inertia[1] + 1.0],
        max_effort_fraction=torque[1] / 150.0 * 0.5,
    )
    assert limited.objective_names == free.objective_names[:2]
    fraction = torque / 150.0 - torque[1] / 150.0 * 0.5
    expected = (mass - 20.0) + 0.5 + np.maximum(fraction, 0.0).sum()
    assert limited.evaluate(x).violations[0] == pytest.approx(expected, rel=1e-12)


def test_a_front_of_torque_against_added_mass():
    """NSGA-II's front over torques and added mass (an ideal given: the added mass's own
    minimum is 0, which the relative criteria cannot divide by)."""
    model = ur5_model(step_deg=30.0, objectives=["torque", "added_mass"], payload_mass=0.0)
    result = minimize(
        model, "nsga2", seed=1, population_size=20, generations=10, ideal=[1.0, 1.0, 1.0]
    )
    front = result.front.objectives
    assert front.shape[1] == 3 and len(front) >= 3
    assert np.ptp(front[:, 2]) > 1.0  # the front spans added mass


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"objectives": ["torque", "mass"]}, "out of torque, force"),
        ({"objectives": ["torque", "torque"]}, "each at most once"),
        ({"objectives": ["force"]}, "needs reaction_forces true"),
        ({"objectives": ["spring_force"]}, "needs at least one spring"),
        ({"max_added_inertia": [1.0]}, "one number per balanced joint"),
        ({"max_added_mass": -1.0}, "max_added_mass must be >= 0"),
        ({"max_effort_fraction": float("nan")}, "must be finite"),
    ],
)
def test_bad_choices_are_refused_with_the_reason(changes, message):
    with pytest.raises(UrdfInputError, match=message):
        ur5_model(step_deg=30.0, **changes)
