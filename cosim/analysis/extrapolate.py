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
circle. :func:`fit` gives the fitted map and its multipliers alone, for a caller that takes
the fixed point only of a contracting, well-fitted map (:meth:`LinearFit.fixed_point`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


class _Multipliers:
    multipliers: np.ndarray

    @property
    def radius(self) -> float:
        return float(np.max(np.abs(self.multipliers))) if self.multipliers.size else 0.0

    def contracting(self, bound: float = 1.0) -> bool:
        """True when every estimated multiplier lies inside |μ| < ``bound``."""
        return bool(self.radius < bound)


@dataclass(frozen=True)
class Extrapolation(_Multipliers):
    """An extrapolated fixed point and the estimated multipliers of the sequence."""

    x: np.ndarray  # the estimate of the fixed point
    multipliers: np.ndarray  # eigenvalues of the fitted map (|·| descending)
    residual: float  # ‖a_{k+1} − A_r a_k‖ over ‖a_{k+1}‖ (rms over the pairs): how linear it is
    rank: int


@dataclass(frozen=True)
class LinearFit(_Multipliers):
    """The linear map fitted to a sequence of iterates (:func:`fit`), before its fixed point;
    its multipliers are computed when first asked for (a caller may reject the fit on its
    residual first)."""

    X: np.ndarray  # the iterates (rows)
    V: np.ndarray  # the differences' leading left singular vectors (d × rank)
    a: np.ndarray  # the differences in those coordinates (rank × m)
    A: np.ndarray  # the fitted map (rank × rank)
    residual: float  # as Extrapolation's
    rank: int

    @functools.cached_property
    def multipliers(self) -> np.ndarray:  # type: ignore[override]
        """The eigenvalues of A (|·| descending)."""
        mu = np.linalg.eigvals(self.A)
        return mu[np.argsort(-np.abs(mu))]

    def fixed_point(self) -> Extrapolation:
        """The fixed point of the fitted map; ValueError for a multiplier at 1 (none)."""
        if self.rank == 0:
            return Extrapolation(self.X[-1].copy(), self.multipliers, self.residual, 0)
        Im = self.A - np.eye(self.rank)
        if np.linalg.cond(Im) > 1e12:
            raise ValueError("the sequence has a multiplier at 1: no fixed point to extrapolate to")
        x = self.X[-2] - self.V @ np.linalg.solve(Im, self.a[:, -1])
        return Extrapolation(x, self.multipliers, self.residual, self.rank)


def fit(X: np.ndarray, rank: int | None = None, rcond: float = 1e-3) -> LinearFit:
    """The linear map of the iterates ``X`` (rows x_0 ... x_m) on their differences' leading
    singular vectors, with its multipliers and residual: :func:`extrapolate` without the fixed
    point (for a caller that first checks the multipliers). ValueError for fewer than 4 iterates
    or non-finite values."""
    X = np.asarray(X, float)
    if X.ndim != 2 or len(X) < 4:
        raise ValueError("need at least 4 iterates (rows) of a vector sequence")
    if not np.all(np.isfinite(X)):
        raise ValueError("iterates must be finite")
    U = np.diff(X, axis=0).T  # d × m differences
    m = U.shape[1]
    V, s, _ = np.linalg.svd(U, full_matrices=False)
    if not s[0] > 0:  # already a fixed point
        return LinearFit(X, V[:, :0], np.zeros((0, m)), np.zeros((0, 0)), 0.0, 0)
    r = int(np.sum(s > rcond * s[0])) if rank is None else int(rank)
    r = max(1, min(r, m - 2, V.shape[1]))
    Vr = V[:, :r]
    a = Vr.T @ U  # r × m
    A = a[:, 1:] @ np.linalg.pinv(a[:, :-1])
    res_fit = a[:, 1:] - A @ a[:, :-1]
    res = float(np.linalg.norm(res_fit) / max(np.linalg.norm(a[:, 1:]), np.finfo(float).tiny))
    return LinearFit(X, Vr, a, A, res, r)


def extrapolate(X: np.ndarray, rank: int | None = None, rcond: float = 1e-3) -> Extrapolation:
    """Fixed point of the iterates ``X`` (rows x_0 ... x_m) from the linear map fitted to them.

    ``rank``: dimension of the fitted map (default: the differences' singular values above
    ``rcond`` × the largest, at most m − 2 so that the fit is overdetermined). ValueError for
    fewer than 4 iterates, non-finite values or a multiplier at 1 (no fixed point).
    """
    return fit(X, rank, rcond).fixed_point()
