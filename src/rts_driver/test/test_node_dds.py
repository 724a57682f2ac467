"""The node through real rclpy and DDS: it publishes, a subscriber in this process receives."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from rts_driver.emulator_process import EmulatorProcess
from rtsins_msgs.msg import RtsObservation

CONFIG = Path(__file__).resolve().parents[1] / "config" / "rts_driver.yaml"


def test_node_publishes_observations_and_diagnostics(
    emulator_factory: Callable[..., EmulatorProcess],
) -> None:
    emu = emulator_factory()
    node_proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rts_driver.node",
            "--ros-args",
            "--params-file",
            str(CONFIG),
            "-p",
            f"port:={emu.port}",
            "-p",
            "latency_s:=0.01",
            "-p",
            "frame_id:=rts",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    observations: list[RtsObservation] = []
    diagnostics: list[DiagnosticArray] = []
    try:
        node = rclpy.create_node("rts_driver_test_listener", context=context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(RtsObservation, "/rts/observation", observations.append, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 60.0
        tracking = False
        while time.monotonic() < deadline and not (len(observations) >= 30 and tracking):
            executor.spin_once(timeout_sec=0.1)
            tracking = any(
                kv.key == "state" and kv.value == "tracking"
                for array in diagnostics
                for status in array.status
                for kv in status.values
            )
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        os.kill(node_proc.pid, signal.SIGINT)
        try:
            output, _ = node_proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            node_proc.kill()
            output, _ = node_proc.communicate()
    assert len(observations) >= 30, output
    assert tracking, output
    last = observations[-1]
    assert last.header.frame_id == "rts"
    assert 0.0 <= last.hz_rad < 2 * math.pi and 0.0 < last.zenith_rad < math.pi
    assert last.sigma_hz_rad > 0.0 and last.sigma_distance_m > 0.0
    assert any(o.distance_valid and 15.0 < o.slope_distance_m < 25.0 for o in observations)
    stamps = [o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 for o in observations]
    receive = [o.receive_time.sec + o.receive_time.nanosec * 1e-9 for o in observations]
    assert all(s < r for s, r in zip(stamps, receive, strict=True))
    assert abs(stamps[-1] - time.time()) < 120.0  # host realtime clock, not a sim clock
    seqs = [o.sequence for o in observations]
    assert seqs == sorted(seqs)
    # the node stopped cleanly on SIGINT: it stopped the instrument before closing the port
    assert node_proc.returncode == 0, output
    assert "stopping the instrument" in output, output
