"""A urdf run's displays of its best design, live, in its bag (read by mcap-ros2-support) and
replayed (real processes over DDS)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from balancing_dev.bags import bag_done, independently
from balancing_dev.runs import optimizer_starter, result_of, trigger
from balancing_dev.waits import spin_until, wait_until
from balancing_ros.bag import check_bag, safe_name
from balancing_ros.export.balanced_urdf import export_model, sphere_radius
from balancing_ros.export.scene import design_scene
from balancing_ros.service.model_identity import model_from_settings

ROOT = Path(__file__).resolve().parent.parent
URDF = (
    "--params-file",
    str(ROOT / "config" / "urdf_puma560.yaml"),
    "-p",
    f"urdf.file:={ROOT / 'config' / 'puma560_two_link.urdf'}",
)
NODE = "/balancing_optimizer"
DISPLAYS = [f"{NODE}/{t}" for t in ("best_design_markers", "worst_configuration")]
DISPLAYS.append(f"{NODE}/worst_configuration_unbalanced")


def listen(node) -> dict[str, list]:
    """Subscribe to the three displays with their QoS; returns topic -> messages."""
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray

    from balancing_ros.nodes.qos import DISPLAY_QOS

    got: dict[str, list] = {topic: [] for topic in DISPLAYS}
    for topic, kind in zip(DISPLAYS, (MarkerArray, JointState, JointState), strict=True):
        node.create_subscription(kind, topic, got[topic].append, DISPLAY_QOS)
    return got


def assert_shows(got: dict[str, list], scene, masses: np.ndarray) -> None:
    """The last messages of each display are the scene of the run's best design."""
    markers = got[DISPLAYS[0]][-1].markers
    assert markers[0].action == 3  # DELETEALL, then the scene in place
    spheres = {m.id: m for m in markers if m.ns == "counterweights"}
    assert sorted(spheres) == [0, 1]
    for k, sphere in enumerate(scene.spheres):
        m = spheres[k]
        assert m.header.frame_id == "base_link" and m.type == 2  # SPHERE
        centre = [m.pose.position.x, m.pose.position.y, m.pose.position.z]
        assert centre == pytest.approx(sphere.centre.tolist(), abs=1e-12)
        assert m.scale.x == pytest.approx(2 * sphere_radius(masses[k], 7850.0), rel=1e-12)
    assert [m.ns for m in markers if m.ns == "configuration"] == ["configuration"]
    worst, unbalanced = got[DISPLAYS[1]][-1], got[DISPLAYS[2]][-1]
    assert list(worst.name) == ["joint1", "joint2"] == list(unbalanced.name)
    assert list(worst.position) == pytest.approx(scene.worst.positions.tolist(), abs=1e-12)
    assert list(worst.effort) == pytest.approx(scene.worst.balanced.tolist(), rel=1e-9)
    assert list(unbalanced.effort) == pytest.approx(scene.worst.unbalanced.tolist(), rel=1e-9)


def shows(got: dict[str, list], scene, masses: np.ndarray) -> bool:
    """Whether ``assert_shows`` holds now."""
    try:
        assert_shows(got, scene, masses)
    except (AssertionError, IndexError):
        return False
    return True


def test_a_urdf_run_shows_its_best_design_in_its_bag_and_replay(processes, make_node, tmp_path):
    folder = tmp_path / "bags"
    folder.mkdir()
    recorder = processes.start("balancing-recorder", "--ros-args", "-p", f"output_dir:={folder}")
    run = ("-p", "generations:=25", "-p", "population_size:=20", "-p", "min_subscribers:=2")
    node = optimizer_starter(processes, make_node)(*URDF, *run)
    live = listen(node)
    reply = trigger(node, node.start)
    assert reply.success, reply.message
    result = result_of(node, reply.message, timeout=120.0)
    assert result.status == "succeeded", result.message
    model = model_from_settings(result.settings)
    design = np.array(result.best_parameters)
    scene = design_scene(model, export_model(model), design)
    masses = design[2:]
    # the last scene went out before the result, on other topics: on a loaded machine it can
    # arrive after the result, so wait until it has (or 10 s), then check it
    spin_until(node, lambda: shows(live, scene, masses), 10.0)
    assert_shows(live, scene, masses)

    bag = folder / safe_name(result.run_id)
    wait_until(lambda: bag_done(bag), 60, recorder)
    assert check_bag(bag).complete
    recorded: dict[str, list] = {topic: [] for topic in DISPLAYS}
    for topic, msg in independently(bag):  # decoded from the file's own schemas
        if topic in recorded:
            recorded[topic].append(msg)
    assert all(recorded.values()), {t: len(v) for t, v in recorded.items()}
    last = recorded[DISPLAYS[0]][-1].markers
    spheres = [m for m in last if m.ns == "counterweights"]
    assert [m.pose.position.x for m in spheres] == pytest.approx(
        [float(s.centre[0]) for s in scene.spheres], abs=1e-12
    )
    assert list(recorded[DISPLAYS[1]][-1].effort) == pytest.approx(scene.worst.balanced.tolist())

    # their transient-local copies go with them; the replay waits for the listener alone
    assert processes.stop(node.server) == 0 and processes.stop(recorder) == 0
    listener = make_node("display_listener")
    replayed = listen(listener)
    proc = processes.start(
        "balancing-replay", str(bag), "--rate", "0", "--topics", *DISPLAYS, "--wait", "60"
    )
    assert spin_until(listener, lambda: proc.poll() is not None, 90.0)
    assert proc.returncode == 0
    spin_until(listener, lambda: shows(replayed, scene, masses), 10.0)
    assert_shows(replayed, scene, masses)
