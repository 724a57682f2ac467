"""Device time to host time: SampleTimeFine unwrapping and an online clock model.

Frames reach the host late by a delay that is never negative (transmission, USB, scheduling)
and jitters by milliseconds. The least-delayed frames trace a line ``host = a + b * device``:
the model keeps the least-delayed sample of each short block and lays the line under those
minima of a sliding window (their lower convex hull at the window's centre), so the jitter
does not reach the stamps. What remains is the smallest delay of the path, which no
data can reveal; calibrate it as a fixed latency.
"""

from __future__ import annotations

import itertools
import re
from collections import deque
from dataclasses import dataclass

import numpy as np

STF_HZ = 10_000
STF_WRAP_32BIT = 2**32  # MTi-1 and MTi-600 series
STF_WRAP_DAILY = 864_000_000  # MTi-10/100 series (and the MTi-G-700/710)


_DAILY_WRAP_MODELS = {10, 20, 30, 100, 200, 300, 700, 710, 750}


def stf_wrap_ticks(product_code: str) -> int:
    """SampleTimeFine wrap of a product: daily on the MTi-10/100 family, 2^32 otherwise."""
    match = re.match(r"MTI-(?:G-)?(\d+)", product_code.strip().upper())
    if match and int(match.group(1)) in _DAILY_WRAP_MODELS:
        return STF_WRAP_DAILY
    return STF_WRAP_32BIT


class SampleTimeUnwrapper:
    """Unwrap SampleTimeFine ticks to a monotonic count.

    Parameters
    ----------
    wrap_ticks
        Where the counter wraps: ``STF_WRAP_32BIT`` or ``STF_WRAP_DAILY``.
    """

    def __init__(self, wrap_ticks: int = STF_WRAP_32BIT) -> None:
        self.wrap_ticks = wrap_ticks
        self._last_raw: int | None = None
        self._total = 0

    def unwrap(self, raw: int) -> int:
        """Unwrapped ticks; a step back of less than half the wrap is kept as a step back."""
        if self._last_raw is None:
            self._total = raw
        else:
            step = (raw - self._last_raw) % self.wrap_ticks
            if step > self.wrap_ticks // 2:
                step -= self.wrap_ticks
            self._total += step
        self._last_raw = raw
        return self._total

    def reset(self) -> None:
        """Start over (new session with the device)."""
        self._last_raw = None


@dataclass
class ClockState:
    """What diagnostics report about the model."""

    converged: bool
    offset_s: float
    drift_ppm: float
    blocks: int
    resets: int
    residual_s: float


def lower_envelope_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The line below every point that lies highest at the points' mean x (``c0, c1``).

    Delays are never negative, so the truth lies below all points; of those lines this one
    minimises the summed delays (the lower convex hull's edge that spans the mean x). Upper
    outliers (stalled blocks) cannot move it.
    """
    order = np.argsort(x)
    hull: list[tuple[float, float]] = []
    for px, py in zip(x[order].tolist(), y[order].tolist(), strict=True):
        while len(hull) >= 2:
            (x1, y1), (x2, y2) = hull[-2], hull[-1]
            if (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1) > 0:
                break
            hull.pop()
        hull.append((px, py))
    x_mean = float(np.mean(x))
    for (x1, y1), (x2, y2) in itertools.pairwise(hull):
        if x1 <= x_mean <= x2:
            slope = (y2 - y1) / (x2 - x1)
            return y1 - slope * x1, slope
    return hull[0][1], 0.0


class ClockModel:
    """Online fit of host time against device time on the least-delayed samples.

    Parameters
    ----------
    block_s
        Device-time length of a block; its least-delayed sample enters the fit.
    window_blocks
        Blocks in the sliding fit window (window_blocks * block_s seconds of history).
    min_blocks
        Blocks needed before the model says it has converged.
    step_threshold_s
        A sample this much earlier than the model, or block minima this much later three times
        in a row, mean the host clock stepped: the model starts over.
    """

    def __init__(self, block_s: float = 0.5, window_blocks: int = 120, min_blocks: int = 6,
                 step_threshold_s: float = 0.005) -> None:
        self.block_s = block_s
        self.min_blocks = min_blocks
        self.step_threshold_s = step_threshold_s
        self._minima: deque[tuple[float, float]] = deque(maxlen=window_blocks)
        self.resets = 0
        self._start()

    def _start(self) -> None:
        self._minima.clear()
        self._ref: tuple[float, float] | None = None  # (device_s, host_s) of the first sample
        self._block_start = 0.0
        self._block_min: tuple[float, float] | None = None
        self._c0 = 0.0  # offset of (host - device) at the reference, s
        self._c1 = 0.0  # drift, s/s
        self._late_blocks = 0
        self._residual_s = 0.0

    def reset(self) -> None:
        """Forget everything (new device session)."""
        self._start()

    def update(self, device_s: float, host_s: float) -> None:
        """Add one observation: device time of a sample and its (latency-corrected) arrival."""
        if self._ref is None:
            self._ref = (device_s, host_s)
            self._block_start = 0.0
        x = device_s - self._ref[0]
        y = host_s - self._ref[1] - x
        if self._minima or self._block_min is not None:
            residual = y - (self._c0 + self._c1 * x)
            if residual < -self.step_threshold_s:
                # nothing arrives before it is sampled: the host clock stepped back
                self.resets += 1
                self._start()
                self.update(device_s, host_s)
                return
        # least delayed = least above the current line (the drift tilts raw offsets)
        if self._block_min is None or y - self._c1 * x < self._block_min[1] - self._c1 * \
                self._block_min[0]:
            self._block_min = (x, y)
            if not self._minima:  # provisional model: slope 1, offset of the least delay
                self._c0 = y
        if x - self._block_start >= self.block_s:
            self._close_block()
            self._block_start = x

    def _close_block(self) -> None:
        assert self._block_min is not None
        if self._minima:
            late = self._block_min[1] - (self._c0 + self._c1 * self._block_min[0])
            self._late_blocks = self._late_blocks + 1 if late > self.step_threshold_s else 0
            if self._late_blocks >= 3:  # host clock stepped forward
                self.resets += 1
                self._start()
                return
        self._minima.append(self._block_min)
        self._block_min = None
        self._fit()

    def _fit(self) -> None:
        pts = np.array(self._minima)
        if len(pts) < 2:
            self._c0, self._c1 = float(pts[0, 1]), 0.0
            return
        self._c0, self._c1 = lower_envelope_line(pts[:, 0], pts[:, 1])
        self._residual_s = float(np.std(pts[:, 1] - (self._c0 + self._c1 * pts[:, 0])))

    def stamp(self, device_s: float) -> float:
        """Host time of a device time (the model must have seen at least one sample)."""
        if self._ref is None:
            raise RuntimeError("clock model has no observation yet")
        x = device_s - self._ref[0]
        return self._ref[1] + x + self._c0 + self._c1 * x

    @property
    def converged(self) -> bool:
        """True once the fit rests on ``min_blocks`` blocks."""
        return len(self._minima) >= self.min_blocks

    def state(self) -> ClockState:
        """Snapshot for diagnostics."""
        offset = 0.0 if self._ref is None else self._ref[1] - self._ref[0] + self._c0
        return ClockState(self.converged, float(offset), self._c1 * 1e6, len(self._minima),
                          self.resets, self._residual_s)
