"""Motion class of one operating point ("nT", "quasi-periodic", "chaotic") from measured indicators.

Decision rule (:func:`classify_motion`), LLE per forcing period, thresholds as parameters:

1. **nT-periodic** when the Poincaré points (last half of the series) repeat cyclically with a
   period n ≤ n_max within ``tol`` × the attractor's size and form exactly n clusters
   (:func:`~cosim.analysis.poincare.poincare_period`): class "1T", "2T", ...
   If not, but the LLE is clearly negative (< −lle_threshold: an attracting orbit still
   converging), the test is repeated at 5 × tol; a period found there gives "nT" with a note.
2. Otherwise **chaotic** when LLE > ``lle_threshold`` *and* K (0-1 test) > ``k_threshold``
   (0.5), or when LLE > 5 × lle_threshold whatever K (K converges slowly on a few hundred
   points); **quasi-periodic** otherwise (both regular, or a marginal LLE that K does not
   confirm, or K > 0.5 with a regular LLE: the LLE measures the divergence of neighbouring
   trajectories directly, so it decides a disagreement; ``reason`` records it).
   Without an LLE, K alone decides.
3. A quasi-periodic point's Poincaré points should fill a closed curve: the correlation
   dimension ``d2`` of the section (≈ 1 for a curve) is reported, and ``reason`` flags a point
   whose d2 is outside [0.6, 1.5] (a higher torus, or a long period beyond n_max), or whose
   LLE is clearly negative (quasi-periodic motion has LLE = 0).
4. A non-periodic point whose Poincaré points drift (first-quarter and last-quarter means
   differ by more than one standard deviation in some coordinate, ``drift`` > 1) has probably
   not settled: ``reason`` says so (lengthen the transient); the class is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .chaos import zero_one_test
from .poincare import PoincarePeriod, correlation_dimension, poincare_period

__all__ = ["MotionIndicators", "classify_motion", "measure_motion", "MOTION_CLASSES"]

MOTION_CLASSES = ("nT", "quasi-periodic", "chaotic")


@dataclass(frozen=True)
class MotionIndicators:
    """Indicators and class of one point."""

    cls: str  # "1T", "2T", ..., "quasi-periodic" or "chaotic"
    n: int | None  # Poincaré period (None if none ≤ n_max)
    n_clusters: int  # distinct Poincaré points (capped at n_max + 1)
    lle: float | None  # largest Lyapunov exponent [1/s] (per iteration for a map)
    lle_per_period: float | None  # per forcing period T
    k01: float  # 0-1 test K
    d2: float  # correlation dimension of the section
    tol: float  # clustering tolerance, fraction of the attractor size
    tol_abs: float | np.ndarray  # the same in the points' unit (per coordinate)
    n_max: int
    reason: str
    drift: float = 0.0  # Poincaré drift, see rule 5

    @property
    def periodic(self) -> bool:
        return self.n is not None


def measure_motion(P: np.ndarray, *, size: float | None = None, tol: float = 1e-2, n_max: int = 32,
                   observable: np.ndarray | None = None,
                   seed: int = 0) -> tuple[PoincarePeriod, float, float]:
    """The indicators of :func:`classify_motion` that the LLE does not enter: the period test
    (``poincare_period``), K of the 0-1 test (NaN below 100 points) and the correlation dimension
    d2, for a second call with the LLE (its ``measured``) on the same series and settings."""
    P = np.asarray(P, float).reshape(len(P), -1)
    per = poincare_period(P, tol=tol, n_max=n_max, size=size)
    phi = P[:, 0] if observable is None else np.asarray(observable, float).ravel()
    k01 = zero_one_test(phi, seed=seed).K if len(phi) >= 100 else float("nan")
    return per, k01, correlation_dimension(P)


def classify_motion(P: np.ndarray, *, size: float | None = None, tol: float = 1e-2, n_max: int = 32,
                    lle: float | None = None, lle_per_period: float | None = None,
                    observable: np.ndarray | None = None, lle_threshold: float = 0.01,
                    k_threshold: float = 0.5, seed: int = 0,
                    measured: tuple[PoincarePeriod, float, float] | None = None) -> MotionIndicators:
    """Classify the Poincaré series P (N or N×d, transient removed) with the rule of this module.

    ``size``: attractor size the tolerance refers to (see ``poincare_period``); ``lle`` /
    ``lle_per_period``: the measured exponent (per time unit / per period; give at least the
    per-period one to use it); ``observable``: the scalar series for the 0-1 test (default P's
    first column); ``lle_threshold`` is per period; ``measured``: :func:`measure_motion` of the
    same P, size, tol, n_max, observable and seed, taken instead of measuring again.
    """
    P = np.asarray(P, float).reshape(len(P), -1)
    per, k01, d2 = measured or measure_motion(P, size=size, tol=tol, n_max=n_max, observable=observable,
                                              seed=seed)
    lpp = lle_per_period
    if lpp is None and lle is not None:
        raise ValueError("give lle_per_period (the threshold is per period)")
    lle_says = None if lpp is None else bool(lpp > lle_threshold)
    k_says = None if not math.isfinite(k01) else bool(k01 > k_threshold)
    ind = f"LLE/period={lpp if lpp is None else f'{lpp:.3g}'}, K={k01:.3f}, d2={d2:.2f}"
    note = ""
    if per.n is None and lpp is not None and lpp < -lle_threshold:
        loose = poincare_period(P, tol=5 * tol, n_max=n_max, size=size)
        if loose.n is not None:
            per = loose
            note = f"; attracting (LLE < 0) but not settled within {tol:g}: period found at {5 * tol:g}×size"
    if per.n is not None:
        cls = f"{per.n}T"
        reason = f"Poincaré points repeat with period {per.n} within {per.tol:g}×size ({ind}){note}"
        if lle_says or k_says:
            reason += "; note: a chaos indicator is high"
        return MotionIndicators(cls, per.n, per.n_clusters, lle, lpp, k01, d2, per.tol, per.tol_abs, n_max,
                                reason, per.drift)
    if lle_says is None and k_says is None:
        raise ValueError("not periodic and no chaos indicator available (need ≥ 100 points or an LLE)")
    reason = f"no period ≤ {n_max}; "
    if lle_says is None or k_says is None:
        chaotic = bool(lle_says if lle_says is not None else k_says)
        reason += "single indicator"
    elif lle_says == k_says:
        chaotic = lle_says
        reason += "chaos indicators agree"
    else:
        chaotic = bool(lpp > 5 * lle_threshold)
        reason += "indicators disagree, LLE decides" + (" (well above threshold)" if chaotic else
                                                         " (not clearly positive)")
    cls = "chaotic" if chaotic else "quasi-periodic"
    reason += f" ({ind})"
    if cls == "quasi-periodic" and not (0.6 <= d2 <= 1.5):
        reason += "; section does not look like a closed curve (d2 outside [0.6, 1.5])"
    if cls == "quasi-periodic" and lpp is not None and lpp < -lle_threshold:
        reason += "; LLE < 0 contradicts quasi-periodicity: not settled, or period > n_max?"
    if per.drift > 1.0:
        reason += f"; Poincaré points drift ({per.drift:.2g} std, first vs last quarter): not settled?"
    return MotionIndicators(cls, None, per.n_clusters, lle, lpp, k01, d2, tol, per.tol_abs, n_max, reason,
                            per.drift)
