"""Leveling and static pole tilt compensation (C-eq 6-10, C-Appendix A).

Frames as in the paper: body b, pole p and navigation n are north-east-down / forward-right-
down; the total-station frame t of C-eq 10 is east-north-up. The IMU driver reports FLU
(x forward, y left, z up): convert with :func:`flu_to_frd` before leveling.
"""

from __future__ import annotations

import numpy as np

from rtsins_fusion.core import frames

FLU_FRD = np.diag(frames.FLIP_YZ)
# C-eq 10: n-frame (NED) components to the t-frame (ENU)
R_N_T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """FLU vectors (rows) to FRD; the same diagonal maps back (REP-103 boundary)."""
    return frames.flu_to_frd(np.asarray(v))


def c1(phi: float) -> np.ndarray:
    """Elementary rotation C1 about x (C-eq A1); the core's rot_x transposed."""
    return frames.rot_x(phi).T


def c2(theta: float) -> np.ndarray:
    """Elementary rotation C2 about y (C-eq A1)."""
    return frames.rot_y(theta).T


def c3(psi: float) -> np.ndarray:
    """Elementary rotation C3 about z (C-eq A1)."""
    return frames.rot_z(psi).T


def dcm_to_ref(phi: float, theta: float, psi: float = 0.0) -> np.ndarray:
    """C_alpha^beta = C3(psi)^T C2(theta)^T C1(phi)^T, object to reference frame (C-eq A2/A3).

    The same matrix as the core's ``euler_to_matrix`` (Rz Ry Rx).
    """
    return frames.euler_to_matrix(phi, theta, psi)


def level(f_b_m_s2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] from calibrated specific force (FRD), rows are samples (C-eq 6)."""
    f = np.atleast_2d(f_b_m_s2)
    phi = np.arctan2(-f[:, 1], -f[:, 2])
    theta = np.arctan(f[:, 0] / np.hypot(f[:, 1], f[:, 2]))
    return phi, theta


def pole_vector_n(
    f_b_m_s2: np.ndarray, mounting_rad: np.ndarray, pole_length_m: float,
    yaw_rad: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Pole vector prism -> tip in the n-frame, rows per sample (C-eq 8-9).

    l^n = C3(psi_nb)^T C_b^n(phi_nb, theta_nb) C_b^p(phi_pb, theta_pb)^T l^p.
    """
    phi, theta = level(f_b_m_s2)
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), phi.shape)
    c_pb = dcm_to_ref(mounting_rad[0], mounting_rad[1]).T  # C_p^b = C_b^p^T
    l_p = np.array([0.0, 0.0, pole_length_m])
    l_b = c_pb @ l_p
    return np.array([dcm_to_ref(p, t, y) @ l_b for p, t, y in zip(phi, theta, yaw, strict=True)])


def tip_from_prism(prism_t_m: np.ndarray, l_n_m: np.ndarray) -> np.ndarray:
    """Ground point r_pt^t = r_i^t + R_n^t l^n (C-eq 10), rows per point."""
    return np.asarray(prism_t_m) + np.asarray(l_n_m) @ R_N_T.T


def horizontal_displacement(l_n_m: np.ndarray) -> np.ndarray:
    """eta = sqrt(n^2 + e^2) of pole vectors (C-eq 15)."""
    l_n = np.atleast_2d(l_n_m)
    return np.hypot(l_n[:, 0], l_n[:, 1])


def tilt_compensation_errors(
    f_b_m_s2: np.ndarray, mounting_rad: np.ndarray, pole_length_m: float,
    prism_t_m: np.ndarray, ground_t_m: np.ndarray,
) -> np.ndarray:
    """Differences dl = l_t - l of C-Section 5.3 in t-frame components (e, n, up) [m].

    l_t is the pole vector from the total station and the known ground point (C-eq 14); l is
    the IMU's pole vector (C-eq 9) with the yaw taken from l_t, as in the paper's evaluation,
    so that the comparison isolates leveling, calibration and mounting.
    """
    l_t = (np.atleast_2d(ground_t_m) - np.atleast_2d(prism_t_m)) @ R_N_T  # R_n^t^T (r_pt - r_i)
    l0 = pole_vector_n(f_b_m_s2, mounting_rad, pole_length_m, 0.0)
    yaw = np.arctan2(l_t[:, 1], l_t[:, 0]) - np.arctan2(l0[:, 1], l0[:, 0])
    l_n = pole_vector_n(f_b_m_s2, mounting_rad, pole_length_m, yaw)
    return (l_t - l_n) @ R_N_T.T
