"""Benchmarks of the IMU driver: decoder throughput, and stamps against the emulator's truth.

``run()`` returns the figures for ``make bench``; ``python -m imu_driver.bench`` prints them.

- ``frames_per_s``: 400 Hz-style MTData2 frames (counter, time, DeltaQ/DeltaV, rate,
  acceleration, status, temperature; 95 bytes) framed, checked and decoded per second, fed in
  4 kB chunks; median of repeats. ``framing_only_frames_per_s`` leaves the decode out.
- ``driver_*``: the driver against ``mti-emulator`` over a real pseudo-terminal at 400 Hz with
  2 ms of uniform line jitter and 50 ppm clock drift: samples delivered per second, lost
  samples, CPU time of the process per sample, and the stamp error (stamp - true sample time)
  after 10 s and after 60 s (the clock model's window full). What remains is mostly the
  latency floor of the host's pty path (never observable from the data);
  ``stamp_error_minus_floor_*`` removes the floor measured in a jitter-free run, as a
  deployment does with its ``latency_s`` parameter.
- ``node_cpu_share_of_one_core_at_400hz``: the whole ``imu_driver_node`` process (reader,
  rclpy publish of every sample, diagnostics) against the emulator.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from imu_driver.device_setup import imu_outputs
from imu_driver.driver import DriverConfig, ImuMeasurement, MtiDriver
from imu_driver.emulator import EmulatorProcess, delta_q, read_truth_log
from imu_driver.mtdata2 import Xdi, decode_mtdata2, encode_mtdata2
from imu_driver.xbus_framing import FrameParser, Mid, build_frame


def sample_stream(n: int) -> bytes:
    """``n`` frames with the driver's full 400 Hz output set."""
    rng = np.random.default_rng(0)
    frames = []
    for k in range(n):
        gyro = rng.normal(0, 0.1, 3)
        accel = rng.normal(0, 0.1, 3) + np.array([0.0, 0.0, 9.81])
        values = {Xdi.PACKET_COUNTER: k & 0xFFFF, Xdi.SAMPLE_TIME_FINE: 25 * k,
                  Xdi.DELTA_Q: delta_q(gyro, 0.0025), Xdi.DELTA_V: (accel * 0.0025).tolist(),
                  Xdi.RATE_OF_TURN: gyro.tolist(), Xdi.ACCELERATION: accel.tolist(),
                  Xdi.STATUS_WORD: 0, Xdi.TEMPERATURE: 31.5}
        payload = encode_mtdata2((xdi, values[xdi]) for xdi, _ in imu_outputs(400))
        frames.append(build_frame(Mid.MTDATA2, payload))
    return b"".join(frames)


def decoder_throughput(n: int = 20_000, repeats: int = 5) -> dict[str, float]:
    """Frames per second through the parser, with and without MTData2 decoding."""
    stream = sample_stream(n)
    chunks = [stream[i:i + 4096] for i in range(0, len(stream), 4096)]
    full, framing = [], []
    for _ in range(repeats):
        parser = FrameParser()
        t = time.perf_counter()
        count = 0
        for c in chunks:
            for f in parser.feed(c):
                decode_mtdata2(f.data)
                count += 1
        full.append(count / (time.perf_counter() - t))
        parser = FrameParser()
        t = time.perf_counter()
        count = sum(len(parser.feed(c)) for c in chunks)
        framing.append(count / (time.perf_counter() - t))
        assert count == n
    return {"frames_per_s": statistics.median(full),
            "framing_only_frames_per_s": statistics.median(framing),
            "frame_bytes": len(stream) / n}


def driver_run(seconds: float, jitter_ms: float,
               drift_ppm: float) -> tuple[dict[str, Any], np.ndarray]:
    """The driver against the emulator: figures, and the stamp errors after convergence."""
    with tempfile.TemporaryDirectory() as tmp:
        truth_path = Path(tmp) / "truth.csv"
        emu = EmulatorProcess(["--jitter-ms", str(jitter_ms), "--drift-ppm", str(drift_ppm),
                               "--truth-log", str(truth_path)])
        got: list[ImuMeasurement] = []
        driver = MtiDriver(DriverConfig(port=emu.port), got.append)
        driver.start()
        deadline = time.monotonic() + 30
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        if not got:
            raise RuntimeError(f"driver got no sample: {driver.stats.last_error}")
        cpu0, t0, n0 = time.process_time(), time.monotonic(), len(got)
        time.sleep(seconds)
        cpu1, t1, n1 = time.process_time(), time.monotonic(), len(got)
        driver.stop()
        emu.stop()
        truth = {stf: t_s for stf, (t_s, _) in read_truth_log(truth_path).items()}
    stfs = [m.sample_time_fine for m in got]
    sent = [s for s in truth if stfs[0] <= s <= stfs[-1]]
    err = np.array([m.stamp_s - truth[m.sample_time_fine] for m in got])
    figures: dict[str, Any] = {
        "samples_per_s": (n1 - n0) / (t1 - t0),
        "samples_lost": len(sent) - len(set(stfs)),
        "cpu_us_per_sample": 1e6 * (cpu1 - cpu0) / max(1, n1 - n0),
        "drift_ppm_estimated": driver.clock.state().drift_ppm,
        "seconds": seconds,
    }
    # after the model's first blocks (10 s), and once its 60 s window is full
    for label, skip_s in (("", 10.0), ("window_full_", 60.0)):
        late = err[int(400 * skip_s):]
        if len(late) < 400 * 10:
            continue
        figures.update({
            f"stamp_error_{label}mean_s": float(late.mean()),
            f"stamp_error_{label}std_s": float(late.std()),
            f"stamp_error_{label}max_abs_s": float(np.abs(late).max()),
            f"stamp_error_{label}p99_abs_s": float(np.percentile(np.abs(late), 99)),
        })
    return figures, err[4000:]


def node_cpu(seconds: float = 15.0) -> dict[str, float]:
    """CPU share of one core that ``imu_driver_node`` needs at 400 Hz against the emulator."""
    emu = EmulatorProcess([])
    port = emu.port
    node = subprocess.Popen([sys.executable, "-m", "imu_driver.node", "--ros-args",
                             "-p", f"port:={port}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tick_s = 1.0 / os.sysconf("SC_CLK_TCK")

    def cpu_s() -> float:
        fields = Path(f"/proc/{node.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) * tick_s

    try:
        time.sleep(5.0)  # startup and setup
        c0, t0 = cpu_s(), time.monotonic()
        time.sleep(seconds)
        share = (cpu_s() - c0) / (time.monotonic() - t0)
    finally:
        node.terminate()
        node.wait(10)
        emu.stop()
    return {"node_cpu_share_of_one_core_at_400hz": share}


def run(seconds: float = 120.0) -> dict[str, Any]:
    """All figures (about ``seconds + 70`` s)."""
    out: dict[str, Any] = decoder_throughput()
    floor, _ = driver_run(30.0, 0.0, 0.0)
    figures, late = driver_run(seconds, 2.0, 50.0)
    out.update({f"driver_{k}": v for k, v in figures.items()})
    out.update(node_cpu())
    out["latency_floor_s"] = floor["stamp_error_mean_s"]
    corrected = np.abs(late - floor["stamp_error_mean_s"])
    out["stamp_error_minus_floor_max_abs_s"] = float(corrected.max())
    out["stamp_error_minus_floor_p99_abs_s"] = float(np.percentile(corrected, 99))
    return out


def main() -> int:
    """Print the figures as JSON."""
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 120.0
    print(json.dumps(run(seconds), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
