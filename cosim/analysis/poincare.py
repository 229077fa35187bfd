"""Poincaré sections (one sample per forcing period T, spec "Period and Poincaré section"),
their period by clustering, and bifurcation-diagram data (paper Figs 3, 7b, 11b, 15b).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .section import poincare_section

__all__ = ["poincare_section", "attractor_size", "PoincarePeriod", "poincare_period", "correlation_dimension",
           "Bifurcation"]


def attractor_size(x: np.ndarray) -> float:
    """Size of a set of points (N or N×d): the diagonal of its bounding box."""
    x = np.asarray(x, float).reshape(len(x), -1)
    return float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))


@dataclass(frozen=True)
class PoincarePeriod:
    """Result of :func:`poincare_period`."""

    n: int | None  # smallest n ≤ n_max with P[k+n] ≈ P[k] for every k; None if none
    n_clusters: int  # distinct points in the tail (greedy clusters of radius tol_abs), capped at n_max + 1
    tol: float  # relative tolerance (fraction of the attractor size)
    tol_abs: float | np.ndarray  # absolute tolerance used (same unit as the points; per coordinate)
    size: float | np.ndarray  # attractor size the tolerance refers to (scalar or per coordinate)
    n_points: int
    drift: float  # max over coordinates of |mean(first quarter) − mean(last quarter)| / std (0 if std = 0)


@njit(cache=True)
def _dist(Z, i, C, j, per_coord):
    """Distance of Z[i] from C[j] in tolerance units: the largest coordinate difference
    (per-coordinate tolerances), else the Euclidean distance."""
    m = 0.0
    for q in range(Z.shape[1]):
        d = abs(Z[i, q] - C[j, q])
        if per_coord:
            if d > m:
                m = d
        else:
            m += d * d
    return m if per_coord else math.sqrt(m)


@njit(cache=True)
def _period(Z, n_max, per_coord):
    """:func:`poincare_period`'s search on the points Z (in tolerance units): (n or −1, number of
    greedy clusters). Clusters: each point farther than 1 from every centre so far starts one
    (at most n_max + 1); n: the smallest n <= n_max with every Z[k + n] within 1 of Z[k] (at
    least 3 repetitions) whose points form exactly n clusters visited cyclically (each point's
    nearest centre, the first of equals)."""
    N = Z.shape[0]
    C = np.empty((min(N, n_max + 1), Z.shape[1]))
    nc = 0
    for i in range(N):
        new = nc == 0
        if not new:
            best = _dist(Z, i, C, 0, per_coord)
            for j in range(1, nc):
                best = min(best, _dist(Z, i, C, j, per_coord))
            new = best > 1.0
        if new:
            C[nc] = Z[i]
            nc += 1
            if nc > n_max:
                break
    for n in range(1, n_max + 1):
        if N < 3 * n:
            break
        m = 0.0
        for i in range(N - n):
            m = max(m, _dist(Z, i + n, Z, i, per_coord))
        if m <= 1.0:
            if nc == n:
                lab = np.empty(N, np.int64)
                for i in range(N):
                    best, arg = _dist(Z, i, C, 0, per_coord), 0
                    for j in range(1, nc):
                        d = _dist(Z, i, C, j, per_coord)
                        if d < best:
                            best, arg = d, j
                    lab[i] = arg
                for i in range(N - n):
                    if lab[i + n] != lab[i]:
                        return -1, nc
                seen = np.zeros(nc, np.bool_)
                for i in range(n):
                    seen[lab[i]] = True
                return (n if seen.sum() == n else -1), nc
            return -1, nc
    return -1, nc


def poincare_period(P: np.ndarray, tol: float = 1e-2, n_max: int = 32, size: float | None = None,
                    atol: float = 0.0, tail: float = 0.5) -> PoincarePeriod:
    """Period n of a Poincaré series P (N or N×d points, transient removed).

    ``size`` is the attractor's size, a scalar (points compared by Euclidean distance) or one
    value per coordinate (default: each coordinate's range over the Poincaré set; for a flow
    pass the trajectory's ranges, so that a 1T orbit's residual scatter does not set the scale).
    Two points are the same when every coordinate differs by at most
    ``tol_abs = max(tol · size, atol, 1e-12 · max|P|)`` (per coordinate) or, for a scalar size,
    when their distance is at most that. The period is sought in the last ``tail`` fraction of
    the series (default the second half: the first half is extra transient). The motion is
    nT-periodic when n is the smallest n ≤ n_max with P[k+n] ≈ P[k] for every k there (at least
    3 repetitions) *and* those points form exactly n clusters (greedy, radius tol_abs) visited
    cyclically (point k and k+n in the same cluster, n consecutive points in n different
    ones), so that a slow drift of a not-yet-settled orbit is not read as periodic.
    ``drift`` is measured on the whole series.
    """
    P = np.asarray(P, float)
    P = P.reshape(len(P), -1)
    if len(P) < 6:
        raise ValueError("need at least 6 Poincaré points")
    if not np.all(np.isfinite(P)):
        raise ValueError("Poincaré points must be finite")
    per_coord = size is None or np.ndim(size) > 0
    if per_coord:
        S = np.ptp(P, axis=0) if size is None else np.broadcast_to(np.asarray(size, float), P.shape[1:])
        floor = np.maximum(1e-12 * np.max(np.abs(P), axis=0), max(atol, np.finfo(float).tiny))
        tol_abs = np.maximum(tol * S, floor)
    else:
        S = float(size)
        tol_abs = max(tol * S, atol, 1e-12 * float(np.max(np.abs(P))), np.finfo(float).tiny)
    if not 0 < tail <= 1:
        raise ValueError("tail must be in (0, 1]")
    Z = P[len(P) - max(int(round(tail * len(P))), 6):] / tol_abs
    n_per, nc = _period(np.ascontiguousarray(Z, float), n_max, per_coord)
    n_found, nc = (None if n_per < 0 else int(n_per)), int(nc)
    q = max(len(P) // 4, 1)
    sd = P.std(axis=0)
    dm = np.abs(P[:q].mean(axis=0) - P[-q:].mean(axis=0))
    drift = float(np.max(np.where(sd > 0, dm / np.where(sd > 0, sd, 1.0), 0.0)))
    return PoincarePeriod(n_found, nc, tol, tol_abs, S, len(P), drift)


@functools.lru_cache(maxsize=8)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The index pairs i < j of n points, row-major (np.triu_indices(n, 1)), read-only."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def correlation_dimension(P: np.ndarray, r_lo: float = 0.02, r_hi: float = 0.1, max_points: int = 1500,
                          seed: int = 0) -> float:
    """Correlation dimension of a point set (Grassberger-Procaccia slope of C(r) between
    ``r_lo`` and ``r_hi`` × the set's size). ≈ 0 for a finite set, ≈ 1 for points filling a curve
    (quasi-periodic section), larger or fractional for chaos. NaN when C(r_lo) is 0.
    """
    P = np.asarray(P, float).reshape(len(P), -1)
    if len(P) > max_points:
        P = P[np.random.default_rng(seed).choice(len(P), max_points, replace=False)]
    S = attractor_size(P)
    if S == 0:
        return 0.0
    i, j = _pairs(len(P))
    d = np.sqrt(((P[i] - P[j]) ** 2).sum(-1))  # each pair once (i < j, row-major)
    c_lo, c_hi = np.mean(d < r_lo * S), np.mean(d < r_hi * S)
    if c_lo == 0:
        return float("nan")
    return float(math.log(c_hi / c_lo) / math.log(r_hi / r_lo))


@dataclass
class Bifurcation:
    """Poincaré values of one coordinate per control-parameter value (a bifurcation diagram)."""

    param: np.ndarray
    values: list[np.ndarray]  # Poincaré values at each parameter value
    param_name: str = "parameter"
    param_unit: str = "1"
    coord_name: str = "x"
    coord_unit: str = "1"
    classes: list[str] | None = field(default=None)  # motion class per parameter value (optional)

    def __post_init__(self) -> None:
        self.param = np.asarray(self.param, float)
        if len(self.values) != len(self.param):
            raise ValueError("need one array of Poincaré values per parameter value")

    def plot(self, ax=None, scale: float = 1.0, unit: str | None = None, **kw):
        """Figure: parameter on x, Poincaré values on y (``scale`` converts for display)."""
        from .. import plots

        return plots.bifurcation_diagram(self, ax=ax, scale=scale, unit=unit, **kw)
