"""The optimiser's displays of a run's best design, for RViz and Foxglove.

For a run whose model has a URDF (``export.balanced_urdf.export_model``), whenever the best
design changes (at most one per ``feedback_period``, as the action feedback, and no sooner
than COST_FACTOR times the last scene's computing time after the last scene, or after the run's
start when a run of the same model timed one before) and at the end (before the result):

- ``~/best_design_markers`` (visualization_msgs/MarkerArray): a DELETEALL, then the
  counterweights as spheres sized by mass at ``counterweight_density`` (namespace
  ``counterweights``, id = the counterweight's index), the springs as lines between their ends
  (``springs``, id = the spring's index) and a text naming the configuration
  (``configuration``, id 0), all in the URDF's root frame at the worst configuration of the
  best design (where its largest |torque| occurs);
- ``~/worst_configuration`` (sensor_msgs/JointState): that configuration, the balanced joints
  then the held ones, with velocity the state's rates and effort the balanced arm's torques
  (N m; NaN for the held joints, which the model does not compute);
- ``~/worst_configuration_unbalanced``: the same configuration with the torques of the arm
  without the design (masses, stiffnesses and initial tensions zero), so each topic's effort
  is one arm's and plots as one line.

All are reliable and transient local (``qos.DISPLAY_QOS``). The scene is computed in
``export.scene`` (no ROS).
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from balancing_ros.models import BalancingModel
from balancing_ros.nodes.qos import DISPLAY_QOS

if TYPE_CHECKING:  # the export modules (pinocchio, the URDF tools) are imported by a run
    from balancing_ros.export.scene import DesignScene
    from balancing_ros.export.torques import WorstConfiguration
    from balancing_ros.models.urdf import UrdfModel

SPHERE_COLOUR = (0.55, 0.57, 0.6, 1.0)  # steel grey
SPRING_COLOUR = (0.95, 0.55, 0.1, 1.0)
SPRING_WIDTH = 0.01  # m
COST_FACTOR = 49.0  # a scene waits at least this many times its computing time after the last


class DesignTopics:
    """The display publishers of a node; ``start`` a run, ``best`` each report, ``finish``."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._markers = node.create_publisher(MarkerArray, "~/best_design_markers", DISPLAY_QOS)
        self._worst = node.create_publisher(JointState, "~/worst_configuration", DISPLAY_QOS)
        self._unbalanced = node.create_publisher(
            JointState, "~/worst_configuration_unbalanced", DISPLAY_QOS
        )
        self._run: DesignRun | None = None
        self._costs: weakref.WeakKeyDictionary[UrdfModel, float] = weakref.WeakKeyDictionary()

    def start(self, model: BalancingModel | None, period: float, density: float) -> None:
        """A run begins: show its designs when its model has a URDF."""
        from balancing_ros.export.balanced_urdf import ExportError, export_model

        self._run = None
        if model is None:
            return
        try:
            urdf_model = export_model(model)
        except ExportError:
            return
        except Exception as exc:  # a display never ends the run
            self.warn(f"cannot show the run's designs: {type(exc).__name__}: {exc}")
            return
        cost = self._costs.get(urdf_model)
        self._run = DesignRun(self, model, urdf_model, period, density, expected_cost=cost)

    def best(self, design: object) -> None:
        """A report's best design (shown when it changed, at most one per period)."""
        if self._run is not None:
            self._run.best(np.asarray(design, dtype=np.float64))

    def finish(self) -> None:
        """The run ended: show its last best design if it was held back."""
        if self._run is not None:
            self._run.flush()
            if self._run.cost is not None:
                self._costs[self._run.urdf_model] = self._run.cost
            self._run = None

    def publish(self, scene: DesignScene) -> None:
        stamp = self._node.get_clock().now().to_msg()
        self._guarded(lambda: self._markers.publish(markers(scene, stamp)))
        worst = scene.worst
        self._guarded(lambda: self._worst.publish(joint_state(worst, worst.balanced, stamp)))
        self._guarded(lambda: self._unbalanced.publish(joint_state(worst, worst.unbalanced, stamp)))

    def warn(self, text: str) -> None:
        self._node.get_logger().warning(text)

    def _guarded(self, send: Callable[[], object]) -> None:
        """Call ``send``; its failure counts only while the node is not shutting down."""
        try:
            send()
        except Exception:
            if self._node.context.ok():
                raise


class DesignRun:
    """One run's displays: the last design seen, the one held back and when the next may go.

    A scene goes out at most once per ``period`` and, as it costs a full load evaluation, no
    sooner than COST_FACTOR times its own computing time after the last (so on a fine grid
    the displays take about 2% of the run's time, and its last scene); with ``expected_cost``
    (the scene's time in the last run of the model) the first one waits as long after the
    start.
    """

    def __init__(
        self,
        topics: DesignTopics,
        model: BalancingModel,
        urdf_model: UrdfModel,
        period: float,
        density: float,
        clock: Callable[[], float] = time.monotonic,
        expected_cost: float | None = None,
    ) -> None:
        self.topics, self.model, self.urdf_model = topics, model, urdf_model
        self.period, self.density, self.clock = period, density, clock
        self.last: np.ndarray | None = None
        self.held: np.ndarray | None = None
        self.cost = expected_cost  # s: the last scene's computing time
        self.next = 0.0 if expected_cost is None else clock() + COST_FACTOR * expected_cost

    def best(self, design: np.ndarray) -> None:
        if self.last is not None and np.array_equal(design, self.last):
            return
        self.last = design
        if self.clock() >= self.next:
            self.show(design)
        else:
            self.held = design

    def flush(self) -> None:
        if self.held is not None:
            self.show(self.held)

    def show(self, design: np.ndarray) -> None:
        self.held = None
        from balancing_ros.export.scene import design_scene

        began = self.clock()
        try:
            scene = design_scene(self.model, self.urdf_model, design, self.density)
        except Exception as exc:  # a display never ends the run: logged, the run goes on
            self.topics.warn(f"cannot show the best design: {type(exc).__name__}: {exc}")
            return
        finally:
            now = self.clock()
            self.cost = now - began
            self.next = now + max(self.period, COST_FACTOR * self.cost)
        self.topics.publish(scene)


def _colour(marker: Marker, rgba: tuple[float, float, float, float]) -> None:
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = rgba


def _point(xyz: np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def markers(scene: DesignScene, stamp: Time) -> MarkerArray:
    """The scene as markers (see the module docstring for namespaces and ids)."""
    out = [Marker(action=Marker.DELETEALL)]
    for k, sphere in enumerate(scene.spheres):
        m = Marker(ns="counterweights", id=k, type=Marker.SPHERE, action=Marker.ADD)
        m.pose.position = _point(sphere.centre)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 2.0 * sphere.radius
        _colour(m, SPHERE_COLOUR)
        m.text = f"{sphere.name}: {sphere.mass:.6g} kg"
        out.append(m)
    for k, spring in enumerate(scene.springs):
        m = Marker(ns="springs", id=k, type=Marker.LINE_LIST, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.points = [_point(spring.end_a), _point(spring.end_b)]
        m.scale.x = SPRING_WIDTH
        _colour(m, SPRING_COLOUR)
        m.text = spring.name
        out.append(m)
    worst = scene.worst
    label = Marker(ns="configuration", id=0, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
    label.pose.orientation.w = 1.0
    label.scale.z = 0.05
    _colour(label, (1.0, 1.0, 1.0, 1.0))
    n_b = int(np.count_nonzero(~np.isnan(worst.balanced)))
    label.text = "worst configuration: " + ", ".join(
        f"{name} = {math.degrees(q):.4g} deg"
        for name, q in zip(worst.names[:n_b], worst.positions[:n_b], strict=True)
    )
    out.append(label)
    for m in out:
        m.header.frame_id = scene.frame
        m.header.stamp = stamp
    return MarkerArray(markers=out)


def joint_state(worst: WorstConfiguration, effort: np.ndarray, stamp: Time) -> JointState:
    """The worst configuration with one arm's torques as effort."""
    msg = JointState(
        name=list(worst.names),
        position=[float(v) for v in worst.positions],
        velocity=[float(v) for v in worst.velocities],
        effort=[float(v) for v in effort],
    )
    msg.header.stamp = stamp
    return msg
