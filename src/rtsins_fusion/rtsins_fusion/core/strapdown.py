"""Strapdown mechanisation in the l-frame (F-eq 2) and the gravity model.

The l-frame is earth fixed, so the equations are those of the e-frame mechanisation with
earth rotation and Coriolis neglected (the paper's argument); both can be switched on by
passing the earth rate in l-frame coordinates. Attitude is propagated with the exact
exponential of the rate vector instead of the first-order ``I + Omega tau`` of F-eq 2, so the
nominal rotation stays orthonormal at any attitude (a pole can point anywhere).
"""

from __future__ import annotations

import math

import numpy as np

from rtsins_fusion.core.frames import c_t_to_l, exp_so3

EARTH_RATE_RAD_S = 7.292115e-5
# GRS80 normal gravity (Somigliana) and its free-air height term
_GE, _K, _E2 = 9.7803267715, 0.001931851353, 0.00669438002290


def normal_gravity(latitude_rad: float, height_m: float = 0.0) -> float:
    """Normal gravity magnitude (GRS80, Somigliana) with a free-air term, m/s^2.

    This is the sum of gravitational and centrifugal acceleration along the plumb line
    (F-eq 2, ``g_b^l``), which is the l-frame z axis by definition.
    """
    s2 = math.sin(latitude_rad) ** 2
    g0 = _GE * (1.0 + _K * s2) / math.sqrt(1.0 - _E2 * s2)
    return g0 - 3.086e-6 * height_m


def gravity_l(gravity_m_s2: float) -> np.ndarray:
    """Gravity vector in the l-frame (z down along gravity)."""
    return np.array([0.0, 0.0, gravity_m_s2])


def earth_rate_l(latitude_rad: float, alpha0_rad: float) -> np.ndarray:
    """Earth rotation rate in the l-frame: NED rate rotated by ``C_t^l`` (F-eq 1)."""
    w_t = EARTH_RATE_RAD_S * np.array([math.cos(latitude_rad), 0.0, -math.sin(latitude_rad)])
    return c_t_to_l(alpha0_rad) @ w_t


def mechanize(
    C: np.ndarray,
    v: np.ndarray,
    r: np.ndarray,
    omega_b: np.ndarray,
    f_b: np.ndarray,
    dt_s: float,
    g_l: np.ndarray,
    omega_ie_l: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One strapdown step (F-eq 2), batched over a leading run axis.

    Parameters
    ----------
    C, v, r
        Attitude ``C_b^l`` (N, 3, 3), velocity (N, 3) and position (N, 3) at the start.
    omega_b, f_b
        Bias-corrected angular rate (rad/s) and specific force (m/s^2), body, (N, 3):
        the mean over the interval.
    dt_s
        Interval, s (> 0).
    g_l
        Gravity in the l-frame, (3,).
    omega_ie_l
        Earth rate in the l-frame or None to neglect earth rotation and Coriolis.

    Returns
    -------
    C_new, v_new, r_new, f_l
        The state at the end and the specific force in the l-frame used (for F-eq 6).
    """
    C_new = C @ exp_so3(omega_b * dt_s)
    if omega_ie_l is not None:
        C_new = exp_so3(-omega_ie_l * dt_s) @ C_new
    # F-eq 2: mean of the attitudes at both ends rotates the specific force
    f_l = 0.5 * np.einsum("nij,nj->ni", C + C_new, f_b)
    acc = f_l + g_l
    if omega_ie_l is not None:
        acc = acc - 2.0 * np.cross(omega_ie_l, v)
    v_new = v + dt_s * acc
    r_new = r + 0.5 * dt_s * (v + v_new)
    return C_new, v_new, r_new, f_l
