"""Pole tip, tilt and static leveling (F-eq C15-C16; leveling as C-eq 6, 9, 10).

The tip vector is IMU -> tip in the body frame, ``l_bv^b = C_p^b l_bv^p``; with the pole
frame of F-eq C15 the prism-tip vector is ``l_bv - l_ba = C_p^b [0, 0, l_p]``.
"""

from __future__ import annotations

import math

import numpy as np

from rtsins_fusion.core.filter import ATT, N_STATES, POS
from rtsins_fusion.core.frames import skew


def pole_vectors(
    pole_length_m: float, lever_arm_m: np.ndarray, C_p_b: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Lever arm and tip vector in the body frame from the pole geometry (F-eq C15).

    Parameters
    ----------
    pole_length_m
        Prism centre to tip, ``l_p``.
    lever_arm_m
        IMU -> prism in the body frame, ``l_ba^b``.
    C_p_b
        Mounting rotation pole -> body (identity if None).

    Returns
    -------
    lever_arm_m, tip_vector_m
        ``l_ba^b`` and ``l_bv^b = l_ba^b + C_p^b [0, 0, l_p]``.
    """
    Cpb = np.eye(3) if C_p_b is None else np.asarray(C_p_b, dtype=float)
    lever = np.asarray(lever_arm_m, dtype=float)
    return lever, lever + Cpb @ np.array([0.0, 0.0, pole_length_m])


def tip_point(
    C: np.ndarray, r: np.ndarray, P: np.ndarray, tip_vector_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tip position ``r + C l_bv`` (F-eq C16) and its covariance from the filter's.

    Parameters
    ----------
    C, r, P
        Attitude (N, 3, 3), IMU position (N, 3), error covariance (N, 15, 15).
    tip_vector_m
        IMU -> tip, body (3,).

    Returns
    -------
    tip_m (N, 3) and tip_covariance_m2 (N, 3, 3), l-frame.
    """
    lever_l = np.einsum("nij,j->ni", C, tip_vector_m)
    J = np.zeros((C.shape[0], 3, N_STATES))
    J[:, :, ATT] = -skew(lever_l)
    J[:, :, POS] = np.eye(3)
    cov = J @ P @ J.transpose(0, 2, 1)
    return r + lever_l, 0.5 * (cov + cov.transpose(0, 2, 1))


_J_TEMPLATE = np.zeros((3, N_STATES))
_J_TEMPLATE[:, POS] = np.eye(3)


def tip_point_one(
    C: np.ndarray, r: np.ndarray, P: np.ndarray, tip_vector_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`tip_point` of one filter: C (3, 3), r (3,), P (15, 15) (F-eq C16).

    ``J = [-[C l_bv]x, 0, I, 0, 0]`` is written directly; returns the tip (3,) and its
    covariance ``J P J^T`` (3, 3), symmetrised.
    """
    lever_l = C @ tip_vector_m
    u0, u1, u2 = lever_l.tolist()
    J = _J_TEMPLATE.copy()  # [0, 0, I, 0, 0]
    J[:, ATT] = ((0.0, u2, -u1), (-u2, 0.0, u0), (u1, -u0, 0.0))  # -[u]x
    cov = J @ P @ J.T
    return r + lever_l, 0.5 * (cov + cov.T)


def tilt_angle_one(C: np.ndarray, pole_axis_b: np.ndarray) -> float:
    """:func:`tilt_angle` of one attitude C (3, 3) for a unit pole axis in the body frame."""
    z = float(C[2] @ pole_axis_b)  # l-frame z of the axis
    return math.acos(min(1.0, max(-1.0, z)))


def pole_axis(lever_arm_m: np.ndarray, tip_vector_m: np.ndarray) -> np.ndarray:
    """Unit vector prism -> tip in the body frame (the axis of :func:`tilt_angle`)."""
    axis_b = np.asarray(tip_vector_m, dtype=float) - np.asarray(lever_arm_m, dtype=float)
    return axis_b / np.linalg.norm(axis_b)


def tilt_angle(C: np.ndarray, lever_arm_m: np.ndarray, tip_vector_m: np.ndarray) -> np.ndarray:
    """Angle between the pole (prism -> tip) and the plumb line (l-frame +z), rad, (N,)."""
    axis_b = np.asarray(tip_vector_m, dtype=float) - np.asarray(lever_arm_m, dtype=float)
    axis_l = np.einsum("nij,j->ni", C, axis_b / np.linalg.norm(axis_b))
    return np.arccos(np.clip(axis_l[:, 2], -1.0, 1.0))


def level(mean_accel_m_s2: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (rad) from the mean specific force of a static window (FRD).

    At rest ``f = -C^T g``, so ``roll = atan2(-f_y, -f_z)`` and
    ``pitch = atan2(f_x, sqrt(f_y^2 + f_z^2))``; valid at any tilt below 90 deg pitch.
    """
    fx, fy, fz = (float(c) for c in mean_accel_m_s2)
    return float(np.arctan2(-fy, -fz)), float(np.arctan2(fx, np.hypot(fy, fz)))
