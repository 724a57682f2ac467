"""What the pipeline keeps to go back in time: the state before each IMU sample it processed
while tracking, so that a late input can be put in its place (:mod:`rtsins_fusion.core.pipeline`).

:class:`HistoryEntry` is one sample and the pipeline's state before it; :class:`HistoryRun`
is a run of quiet samples predicted in one kernel call (offline processing), kept whole until
a rewind reaches into it; :class:`Tally` is a Counter that says whether anything was counted,
so the counts a redone sample made can be taken back exactly.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from rtsins_fusion.core.filter import BatchEKF
from rtsins_fusion.core.types import ImuSample, RtsObservation


class Tally(Counter):
    """A Counter that counts its own changes: one integer tells whether anything was counted."""

    changes = 0

    def __setitem__(self, key: str, value: int) -> None:
        self.changes += 1
        super().__setitem__(key, value)

    def __delitem__(self, key: str) -> None:
        self.changes += 1
        super().__delitem__(key)


class HistoryEntry:
    """One IMU sample processed while tracking and the pipeline's state before it."""

    __slots__ = (
        "P",
        "counted",
        "ekf",
        "last_imu_t",
        "last_output_s",
        "last_update_s",
        "phase",
        "rts",
        "sample",
        "t_s",
        "x",
    )

    def __init__(self, sample: ImuSample, ekf: BatchEKF, x: np.ndarray, P: np.ndarray,
                 t_s: float, last_imu_t: float | None, last_output_s: float,
                 last_update_s: float, phase: str) -> None:
        self.sample, self.ekf, self.x, self.P, self.t_s = sample, ekf, x, P, t_s
        self.last_imu_t, self.last_output_s = last_imu_t, last_output_s
        self.last_update_s, self.phase = last_update_s, phase
        self.rts: list[RtsObservation] = []  # epochs processed with this sample
        self.counted: tuple[Counter[str], ...] = ()  # what processing it counted

    @property
    def first_t(self) -> float:
        return self.sample.t_s


class HistoryRun:
    """Quiet samples predicted in one kernel call, with the states before each: what
    :class:`HistoryEntry` objects would hold, made only when a rewind reaches them."""

    __slots__ = ("P_before", "accel", "ekf", "gyro", "last_imu_t", "last_output_s",
                 "last_update_s", "outputs_at", "phase", "stamps", "t_s", "x_before")

    def __init__(self, stamps: list[float], gyro: np.ndarray, accel: np.ndarray,
                 x_before: np.ndarray, P_before: np.ndarray, ekf: BatchEKF, t_s: float,
                 last_imu_t: float | None, last_output_s: float, last_update_s: float,
                 phase: str, outputs_at: Sequence[int] = ()) -> None:
        self.stamps, self.gyro, self.accel = stamps, gyro, accel
        self.outputs_at = list(outputs_at)  # samples of the run that made an output
        self.x_before, self.P_before, self.ekf, self.t_s = x_before, P_before, ekf, t_s
        self.last_imu_t, self.last_output_s = last_imu_t, last_output_s
        self.last_update_s, self.phase = last_update_s, phase

    @property
    def first_t(self) -> float:
        return self.stamps[0]

    @property
    def last_t(self) -> float:
        return self.stamps[-1]

    def filter_times(self) -> list[float]:
        """The filter's time before each sample, then after the last: advanced as
        :meth:`BatchEKF.predict` does it (``t += stamp - t``), so bit for bit the same."""
        times = [self.t_s]
        for t in self.stamps:
            times.append(times[-1] + (t - times[-1]))
        return times

    def entries(self) -> list[HistoryEntry]:
        """The run as one :class:`HistoryEntry` per sample."""
        last_imu = [self.last_imu_t, *self.stamps[:-1]]
        last_output = [self.last_output_s]  # before each sample: the latest output's stamp
        made = set(self.outputs_at)
        for k, t in enumerate(self.stamps[:-1]):
            last_output.append(t if k in made else last_output[-1])
        return [HistoryEntry(ImuSample(t, self.gyro[k], self.accel[k]), self.ekf,
                             self.x_before[k], self.P_before[k], t_filter, last_imu[k],
                             last_output[k], self.last_update_s, self.phase)
                for k, (t, t_filter) in enumerate(zip(self.stamps, self.filter_times(),
                                                      strict=False))]
