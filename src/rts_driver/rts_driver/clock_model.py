"""Online fit of the instrument's clock against the host clock: offset and drift.

Model: ``instrument_s - host_s = offset_s + drift * (host_s - host_ref_s)`` over a sliding
window of (host stamp, instrument time) pairs, relative to the first pair so the numbers stay
small; ``drift_ppm`` > 0 means the instrument clock runs fast. Host stamps of a serial link are
late now and then (a descheduled reader), never early, so the fit is robust: least squares,
then pairs off the line by more than 3 MAD-sigmas are left out and the line refitted. An
instrument clock that jumps back (power cycle) restarts the fit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

# beyond any plausible clock reading (UNIX time or an uptime), s: not a time at all
MAX_TIME_S = 1e11


@dataclass
class ClockFit:
    """The current relation; NaN until enough pairs are in."""

    offset_s: float = math.nan
    drift_ppm: float = math.nan
    residual_rms_s: float = math.nan
    n_pairs: int = 0
    n_used: int = 0
    rejected: int = 0
    resets: int = 0


class ClockModel:
    """Sliding-window robust line fit of (instrument - host) time over host time.

    Parameters
    ----------
    window : int
        Pairs kept in the fit.
    min_pairs : int
        Pairs needed before the fit is reported.
    floor_s : float
        Smallest outlier gate, s (the instrument's ms resolution sets the noise floor).
    """

    def __init__(self, window: int = 600, min_pairs: int = 20, floor_s: float = 0.0005) -> None:
        self.window = window
        self.min_pairs = min_pairs
        self.floor_s = floor_s
        self._pairs: deque[tuple[float, float]] = deque(maxlen=window)
        self._ref: tuple[float, float] | None = None
        self._last_instrument_s = -math.inf
        self.fit = ClockFit()

    def add(self, instrument_s: float, host_s: float) -> bool:
        """Add one pair; returns False when it was rejected as non-finite."""
        if (
            not (math.isfinite(instrument_s) and math.isfinite(host_s))
            or max(abs(instrument_s), abs(host_s)) > MAX_TIME_S
        ):
            self.fit.rejected += 1
            return False
        if instrument_s < self._last_instrument_s - 1.0:
            # the instrument clock went back: a restart, not drift
            self._pairs.clear()
            self._ref = None
            self.fit = ClockFit(rejected=self.fit.rejected, resets=self.fit.resets + 1)
        self._last_instrument_s = instrument_s
        if self._ref is None:
            self._ref = (host_s, instrument_s)
        x = host_s - self._ref[0]
        y = (instrument_s - self._ref[1]) - x
        if abs(x) > 1e6 or abs(y) > 1e3:
            # a host jump of days or an instrument 1000 s off the line: restart from this pair
            self._pairs.clear()
            self._ref = (host_s, instrument_s)
            self.fit = ClockFit(rejected=self.fit.rejected, resets=self.fit.resets + 1)
            x = y = 0.0
        self._pairs.append((x, y))
        self._refit()
        return True

    def _refit(self) -> None:
        n = len(self._pairs)
        self.fit.n_pairs = n
        if n < max(self.min_pairs, 3):
            return
        data = np.asarray(self._pairs)
        x, y = data[:, 0], data[:, 1]
        used = np.ones(n, dtype=bool)
        slope = intercept = 0.0
        for _ in range(5):
            if np.ptp(x[used]) <= 0.0:
                return
            slope, intercept = np.polyfit(x[used], y[used], 1)
            residual = y - (intercept + slope * x)
            # centred on the median: the first line is pulled by the late stamps, the median not
            centre = float(np.median(residual[used]))
            mad = float(np.median(np.abs(residual[used] - centre)))
            gate = max(3.0 * 1.4826 * mad, self.floor_s)
            new_used = np.abs(residual - centre) <= gate
            if new_used.sum() < 3 or np.array_equal(new_used, used):
                break
            used = new_used
        residual = y - (intercept + slope * x)
        self.fit.offset_s = float(intercept)
        self.fit.drift_ppm = float(slope) * 1e6
        self.fit.residual_rms_s = float(np.sqrt(np.mean(residual[used] ** 2)))
        self.fit.n_used = int(used.sum())

    def host_time(self, instrument_s: float) -> float:
        """Host time of an instrument time under the current fit (NaN before the fit)."""
        if self._ref is None or self.fit.n_pairs < self.min_pairs or math.isnan(self.fit.offset_s):
            return math.nan
        # instrument - ref_i = x + offset + drift * x, solved for x
        x = (instrument_s - self._ref[1] - self.fit.offset_s) / (1.0 + self.fit.drift_ppm * 1e-6)
        return self._ref[0] + x
