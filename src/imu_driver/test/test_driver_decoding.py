"""The driver's message handling on the real capture, and the emulator's motion file path."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from imu_driver.driver import DriverConfig, ImuMeasurement, MtiDriver
from imu_driver.mtdata2 import Xdi, decode_mtdata2, encode_mtdata2
from imu_driver.xbus_framing import Frame, FrameParser, Mid

DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "xsens-mti-g-710"
STF_START = 123_456_789  # the emulator's default SampleTimeFine of trajectory time 0


def test_gnss_messages_with_older_times_are_not_drops() -> None:
    """Capture 1: 96 IMU messages at 100 Hz, 4 GNSS PVT messages with older SampleTimeFine."""
    got: list[ImuMeasurement] = []
    driver = MtiDriver(DriverConfig(port="unused", rate_hz=100), got.append)
    frames = FrameParser().feed((DATA / "1" / "output.bin").read_bytes())
    t = 1.8e9
    for frame in frames:
        t += 0.01
        driver._handle(frame, t)
    assert driver.stats.other_messages == 4
    assert driver.stats.dropped_samples == 0 and driver.stats.time_jumps == 0
    assert len(got) == 96
    # DeltaV / dt equals the Acceleration output of the same message to float32 precision
    assert abs(got[0].accel_m_s2[1] - (-7.255744934082031)) < 1e-4
    # the same capture with every third IMU message removed: each removal is one drop
    driver2 = MtiDriver(DriverConfig(port="unused", rate_hz=100), lambda m: None)
    imu_index = 0
    removed = 0
    for frame in frames:
        if "delta_v" in decode_mtdata2(frame.data):
            imu_index += 1
            if imu_index % 3 == 0 and imu_index < 96:
                removed += 1
                continue
        driver2._handle(frame, t)
    assert driver2.stats.dropped_samples == removed


def test_motion_rows_are_sent_as_they_are_and_clipping_is_flagged(start_emulator,
                                                                  tmp_path: Path) -> None:
    n = 4000
    i = np.arange(n)
    rows = np.column_stack([i / 400.0, 1e-3 * (i % 97), -2e-3 * (i % 13), 0.5 * np.sin(i / 50),
                            0.01 * (i % 7), -0.02 * (i % 11), 9.80665 + 0.001 * (i % 5)])
    rows[i % 500 == 250, 6] = 150.0  # beyond the 10 g range
    csv = tmp_path / "imu_motion.csv"
    header = "t_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,accel_x_m_s2,accel_y_m_s2,accel_z_m_s2"
    np.savetxt(csv, rows, delimiter=",", header=header, comments="", fmt="%.9g")
    emu = start_emulator("--motion", str(csv), "--t0", f"{time.time() - 1.0:.6f}")
    got: list[ImuMeasurement] = []
    driver = MtiDriver(DriverConfig(port=emu.port), got.append)
    driver.start()
    deadline = time.monotonic() + 30
    while len(got) < 1200 and time.monotonic() < deadline:
        time.sleep(0.05)
    driver.stop()
    assert len(got) >= 1200
    clipped = 0
    for m in got:
        k = (m.sample_time_fine - STF_START) // 25
        row = rows[min(max(k, 0), n - 1)]
        assert np.allclose(m.gyro_rad_s, row[1:4], atol=2e-4), (k, m.gyro_rad_s, row[1:4])
        want_accel = np.clip(row[4:7], -98.0665, 98.0665)
        assert np.allclose(m.accel_m_s2, want_accel, atol=1e-3), (k, m.accel_m_s2, row[4:7])
        if row[6] > 98.0665:
            clipped += 1
            assert m.status_word & (1 << 19) and m.status_word & (1 << 10)  # clip, ClipAccZ
    assert clipped >= 1 and driver.stats.clipped_samples == clipped


def test_sample_time_fine_wrap_on_the_line(start_emulator) -> None:
    """MTi-630: SampleTimeFine wraps at 2^32 about 2 s into the run; no jump, no drop."""
    emu = start_emulator("--stf-start", str(2**32 - 400 * 25 * 2))
    got: list[ImuMeasurement] = []
    driver = MtiDriver(DriverConfig(port=emu.port), got.append)
    driver.start()
    deadline = time.monotonic() + 30
    while (not got or got[-1].sample_time_fine > 2**31) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    driver.stop()
    stfs = [m.sample_time_fine for m in got]
    assert stfs[0] > 2**31 and stfs[-1] < 2**31, "the run did not cross the wrap"
    device_s = np.array([m.device_time_s for m in got])
    assert np.allclose(np.diff(device_s), 0.0025)
    assert driver.stats.time_jumps == 0 and driver.stats.dropped_samples == 0


def imu_frame(stf: int) -> Frame:
    payload = encode_mtdata2([(Xdi.SAMPLE_TIME_FINE, stf), (Xdi.DELTA_Q, (1.0, 0.0, 0.0, 0.0)),
                              (Xdi.DELTA_V, (0.0, 0.0, 0.0245))])
    return Frame(0xFF, Mid.MTDATA2, payload)


def test_device_clock_restart_is_a_time_jump_not_drops() -> None:
    got: list[ImuMeasurement] = []
    driver = MtiDriver(DriverConfig(port="unused"), got.append)
    stfs = [10_000_000 + 25 * i for i in range(5)]
    stfs += [100 + 25 * i for i in range(5)]  # restart: back to almost zero
    stfs += [stfs[-1]]  # a duplicate
    stfs += [2**31 + 25 * i for i in range(3)]  # a jump forward by days
    stfs += [2**31 + 25 * 4]  # one sample lost
    for i, stf in enumerate(stfs):
        driver._handle(imu_frame(stf), 1.8e9 + 0.0025 * i)
    s = driver.stats
    assert s.time_jumps == 2 and s.duplicate_samples == 1 and s.dropped_samples == 1
    assert len(got) == len(stfs) - 1
    assert driver.clock.resets == 0  # restarted by the driver, not by the step detector


def test_a_failing_consumer_does_not_kill_the_reader(start_emulator) -> None:
    emu = start_emulator()
    got: list[ImuMeasurement] = []

    def consumer(m: ImuMeasurement) -> None:
        if not got:
            got.append(m)
            raise RuntimeError("consumer bug")
        got.append(m)

    driver = MtiDriver(DriverConfig(port=emu.port), consumer)
    driver.start()
    deadline = time.monotonic() + 30
    while len(got) < 400 and time.monotonic() < deadline:
        time.sleep(0.05)
    driver.stop()
    assert len(got) >= 400
    assert driver.stats.internal_errors == 1 and driver.stats.sessions >= 2
    assert "consumer bug" in driver.stats.last_error


def test_device_orientation_when_requested(start_emulator, tmp_path: Path) -> None:
    """A constant yaw rate: the emulator's quaternion turns about z, and the driver passes it."""
    n = 4000
    rows = np.zeros((n, 7))
    rows[:, 0] = np.arange(n) / 400.0
    rows[:, 3] = 0.5  # rad/s about z
    rows[:, 6] = 9.80665
    csv = tmp_path / "imu_motion.csv"
    header = "t_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,accel_x_m_s2,accel_y_m_s2,accel_z_m_s2"
    np.savetxt(csv, rows, delimiter=",", header=header, comments="", fmt="%.9g")
    emu = start_emulator("--motion", str(csv))
    got: list[ImuMeasurement] = []
    driver = MtiDriver(DriverConfig(port=emu.port, orientation=True), got.append)
    driver.start()
    deadline = time.monotonic() + 30
    while len(got) < 200 and time.monotonic() < deadline:
        time.sleep(0.05)
    driver.stop()
    quats = np.array([m.orientation_wxyz for m in got])
    assert np.allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-6)
    assert np.allclose(quats[:, 1:3], 0.0, atol=1e-6)
    yaw = 2 * np.arctan2(quats[:, 3], quats[:, 0])
    steps = np.angle(np.exp(1j * np.diff(yaw)))
    assert np.allclose(steps, 0.5 / 400, atol=1e-5)  # 0.5 rad/s at 400 Hz
