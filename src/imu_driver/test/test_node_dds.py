"""Real rclpy and Fast DDS: imu_driver_node reads the emulator and another process receives."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

WANT = 400


@pytest.mark.parametrize("orientation", [False, True])
def test_node_publishes_calibrated_imu_and_diagnostics(start_emulator, tmp_path: Path,
                                                       orientation: bool) -> None:
    emu = start_emulator("--rate", "400")
    calib = tmp_path / "calib.yaml"
    calib.write_text("bias_m_s2: [0.0, 0.0, 0.19335]\n"
                     "matrix: [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n")
    # the installed console script when the workspace is built, else the module
    entry = shutil.which("imu_driver_node")
    command = [entry] if entry else [sys.executable, "-m", "imu_driver.node"]
    node = subprocess.Popen(
        [*command, "--ros-args", "-p", f"port:={emu.port}",
         "-p", f"calibration_file:={calib}", "-p", "frame_id:=imu_link",
         "-p", f"publish_orientation:={str(orientation).lower()}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    imus: list[Imu] = []
    diags: list[DiagnosticArray] = []
    rclpy.init()
    try:
        sub_node = rclpy.create_node("imu_test_subscriber")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        sub_node.create_subscription(Imu, "/imu/data", imus.append, qos)
        sub_node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
        deadline = time.monotonic() + 60
        while (len(imus) < WANT or not diags) and time.monotonic() < deadline:
            rclpy.spin_once(sub_node, timeout_sec=0.1)
            assert node.poll() is None, node.stdout.read() if node.stdout else ""
        sub_node.destroy_node()
    finally:
        rclpy.shutdown()
        node.terminate()
        node.wait(10)
    assert len(imus) >= WANT
    m = imus[-1]
    assert m.header.frame_id == "imu_link"
    if orientation:  # the device's quaternion: level and still
        assert m.orientation_covariance[0] > 0
        assert abs(m.orientation.w - 1.0) < 1e-6
    else:
        assert m.orientation_covariance[0] == -1.0
    # static level IMU: a = M (raw - b) with raw z = 9.80665
    assert abs(m.linear_acceleration.z - 2 * (9.80665 - 0.19335)) < 1e-4
    assert abs(m.linear_acceleration.x) < 1e-6 and abs(m.angular_velocity.z) < 1e-6
    assert m.angular_velocity_covariance[0] > 0 and m.linear_acceleration_covariance[8] > 0
    stamps = np.array([x.header.stamp.sec + 1e-9 * x.header.stamp.nanosec for x in imus])
    # stamps come from device time: 2.5 ms apart whatever the arrival jitter
    steps = np.diff(stamps[len(stamps) // 2:])
    assert np.all(np.abs(steps - 0.0025) < 5e-4), steps
    assert abs(stamps[-1] - time.time()) < 5.0
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert values["product_code"].startswith("MTi-630")
    assert int(values["dropped_samples"]) == 0
    assert int(values["checksum_errors"]) == 0
    assert float(values["temperature_c"]) == 31.5
