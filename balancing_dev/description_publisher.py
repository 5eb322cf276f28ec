"""Publish a file's text once on a std_msgs/String topic, transient local (as
robot_state_publisher offers /robot_description), and keep it offered until SIGINT/SIGTERM.

    python balancing_dev/description_publisher.py FILE [TOPIC]
"""

from __future__ import annotations

import contextlib
import signal
import sys
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String


def main(argv: list[str]) -> int:
    text = Path(argv[1]).read_text()
    topic = argv[2] if len(argv) > 2 else "/robot_description"
    rclpy.init()
    node = rclpy.create_node("description_publisher")
    qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    publisher = node.create_publisher(String, topic, qos)
    publisher.publish(String(data=text))
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        rclpy.spin(node)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
