"""Button node in its own process (sim backend: the stand-in GPIO line) over real DDS."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Joy

from rtsins_msgs.msg import ButtonEvent

LONG_PRESS_S = 1.0


def test_sim_line_presses_become_short_and_long_events(tmp_path: Path) -> None:
    out_path = tmp_path / "button_node.out"
    with out_path.open("wb") as out:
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
        line = node.create_publisher(Joy, "/button_node/sim_line", qos)
        node.create_subscription(ButtonEvent, "/pole/button", events.append, qos)

        def spin_until(condition, timeout_s: float = 60.0) -> bool:
            deadline = node.get_clock().now() + Duration(seconds=timeout_s)
            while not condition() and node.get_clock().now() < deadline:
                rclpy.spin_once(node, timeout_sec=0.02)
            return condition()

        def change(level: int, ago_s: float, buttons: list[int] | None = None) -> None:
            msg = Joy(buttons=[level] if buttons is None else buttons)
            msg.header.stamp = (node.get_clock().now() - Duration(seconds=ago_s)).to_msg()
            line.publish(msg)

        assert spin_until(lambda: line.get_subscription_count() > 0), out_path.read_text()
        assert spin_until(lambda: node.count_publishers("/pole/button") > 0)
        # stamped changes: the press lengths are the stamps', whenever DDS delivers them
        change(1, 0.35)
        change(0, 0.10)  # short: 0.25 s
        assert spin_until(lambda: len(events) == 1), out_path.read_text()
        # the next press starts after that release (the line's changes are in time order)
        spin_until(lambda: False, 2.0)
        change(1, 2.00, buttons=[1, 0])
        change(0, 0.50, buttons=[0, 1])  # long: 1.5 s (another button moves: not ours)
        change(1, 0.4, buttons=[])  # no button 0: rejected, counted, no crash
        assert spin_until(lambda: len(events) == 2), out_path.read_text()
        node.destroy_node()
    finally:
        rclpy.shutdown()
        node_proc.send_signal(signal.SIGINT)
        node_proc.wait(timeout=20)
    assert [e.kind for e in events] == [ButtonEvent.SHORT_PRESS, ButtonEvent.LONG_PRESS]
    # to the clock reading's jitter (a loaded machine preempts between two reads); taken on
    # arrival, both presses would have lasted about 0 s (published back to back)
    assert abs(events[0].duration_s - 0.25) < 0.02
    assert abs(events[1].duration_s - 1.5) < 0.02
    assert events[0].header.stamp.sec > 1_600_000_000  # host time of the release
    assert node_proc.returncode == 0, out_path.read_text()
