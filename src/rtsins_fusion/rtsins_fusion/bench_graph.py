"""Benchmark of offline processing and of the live graph (``make bench``).

- ``offline.realtime_factor``: bag duration over wall time of ``smartpole-offline``'s core loop
  on the simulated 30 s scenario (median of runs).
- ``graph.latency_ms``: an RTS observation published (host time at publish) to the
  ``/fusion/odometry`` of its epoch received, between processes over DDS: this process plays
  the simulated IMU and RTS in real time with live stamps, the fusion node runs as its own
  process. It includes the reorder buffer (``reorder_buffer_s``) by design.
"""

from __future__ import annotations

import bisect
import os
import random
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from rtsins_fusion.bagio.input_bag import write_simulated_bag
from rtsins_fusion.fusion_parameters import read_parameters_file
from rtsins_fusion.graph_profile import resolve_file

OFFLINE_RUNS = 3
LIVE_DURATION_S = 14.0
MATCH_TOLERANCE_NS = 2_000  # stamps pass through float seconds inside the core


def _params_file(directory: Path) -> tuple[Path, dict]:
    from rtsins_fusion.core.simulation import Scenario

    params = read_parameters_file(resolve_file("pkg://rtsins_fusion/config/fusion.yaml"))
    params["gravity_m_s2"] = Scenario().gravity_m_s2
    path = directory / "fusion_bench.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return path, params


def bench_offline(directory: Path, params: dict) -> dict:
    """Median real-time factor of offline processing of the 30 s scenario."""
    from rtsins_fusion.offline import process_bag

    bag = directory / "scenario"
    write_simulated_bag(bag)
    factors = []
    for run in range(OFFLINE_RUNS):
        result = process_bag(bag, directory / f"offline_{run}", params, progress=False)
        factors.append(result.realtime_factor)
    return {"realtime_factor": statistics.median(factors), "runs": OFFLINE_RUNS,
            "bag_duration_s": 30.0, "per_run": factors}


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


def bench_latency(params_file: Path) -> dict:
    """RTS published -> /fusion/odometry of that epoch received, ms (fusion node in a process)."""
    import dataclasses

    import numpy as np
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from rtsins_fusion.core.simulation import Scenario, simulate_run
    from rtsins_fusion.nodes.conversions import set_stamp, stamp_to_ns
    from rtsins_msgs.msg import RtsObservation

    domain = random.randint(120, 230)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    fusion = subprocess.Popen(
        [sys.executable, "-m", "rtsins_fusion.nodes.fusion_node", "--ros-args",
         "--params-file", str(params_file)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    sim = simulate_run(dataclasses.replace(Scenario(), duration_s=LIVE_DURATION_S))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    published: dict[int, float] = {}
    keys: list[int] = []
    latencies: list[float] = []
    lock = threading.Lock()
    try:
        node = rclpy.create_node("bench_graph", context=context)
        qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        imu_pub = node.create_publisher(Imu, "/imu/data", qos)
        rts_pub = node.create_publisher(RtsObservation, "/rts/observation", qos)

        def on_odometry(msg: Odometry) -> None:
            now = time.time()
            t_ns = stamp_to_ns(msg.header.stamp)
            with lock:
                i = bisect.bisect_left(keys, t_ns - MATCH_TOLERANCE_NS)
                if i < len(keys) and abs(keys[i] - t_ns) <= MATCH_TOLERANCE_NS:
                    latencies.append((now - published[keys[i]]) * 1e3)

        node.create_subscription(Odometry, "/fusion/odometry", on_odometry, qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        deadline = time.monotonic() + 60
        while (imu_pub.get_subscription_count() == 0 or rts_pub.get_subscription_count() == 0
               or node.count_publishers("/fusion/odometry") == 0):
            if time.monotonic() > deadline or fusion.poll() is not None:
                raise RuntimeError("the fusion node did not come up")
            time.sleep(0.05)
        time.sleep(0.5)
        events = sorted([(s.t_s, 0, s) for s in sim.imu] + [(o.t_s, 1, o) for o in sim.rts],
                        key=lambda e: (e[0], e[1]))
        t0 = time.time() + 0.2
        for t_s, kind, item in events:
            delay = t0 + t_s - time.time()
            if delay > 0:
                time.sleep(delay)
            stamp_ns = round((t0 + t_s) * 1e9)
            if kind == 0:
                msg = Imu()
                set_stamp(msg.header.stamp, stamp_ns)
                msg.header.frame_id = "imu_link"
                g = np.asarray(item.gyro_rad_s) * [1, -1, -1]
                a = np.asarray(item.accel_m_s2) * [1, -1, -1]
                msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = g
                a_msg = msg.linear_acceleration
                a_msg.x, a_msg.y, a_msg.z = a
                imu_pub.publish(msg)
            else:
                msg = RtsObservation()
                set_stamp(msg.header.stamp, stamp_ns)
                msg.hz_rad, msg.zenith_rad = item.hz_rad, item.zenith_rad
                msg.slope_distance_m = item.slope_distance_m
                msg.distance_valid = msg.distance_new = True
                msg.lock_state = RtsObservation.LOCK_IN
                msg.sigma_hz_rad, msg.sigma_zenith_rad = item.sigma_hz_rad, item.sigma_zenith_rad
                msg.sigma_distance_m = item.sigma_distance_m
                with lock:
                    published[stamp_ns] = time.time()
                    bisect.insort(keys, stamp_ns)
                rts_pub.publish(msg)
        time.sleep(1.0)
        executor.shutdown(timeout_sec=2.0)
    finally:
        rclpy.try_shutdown(context=context)
        fusion.terminate()
        try:
            fusion.wait(timeout=10)
        except subprocess.TimeoutExpired:
            fusion.kill()
    if not latencies:
        raise RuntimeError("no /fusion/odometry matched an RTS epoch")
    return {"latency_ms": {"median": statistics.median(latencies),
                           "p99": _percentile(latencies, 0.99), "n": len(latencies)},
            "rts_published": len(published)}


def run() -> dict:
    """Both figures, for ``make bench`` (scripts/bench.py)."""
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        directory = Path(tmp)
        params_file, params = _params_file(directory)
        offline = bench_offline(directory, params)
        graph = bench_latency(params_file)
    graph["reorder_buffer_s"] = params["reorder_buffer_s"]
    return {"offline": offline, "graph": graph}


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
