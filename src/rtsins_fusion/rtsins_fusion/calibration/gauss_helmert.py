"""Iterative Gauss-Helmert adjustment of implicit condition equations f(x, l + v) = 0.

The general model behind C-eq 12 and C-eq 16 (condition equations that mix parameters and
observations). Linearisation follows Pope (1972): the misclosure is referred to the original
observations, w = f(x0, l0) + B (l - l0), and the iteration stops only when both the parameter
update and the change of the residuals are negligible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

ConditionFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
JacobianFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class AdjustmentError(RuntimeError):
    """The adjustment cannot be computed (singular normals, no redundancy, divergence)."""


@dataclass
class GlobalTest:
    """Global test of the adjustment: T = s0^2 / sigma0^2 against F(r, inf) = chi2_r / r."""

    statistic: float
    threshold: float
    alpha: float
    redundancy: int
    accepted: bool

    def to_dict(self) -> dict:
        """Plain-type mapping for YAML/JSON."""
        return {
            "statistic": float(self.statistic),
            "threshold": float(self.threshold),
            "alpha": float(self.alpha),
            "redundancy": int(self.redundancy),
            "accepted": bool(self.accepted),
        }


@dataclass
class GHResult:
    """Result of a Gauss-Helmert adjustment.

    Attributes
    ----------
    x : adjusted parameters (u,)
    v : residuals of the observations (n,), adjusted observations are l + v
    sigma0_sq_post : a-posteriori variance factor s0^2 = v' P v / r
    redundancy : r = number of conditions - number of parameters
    cov_x_prior : sigma0^2 N^-1 (covariance with the a-priori variance factor)
    cov_x_post : s0^2 N^-1
    iterations : iterations used
    converged : True when the dx and dv criteria were both met
    misclosure_max : max |f(x, l + v)| at the solution (should be ~0)
    """

    x: np.ndarray
    v: np.ndarray
    sigma0_sq_post: float
    sigma0_sq_prior: float
    redundancy: int
    cov_x_prior: np.ndarray
    cov_x_post: np.ndarray
    iterations: int
    converged: bool
    misclosure_max: float
    history: list[dict] = field(default_factory=list)

    @property
    def sigma_x_prior(self) -> np.ndarray:
        """Standard deviations from the a-priori variance factor."""
        return np.sqrt(np.diag(self.cov_x_prior))

    @property
    def sigma_x_post(self) -> np.ndarray:
        """Standard deviations from the a-posteriori variance factor."""
        return np.sqrt(np.diag(self.cov_x_post))

    def global_test(self, alpha: float = 0.05) -> GlobalTest:
        """One-sided global test of the variance factor (Heunecke et al. 2013).

        T = s0^2 / sigma0^2 follows F(r, inf) under H0; H0 is kept if T <= F_{1-alpha}(r, inf).
        """
        return global_test(self.sigma0_sq_post, self.sigma0_sq_prior, self.redundancy, alpha)


def global_test(
    sigma0_sq_post: float, sigma0_sq_prior: float, redundancy: int, alpha: float = 0.05
) -> GlobalTest:
    """Global test T = s0^2/sigma0^2 against chi2_{1-alpha}(r)/r (= F_{1-alpha}(r, inf))."""
    if redundancy < 1:
        raise AdjustmentError("global test needs a redundancy of at least 1")
    threshold = float(stats.chi2.ppf(1.0 - alpha, redundancy) / redundancy)
    t = float(sigma0_sq_post / sigma0_sq_prior)
    return GlobalTest(t, threshold, alpha, redundancy, t <= threshold)


def numeric_jacobian(
    fun: Callable[[np.ndarray], np.ndarray], z: np.ndarray, step: np.ndarray | float = 1e-6
) -> np.ndarray:
    """Central-difference Jacobian of fun at z (columns = components of z)."""
    z = np.asarray(z, dtype=float)
    h = np.broadcast_to(np.asarray(step, dtype=float), z.shape) * np.maximum(1.0, np.abs(z))
    f0 = np.asarray(fun(z), dtype=float)
    jac = np.empty((f0.size, z.size))
    for j in range(z.size):
        zp = z.copy()
        zm = z.copy()
        zp[j] += h[j]
        zm[j] -= h[j]
        jac[:, j] = (np.asarray(fun(zp)) - np.asarray(fun(zm))) / (2.0 * h[j])
    return jac


def gauss_helmert(
    condition: ConditionFn,
    x0: np.ndarray,
    l_obs: np.ndarray,
    q_ll: np.ndarray,
    *,
    jac_x: JacobianFn | None = None,
    jac_l: JacobianFn | None = None,
    sigma0_sq_prior: float = 1.0,
    max_iter: int = 50,
    tol_dx: float = 1e-10,
    tol_dv: float = 1e-10,
    pope_misclosure: bool = True,
    stop_on_dx_only: bool = False,
) -> GHResult:
    """Adjust f(x, l + v) = 0 with cofactor matrix Q_ll (C-eq 12, C-eq 16, C-eq 21).

    Parameters
    ----------
    condition : f(x, l) -> (m,) condition values
    x0 : approximate parameters (u,)
    l_obs : observations (n,)
    q_ll : cofactor matrix of the observations (n, n); Sigma_ll = sigma0^2 Q_ll
    jac_x, jac_l : analytic Jacobians A = df/dx (m, u) and B = df/dl (m, n); numeric if None
    sigma0_sq_prior : a-priori variance factor
    tol_dx, tol_dv : convergence thresholds on max|dx| and on max|v_k - v_{k-1}|, both relative
        to max(1, |value|)
    pope_misclosure : True (correct) uses w = f(x0, l0) + B (l - l0) with l0 = l + v. False
        reproduces Pope's first pitfall (w = f(x0, l0), residuals accumulated from the
        updated observations); kept only so that the tests can show the difference.
    stop_on_dx_only : True reproduces Pope's second pitfall (stop as soon as dx is small).

    Returns
    -------
    GHResult
    """
    x = np.asarray(x0, dtype=float).copy()
    l_obs = np.asarray(l_obs, dtype=float)
    q_ll = np.asarray(q_ll, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(l_obs)) and np.all(np.isfinite(q_ll))):
        raise AdjustmentError("non-finite approximate values, observations or cofactors")
    n = l_obs.size
    if q_ll.shape != (n, n):
        raise AdjustmentError(f"Q_ll has shape {q_ll.shape}, expected {(n, n)}")

    def a_of(xx: np.ndarray, ll: np.ndarray) -> np.ndarray:
        if jac_x is not None:
            return np.atleast_2d(jac_x(xx, ll))
        return numeric_jacobian(lambda z: condition(z, ll), xx)

    def b_of(xx: np.ndarray, ll: np.ndarray) -> np.ndarray:
        if jac_l is not None:
            return np.atleast_2d(jac_l(xx, ll))
        return numeric_jacobian(lambda z: condition(xx, z), ll)

    v = np.zeros(n)
    l0 = l_obs.copy()
    converged = False
    history: list[dict] = []
    n_mat = np.eye(x.size)
    it = 0
    for it in range(1, max_iter + 1):
        a = a_of(x, l0)
        b = b_of(x, l0)
        m, u = a.shape
        if m <= u:
            raise AdjustmentError(f"no redundancy: {m} conditions for {u} parameters")
        f0 = np.asarray(condition(x, l0), dtype=float)
        w = f0 + b @ (l_obs - l0) if pope_misclosure else f0
        q_ww = b @ q_ll @ b.T
        try:
            c_ww = np.linalg.cholesky(q_ww)
        except np.linalg.LinAlgError as exc:
            raise AdjustmentError("B Q_ll B' is not positive definite") from exc
        # whitened system: solve with Cholesky factors for numerical stability
        a_w = np.linalg.solve(c_ww, a)
        w_w = np.linalg.solve(c_ww, w)
        n_mat = a_w.T @ a_w
        cond = np.linalg.cond(n_mat)
        if not np.isfinite(cond) or cond > 1e14:
            raise AdjustmentError(f"normal matrix singular (condition number {cond:.3g})")
        dx = -np.linalg.solve(n_mat, a_w.T @ w_w)
        k = -np.linalg.solve(c_ww.T, a_w @ dx + w_w)
        v_inc = q_ll @ b.T @ k
        if pope_misclosure:
            v_new = v_inc
            l0 = l_obs + v_new
        else:
            v_new = v + v_inc
            l0 = l0 + v_inc
        x = x + dx
        dv = np.max(np.abs(v_new - v)) if n else 0.0
        v = v_new
        dx_rel = float(np.max(np.abs(dx) / np.maximum(1.0, np.abs(x))))
        dv_rel = float(dv / max(1.0, float(np.max(np.abs(l_obs)))))
        history.append({"iteration": it, "max_dx_rel": dx_rel, "max_dv_rel": dv_rel})
        if not np.all(np.isfinite(x)):
            raise AdjustmentError("adjustment diverged (non-finite parameters)")
        if dx_rel < tol_dx and (stop_on_dx_only or dv_rel < tol_dv):
            converged = True
            break
    m = int(np.asarray(condition(x, l_obs + v)).size)
    r = m - x.size
    p_v = np.linalg.solve(q_ll, v)
    s0_sq = float(v @ p_v / r)
    n_inv = np.linalg.inv(n_mat)
    misclosure = float(np.max(np.abs(condition(x, l_obs + v))))
    return GHResult(
        x=x,
        v=v,
        sigma0_sq_post=s0_sq,
        sigma0_sq_prior=float(sigma0_sq_prior),
        redundancy=r,
        cov_x_prior=sigma0_sq_prior * n_inv,
        cov_x_post=s0_sq * n_inv,
        iterations=it,
        converged=converged,
        misclosure_max=misclosure,
        history=history,
    )


def expected_covariance(a: np.ndarray, b: np.ndarray, sigma_ll: np.ndarray) -> np.ndarray:
    """Expected parameter VCM Sigma_xx = (A' (B Sigma_ll B')^-1 A)^-1 (C-eq 21)."""
    s_ww = b @ sigma_ll @ b.T
    return np.linalg.inv(a.T @ np.linalg.solve(s_ww, a))
