"""Online fit of the host clock against the instrument's clock: offset and drift.

Model: ``host_s = host_ref_s + offset_s + (1 + drift) * (instrument_s - instrument_ref_s)``, a
least-squares line over a sliding window of (instrument time, host stamp) pairs, both taken
relative to the first pair so the numbers stay small. Pairs far off the current line (a
serial hiccup, a late reply) are rejected and counted; an instrument clock that jumps back
(power cycle) restarts the fit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass
class ClockFit:
    """The current relation; NaN until enough pairs are in."""

    offset_s: float = math.nan
    drift_ppm: float = math.nan
    residual_rms_s: float = math.nan
    n_pairs: int = 0
    rejected: int = 0
    resets: int = 0


class ClockModel:
    """Sliding-window line fit of host time over instrument time.

    Parameters
    ----------
    window : int
        Pairs kept in the fit.
    min_pairs : int
        Pairs needed before the fit is reported.
    reject_s : float
        Floor of the outlier gate, s (the gate is max(reject_s, 5 * rms)).
    """

    def __init__(self, window: int = 600, min_pairs: int = 20, reject_s: float = 0.005) -> None:
        self.window = window
        self.min_pairs = min_pairs
        self.reject_s = reject_s
        self._pairs: deque[tuple[float, float]] = deque(maxlen=window)
        self._ref: tuple[float, float] | None = None
        self._last_instrument_s = -math.inf
        self.fit = ClockFit()

    def add(self, instrument_s: float, host_s: float) -> bool:
        """Add one pair; returns False when it was rejected (non-finite or off the line)."""
        if not (math.isfinite(instrument_s) and math.isfinite(host_s)):
            self.fit.rejected += 1
            return False
        if instrument_s < self._last_instrument_s - 1.0:
            # the instrument clock went back: a restart, not drift
            self._pairs.clear()
            self._ref = None
            self.fit = ClockFit(rejected=self.fit.rejected, resets=self.fit.resets + 1)
        if self._ref is None:
            self._ref = (instrument_s, host_s)
        x = instrument_s - self._ref[0]
        y = host_s - self._ref[1] - x
        if self.fit.n_pairs >= self.min_pairs:
            predicted = self.fit.offset_s + self.fit.drift_ppm * 1e-6 * x
            gate_s = max(self.reject_s, 5.0 * self.fit.residual_rms_s)
            if abs(y - predicted) > gate_s:
                self.fit.rejected += 1
                return False
        self._last_instrument_s = max(self._last_instrument_s, instrument_s)
        self._pairs.append((x, y))
        self._refit()
        return True

    def _refit(self) -> None:
        n = len(self._pairs)
        self.fit.n_pairs = n
        if n < max(self.min_pairs, 2):
            return
        data = np.asarray(self._pairs)
        x, y = data[:, 0], data[:, 1]
        x_mean = float(x.mean())
        spread = float(np.sum((x - x_mean) ** 2))
        if spread <= 0.0:
            return
        slope = float(np.sum((x - x_mean) * (y - y.mean())) / spread)
        intercept = float(y.mean() - slope * x_mean)
        residual = y - (intercept + slope * x)
        self.fit.offset_s = intercept
        self.fit.drift_ppm = slope * 1e6
        self.fit.residual_rms_s = float(np.sqrt(np.mean(residual**2)))

    def host_time(self, instrument_s: float) -> float:
        """Host time of an instrument time under the current fit (NaN before the fit)."""
        if self._ref is None or self.fit.n_pairs < self.min_pairs:
            return math.nan
        x = instrument_s - self._ref[0]
        return self._ref[1] + x + self.fit.offset_s + self.fit.drift_ppm * 1e-6 * x
