"""Sampling a trajectory at the Poincaré section t = kT (spec "Period and Poincaré section").

Its own module so that figures (:mod:`cosim.plots`) can sample a section without importing the
rest of the analysis (whose result objects draw themselves with :mod:`cosim.plots`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["poincare_section"]


def poincare_section(t: np.ndarray, x: np.ndarray, T: float, t_transient: float = 0.0) -> tuple[np.ndarray,
                                                                                               np.ndarray]:
    """Samples of ``x`` (N or N×d, at times t [s]) at the multiples of T [s] in [t_transient, t[-1]].

    Uses the sample itself where t holds k·T (within 1e-9 T), else a cubic spline through x.
    Returns (tP, xP).
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if t.ndim != 1 or x.shape[0] != t.size or t.size < 4:
        raise ValueError("t must be 1-D (≥ 4 samples) and x must have len(t) rows")
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"T={T!r} must be a positive period [s]")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    k = np.arange(math.ceil(max(t_transient, t[0]) / T - 1e-9), math.floor(t[-1] / T + 1e-9) + 1)
    tP = k * T
    j = np.clip(np.searchsorted(t, tP), 0, t.size - 1)
    jm = np.clip(j - 1, 0, t.size - 1)
    jj = np.where(np.abs(t[jm] - tP) < np.abs(t[j] - tP), jm, j)
    exact = np.abs(t[jj] - tP) <= 1e-9 * T
    if np.all(exact):
        return tP, x[jj]
    xP = CubicSpline(t, x, axis=0)(tP)
    xP[exact] = x[jj[exact]]
    return tP, xP
