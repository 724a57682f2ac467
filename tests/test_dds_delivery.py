"""Real rclpy and Fast DDS: RtsObservation published in this process reaches another process."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from rtsins_msgs.msg import RtsObservation

ECHO = Path(__file__).parent / "helpers" / "rts_echo.py"
COUNT = 50


def make_observation(i: int) -> RtsObservation:
    msg = RtsObservation()
    msg.header.stamp.sec = 1_700_000_000 + i
    msg.header.stamp.nanosec = 133_333_333 * (i % 7)
    msg.header.frame_id = "rts"
    msg.hz_rad = 0.1 + 1e-3 * i
    msg.zenith_rad = math.pi / 2 - 1e-4 * i
    msg.slope_distance_m = 21.5 + 1e-3 * i if i % 5 else math.nan
    msg.distance_valid = bool(i % 5)
    msg.distance_new = bool(i % 3)
    msg.return_code = 0 if i % 5 else 1284
    msg.lock_state = RtsObservation.LOCK_IN
    msg.sigma_hz_rad = 0.3e-3 * math.pi / 200
    msg.sigma_zenith_rad = 0.3e-3 * math.pi / 200
    msg.sigma_distance_m = 0.003
    msg.instrument_time_s = 1234.5 + i / 7.5
    msg.sequence = i
    return msg


def test_observations_cross_processes_intact() -> None:
    echo = subprocess.Popen(
        [sys.executable, str(ECHO), str(COUNT), "20"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert echo.stdout is not None
    assert echo.stdout.readline().strip() == "ready"
    rclpy.init()
    try:
        node = rclpy.create_node("rts_publisher_test")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        pub = node.create_publisher(RtsObservation, "/rts/observation", qos)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert pub.get_subscription_count() == 1, "subscriber process never matched"
        sent = [make_observation(i) for i in range(COUNT)]
        for msg in sent:
            pub.publish(msg)
        out, err = echo.communicate(timeout=30)
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert echo.returncode == 0, err
    got = [json.loads(line) for line in out.splitlines() if line.strip()]
    assert len(got) == COUNT
    for msg, rec in zip(sent, got, strict=True):
        assert rec["sequence"] == msg.sequence
        assert rec["header"]["stamp"] == {"sec": msg.header.stamp.sec,
                                          "nanosec": msg.header.stamp.nanosec}
        assert rec["header"]["frame_id"] == "rts"
        assert rec["hz_rad"] == msg.hz_rad
        assert rec["zenith_rad"] == msg.zenith_rad
        if msg.distance_valid:
            assert rec["slope_distance_m"] == msg.slope_distance_m
        else:
            assert math.isnan(rec["slope_distance_m"])
        assert rec["distance_valid"] == msg.distance_valid
        assert rec["distance_new"] == msg.distance_new
        assert rec["return_code"] == msg.return_code
        assert rec["sigma_distance_m"] == msg.sigma_distance_m
        assert rec["instrument_time_s"] == msg.instrument_time_s
