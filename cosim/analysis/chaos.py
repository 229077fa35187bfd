"""Chaos indicators: the largest Lyapunov exponent (Benettin's two-trajectory method) and the 0-1
test for chaos (Gottwald & Melbourne, correlation method).

References: G. Benettin et al., Meccanica 15 (1980) 9-20; G. A. Gottwald and I. Melbourne,
SIAM J. Appl. Dyn. Syst. 8 (2009) 129-145 ("On the implementation of the 0-1 test for chaos").
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

__all__ = ["Lyapunov", "largest_lyapunov", "ZeroOne", "zero_one_test"]


@dataclass(frozen=True)
class Lyapunov:
    """Largest Lyapunov exponent: ``lle`` per unit time (per second for a flow, = per iteration
    for a map with period 1) and ``lle_per_period`` (per call of the period map)."""

    lle: float
    lle_per_period: float
    period: float
    n_periods: int
    d0: float
    running: np.ndarray  # running estimate per period [1/unit time]

    def plot(self, ax=None):
        from .. import plots

        return plots.lyapunov_convergence(self, ax=ax)


def largest_lyapunov(step_period: Callable[[np.ndarray], np.ndarray], y0: np.ndarray, n_periods: int,
                     d0: float = 1e-8, norm_scale: np.ndarray | float | None = None, period: float = 1.0,
                     n_transient: int = 0, project: Callable[[np.ndarray], np.ndarray] | None = None,
                     n_align: int = 0, seed: int = 0, progress: bool = False,
                     reference: np.ndarray | None = None, stop_above: float | None = None,
                     n_min: int = 20) -> Lyapunov:
    """Benettin's estimate of the largest Lyapunov exponent of the map ``y ↦ step_period(y)``.

    A reference and a neighbour at scaled distance ``d0`` are advanced one period each; the
    distance d is measured in scaled coordinates ``(z − y) / norm_scale`` (so that m, rad, m/s,
    rad/s compare), ln(d/d0) accumulated and the neighbour pulled back to distance d0 along the
    same direction. The first ``n_align`` periods only renormalise (the separation turns into
    the most expanding direction) and are not counted, which removes the O(1/n) bias of a
    random initial direction. ``project`` (optional) is applied to the scaled separation before its norm
    is taken (e.g. to drop a neutral rigid-body direction). The exponent is
    ``Σ ln(d/d0) / (n_periods · period)``: per second when ``period`` is the forcing period T
    in seconds, per iteration for a map (period 1). ``n_transient`` periods are run first.

    ``reference`` (optional): the reference trajectory already computed, its states one period
    apart (rows y0, y1, ..., at least ``n_align + n_periods + 1``; ``y0`` is then its first row):
    only the neighbour is integrated, each period from the reference state plus the pulled-back
    separation (the same estimate at half the cost when the trajectory is recorded anyway).

    ``stop_above`` (optional, per period): stop once at least ``n_min`` periods are counted and
    the running exponent per period exceeds it (a decision that the rest of the periods would not
    reverse: a classification that only asks whether the exponent is positive); ``n_periods`` of
    the result is then the number counted.
    """
    if n_periods < 1:
        raise ValueError("n_periods must be ≥ 1")
    if not (d0 > 0 and math.isfinite(d0)):
        raise ValueError("d0 must be a small positive distance (scaled)")
    if not period > 0:
        raise ValueError("period must be > 0")
    y = np.array(y0, float).ravel()
    scale = np.ones_like(y) if norm_scale is None else np.broadcast_to(np.asarray(norm_scale, float), y.shape)
    if np.any(scale <= 0):
        raise ValueError("norm_scale must be positive")
    proj = project if project is not None else (lambda u: u)
    ref = None
    if reference is not None:
        ref = np.asarray(reference, float)
        if ref.ndim != 2 or ref.shape[1] != y.size or len(ref) < n_align + n_periods + 1 or n_transient:
            raise ValueError(f"reference must hold >= n_align + n_periods + 1 = {n_align + n_periods + 1} "
                             f"states of size {y.size} (and n_transient = 0), got {np.shape(reference)}")
        y = ref[0].copy()
    for _ in range(n_transient):
        y = np.asarray(step_period(y), float)
    u = proj(np.random.default_rng(seed).standard_normal(y.size))
    u /= np.linalg.norm(u)
    z = y + d0 * u * scale
    fast = getattr(step_period, "separations", None)
    if fast is not None and ref is not None and project is not None and project == step_period.project \
            and not progress:  # the library's period map: the same loop in compiled code
        logs = fast(ref, z, d0, n_align, n_periods, math.inf if stop_above is None else stop_above, n_min,
                    np.ascontiguousarray(scale))
        total_k = np.cumsum(logs)  # (a running sum, in order: the loop's totals)
        running = total_k / (np.arange(1, len(logs) + 1) * period)
        lpp = float(total_k[-1]) / len(logs)
        return Lyapunov(lpp / period, lpp, period, len(logs), d0, running)
    total = 0.0
    running = np.empty(n_periods)
    it = range(-n_align, n_periods)
    if progress:
        it = tqdm(it, desc="Lyapunov", unit="period")
    for i in it:
        y = ref[i + n_align + 1] if ref is not None else np.asarray(step_period(y), float)
        z = np.asarray(step_period(z), float)
        s = proj((z - y) / scale)
        d = float(np.linalg.norm(s))
        if not (d > 0 and math.isfinite(d)):
            raise FloatingPointError(f"separation {d!r} after {i + 1} periods: reduce d0 or check the map")
        z = y + (d0 / d) * s * scale
        if i >= 0:
            total += math.log(d / d0)
            running[i] = total / ((i + 1) * period)
            if stop_above is not None and i + 1 >= n_min and total / (i + 1) > stop_above:
                n_periods, running = i + 1, running[: i + 1]
                break
    lpp = total / n_periods
    return Lyapunov(lpp / period, lpp, period, n_periods, d0, running)


@dataclass(frozen=True)
class ZeroOne:
    """0-1 test result: K (median of K_c) ≈ 0 regular, ≈ 1 chaotic."""

    K: float
    Kc: np.ndarray
    c: np.ndarray
    n_cut: int


@functools.lru_cache(maxsize=8)
def _zero_one_terms(N: int, n_c: int, c_range: tuple[float, float], n_cut: int,
                    seed: int) -> tuple[np.ndarray, ...]:
    """The 0-1 test's terms that depend on the series' length only (the same for every series
    of N samples): c, cos(jc), sin(jc), 1 − cos(nc) and (1 − cos c) as a column (read-only)."""
    c = np.random.default_rng(seed).uniform(*c_range, n_c)
    j = np.arange(1, N + 1)
    n = np.arange(1, n_cut + 1)
    jc = np.outer(c, j)
    out = (c, np.cos(jc), np.sin(jc), 1 - np.cos(np.outer(c, n)), (1 - np.cos(c))[:, None])
    for a in out:
        a.setflags(write=False)
    return out


def zero_one_test(phi: np.ndarray, n_c: int = 100,
                  c_range: tuple[float, float] = (math.pi / 5, 4 * math.pi / 5),
                  n_cut: int | None = None, seed: int = 0) -> ZeroOne:
    """Gottwald-Melbourne 0-1 test (correlation method) on the series φ(j), j = 1..N.

    For each of ``n_c`` random c in ``c_range``: p_c(n) = Σ φ(j) cos(jc), q_c(n) = Σ φ(j) sin(jc);
    M_c(n) = mean_j [(p(j+n) − p(j))² + (q(j+n) − q(j))²] over j ≤ N − n, for n ≤ n_cut = N/10;
    D_c(n) = M_c(n) − (Eφ)² (1 − cos nc)/(1 − cos c); K_c = corr(n, D_c(n)); K = median K_c.
    Use a Poincaré series or a coarsely subsampled observable (an oversampled flow reads regular).
    """
    phi = np.asarray(phi, float).ravel()
    N = phi.size
    if N < 100:
        raise ValueError("the 0-1 test needs at least 100 samples")
    if not np.all(np.isfinite(phi)):
        raise ValueError("phi must be finite")
    n_cut = N // 10 if n_cut is None else int(n_cut)
    terms = _zero_one_terms(N, n_c, (float(c_range[0]), float(c_range[1])), n_cut, seed)
    c, cos_jc, sin_jc, one_cos_nc, one_cos_c = terms
    n = np.arange(1, n_cut + 1)
    Ephi = phi.mean()
    # all c at once: rows of P, Q are p_c, q_c
    P = np.cumsum(phi * cos_jc, axis=1)
    Q = np.cumsum(phi * sin_jc, axis=1)
    M = np.empty((n_c, n_cut))
    for k in n:
        M[:, k - 1] = np.mean((P[:, k:] - P[:, :-k]) ** 2 + (Q[:, k:] - Q[:, :-k]) ** 2, axis=1)
    D = M - Ephi**2 * one_cos_nc / one_cos_c
    Dc = D - D.mean(axis=1, keepdims=True)
    nc = n - n.mean()
    sd = np.sqrt(np.sum(Dc**2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        Kc = np.where(sd > 0, (Dc @ nc) / (sd * np.sqrt(np.sum(nc**2))), 0.0)
    return ZeroOne(float(np.median(Kc)), Kc, c.copy(), n_cut)
