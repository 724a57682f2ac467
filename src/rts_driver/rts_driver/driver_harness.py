"""Run the tracking driver against the emulator without ROS: tests, benchmark, demo.

:class:`DriverRun` runs a :class:`~rts_driver.tracking.TrackingDriver` in its thread and keeps
what it publishes; :func:`write_motion_csv` and :func:`read_truth` are the emulator's files.
"""

from __future__ import annotations

import csv
import logging
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rts_driver.tracking import DriverConfig, Observation, TrackingDriver


def wait_for(
    predicate: Callable[[], bool], timeout_s: float = 20.0, period_s: float = 0.05
) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` passes; returns its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


class DriverRun:
    """A TrackingDriver in its thread, collecting what it publishes (a context manager)."""

    def __init__(self, config: DriverConfig) -> None:
        self.observations: list[Observation] = []
        self._lock = threading.Lock()
        self.driver = TrackingDriver(config, self._sink, logging.getLogger("test.rts_driver"))
        self.states: list[str] = []
        self._watch = threading.Thread(target=self._watch_states, daemon=True)

    def _sink(self, obs: Observation) -> None:
        with self._lock:
            self.observations.append(obs)

    def _watch_states(self) -> None:
        while not self.driver.stop_event.is_set():
            state = self.driver.status().state
            if not self.states or self.states[-1] != state:
                self.states.append(state)
            time.sleep(0.02)

    def published(self) -> int:
        with self._lock:
            return len(self.observations)

    def snapshot(self) -> list[Observation]:
        with self._lock:
            return list(self.observations)

    def __enter__(self) -> DriverRun:
        self.driver.start()
        self._watch.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.driver.stop()
        self._watch.join(2.0)


def write_motion_csv(path: Path, duration_s: float = 120.0) -> Path:
    """A walk past the instrument: 25 m out, 0.5 m/s sideways, a slow height change (l-frame)."""
    t_s = np.arange(0.0, duration_s, 0.02)
    x_m = 25.0 - 0.05 * t_s
    y_m = -3.0 + 0.5 * np.sin(2 * math.pi * t_s / 30.0) * 3.0
    z_m = -0.3 + 0.1 * np.sin(2 * math.pi * t_s / 7.0)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t_s", "x_m", "y_m", "z_m"])
        writer.writerows(zip(t_s, x_m, y_m, z_m, strict=True))
    return path


def read_truth(path: Path) -> list[dict[str, float]]:
    """Rows of the emulator's truth log."""
    with open(path, newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def driver_config(port: str, **overrides: object) -> DriverConfig:
    """Driver configuration for a run against the emulator at ``port``."""
    values: dict[str, object] = {"port": port, "latency_s": 0.010, "reply_timeout_s": 0.4}
    values.update(overrides)
    return DriverConfig.from_dict(values)
