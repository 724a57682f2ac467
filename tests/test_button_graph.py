"""Button node in its own process (sim backend: the stand-in GPIO line) over real DDS."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from rtsins_msgs.msg import ButtonEvent

LONG_PRESS_S = 0.5


def test_sim_line_presses_become_short_and_long_events(tmp_path: Path) -> None:
    out = (tmp_path / "button_node.out").open("wb")
    node_proc = subprocess.Popen(
        [sys.executable, "-m", "rtsins_fusion.nodes.button_node", "--ros-args",
         "-p", "backend:=sim", "-p", f"long_press_s:={LONG_PRESS_S}"],
        stdout=out, stderr=subprocess.STDOUT,
    )
    rclpy.init()
    events: list[ButtonEvent] = []
    try:
        node = rclpy.create_node("button_test")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        level = node.create_publisher(Bool, "/button_node/sim_level", qos)
        node.create_subscription(ButtonEvent, "/pole/button", events.append, qos)

        def spin_until(condition, timeout_s: float = 60.0) -> bool:
            deadline = time.monotonic() + timeout_s
            while not condition() and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.02)
            return condition()

        def hold(duration_s: float) -> None:
            level.publish(Bool(data=True))
            spin_until(lambda: False, duration_s)
            level.publish(Bool(data=False))

        assert spin_until(lambda: level.get_subscription_count() > 0), "button node not up"
        assert spin_until(lambda: node.count_publishers("/pole/button") > 0)
        hold(0.1)
        assert spin_until(lambda: len(events) == 1)
        hold(2.5 * LONG_PRESS_S)
        assert spin_until(lambda: len(events) == 2)
        node.destroy_node()
    finally:
        rclpy.shutdown()
        node_proc.send_signal(signal.SIGINT)
        node_proc.wait(timeout=20)
        out.close()
    assert [e.kind for e in events] == [ButtonEvent.SHORT_PRESS, ButtonEvent.LONG_PRESS]
    assert 0.0 < events[0].duration_s < LONG_PRESS_S
    assert events[1].duration_s >= LONG_PRESS_S
    assert events[0].header.stamp.sec > 1_600_000_000  # host time of the release
    assert node_proc.returncode == 0, (tmp_path / "button_node.out").read_text()
