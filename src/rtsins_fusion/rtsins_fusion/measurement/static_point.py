"""A static point: wait until the tip is still, then average it over the static window.

ROS-free. Feed the filter's tip epochs (only those of a ready filter) to
:meth:`StaticPointAverager.add`; it returns the measurement once the last ``window_s`` of
epochs stayed within ``still_radius_m`` of their mean. :meth:`StaticPointAverager.failure`
tells, on the caller's clock, when and why to give up.

Stillness is judged on the *tip*, not on the body's velocity: a tilt-compensated pole may sway
about a tip that stands on the mark, and that is a valid static measurement.

Covariance of the mean
----------------------
The filter's epochs are strongly correlated in time: within a second the estimate is mostly
the propagation of the same state, the same attitude and bias errors and the same few RTS
observations. Dividing the mean covariance by N (independent epochs) would claim about
sqrt(N) too much precision. We use the mean of the epochs' covariances, ``C_mean``, which is
an upper bound of the covariance of the mean for *any* correlation between the epochs (for
every direction a, Var(a^T mean) <= mean of Var(a^T x_i) by Cauchy-Schwarz), and exact when
they are fully correlated, the case the filter is close to. If the tip actually scattered
more than the filter believed (a wobbling pole), the excess of the sample covariance ``S``
over ``C_mean`` (its positive semi-definite part) is added, undivided by N for the same reason.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from rtsins_fusion.measurement.tip_sample import TipMeasurement, TipSample


@dataclass(frozen=True)
class StaticConfig:
    """Parameters of the static measurement.

    Attributes
    ----------
    window_s : float
        Length of the averaging window, s.
    settle_s : float
        Epochs in the first ``settle_s`` after the trigger are skipped (pressing the button
        jolts the pole), s.
    still_radius_m : float
        Every epoch of the window must lie within this 3D distance of the window's mean, m.
    timeout_s : float
        Give up when no still window was found this long after the trigger, s.
    min_samples : int
        Fewest epochs a window must hold.
    max_gap_s : float
        A larger gap between epochs restarts the window (outage of the filter output), s.
    """

    window_s: float = 1.0
    settle_s: float = 0.3
    still_radius_m: float = 0.01
    timeout_s: float = 10.0
    min_samples: int = 5
    max_gap_s: float = 0.5

    def __post_init__(self) -> None:
        """Refuse parameters with which no point can be measured."""
        for name in ("window_s", "still_radius_m", "timeout_s", "max_gap_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0.0):
            raise ValueError(f"settle_s must be finite and >= 0, got {self.settle_s}")
        if self.min_samples < 1:
            raise ValueError(f"min_samples must be >= 1, got {self.min_samples}")

    def with_window(self, window_s: float) -> StaticConfig:
        """Return a copy with another window (0 or less keeps this one)."""
        if window_s <= 0.0:
            return self
        return StaticConfig(
            window_s, self.settle_s, self.still_radius_m, self.timeout_s,
            self.min_samples, self.max_gap_s,
        )


def mean_with_covariance(samples: list[TipSample]) -> TipMeasurement:
    """Average tip epochs; covariance as in the module's docstring (no division by N).

    Parameters
    ----------
    samples : list of TipSample
        At least one epoch.

    Returns
    -------
    TipMeasurement
        Mean position, its (conservative) covariance, window and scatter.
    """
    tips_m = np.array([s.tip_m for s in samples], dtype=float)
    mean_m = tips_m.mean(axis=0)
    cov_mean_m2 = np.mean([s.covariance_m2 for s in samples], axis=0)
    residuals_m = tips_m - mean_m
    scatter_m2 = residuals_m.T @ residuals_m / max(len(samples) - 1, 1)
    excess_values, excess_vectors = np.linalg.eigh(scatter_m2 - cov_mean_m2)
    excess_m2 = (excess_vectors * np.clip(excess_values, 0.0, None)) @ excess_vectors.T
    covariance_m2 = cov_mean_m2 + excess_m2
    tilts_rad = [s.tilt_rad for s in samples if math.isfinite(s.tilt_rad)]
    return TipMeasurement(
        position_m=mean_m,
        covariance_m2=0.5 * (covariance_m2 + covariance_m2.T),
        start_s=samples[0].t_s,
        end_s=samples[-1].t_s,
        sample_count=len(samples),
        tilt_rad=float(np.mean(tilts_rad)) if tilts_rad else math.nan,
        scatter_rms_m=float(np.sqrt(np.mean(np.sum(residuals_m**2, axis=1)))),
    )


class StaticPointAverager:
    """One static measurement in progress.

    Parameters
    ----------
    config : StaticConfig
        Window, stillness and timeout.
    started_s : float
        Time of the trigger on the caller's clock (used only for the timeout).
    trigger_stamp_s : float, optional
        Time of the trigger on the clock of the epochs' stamps. The settle time counts from
        it, not from the first epoch that arrives: the fusion delivers epochs with a delay
        (its reorder buffer), so the first to arrive may predate the press and its jolt.
    """

    def __init__(
        self, config: StaticConfig, started_s: float, trigger_stamp_s: float = -math.inf
    ) -> None:
        self.config = config
        self.started_s = started_s
        self.trigger_stamp_s = trigger_stamp_s
        self._window: deque[TipSample] = deque()
        self._first_s: float | None = None
        self._last_s: float | None = None
        self.samples_seen = 0
        self.last_spread_m = math.nan
        self.restarts = 0

    def restart(self) -> None:
        """Drop the window (the filter stopped being ready): stillness must be shown anew."""
        if self._window:
            self.restarts += 1
        self._window.clear()
        self._last_s = None

    def add(self, sample: TipSample) -> TipMeasurement | None:
        """Add one epoch of a ready filter; return the point once a still window is complete.

        Parameters
        ----------
        sample : TipSample
            A valid epoch (see :func:`tip_sample.sample_problem`).

        Returns
        -------
        TipMeasurement or None
            The averaged point, or None while still waiting.
        """
        self.samples_seen += 1
        if self._first_s is None:
            self._first_s = max(sample.t_s, self.trigger_stamp_s)
        if sample.t_s < self._first_s + self.config.settle_s:
            return None
        if self._last_s is not None:
            if sample.t_s <= self._last_s:
                return None  # repeated or out-of-order epoch: no new information
            if sample.t_s - self._last_s > self.config.max_gap_s:
                self.restart()
        self._last_s = sample.t_s
        window = self._window
        window.append(sample)
        # keep one epoch at or before the window's start, so the window spans window_s
        while len(window) > 1 and window[1].t_s <= sample.t_s - self.config.window_s:
            window.popleft()
        while True:
            tips_m = np.array([s.tip_m for s in window])
            spread_m = float(np.max(np.linalg.norm(tips_m - tips_m.mean(axis=0), axis=1)))
            if spread_m <= self.config.still_radius_m:
                break
            self.last_spread_m = spread_m
            window.popleft()  # moving: the still run can only start later
        spans_window = sample.t_s - window[0].t_s >= self.config.window_s
        if spans_window and len(window) >= self.config.min_samples:
            return mean_with_covariance(list(window))
        return None

    def failure(self, now_s: float) -> str | None:
        """Return why the measurement failed if the timeout has passed at ``now_s``, else None."""
        if now_s - self.started_s < self.config.timeout_s:
            return None
        cfg = self.config
        if self.samples_seen == 0:
            return f"no tip estimate from a ready filter within {cfg.timeout_s:g} s"
        if math.isfinite(self.last_spread_m):
            return (
                f"pole not still within {cfg.timeout_s:g} s: the tip moved up to "
                f"{self.last_spread_m:.3f} m from the mean of the window (limit "
                f"{cfg.still_radius_m:.3f} m over {cfg.window_s:g} s)"
            )
        return (
            f"no complete still window of {cfg.window_s:g} s within {cfg.timeout_s:g} s "
            f"({self.samples_seen} epochs, filter outages restarted it {self.restarts} times)"
        )
