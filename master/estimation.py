"""Least squares for y = Ψ Θ: batch (QR, never the explicit normal inverse) and recursive (Eq 3-20).

Batch LS reports the condition number of Ψ, the residual, the parameter covariance
σ² (ΨᵀΨ)⁻¹ = σ² R⁻¹ R⁻ᵀ (from the QR factor) and 95 % confidence half-widths (Student t). The
covariance assumes white equation errors; with coloured errors (filtered data, model error) the
intervals are optimistic, which ``docs/reproduction.md`` discusses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, special


@dataclass(frozen=True)
class LsResult:
    theta: np.ndarray  #: estimate (5,)
    ci95: np.ndarray  #: 95 % confidence half-widths (5,)
    cov: np.ndarray  #: covariance (5, 5)
    cond: float  #: condition number of Ψ (2-norm)
    residual_rms: float  #: rms of y - Ψ Θ
    dof: int  #: degrees of freedom

    def as_dict(self) -> dict[str, object]:
        return {
            "theta": self.theta.tolist(),
            "ci95": self.ci95.tolist(),
            "interval": [[float(t - c), float(t + c)] for t, c in zip(self.theta, self.ci95)],
            "condition_number": self.cond,
            "residual_rms": self.residual_rms,
        }


def batch_ls(y: np.ndarray, Psi: np.ndarray) -> LsResult:
    """Ordinary least squares by Householder QR (Eq 3-14 solved without forming ΨᵀΨ)."""
    m, n = Psi.shape
    if m <= n:
        raise ValueError(f"need more observations than parameters, got {m} for {n}")
    if not (np.all(np.isfinite(Psi)) and np.all(np.isfinite(y))):
        raise ValueError("regression data contain NaN or inf")
    Q, R = np.linalg.qr(Psi, mode="reduced")
    theta = linalg.solve_triangular(R, Q.T @ y)
    resid = y - Psi @ theta
    dof = m - n
    s2 = float(resid @ resid) / dof
    Rinv, info = linalg.lapack.dtrtri(R, lower=0)  # R⁻¹ (solve_triangular with a matrix RHS is slow)
    if info != 0:
        raise ValueError(f"regressors are rank deficient (R[{info - 1}, {info - 1}] = 0)")
    cov = s2 * (Rinv @ Rinv.T)
    # Student t's 97.5 % quantile: scipy.special's inverse CDF, which is what stats.t.ppf returns
    # (the same value), without importing scipy.stats (a second of import)
    half = special.stdtrit(dof, 0.975) * np.sqrt(np.diag(cov))
    sv = np.linalg.svd(Psi, compute_uv=False)
    return LsResult(theta, half, cov, float(sv[0] / sv[-1]), float(np.sqrt(np.mean(resid**2))), dof)


def rls(y: np.ndarray, Psi: np.ndarray, groups: int = 1, forgetting: float = 1.0,
        p0: float = 1e10, theta0: np.ndarray | None = None) -> np.ndarray:
    """Recursive least squares, Eq 3-20, one sample (``groups`` rows) at a time.

    Returns the estimate after every sample, shape (samples, 5): the thesis's stepwise figures.
    ``forgetting`` λ <= 1 discounts old data (λ = 1 is Eq 3-20 exactly). P(0) = p0 I, Θ(0) = theta0
    (Eq 3-21: a large p0 makes the prior's influence negligible).
    """
    if not 0 < forgetting <= 1:
        raise ValueError(f"forgetting must be in (0, 1], got {forgetting}")
    n = Psi.shape[1]
    th = np.zeros(n) if theta0 is None else np.asarray(theta0, dtype=float).copy()
    P = np.eye(n) * p0
    steps = len(y) // groups
    out = np.empty((steps, n))
    I_g = np.eye(groups)
    for k in range(steps):
        phi = Psi[k * groups:(k + 1) * groups].T  # (n, g)
        yk = y[k * groups:(k + 1) * groups]
        S = forgetting * I_g + phi.T @ P @ phi
        L = np.linalg.solve(S, (P @ phi).T).T  # Eq 3-20b
        th = th + L @ (yk - phi.T @ th)  # Eq 3-20a
        P = (P - L @ phi.T @ P) / forgetting  # Eq 3-20c
        P = 0.5 * (P + P.T)
        out[k] = th
    return out
