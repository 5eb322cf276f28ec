"""Balanced URDF export: exactly the optimised arm (Pinocchio RNEA), parsers, byte-kept original,
springs' frames and YAML, torques before and after, bad input, the display throttle (no DDS)."""

from __future__ import annotations

import dataclasses
import difflib
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from urdf_parser_py.urdf import URDF

from balancing_dev.urdf_models import ur5_model, ur5_springs_parameters
from balancing_ros.export.balanced_urdf import (
    STEEL_DENSITY,
    ExportError,
    SpringEnds,
    balanced_urdf,
    describe_design,
    export_model,
    sphere_radius,
    spring_from_values,
    springs_path,
    write_description,
)
from balancing_ros.export.torques import (
    BalancedArm,
    joint_torques,
    spring_tensions,
    unbalanced_design,
    worst_configuration,
)
from balancing_ros.models import get_model
from balancing_ros.models.puma560 import PUMA560Model, PUMA560Params
from balancing_ros.models.urdf import UrdfModel, settings_from_parameters
from balancing_ros.service.refusals import ErrorCode

ROOT = Path(__file__).resolve().parent.parent
PUMA_URDF = ROOT / "config" / "puma560_two_link.urdf"
PUMA_DESIGN = np.array([0.12, 0.17, 21.0, 6.5])


def rnea_loads(urdf: str, model: UrdfModel) -> np.ndarray:
    """Pinocchio's RNEA on a URDF text alone over the model's load rows: (n_points, k) =
    balanced torques (N m), then with reaction forces each balanced joint's |force| (N)."""
    robot = pin.buildModelFromXML(urdf)
    robot.gravity = pin.Motion(model.gravity, np.zeros(3))
    data = robot.createData()
    ids = [robot.getJointId(j) for j in model.balanced_joints]
    n_b = len(ids)
    out = []
    for row in model.points:
        q, v, a = pin.neutral(robot), np.zeros(robot.nv), np.zeros(robot.nv)
        for joint, value in model.held.items():
            q[robot.idx_qs[robot.getJointId(joint)]] = value
        for k, j in enumerate(ids):
            q[robot.idx_qs[j]] = np.radians(row[k])
            v[robot.idx_vs[j]], a[robot.idx_vs[j]] = row[n_b + k], row[2 * n_b + k]
        tau = pin.rnea(robot, data, q, v, a)
        values = [tau[robot.idx_vs[j]] for j in ids]
        if model.reaction_forces:
            values += [np.linalg.norm(data.f[j].linear) for j in ids]
        out.append(values)
    return np.array(out)


def assert_relative(actual: np.ndarray, expected: np.ndarray, tol: float = 1e-9) -> None:
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    assert float(np.max(np.abs(actual - expected))) <= tol * scale


@pytest.mark.parametrize("profile", ["trapezoidal", "trapezoidal_phases"])
def test_puma560_design_written_into_its_urdf_gives_the_run_loads(profile: str) -> None:
    model = PUMA560Model(step_deg=20.0, profile=profile)
    written = describe_design(model, PUMA_DESIGN).urdf
    expected = model.evaluate(PUMA_DESIGN[None], return_loads=True)
    assert expected.loads is not None
    loads = rnea_loads(written, export_model(model))
    assert_relative(loads, expected.loads[0])
    assert_relative(np.max(np.abs(loads), axis=0), expected.objectives[0])


def test_ur5_with_held_joints_and_payload_gives_the_model_loads() -> None:
    model = UrdfModel(**_ur5_settings(held={"wrist_1_joint": 0.4}))
    design = np.array([0.21, 0.13, 17.0, 4.5])
    written = describe_design(model, design).urdf
    expected = model.evaluate(design[None], return_loads=True)
    assert expected.loads is not None
    loads = rnea_loads(written, model)
    assert_relative(loads, expected.loads[0])
    assert_relative(np.max(np.abs(loads), axis=0), expected.objectives[0])


def written_spring_loads(
    urdf: str, springs_yaml: str, model: UrdfModel
) -> tuple[np.ndarray, np.ndarray]:
    """Over the model's load rows, from the written files alone: the balanced torques (N m),
    Pinocchio's RNEA on the URDF plus each spring of the YAML, its tension T along the unit
    vector u from frame_a to frame_b mapped through the frames' Jacobians (T (J_b - J_a)^T u,
    what the joints supply against it); and each spring's tension (N). (n_points, n_b),
    (n_points, n_springs)."""
    robot = pin.buildModelFromXML(urdf)
    robot.gravity = pin.Motion(model.gravity, np.zeros(3))
    data = robot.createData()
    springs = yaml.safe_load(springs_yaml)["springs"]
    frames = [(robot.getFrameId(s["frame_a"]), robot.getFrameId(s["frame_b"])) for s in springs]
    ids = [robot.getJointId(j) for j in model.balanced_joints]
    n_b, columns = len(ids), [robot.idx_vs[j] for j in ids]
    torques, tensions = [], []
    for row in model.points:
        q, v, a = pin.neutral(robot), np.zeros(robot.nv), np.zeros(robot.nv)
        for k, j in enumerate(ids):
            q[robot.idx_qs[j]] = np.radians(row[k])
            v[robot.idx_vs[j]], a[robot.idx_vs[j]] = row[n_b + k], row[2 * n_b + k]
        tau = pin.rnea(robot, data, q, v, a).copy()
        pin.computeJointJacobians(robot, data, q)
        pin.updateFramePlacements(robot, data)
        pulls = []
        for spring, (fa, fb) in zip(springs, frames, strict=True):
            chord = data.oMf[fb].translation - data.oMf[fa].translation
            length = float(np.linalg.norm(chord))
            stretch = length - spring["free_length"]
            tension = spring["initial_tension"] + spring["stiffness"] * stretch
            tension = tension if stretch >= 0 else 0.0
            jacobians = [
                pin.getFrameJacobian(robot, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
                for f in (fa, fb)
            ]
            tau += tension * (jacobians[1] - jacobians[0]).T @ (chord / length)
            pulls.append(tension)
        torques.append(tau[columns])
        tensions.append(pulls)
    return np.array(torques), np.array(tensions)


def test_a_ur5_with_springs_written_out_gives_the_model_loads_and_objectives() -> None:
    flat = ur5_springs_parameters() | {
        "spring_free_length_bounds": [0.0, 0.3, 0.0, 0.25],
        "spring_initial_tension_bounds": [0.0, 80.0, 0.0, 60.0],
        "max_speed": [1.0, 1.5],
        "max_acceleration": [2.0, 3.0],
        "objectives": ["torque", "added_mass", "spring_force"],
    }
    model = UrdfModel(**settings_from_parameters(flat))
    rng = np.random.default_rng(7)
    designs = rng.uniform(model.lower_bounds, model.upper_bounds, (3, model.n_variables))
    designs[0, model.variable_names.index("sh_free_length")] = 0.3  # slack at some angles
    slack = 0
    for design in designs:
        written = describe_design(model, design)
        torques, tensions = written_spring_loads(written.urdf, written.springs_yaml, model)
        slack += int(np.sum(tensions == 0.0))
        expected = model.evaluate(design[None], return_loads=True)
        assert expected.loads is not None
        assert_relative(torques, expected.loads[0])
        robot = URDF.from_xml_string(written.urdf.encode())
        added = sum(k.inertial.mass for k in robot.links if k.name.endswith("_counterweight"))
        objectives = [*np.max(np.abs(torques), axis=0), added, tensions.max()]
        for value, reference in zip(objectives, expected.objectives[0], strict=True):
            assert abs(value - reference) <= 1e-9 * max(abs(reference), 1e-300)
    assert slack > 0  # the slack branch is covered


def _ur5_settings(**overrides: object) -> dict[str, object]:
    model = ur5_model()
    settings: dict[str, object] = {
        "description": model.description,
        "balanced_joints": list(model.balanced_joints),
        "counterweights": list(model.counterweights),
        "lower_deg": [-180.0, -180.0],
        "upper_deg": [0.0, 180.0],
        "step_deg": 30.0,
        "payload_mass": 5.0,
        "payload_frame": "tool0",
        "max_speed": [1.0, 1.5],
        "max_acceleration": [2.0, 3.0],
        "reaction_forces": True,
    }
    return settings | overrides


def test_the_written_file_parses_with_urdfdom_and_pinocchio(tmp_path: Path) -> None:
    description = describe_design(PUMA560Model(), PUMA_DESIGN)
    path = tmp_path / "balanced.urdf"
    assert write_description(description, path) == [path]
    robot = URDF.from_xml_string(path.read_text())
    links = {link.name: link for link in robot.links}
    cw = links["x1x3_counterweight"]
    assert cw.inertial.mass == pytest.approx(21.0)
    radius = sphere_radius(21.0, STEEL_DENSITY)
    assert cw.visual.geometry.radius == pytest.approx(radius)
    assert cw.collision.geometry.radius == pytest.approx(radius)
    assert 4 / 3 * math.pi * radius**3 * STEEL_DENSITY == pytest.approx(21.0)
    joint = next(j for j in robot.joints if j.name == "x2x4_counterweight_joint")
    assert (joint.type, joint.parent, joint.child) == ("fixed", "link2", "x2x4_counterweight")
    assert joint.origin.xyz == pytest.approx([-0.17, 0.0, 0.0])
    assert pin.buildModelFromUrdf(str(path)).nq == 2


def test_the_original_text_is_kept_byte_for_byte() -> None:
    original = ur5_model().description
    written = describe_design(ur5_model(), np.array([0.1, 0.1, 3.0, 1.0])).urdf
    matcher = difflib.SequenceMatcher(None, original, written, autojunk=False)
    ops = [op for op in matcher.get_opcodes() if op[0] != "equal"]
    assert [op[0] for op in ops] == ["insert"]
    j1, j2 = ops[0][3:]
    assert written[:j1] + written[j2:] == original
    assert written[j1:j2].count("<link ") == 3  # two counterweights and the payload


def test_a_density_setting_sizes_the_spheres() -> None:
    light = describe_design(PUMA560Model(), PUMA_DESIGN, density=2700.0).urdf
    robot = URDF.from_xml_string(light)
    sphere = next(k for k in robot.links if k.name == "x1x3_counterweight").visual.geometry
    assert sphere.radius == pytest.approx(sphere_radius(21.0, 2700.0))
    assert sphere.radius > sphere_radius(21.0, STEEL_DENSITY)
    with pytest.raises(ExportError, match="density"):
        describe_design(PUMA560Model(), PUMA_DESIGN, density=0.0)


def test_a_massless_counterweight_is_an_inertial_without_geometry() -> None:
    robot = URDF.from_xml_string(describe_design(PUMA560Model(), [0.1, 0.1, 0.0, 3.0]).urdf)
    link = next(k for k in robot.links if k.name == "x1x3_counterweight")
    assert link.inertial.mass == 0.0 and link.visual is None and link.collision is None


def hand_springs() -> list[SpringEnds]:
    """A spring from the base to link 2 of the two-link arm, as spring_values would give it."""
    values = {
        "name": "s1",
        "stiffness": 900.0,
        "free_length": 0.1,
        "initial_tension": 5.0,
        "link_a": "base_link",
        "xyz_a": [0.0, 0.0, 0.3],
        "link_b": "link2",
        "xyz_b": [0.05, 0.0, 0.0],
        "length_limits": [0.05, 0.9],
        "max_force": 700.0,
    }
    return [spring_from_values(values)]


def test_spring_ends_are_frames_and_the_spring_goes_to_yaml(tmp_path: Path) -> None:
    text = PUMA_URDF.read_text()
    cws = [{"name": "c", "link": "link1", "xyz": [-0.1, 0.0, 0.0], "mass": 10.0}]
    description = balanced_urdf(text, cws, hand_springs())
    assert description.spring_frames == ("s1_end_a", "s1_end_b")
    robot = URDF.from_xml_string(description.urdf)
    end_b = next(j for j in robot.joints if j.child == "s1_end_b")
    assert (end_b.parent, end_b.origin.xyz) == ("link2", [0.05, 0.0, 0.0])
    files = write_description(description, tmp_path / "arm.urdf")
    assert files == [tmp_path / "arm.urdf", tmp_path / "arm.springs.yaml"]
    document = yaml.safe_load(files[1].read_text())
    spring = document["springs"][0]
    assert document["root_link"] == "base_link"
    assert (spring["frame_a"], spring["frame_b"]) == ("s1_end_a", "s1_end_b")
    assert (spring["stiffness"], spring["free_length"], spring["initial_tension"]) == (
        900.0,
        0.1,
        5.0,
    )
    assert (spring["length_limits"], spring["max_force"]) == ([0.05, 0.9], 700.0)
    # the tension from the frames' distance, checked by hand at joint1 = joint2 = 0
    arm = BalancedArm(description, np.array([0.0, 0.0, -9.81]))
    ends = arm.frame_positions({"joint1": 0.0, "joint2": 0.0}, list(description.spring_frames))
    length = float(np.linalg.norm(ends[1] - ends[0]))
    assert length == pytest.approx(math.hypot(0.43 + 0.05, 0.3))
    tension = hand_springs()[0].tension(np.array([length, 0.05]))
    assert tension.tolist() == pytest.approx([5.0 + 900.0 * (length - 0.1), 0.0])


def test_spring_tensions_span_the_grid() -> None:
    model = export_model(PUMA560Model(step_deg=20.0))
    text = PUMA_URDF.read_text()
    springs = hand_springs()
    description = balanced_urdf(text, model.counterweight_values(PUMA_DESIGN), springs)
    low, high = spring_tensions(BalancedArm(description, model.gravity), springs, model)[0]
    # by hand: link i turns about -y, so a positive angle lifts it in the x-z plane
    q1, q2 = np.meshgrid(*(np.radians(g) for g in model.grids_deg), indexing="ij")
    x = 0.43 * np.cos(q1) + 0.05 * np.cos(q1 + q2)
    z = 0.43 * np.sin(q1) + 0.05 * np.sin(q1 + q2) - 0.3
    tension = springs[0].tension(np.hypot(x, z))
    assert (low, high) == pytest.approx((tension.min(), tension.max()), rel=1e-12)
    assert low < high


def test_spring_values_must_be_complete() -> None:
    with pytest.raises(ExportError, match="lack stiffness"):
        spring_from_values({"name": "s", "free_length": 0.0, "initial_tension": 0.0,
                            "link_a": "a", "xyz_a": [0, 0, 0], "link_b": "b",
                            "xyz_b": [0, 0, 0]})  # fmt: skip


def test_torques_before_and_after_and_the_worst_configuration() -> None:
    model = export_model(PUMA560Model(step_deg=20.0))
    torques = joint_torques(model, PUMA_DESIGN)
    unbalanced = model.evaluate(unbalanced_design(model, PUMA_DESIGN)).objectives[0]
    balanced = model.evaluate(PUMA_DESIGN).objectives[0]
    for k, t in enumerate(torques):
        assert t.max_before == pytest.approx(unbalanced[k], rel=1e-12)
        assert t.max_after == pytest.approx(balanced[k], rel=1e-12)
        assert t.effort_limit == 1000.0
        assert t.effort_fraction == pytest.approx(balanced[k] / 1000.0)
    first = torques[0]
    assert first.reduction_percent == pytest.approx(
        100 * (unbalanced[0] - balanced[0]) / unbalanced[0]
    )
    assert 0 < first.reduction_percent < 100
    worst = worst_configuration(model, PUMA_DESIGN)
    assert worst.names == ("joint1", "joint2")
    assert float(np.max(np.abs(worst.balanced))) == pytest.approx(float(balanced[:2].max()))
    row = model.points[worst.point]
    again = model.joint_loads(PUMA_DESIGN, row[None, :2], row[None, 2:4], row[None, 4:6])
    assert again[0, 0, :2] == pytest.approx(worst.balanced)
    assert np.degrees(worst.positions) == pytest.approx(row[:2])


def test_bad_input_is_refused_with_what_is_wrong(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="3 values; model 'puma560' has 4") as info:
        describe_design(PUMA560Model(), [0.1, 0.1, 1.0])
    assert info.value.code == ErrorCode.INVALID_REQUEST
    with pytest.raises(ExportError, match="koski1990"):
        describe_design(PUMA560Model(variant="koski1990"), PUMA_DESIGN)
    with pytest.raises(ExportError, match="m1"):
        describe_design(PUMA560Model(params=PUMA560Params(m1=20.0)), PUMA_DESIGN)
    with pytest.raises(ExportError, match="no URDF"):
        apr20 = get_model("apr20")
        describe_design(apr20, np.zeros(apr20.n_variables))
    text = PUMA_URDF.read_text().replace('"tool0"', '"c_counterweight"')
    cws = [{"name": "c", "link": "link1", "xyz": [0.0, 0.0, 0.0], "mass": 1.0}]
    with pytest.raises(ExportError, match="'c_counterweight' already"):
        balanced_urdf(text, cws)


def test_an_unwritable_path_leaves_nothing_behind(tmp_path: Path) -> None:
    description = balanced_urdf(PUMA_URDF.read_text(), [], hand_springs())
    blocker = tmp_path / "file"
    blocker.write_text("kept")
    with pytest.raises(ExportError, match="cannot write"):
        write_description(description, blocker / "arm.urdf")
    (tmp_path / "arm.urdf").mkdir()
    with pytest.raises(ExportError, match="is a folder"):
        write_description(description, tmp_path / "arm.urdf")
    # the URDF cannot be placed (its name is a folder): its springs' YAML is taken back
    (tmp_path / "arm.urdf").rmdir()
    (tmp_path / "arm.urdf").symlink_to(tmp_path / "missing" / "x")
    with pytest.raises(ExportError):
        write_description(description, tmp_path / "missing" / "arm.urdf")
    left = sorted(p.name for p in tmp_path.rglob("*"))
    assert left == ["arm.urdf", "file"], left
    assert springs_path(tmp_path / "arm.urdf").name == "arm.springs.yaml"


def test_the_model_service_reply_of_a_balanced_description() -> None:
    from balancing_ros.export.description import balanced_reply
    from balancing_ros.service.model_service import ModelService, settings_from_flat

    service = ModelService(settings_from_flat({}, counterweight_density=2700.0))
    reply = balanced_reply(service, "puma560", 0, PUMA_DESIGN.tolist())
    assert reply.success, reply.message
    assert reply.urdf == describe_design(PUMA560Model(), PUMA_DESIGN, density=2700.0).urdf
    assert reply.settings_hash == service.settings_hash("puma560", 0)
    assert reply.springs_yaml == ""
    for model, design, code, words in (
        ("puma560", [0.1], ErrorCode.INVALID_REQUEST, "1 values; model 'puma560' has 4"),
        ("apr20", [0.0] * 4, ErrorCode.INVALID_REQUEST, "has no URDF"),
        ("nope", [0.0], ErrorCode.INVALID_REQUEST, "nope"),
        ("urdf", [0.0], ErrorCode.MODEL_UNAVAILABLE, "not configured"),
    ):
        refused = balanced_reply(service, model, 1 if model == "apr20" else 0, design)
        assert (refused.success, refused.error_code, refused.urdf) == (False, code, "")
        assert words in refused.message


class SprungModel(UrdfModel):
    """The two-link arm with one hand-made spring (until the model has springs of its own)."""

    def spring_values(self, design: object) -> list[dict[str, object]]:
        return [dataclasses.asdict(hand_springs()[0])]


def test_the_scene_puts_spheres_and_springs_where_the_urdf_has_them() -> None:
    from balancing_ros.export.scene import design_scene

    base = export_model(PUMA560Model(step_deg=20.0))
    model = SprungModel(
        description=base.description,
        balanced_joints=list(base.balanced_joints),
        counterweights=list(base.counterweights),
        payload_mass=2.0,
        payload_frame="tool0",
        step_deg=20.0,
    )
    scene = design_scene(model, model, PUMA_DESIGN, density=STEEL_DENSITY)
    assert scene.frame == "base_link"
    q1, q2 = scene.worst.positions
    u1 = np.array([math.cos(q1), 0.0, math.sin(q1)])
    u12 = np.array([math.cos(q1 + q2), 0.0, math.sin(q1 + q2)])
    first, second = scene.spheres
    assert first.centre == pytest.approx(-0.12 * u1)
    assert second.centre == pytest.approx(0.43 * u1 - 0.17 * u12)
    assert (first.mass, first.radius) == (21.0, sphere_radius(21.0, STEEL_DENSITY))
    (spring,) = scene.springs
    assert spring.end_a == pytest.approx([0.0, 0.0, 0.3])
    assert spring.end_b == pytest.approx(0.43 * u1 + 0.05 * u12)
    assert "s1_end_a" in describe_design(model, PUMA_DESIGN).urdf


def test_designs_are_shown_when_they_change_at_most_once_per_period() -> None:
    from balancing_ros.nodes.design_topics import DesignRun

    class Topics:
        def __init__(self) -> None:
            self.shown: list[np.ndarray] = []

        def publish(self, scene: object) -> None:
            self.shown.append(np.array([s.mass for s in scene.spheres]))  # type: ignore[attr-defined]

        def warn(self, text: str) -> None:
            raise AssertionError(text)

    now = [0.0]
    model = PUMA560Model(step_deg=30.0)
    topics = Topics()
    run = DesignRun(topics, model, export_model(model), 1.0, STEEL_DENSITY, lambda: now[0])  # type: ignore[arg-type]
    first, second, third = (PUMA_DESIGN + np.array([0, 0, k, 0]) for k in (0.0, 1.0, 2.0))
    run.best(first)
    run.best(first)  # unchanged: nothing
    now[0] = 0.5
    run.best(second)  # within the period: held
    run.best(third)
    assert [m[0] for m in topics.shown] == [21.0]
    now[0] = 1.2
    run.best(third)  # the same as the held one: still held
    run.flush()
    assert [m[0] for m in topics.shown] == [21.0, 23.0]
    run.flush()
    assert len(topics.shown) == 2
