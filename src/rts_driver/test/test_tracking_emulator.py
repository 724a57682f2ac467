"""The tracking driver (no ROS) against the emulator over a real pseudo-terminal and TCP."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from rts_driver.driver_harness import (
    DriverRun,
    driver_config,
    read_truth,
    wait_for,
    write_motion_csv,
)
from rts_driver.emulator_process import EmulatorProcess
from rts_driver.motion import load_motion_csv, to_spherical

SIGMA_DISTANCE_M = 0.003
DRIFT_PPM = 1000.0  # a poor instrument clock (fast), so a few seconds of fit can see it


def test_observations_follow_the_trajectory(
    tmp_path: Path, emulator_factory: Callable[..., EmulatorProcess]
) -> None:
    motion = write_motion_csv(tmp_path / "rts_motion.csv")
    truth_path = tmp_path / "truth.csv"
    t0_unix_s = time.time() - 5.0  # the walk began 5 s ago (as the demo's --t0 may say)
    emu = emulator_factory(
        "--motion",
        str(motion),
        "--truth-log",
        str(truth_path),
        "--clock-drift-ppm",
        str(DRIFT_PPM),
        "--latency-s",
        "0.010",
        "--t0",
        f"{t0_unix_s:.6f}",
    )
    assert emu.t0_unix_s == pytest.approx(t0_unix_s, abs=1e-6)
    with DriverRun(driver_config(emu.port, latency_s=0.010)) as run:
        assert wait_for(lambda: run.published() >= 150, 40.0), run.driver.status()
        status = run.driver.status()
    observations = run.snapshot()
    truth = {row["hz_rad"]: row for row in read_truth(truth_path)}
    matched = [(obs, truth[obs.hz_rad]) for obs in observations if obs.hz_rad in truth]
    assert len(matched) >= 0.9 * len(observations)

    # the emulated truth is the motion file's trajectory, interpolated at the epoch
    traj = load_motion_csv(motion)
    distance_residuals_m = []
    stamp_errors_s = []
    for obs, row in matched:
        hz_file, zenith_file, d_file = to_spherical(traj.position_at(row["traj_t_s"]))
        assert (hz_file, zenith_file, d_file) == pytest.approx(
            (row["hz_true_rad"], row["zenith_true_rad"], row["distance_true_m"]), abs=1e-9
        )
        assert row["traj_t_s"] == pytest.approx(row["epoch_unix_s"] - emu.t0_unix_s, abs=1e-6)
        assert row["return_code"] in (0.0, 1284.0)
        d_hz = (obs.hz_rad - row["hz_true_rad"] + math.pi) % (2 * math.pi) - math.pi
        assert abs(d_hz) < 6 * obs.sigma_hz_rad, (obs, row)
        assert abs(obs.zenith_rad - row["zenith_true_rad"]) < 6 * obs.sigma_zenith_rad
        # a repeated EDM value is marked, never passed on as new
        assert obs.distance_new == bool(row["distance_new"])
        assert obs.distance_valid == obs.distance_new
        if obs.distance_valid:
            distance_residuals_m.append(obs.slope_distance_m - row["distance_true_m"])
            assert obs.instrument_time_s == row["dist_time_ms"] / 1000.0
        else:
            assert math.isnan(obs.slope_distance_m)
        assert obs.stamp_s < obs.receive_time_s
        stamp_errors_s.append(obs.stamp_s - row["epoch_unix_s"])

    assert len(distance_residuals_m) >= 30
    assert max(abs(r) for r in distance_residuals_m) < 6 * SIGMA_DISTANCE_M
    # the prism constant is applied: no bias beyond the noise of the mean
    assert abs(statistics.fmean(distance_residuals_m)) < 5 * SIGMA_DISTANCE_M / math.sqrt(
        len(distance_residuals_m)
    )
    assert 0.001 < statistics.stdev(distance_residuals_m) < 0.006
    # stamps are at the measurement epoch, not at reception (loose: the machine is shared)
    assert abs(statistics.median(stamp_errors_s)) < 0.005
    sequences = [obs.sequence for obs in observations]
    assert sequences == list(range(1, len(sequences) + 1))
    # the clock fit sees the instrument's drift
    assert status.clock_pairs >= 20
    assert abs(status.clock_drift_ppm - DRIFT_PPM) < 0.4 * DRIFT_PPM, status
    assert status.reconnects == 0 and status.lock_losses == 0


def test_tcp_connection(emulator_factory: Callable[..., EmulatorProcess]) -> None:
    emu = emulator_factory("--tcp-port", "0", "--baud", "0")
    host, port = emu.port.removeprefix("tcp://").split(":")
    config = driver_config("", connection="tcp", tcp_host=host, tcp_port=int(port))
    with DriverRun(config) as run:
        assert wait_for(lambda: run.published() >= 20, 30.0), run.driver.status()
    assert run.driver.status().state == "stopped"
    assert all(0.0 <= obs.hz_rad < 2 * math.pi for obs in run.snapshot())


def test_unreachable_port_keeps_retrying(tmp_path: Path) -> None:
    config = driver_config(str(tmp_path / "no-such-port"), reconnect_max_backoff_s=0.2)
    with DriverRun(config) as run:
        assert wait_for(lambda: run.driver.status().reconnect_attempts >= 2, 20.0)
        status = run.driver.status()
        assert status.state in ("reconnecting", "connecting")
        assert not status.connected
    assert run.published() == 0
