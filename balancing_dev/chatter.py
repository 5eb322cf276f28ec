"""A plain rclpy talker or listener, for the tests of hosts on a network.

python balancing_dev/chatter.py talk TOPIC COUNT     # once a subscriber matches: COUNT
                                                    # reliable std_msgs/String, then wait
python balancing_dev/chatter.py listen TOPIC COUNT   # print each message; exit after COUNT
python balancing_dev/chatter.py reports TOPIC        # print each GenerationReport's
                                                    # run id and generation until SIGINT
"""

from __future__ import annotations

import contextlib
import signal
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def main(argv: list[str]) -> int:
    mode, topic = argv[1], argv[2]
    count = int(argv[3]) if len(argv) > 3 else 0
    rclpy.init()
    node = rclpy.create_node(f"chatter_{mode}")
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    received = [0]

    def show(message: Any) -> None:
        received[0] += 1
        if mode == "reports":
            print(f"report {message.run_id} {message.generation} {time.monotonic()}", flush=True)
        else:
            print(f"got {message.data}", flush=True)
        if mode == "listen" and received[0] >= count:
            rclpy.try_shutdown()

    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        if mode == "talk":
            publisher = node.create_publisher(String, topic, QOS)
            while publisher.get_subscription_count() == 0:
                time.sleep(0.05)
            for index in range(count):
                publisher.publish(String(data=str(index)))
            print(f"sent {count}", flush=True)
        elif mode == "reports":
            from balancing_interfaces.msg import GenerationReport

            node.create_subscription(GenerationReport, topic, show, QOS)
        else:
            node.create_subscription(String, topic, show, QOS)
        print("ready", flush=True)
        rclpy.spin(node)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
