"""A kinematic path: tip epochs taken while the path is active, thinned by time and distance.

ROS-free. :meth:`PathRecorder.start` and :meth:`PathRecorder.stop` bracket a path; while it is
active, :meth:`PathRecorder.add` returns the epochs to record (each becomes one logged
kinematic point) and keeps them for the published path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rtsins_fusion.measurement.tip_sample import TipMeasurement, TipSample


@dataclass(frozen=True)
class PathConfig:
    """Thinning of a path.

    Attributes
    ----------
    min_interval_s : float
        Least time between two recorded epochs, s (0 records every epoch).
    min_spacing_m : float
        Least 3D distance from the previously recorded epoch, m (0 records standing still too).
    """

    min_interval_s: float = 0.2
    min_spacing_m: float = 0.0

    def __post_init__(self) -> None:
        """Refuse negative or non-finite thinning."""
        for name in ("min_interval_s", "min_spacing_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")


@dataclass
class ActivePath:
    """A path being recorded.

    Attributes
    ----------
    path_id : int
        Number of the path.
    label : str
        User label or code of the path.
    points : list of TipMeasurement
        Recorded epochs, oldest first.
    """

    path_id: int
    label: str
    points: list[TipMeasurement] = field(default_factory=list)


class PathRecorder:
    """Start, feed and stop kinematic paths.

    Parameters
    ----------
    config : PathConfig
        Thinning of the recorded epochs.
    """

    def __init__(self, config: PathConfig) -> None:
        self.config = config
        self.active: ActivePath | None = None

    def start(self, path_id: int, label: str = "") -> ActivePath:
        """Start path ``path_id``; raises RuntimeError when one is already active."""
        if self.active is not None:
            raise RuntimeError(f"path {self.active.path_id} is already active")
        self.active = ActivePath(path_id, label)
        return self.active

    def stop(self) -> ActivePath:
        """Stop the active path and return it; raises RuntimeError when none is active."""
        if self.active is None:
            raise RuntimeError("no path is active")
        path, self.active = self.active, None
        return path

    def add(self, sample: TipSample) -> TipMeasurement | None:
        """Offer one epoch; return it as a measurement when it is to be recorded.

        The caller logs the returned measurement and then calls :meth:`commit`, so that a
        point that failed to reach the disk is not in the published path either.
        """
        path = self.active
        if path is None:
            return None
        if path.points:
            last = path.points[-1]
            dt_s = sample.t_s - last.end_s
            # 1 us of slack: stamps k/rate in float are not exact multiples of the interval
            if dt_s <= 0.0 or dt_s < self.config.min_interval_s - 1e-6:
                return None
            spacing_m = float(np.linalg.norm(sample.tip_m - last.position_m))
            if spacing_m < self.config.min_spacing_m:
                return None
        return TipMeasurement.from_sample(sample)

    def commit(self, point: TipMeasurement) -> None:
        """Keep a point that was logged in the active path."""
        if self.active is not None:
            self.active.points.append(point)
