"""IMU-to-pole mounting: roll and pitch of the mounting by Gauss-Helmert (C-eq 13-16).

The pole is tilted over a known ground point; the total station tracks the prism. Condition
per static position i: eta_t,i - eta_i = 0, with eta_t from prism and ground coordinates and
eta from leveling plus mounting (C-eq 15-16). Observations per position: prism (e, n), ground
point (e, n) (to allow for a gliding tip) and the calibrated mean force f^b (FRD).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rtsins_fusion.calibration.accel_models import CalibrationInputError
from rtsins_fusion.calibration.gauss_helmert import (
    AdjustmentError,
    GHResult,
    GlobalTest,
    gauss_helmert,
    numeric_jacobian,
)
from rtsins_fusion.calibration.leveling import horizontal_displacement, pole_vector_n

OBS_PER_POSITION = 7  # e_i, n_i, e_pt, n_pt, f_x, f_y, f_z


@dataclass
class MountingResult:
    """Mounting roll/pitch [rad] with covariance, global test and residuals."""

    mounting_rad: np.ndarray
    cov_rad2: np.ndarray
    cov_prior_rad2: np.ndarray
    test: GlobalTest
    residuals: np.ndarray  # (k, 7) in the observation units (m, m/s^2)
    pole_length_m: float
    adjustment: GHResult = field(repr=False)

    @property
    def sigmas_rad(self) -> np.ndarray:
        """A-posteriori standard deviations of roll and pitch of the mounting."""
        return np.sqrt(np.diag(self.cov_rad2))


def _eta_condition(pole_length_m: float):
    def cond(x: np.ndarray, l_obs: np.ndarray) -> np.ndarray:
        o = l_obs.reshape(-1, OBS_PER_POSITION)
        eta_t = np.hypot(o[:, 2] - o[:, 0], o[:, 3] - o[:, 1])
        eta = horizontal_displacement(pole_vector_n(o[:, 4:7], x, pole_length_m))
        return eta_t - eta

    def jac_l(x: np.ndarray, l_obs: np.ndarray) -> np.ndarray:
        # each condition depends only on its own position's 7 observations: block Jacobian
        o = l_obs.reshape(-1, OBS_PER_POSITION)
        k = o.shape[0]
        b = np.zeros((k, k * OBS_PER_POSITION))
        for i in range(k):
            row = numeric_jacobian(lambda z, xx=x: cond(xx, z), o[i], step=1e-7)
            b[i, i * OBS_PER_POSITION : (i + 1) * OBS_PER_POSITION] = row[0]
        return b

    return cond, jac_l


def estimate_mounting(
    prism_en_m: np.ndarray,
    ground_en_m: np.ndarray,
    f_b_m_s2: np.ndarray,
    cov_f_m2_s4: np.ndarray,
    pole_length_m: float,
    sigma_prism_m: float,
    sigma_ground_m: float,
    alpha: float = 0.05,
    calib_jacobians: np.ndarray | None = None,
    calib_cov: np.ndarray | None = None,
) -> MountingResult:
    """Estimate (phi_pb, theta_pb) from static tilted positions (C-eq 16).

    Parameters
    ----------
    prism_en_m : (k, 2) horizontal prism coordinates per position (any horizontal frame)
    ground_en_m : (k, 2) or (2,) known ground point, same frame
    f_b_m_s2 : (k, 3) calibrated mean specific force per position, body FRD
    cov_f_m2_s4 : (k, 3, 3) covariance of those means
    sigma_prism_m, sigma_ground_m : standard deviation per horizontal coordinate
    calib_jacobians, calib_cov : optional (k, 3, u) derivatives of the calibrated forces with
        respect to the triad parameters and their (u, u) covariance. Given, the calibration's
        uncertainty enters Q_ll, correlated over all positions (the paper treats the
        calibration as known, which makes the mounting sigmas too small when the triad
        parameters are uncertain: alpha_zx/alpha_zy act like phi_pb/theta_pb).
    """
    prism = np.asarray(prism_en_m, dtype=float)
    k = prism.shape[0]
    ground = np.broadcast_to(np.asarray(ground_en_m, dtype=float), (k, 2))
    f = np.asarray(f_b_m_s2, dtype=float)
    cov_f = np.asarray(cov_f_m2_s4, dtype=float)
    if k < 3:
        raise CalibrationInputError(f"mounting needs at least 3 tilted positions, got {k}")
    arrays = (prism, ground, f, cov_f)
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise CalibrationInputError("mounting input contains NaN/inf")
    if f.shape != (k, 3) or cov_f.shape != (k, 3, 3):
        raise CalibrationInputError("f_b must be (k, 3) and its covariance (k, 3, 3)")
    l_obs = np.column_stack([prism, ground, f]).ravel()
    q_ll = np.zeros((k * OBS_PER_POSITION, k * OBS_PER_POSITION))
    for i in range(k):
        s = i * OBS_PER_POSITION
        q_ll[s : s + 2, s : s + 2] = np.eye(2) * sigma_prism_m**2
        q_ll[s + 2 : s + 4, s + 2 : s + 4] = np.eye(2) * sigma_ground_m**2
        q_ll[s + 4 : s + 7, s + 4 : s + 7] = cov_f[i]
    if calib_jacobians is not None and calib_cov is not None:
        jac = np.asarray(calib_jacobians, dtype=float)
        cc = np.einsum("iau,uv,jbv->iajb", jac, np.asarray(calib_cov, dtype=float), jac)
        idx = np.array([i * OBS_PER_POSITION + 4 + a for i in range(k) for a in range(3)])
        q_ll[np.ix_(idx, idx)] += cc.reshape(3 * k, 3 * k)
    cond, jl = _eta_condition(pole_length_m)
    try:
        res = gauss_helmert(cond, np.zeros(2), l_obs, q_ll, jac_l=jl, tol_dx=1e-9,
                            tol_dv=1e-8)
    except AdjustmentError as exc:
        raise CalibrationInputError(
            f"mounting cannot be determined from these {k} positions: {exc} "
            "(tilt the pole in several directions)"
        ) from exc
    if not res.converged:
        raise CalibrationInputError("mounting adjustment did not converge")
    return MountingResult(
        mounting_rad=res.x, cov_rad2=res.cov_x_post, cov_prior_rad2=res.cov_x_prior,
        test=res.global_test(alpha), residuals=res.v.reshape(k, OBS_PER_POSITION),
        pole_length_m=pole_length_m, adjustment=res,
    )
