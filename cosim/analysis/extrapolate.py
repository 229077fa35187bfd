"""The fixed point of a slowly converging sequence of iterates, from a fitted linear map.

Near a stable periodic orbit the Poincaré map is linear, ``x_{k+1} − x* = A (x_k − x*)``, and a
sequence of iterates converges only as fast as A's largest eigenvalues decay: for the gearbox's
lightly damped modes (ζ ≈ 0.2 %, τ ≈ 1 s) that takes hundreds of forcing periods. The
differences ``u_k = x_{k+1} − x_k`` obey ``u_{k+1} = A u_k``; once the fast modes have died the
differences span only the slow modes' subspace. :func:`extrapolate` fits A on the leading
``rank`` left singular vectors V of the differences (dynamic mode decomposition of the
differences; the reduced-rank relative of minimal polynomial extrapolation, Sidi 2017 ch. 1):
``a_k = Vᵀ u_k`` (k = 0 … m−1 for the iterates x_0 … x_m), ``A_r = [a_1 … a_{m−1}]
[a_0 … a_{m−2}]⁺``, and returns ``x* = x_{m−1} − V (A_r − I)⁻¹ a_{m−1}`` (since
u_{m−1} = (A − I)(x_{m−1} − x*)), exact for a linear map whose differences span at most
``rank`` dimensions. The eigenvalues of A_r estimate the sequence's multipliers: it is a
contraction (a stable fixed point, not an unstable one) only if they all lie inside the unit
circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Extrapolation:
    """An extrapolated fixed point and the estimated multipliers of the sequence."""

    x: np.ndarray  # the estimate of the fixed point
    multipliers: np.ndarray  # eigenvalues of the fitted map (|·| descending)
    residual: float  # ‖a_{k+1} − A_r a_k‖ over ‖a_{k+1}‖ (rms over the pairs): how linear it is
    rank: int

    @property
    def radius(self) -> float:
        return float(np.max(np.abs(self.multipliers))) if self.multipliers.size else 0.0

    def contracting(self, bound: float = 1.0) -> bool:
        """True when every estimated multiplier lies inside |μ| < ``bound``."""
        return bool(self.radius < bound)


def extrapolate(X: np.ndarray, rank: int | None = None, rcond: float = 1e-3) -> Extrapolation:
    """Fixed point of the iterates ``X`` (rows x_0 ... x_m) from the linear map fitted to them.

    ``rank``: dimension of the fitted map (default: the differences' singular values above
    ``rcond`` × the largest, at most m − 2 so that the fit is overdetermined). ValueError for
    fewer than 4 iterates, non-finite values or a multiplier at 1 (no fixed point).
    """
    X = np.asarray(X, float)
    if X.ndim != 2 or len(X) < 4:
        raise ValueError("need at least 4 iterates (rows) of a vector sequence")
    if not np.all(np.isfinite(X)):
        raise ValueError("iterates must be finite")
    U = np.diff(X, axis=0).T  # d × m differences
    m = U.shape[1]
    V, s, _ = np.linalg.svd(U, full_matrices=False)
    if not s[0] > 0:
        return Extrapolation(X[-1].copy(), np.zeros(0), 0.0, 0)  # already a fixed point
    r = int(np.sum(s > rcond * s[0])) if rank is None else int(rank)
    r = max(1, min(r, m - 2, V.shape[1]))
    a = V[:, :r].T @ U  # r × m
    A = a[:, 1:] @ np.linalg.pinv(a[:, :-1])
    fit = a[:, 1:] - A @ a[:, :-1]
    res = float(np.linalg.norm(fit) / max(np.linalg.norm(a[:, 1:]), np.finfo(float).tiny))
    mu = np.linalg.eigvals(A)
    mu = mu[np.argsort(-np.abs(mu))]
    Im = A - np.eye(r)
    if np.linalg.cond(Im) > 1e12:
        raise ValueError("the sequence has a multiplier at 1: no fixed point to extrapolate to")
    x = X[-2] - V[:, :r] @ np.linalg.solve(Im, a[:, -1])
    return Extrapolation(x, mu, res, r)
