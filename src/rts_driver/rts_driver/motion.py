"""Prism trajectories for the emulator and l-frame <-> spherical geometry.

The l-frame (docs/interfaces.md): origin at the instrument's tilting axis, x towards the Hz
zero, y to the right, z down. Hz grows clockwise seen from above, the zenith angle is measured
from up (-z).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

GON_RAD = math.pi / 200.0
TWO_PI = 2.0 * math.pi


def to_spherical(position_m: np.ndarray) -> tuple[float, float, float]:
    """Convert an l-frame point to (Hz, zenith angle, slope distance).

    Parameters
    ----------
    position_m : np.ndarray
        (3,) point in the l-frame, m.

    Returns
    -------
    tuple[float, float, float]
        hz_rad in [0, 2 pi), zenith_rad in [0, pi], slope_distance_m.
    """
    x, y, z = (float(v) for v in position_m)
    hz_rad = math.atan2(y, x) % TWO_PI
    zenith_rad = math.atan2(math.hypot(x, y), -z)
    return hz_rad, zenith_rad, math.sqrt(x * x + y * y + z * z)


def to_cartesian(hz_rad: float, zenith_rad: float, slope_distance_m: float) -> np.ndarray:
    """Convert (Hz, zenith angle, slope distance) to an l-frame point (z down), m."""
    horizontal_m = slope_distance_m * math.sin(zenith_rad)
    return np.array(
        [
            horizontal_m * math.cos(hz_rad),
            horizontal_m * math.sin(hz_rad),
            -slope_distance_m * math.cos(zenith_rad),
        ]
    )


@dataclass
class Trajectory:
    """Prism centre over time, linearly interpolated, held at the ends.

    Attributes
    ----------
    t_s : np.ndarray
        (N,) increasing trajectory times, s.
    position_m : np.ndarray
        (N, 3) prism centre in the l-frame, m.
    """

    t_s: np.ndarray
    position_m: np.ndarray

    def __post_init__(self) -> None:
        if self.t_s.ndim != 1 or self.position_m.shape != (self.t_s.size, 3):
            raise ValueError("trajectory needs t_s (N,) and position_m (N, 3)")
        if self.t_s.size < 2 or np.any(np.diff(self.t_s) <= 0.0):
            raise ValueError("trajectory times must be at least 2 and strictly increasing")
        if not np.all(np.isfinite(self.position_m)):
            raise ValueError("trajectory positions must be finite")

    def position_at(self, t_s: float) -> np.ndarray:
        """Prism centre at trajectory time ``t_s``, m (l-frame)."""
        return np.array([np.interp(t_s, self.t_s, self.position_m[:, i]) for i in range(3)])

    @property
    def duration_s(self) -> float:
        """Length of the trajectory, s."""
        return float(self.t_s[-1] - self.t_s[0])


def load_motion_csv(path: str | Path) -> Trajectory:
    """Read ``rts_motion.csv`` (header ``t_s,x_m,y_m,z_m``, see docs/interfaces.md).

    Raises
    ------
    ValueError
        If the header or a row is not what the contract says.
    """
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = [h.strip() for h in next(reader, [])]
        if header[:4] != ["t_s", "x_m", "y_m", "z_m"]:
            raise ValueError(f"{path}: header must start with t_s,x_m,y_m,z_m, got {header}")
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                rows.append([float(v) for v in row[:4]])
            except ValueError as exc:
                raise ValueError(f"{path}:{line_no}: not a number: {row}") from exc
    data = np.asarray(rows, dtype=float).reshape(-1, 4)
    return Trajectory(t_s=data[:, 0], position_m=data[:, 1:4])


def builtin_circle(
    duration_s: float = 3600.0,
    centre_m: tuple[float, float, float] = (20.0, 0.0, -0.4),
    radius_m: float = 2.0,
    period_s: float = 40.0,
    rate_hz: float = 50.0,
) -> Trajectory:
    """A slow circle of the prism about 20 m from the instrument (default motion).

    The prism walks a horizontal circle (0.3 m/s at the defaults) and bobs 5 cm vertically, as a
    pole carried by a surveyor would.
    """
    t_s = np.arange(0.0, duration_s + 1.0 / rate_hz, 1.0 / rate_hz)
    phase = TWO_PI * t_s / period_s
    position_m = np.column_stack(
        [
            centre_m[0] + radius_m * np.cos(phase),
            centre_m[1] + radius_m * np.sin(phase),
            centre_m[2] + 0.05 * np.sin(2.0 * TWO_PI * t_s / 1.2),
        ]
    )
    return Trajectory(t_s=t_s, position_m=position_m)
