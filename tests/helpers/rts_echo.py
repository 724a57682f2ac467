"""Subscribe to /rts/observation in its own process; print each message as one JSON line.

Usage: python rts_echo.py COUNT TIMEOUT_S. Exits 0 after COUNT messages, 1 on timeout.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from rtsins_msgs.msg import RtsObservation


def to_dict(msg: object) -> object:
    """Convert a ROS message to plain Python data, recursively (no rosidl_runtime_py here)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    return msg


def main() -> int:
    count, timeout_s = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("rts_echo")
    received: list[RtsObservation] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(RtsObservation, "/rts/observation", received.append, qos)
    print("ready", flush=True)
    deadline = time.monotonic() + timeout_s
    while len(received) < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    for msg in received:
        print(json.dumps(to_dict(msg)), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if len(received) >= count else 1


if __name__ == "__main__":
    raise SystemExit(main())
