"""Variance-based sensitivity of leveling and pole tilt compensation (C-eq 17-20).

Sobol total effects S_T (C-eq 20) with SALib (Saltelli/Sobol sampling). SALib's estimator
assumes independent inputs; the adjusted calibration parameters are correlated. Like the paper
we sample each input from its marginal normal distribution (the correlations are ignored) and
we report, beside the indices, how much the neglected correlation changes the output variance
by linear propagation (``correlation_variance_ratio``: full covariance / diagonal only).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import sobol as sobol_sample
from tqdm import tqdm

from rtsins_fusion.calibration.accel_models import PARAM_NAMES, simulate_raw
from rtsins_fusion.calibration.leveling import dcm_to_ref
from rtsins_fusion.core.frames import euler_to_matrix

GON = np.pi / 200.0
LEVELING_INPUTS = (*PARAM_NAMES, "f_x", "f_y", "f_z")
POLE_INPUTS = (*LEVELING_INPUTS, "yaw", "phi_pb", "theta_pb")


@dataclass(frozen=True)
class TiltClass:
    """A representative pole attitude: tilt and its direction (n-frame), C-Fig. 5 classes."""

    name: str
    tilt_gon: float
    azimuth_gon: float


# C1 about level, C2 about 20 gon, C3-C5 about 40 gon in different directions (one quadrant)
TILT_CLASSES = (
    TiltClass("C1", 0.5, 50.0),
    TiltClass("C2", 20.0, 50.0),
    TiltClass("C3", 40.0, 0.0),
    TiltClass("C4", 40.0, 50.0),
    TiltClass("C5", 40.0, 100.0),
)


def _calibrate_rows(x: np.ndarray) -> np.ndarray:
    """Vectorised inverse of C-eq 5 for sample rows [b(3), s(3), alpha(3), f_s(3)]."""
    b, s, al, fs = x[:, 0:3], x[:, 3:6], x[:, 6:9], x[:, 9:12]
    z = (fs - b) / (1.0 + s)
    azx, azy, ayz = al[:, 0], al[:, 1], al[:, 2]
    fx = z[:, 0] - ayz * z[:, 1] + azy * z[:, 2]
    fy = z[:, 1] - azx * z[:, 2]
    return np.column_stack([fx, fy, z[:, 2]])


def _roll_pitch(f: np.ndarray) -> np.ndarray:
    """C-eq 6, vectorised."""
    return np.column_stack([np.arctan2(-f[:, 1], -f[:, 2]),
                            np.arctan(f[:, 0] / np.hypot(f[:, 1], f[:, 2]))])


def leveling_model(x: np.ndarray) -> np.ndarray:
    """A_1 (C-eq 18): roll and pitch [rad] from calibration parameters and raw forces."""
    return _roll_pitch(_calibrate_rows(x))


def pole_model(x: np.ndarray, pole_length_m: float) -> np.ndarray:
    """A_2 (C-eq 19): pole components (n, e, d) [m] of C-eq 9 for sample rows."""
    rp = _roll_pitch(_calibrate_rows(x[:, :12]))
    c_bn = euler_to_matrix(rp[:, 0], rp[:, 1], x[:, 12])
    zero = np.zeros(len(x))
    c_bp = euler_to_matrix(x[:, 13], x[:, 14], zero)  # C_b^p(phi_pb, theta_pb)
    l_b = c_bp[:, 2, :] * pole_length_m  # C_p^b l^p = (C_b^p)^T l^p = third row of C_b^p
    return np.einsum("nij,nj->ni", c_bn, l_b)


def body_attitude(cls: TiltClass, yaw_rad: float, mounting_rad: Sequence[float]) -> np.ndarray:
    """C_b^n of the IMU when the pole has the class's tilt (pole yaw = ``yaw_rad``)."""
    from rtsins_fusion.calibration.simulation import pole_attitude

    c_pn = pole_attitude(cls.tilt_gon * GON, cls.azimuth_gon * GON, yaw_rad)
    return c_pn @ dcm_to_ref(mounting_rad[0], mounting_rad[1])


@dataclass
class SobolResult:
    """Total effects per class and output, with confidence and the output sigma."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    classes: list[str]
    st: np.ndarray  # (classes, outputs, inputs)
    st_conf: np.ndarray
    output_sigma: np.ndarray  # (classes, outputs), from the Sobol sample
    correlation_variance_ratio: np.ndarray | None  # (classes, outputs) or None

    def to_dict(self) -> dict:
        """Plain mapping for JSON."""
        return {
            "inputs": list(self.inputs), "outputs": list(self.outputs), "classes": self.classes,
            "ST": self.st.round(4).tolist(), "ST_conf": self.st_conf.round(4).tolist(),
            "output_sigma": self.output_sigma.tolist(),
            "correlation_variance_ratio": None if self.correlation_variance_ratio is None
            else self.correlation_variance_ratio.round(4).tolist(),
        }


def _sobol(names: Sequence[str], means: np.ndarray, sds: np.ndarray, fun, n_base: int,
           seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    problem = {"num_vars": len(names), "names": list(names),
               "bounds": [[float(m), float(s)] for m, s in zip(means, sds, strict=True)],
               "dists": ["norm"] * len(names)}
    x = sobol_sample.sample(problem, n_base, calc_second_order=False, seed=seed)
    y = fun(x)
    st, conf, sig = [], [], []
    for j in range(y.shape[1]):
        si = sobol_analyze.analyze(problem, y[:, j], calc_second_order=False,
                                   num_resamples=100, seed=seed)
        st.append(si["ST"])
        conf.append(si["ST_conf"])
        sig.append(np.std(y[:, j]))
    return np.array(st), np.array(conf), np.array(sig), x


def _linear_ratio(fun, means: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Var with full input covariance / var with its diagonal, by numeric linearisation."""
    h = np.maximum(np.sqrt(np.diag(cov)), 1e-12) * 1e-3
    f0 = fun(means[None, :])[0]
    jac = np.empty((f0.size, means.size))
    for k in range(means.size):
        xp = means.copy()
        xp[k] += h[k]
        jac[:, k] = (fun(xp[None, :])[0] - f0) / h[k]
    full = np.einsum("ij,jk,ik->i", jac, cov, jac)
    diag = np.einsum("ij,j,ij->i", jac, np.diag(cov), jac)
    return full / diag


def leveling_sensitivity(
    p9: np.ndarray, sigma_p9: np.ndarray, sigma_f_m_s2: float, g_m_s2: float,
    classes: Sequence[TiltClass] = TILT_CLASSES, n_base: int = 1024, seed: int = 1,
    cov_p9: np.ndarray | None = None, yaw_rad: float = 0.0,
) -> SobolResult:
    """Total effects of calibration parameters and raw forces on roll/pitch (C-eq 18, 20)."""
    st, conf, sig, ratio = [], [], [], []
    for cls in tqdm(classes, desc="Sobol leveling", leave=False):
        c_bn = body_attitude(cls, yaw_rad, (0.0, 0.0))
        f_raw = simulate_raw(p9, (c_bn.T @ np.array([0.0, 0.0, -g_m_s2]))[None, :])[0]
        means = np.concatenate([p9, f_raw])
        sds = np.concatenate([sigma_p9, np.full(3, sigma_f_m_s2)])
        a, b, c, _ = _sobol(LEVELING_INPUTS, means, sds, leveling_model, n_base, seed)
        st.append(a)
        conf.append(b)
        sig.append(c)
        if cov_p9 is not None:
            cov = np.zeros((12, 12))
            cov[:9, :9] = cov_p9
            cov[9:, 9:] = np.eye(3) * sigma_f_m_s2**2
            ratio.append(_linear_ratio(leveling_model, means, cov))
    return SobolResult(LEVELING_INPUTS, ("roll", "pitch"), [c.name for c in classes],
                       np.array(st), np.array(conf), np.array(sig),
                       np.array(ratio) if ratio else None)


def pole_sensitivity(
    p9: np.ndarray, sigma_p9: np.ndarray, sigma_f_m_s2: float, g_m_s2: float,
    mounting_rad: np.ndarray, sigma_mounting_rad: np.ndarray, sigma_yaw_rad: float,
    pole_length_m: float, classes: Sequence[TiltClass] = TILT_CLASSES, n_base: int = 1024,
    seed: int = 2, cov_p9: np.ndarray | None = None, yaw_rad: float = 0.0,
) -> SobolResult:
    """Total effects on the pole components n, e, d (C-eq 19, 20; C-Fig. 7)."""
    st, conf, sig, ratio = [], [], [], []

    def fun(x: np.ndarray) -> np.ndarray:
        return pole_model(x, pole_length_m)

    for cls in tqdm(classes, desc="Sobol pole", leave=False):
        c_bn = body_attitude(cls, yaw_rad, mounting_rad)
        f_raw = simulate_raw(p9, (c_bn.T @ np.array([0.0, 0.0, -g_m_s2]))[None, :])[0]
        # the IMU's own yaw so that leveling + mounting reproduce the class's pole attitude
        psi_nb = np.arctan2(c_bn[1, 0], c_bn[0, 0])
        means = np.concatenate([p9, f_raw, [psi_nb], mounting_rad])
        sds = np.concatenate([sigma_p9, np.full(3, sigma_f_m_s2), [sigma_yaw_rad],
                              sigma_mounting_rad])
        a, b, c, _ = _sobol(POLE_INPUTS, means, sds, fun, n_base, seed)
        st.append(a)
        conf.append(b)
        sig.append(c)
        if cov_p9 is not None:
            cov = np.diag(sds**2)
            cov[:9, :9] = cov_p9
            ratio.append(_linear_ratio(fun, means, cov))
    return SobolResult(POLE_INPUTS, ("n", "e", "d"), [c.name for c in classes],
                       np.array(st), np.array(conf), np.array(sig),
                       np.array(ratio) if ratio else None)
