"""IMU noise from a static recording by overlapping Allan deviation (allantools).

White noise N: the -1/2 slope line read at tau = 1 s (N = median of ADEV(tau) sqrt(tau) over
the white-noise part, tau <= min(1 s, tau_min / 3)). Bias instability B: ADEV minimum divided
by sqrt(2 ln 2 / pi) = 0.664 (IEEE convention; allan_variance_ros prints the raw minimum).
Results in the units of the fusion paper's Table 1 (F-Table 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import allantools
import numpy as np

from rtsins_fusion.calibration.accel_models import CalibrationInputError

G0_M_S2 = 9.80665
BI_FACTOR = float(np.sqrt(2.0 * np.log(2.0) / np.pi))  # 0.664


@dataclass
class AxisNoise:
    """Noise of one axis from its ADEV curve."""

    white_noise_per_sqrt_hz: float  # N in (unit)/sqrt(Hz)
    bias_instability: float  # B in unit
    tau_min_s: float
    adev_min: float
    minimum_reached: bool  # False: ADEV still falling at the longest tau (record longer)
    taus_s: np.ndarray
    adev: np.ndarray


def axis_noise(x: np.ndarray, rate_hz: float) -> AxisNoise:
    """N and B of one axis (rate signal in SI) by overlapping ADEV."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise CalibrationInputError(f"{int(np.sum(~np.isfinite(x)))} NaN/inf samples")
    n = x.size
    tau_max = n / rate_hz / 9.0
    taus = np.logspace(np.log10(2.0 / rate_hz), np.log10(tau_max), 60)
    t, ad, _, _ = allantools.oadev(x, rate=rate_hz, data_type="freq", taus=taus)
    t, ad = np.asarray(t), np.asarray(ad)
    k = int(np.argmin(ad))
    white = t <= min(1.0, t[k] / 3.0)
    if not np.any(white):
        white = t <= t[k]
    n_white = float(np.median(ad[white] * np.sqrt(t[white])))
    return AxisNoise(n_white, float(ad[k] / BI_FACTOR), float(t[k]), float(ad[k]),
                     k < len(t) - 3, t, ad)


def imu_noise(
    t_s: np.ndarray, accel_m_s2: np.ndarray, gyro_rad_s: np.ndarray, min_duration_s: float = 60.0,
) -> tuple[dict, dict]:
    """Noise values for the fusion (F-Table 1 units) and the per-axis detail.

    Takes the worst (largest) axis of each sensor, as Kalibr's tools do.

    Raises
    ------
    CalibrationInputError
        Recording shorter than ``min_duration_s``, irregular sampling or NaN samples.
    """
    t = np.asarray(t_s, dtype=float)
    if t.size < 100:
        raise CalibrationInputError(f"only {t.size} samples: record at least minutes")
    dt = np.diff(t)
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        raise CalibrationInputError("time stamps must be finite and strictly increasing")
    rate = 1.0 / float(np.median(dt))
    if np.max(np.abs(dt * rate - 1.0)) > 0.5:
        raise CalibrationInputError("irregular sampling (gaps): Allan deviation needs a "
                                    "uniformly sampled static recording")
    duration = t[-1] - t[0]
    if duration < min_duration_s:
        raise CalibrationInputError(f"recording is {duration:.0f} s; at least "
                                    f"{min_duration_s:.0f} s needed (3 h for bias instability)")
    acc = [axis_noise(np.asarray(accel_m_s2)[:, i], rate) for i in range(3)]
    gyr = [axis_noise(np.asarray(gyro_rad_s)[:, i], rate) for i in range(3)]
    rad2deg = 180.0 / np.pi
    values = {
        "accel_white_noise_ug_per_sqrt_hz":
            max(a.white_noise_per_sqrt_hz for a in acc) / G0_M_S2 * 1e6,
        "gyro_white_noise_deg_s_per_sqrt_hz":
            max(g.white_noise_per_sqrt_hz for g in gyr) * rad2deg,
        "accel_bias_instability_m_s2": max(a.bias_instability for a in acc),
        "gyro_bias_instability_deg_s": max(g.bias_instability for g in gyr) * rad2deg,
    }
    detail = {
        "rate_hz": rate, "duration_s": float(duration),
        "minimum_reached": bool(all(a.minimum_reached for a in acc + gyr)),
        "per_axis": {
            f"{s}_{ax}": {"white_noise_si_per_sqrt_hz": a.white_noise_per_sqrt_hz,
                          "bias_instability_si": a.bias_instability, "tau_min_s": a.tau_min_s}
            for s, lst in (("accel", acc), ("gyro", gyr))
            for ax, a in zip("xyz", lst, strict=True)
        },
        "curves": {"accel": {ax: (a.taus_s, a.adev) for ax, a in zip("xyz", acc, strict=True)},
                   "gyro": {ax: (g.taus_s, g.adev) for ax, g in zip("xyz", gyr, strict=True)}},
    }
    return values, detail
