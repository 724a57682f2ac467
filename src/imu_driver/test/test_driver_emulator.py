"""The driver against the emulator over real pseudo-terminals and real pyserial at 400 Hz.

The emulator's truth log says which samples it sent and which faults it injected; the driver
must deliver every sample that crossed the line intact, count every fault, and come back after
the port is dropped.
"""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import numpy as np
import serial

from imu_driver.device_setup import DeviceError, MtiDevice, imu_outputs
from imu_driver.driver import DriverConfig, ImuMeasurement, MtiDriver
from imu_driver.emulator import read_truth_log
from imu_driver.mtdata2 import Xdi

LOST_FAULTS = {"drop", "bad_checksum", "truncate"}


class Recorder:
    """Collects measurements with the driver session they came in."""

    def __init__(self) -> None:
        self.items: list[tuple[int, ImuMeasurement]] = []
        self.driver: MtiDriver | None = None
        self.lock = threading.Lock()

    def __call__(self, m: ImuMeasurement) -> None:
        assert self.driver is not None
        with self.lock:
            self.items.append((self.driver.stats.sessions, m))

    def count(self) -> int:
        with self.lock:
            return len(self.items)


def wait_until(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


def test_faults_counted_and_survived_and_port_loss_reconnected(start_emulator,
                                                              tmp_path: Path) -> None:
    truth_path = tmp_path / "truth.csv"
    emu = start_emulator("--truth-log", str(truth_path), "--jitter-ms", "1",
                         "--garbage-every", "41", "--bad-checksum-every", "97",
                         "--truncate-every", "113", "--extended-every", "53",
                         "--drop-every", "151", "--seed", "3")
    rec = Recorder()
    driver = MtiDriver(DriverConfig(port=emu.port, rate_hz=400), rec)
    rec.driver = driver
    driver.start()
    try:
        assert wait_until(lambda: rec.count() >= 1200, 30), driver.stats
        # one-shot faults and line changes through the control channel too
        for command in ("bad_checksum 2", "garbage 300", "jitter 2", "drift 50", "extended 3"):
            assert emu.command(command)["ok"], command
        assert wait_until(lambda: rec.count() >= 1600, 30)
        assert emu.command("drop_port 1.0")["ok"]
        assert wait_until(lambda: driver.stats.sessions >= 2 and driver.connected.is_set(), 30)
        n = rec.count()
        assert wait_until(lambda: rec.count() >= n + 800, 30), driver.stats
        stats = emu.command("stats")
    finally:
        driver.stop()
        emu.stop()
    truth = read_truth_log(truth_path)
    assert stats["drop_port"] == 1
    by_session: dict[int, list[int]] = {}
    for session, m in rec.items:
        by_session.setdefault(session, []).append(m.sample_time_fine)
    assert len(by_session) >= 2, "no samples after the port came back"
    received = {stf for stfs in by_session.values() for stf in stfs}
    lost_in_sessions = 0
    faults_seen: dict[str, int] = {}
    for stfs in by_session.values():
        lo, hi = min(stfs), max(stfs)
        for stf, (_, fault) in truth.items():
            if not lo <= stf <= hi:
                continue
            names = set(fault.split("+")) - {""}
            for name in names:
                faults_seen[name] = faults_seen.get(name, 0) + 1
            if names & LOST_FAULTS:
                lost_in_sessions += 1
                assert stf not in received
            else:
                assert stf in received, f"sample {stf} ({fault or 'clean'}) was sent but lost"
    # every kind of fault happened while the driver listened
    assert set(faults_seen) >= {"garbage", "bad_checksum", "truncate", "extended", "drop"}
    s, f = driver.stats, driver.parser.stats
    assert s.dropped_samples == lost_in_sessions
    assert f.checksum_errors + f.length_errors + f.packet_errors >= (
        faults_seen["bad_checksum"] + faults_seen["truncate"])
    assert f.skipped_bytes >= 32 * faults_seen["garbage"]
    assert f.extended_frames >= faults_seen["extended"]  # setup phases may add some
    assert s.disconnects >= 1 and s.sessions >= 2
    assert s.malformed_messages == 0 and s.time_jumps == 0
    # samples arrive in order and stamps follow device time
    for stfs in by_session.values():
        assert all(b > a for a, b in itertools.pairwise(stfs))


def test_stamp_error_with_line_jitter_and_drift(start_emulator, tmp_path: Path) -> None:
    """Shortened run (the full figure is in imu_driver.bench): 2 ms jitter, 50 ppm drift."""
    truth_path = tmp_path / "truth.csv"
    emu = start_emulator("--truth-log", str(truth_path), "--jitter-ms", "2",
                         "--drift-ppm", "50")
    rec = Recorder()
    arrivals: list[float] = []
    driver = MtiDriver(DriverConfig(port=emu.port), rec)
    rec.driver = driver
    update = driver.clock.update

    def spy(device_s: float, host_s: float) -> None:
        arrivals.append(host_s)
        update(device_s, host_s)

    driver.clock.update = spy  # type: ignore[method-assign]
    driver.start()
    try:
        assert wait_until(lambda: rec.count() >= 400 * 8, 60)
    finally:
        driver.stop()
        emu.stop()
    truth = read_truth_log(truth_path)
    items = [m for _, m in rec.items]
    t_true = np.array([truth[m.sample_time_fine][0] for m in items])
    err = np.array([m.stamp_s for m in items]) - t_true
    raw = np.array(arrivals[:len(items)]) - t_true
    converged = np.array([m.clock_converged for m in items])
    assert converged[-1] and abs(driver.clock.state().drift_ppm - 50) < 25
    late = err[converged][400:]
    # the arrival delays spread over milliseconds, the stamps only by the host's wake-up noise
    # (bounds loose enough for a loaded CI machine; the quiet-host figure is in the bench)
    centre = np.median(late)
    assert abs(centre) < 0.5e-3
    assert np.percentile(np.abs(late - centre), 99) < 0.5e-3
    assert late.std() < 0.5 * raw[converged][400:].std()


def test_setup_checks_acked_rates_and_sets_the_baud_rate(start_emulator) -> None:
    emu = start_emulator("--baud", "460800")
    with serial.Serial(emu.port, 460800, timeout=0.05) as port:
        device = MtiDevice(port)
        device.go_to_config()
        info = device.read_info()
        assert info.product_code.startswith("MTi-630") and info.device_id == 0x02301234
        assert device.read_baudrate() == 460800
        outputs = imu_outputs(400)
        acked = device.configure_outputs(outputs)
        assert dict(acked)[Xdi.DELTA_Q] == 400
        try:
            device.configure_outputs([(Xdi.ACCELERATION, 300)])  # not on the device's grid
            raise AssertionError("a changed rate in the Ack must be refused")
        except DeviceError as exc:
            assert "300" in str(exc)
        device.set_baudrate(921600)
        device.reset()
        assert device.wait_for({0x3E}, 2.0) is not None  # WakeUp after the reboot
        device.go_to_config()
        assert device.read_baudrate() == 921600
        assert device.wakeups_acked >= 1
