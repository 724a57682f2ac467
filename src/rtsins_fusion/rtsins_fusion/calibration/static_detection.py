"""Static pose detection in an IMU recording (C-Section 3.1: quasi-static positions).

A sample is static when the moving standard deviation of every accelerometer axis (and the
gyro rate, if given) is below a threshold. Contiguous static runs become candidate windows;
a time gap or a NaN sample ends a window; a candidate is rejected, with a counted reason,
when it is too short or drifts (slow motion that passes the noise threshold: the means of
its first and last thirds differ by more than ``max_drift_sigma`` standard errors).
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from rtsins_fusion.calibration.accel_models import (
    CalibrationInputError,
    PoseObservation,
    pose_from_samples,
)


@dataclass(frozen=True)
class Rejection:
    """A candidate window that was not used, and why."""

    t_start_s: float
    t_end_s: float
    n_samples: int
    reason: str  # "too short", "drifting"
    detail: str


@dataclass
class DetectionReport:
    """Static windows found, candidates rejected, and the thresholds used."""

    poses: list[PoseObservation]
    rejections: list[Rejection]
    accel_std_threshold_m_s2: float
    n_samples: int
    n_nan_samples: int
    rate_hz: float
    n_time_gaps: int = 0
    windows_idx: list[tuple[int, int]] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        """Rejections per reason."""
        return dict(Counter(r.reason for r in self.rejections))

    def summary(self) -> str:
        """Human-readable one-paragraph report."""
        rej = ", ".join(f"{n} {k}" for k, n in sorted(self.counts().items())) or "none"
        return (f"found {len(self.poses)} static windows in {self.n_samples} samples at "
                f"{self.rate_hz:.1f} Hz (threshold {1e3 * self.accel_std_threshold_m_s2:.1f} "
                f"mm/s^2 moving std); rejected candidates: {rej}; NaN samples: "
                f"{self.n_nan_samples}; time gaps: {self.n_time_gaps}")


def moving_std(x: np.ndarray, w: int) -> np.ndarray:
    """Centred moving standard deviation of the columns of x over w samples (NaN-safe)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    bad = ~np.all(np.isfinite(x), axis=1)
    xz = np.where(bad[:, None], 0.0, x)
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xz, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xz**2, axis=0)])
    cb = np.concatenate([[0], np.cumsum(bad)])
    lo = np.clip(np.arange(n) - w // 2, 0, n)
    hi = np.clip(lo + w, 0, n)
    lo = np.clip(hi - w, 0, n)
    cnt = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / cnt
    var = np.maximum((c2[hi] - c2[lo]) / cnt - mean**2, 0.0)
    out = np.sqrt(var)
    out[(cb[hi] - cb[lo]) > 0] = np.inf  # a window touching NaN is never static
    return out


def detect_static_windows(
    t_s: np.ndarray,
    accel_m_s2: np.ndarray,
    gyro_rad_s: np.ndarray | None = None,
    window_s: float = 1.0,
    accel_std_threshold_m_s2: float | None = None,
    gyro_threshold_rad_s: float = 0.05,
    min_duration_s: float = 3.0,
    trim_s: float = 0.5,
    max_drift_sigma: float = 6.0,
    min_samples: int = 20,
) -> DetectionReport:
    """Find static windows and compute each pose's mean and variance of the mean.

    Parameters
    ----------
    t_s : (n,) sample times [s], increasing
    accel_m_s2 : (n, 3) raw specific force
    gyro_rad_s : optional (n, 3) angular rate; static also requires |omega| below threshold
    accel_std_threshold_m_s2 : moving-std threshold; default 3x the 10th percentile of the
        moving std over the recording (the quietest tenth is taken as at rest)
    min_duration_s, trim_s : minimum usable duration after trimming trim_s at both ends
    max_drift_sigma : drift test threshold (first vs last third, in standard errors)
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_m_s2, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or t.shape != (a.shape[0],):
        raise CalibrationInputError(f"need t (n,) and accel (n, 3), got {t.shape}, {a.shape}")
    if a.shape[0] < 10:
        raise CalibrationInputError(f"recording has only {a.shape[0]} samples")
    finite_t = np.isfinite(t)
    if not np.all(finite_t):
        raise CalibrationInputError(f"{int(np.sum(~finite_t))} non-finite time stamps")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise CalibrationInputError("time stamps are not strictly increasing (sort the data)")
    dt_med = float(np.median(dt))
    rate = 1.0 / dt_med
    w = max(3, round(window_s * rate))
    nan_rows = ~np.all(np.isfinite(a), axis=1)
    mstd = moving_std(a, w).max(axis=1)
    if accel_std_threshold_m_s2 is None:
        finite = mstd[np.isfinite(mstd)]
        if finite.size == 0:
            raise CalibrationInputError("no finite accelerometer data")
        accel_std_threshold_m_s2 = float(3.0 * np.percentile(finite, 10))
    static = mstd < accel_std_threshold_m_s2
    if gyro_rad_s is not None:
        g = np.asarray(gyro_rad_s, dtype=float)
        gn = np.linalg.norm(np.where(np.isfinite(g), g, np.inf), axis=1)
        static &= gn < gyro_threshold_rad_s
    static &= ~nan_rows
    gaps = np.concatenate([[False], dt > 5.0 * dt_med])
    poses: list[PoseObservation] = []
    rejections: list[Rejection] = []
    idx: list[tuple[int, int]] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], static.astype(int), [0]])))
    runs = []
    for s, e in zip(edges[0::2], edges[1::2], strict=True):
        # a gap in the time stamps ends a window: the pose may have changed unseen
        cuts = [s, *(s + 1 + np.flatnonzero(gaps[s + 1 : e])), e]
        runs += list(itertools.pairwise(cuts))
    trim = round(trim_s * rate)
    for k, (s, e) in enumerate(runs):
        t0, t1 = t[s], t[e - 1]
        s2, e2 = s + trim, e - trim
        dur = (t[e2 - 1] - t[s2]) if e2 - s2 > 1 else 0.0
        if dur < min_duration_s or e2 - s2 < min_samples:
            rejections.append(Rejection(t0, t1, e - s, "too short",
                                        f"{dur:.2f} s after trimming < {min_duration_s} s"))
            continue
        seg = a[s2:e2]
        third = seg.shape[0] // 3
        d = seg[-third:].mean(axis=0) - seg[:third].mean(axis=0)
        se = np.sqrt(seg[:third].var(axis=0, ddof=1) / third
                     + seg[-third:].var(axis=0, ddof=1) / third)
        z = np.max(np.abs(d) / se)
        if z > max_drift_sigma:
            rejections.append(Rejection(
                t0, t1, e - s, "drifting",
                f"mean changed by {1e3 * np.max(np.abs(d)):.1f} mm/s^2 = {z:.1f} standard "
                f"errors (> {max_drift_sigma}): the IMU moved"))
            continue
        poses.append(pose_from_samples(seg, f"W{k:03d}", float(t[s2]), float(t[e2 - 1]),
                                       min_samples))
        idx.append((int(s2), int(e2)))
    return DetectionReport(poses, rejections, float(accel_std_threshold_m_s2), a.shape[0],
                           int(np.sum(nan_rows)), rate, int(np.sum(gaps)), idx)
