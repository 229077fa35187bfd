"""Compiled integrator kernels: classical RK4 on a fixed grid, with the kinks of f(δ) located.

One step at a time (:func:`_step`); the runs of grid steps that the FMU's stepper and
``solve`` drive are in :mod:`gearbox_fmu.runs`. The crossings come from
:mod:`gearbox_fmu.hermite`, the tabulated time terms from :mod:`gearbox_fmu.forcing`.

The grid is anchored at t = 0 with ``h = Tm / ceil(Tm / h_max)``, so the forcing period T
(a whole number of mesh periods) is a whole number of steps and Poincaré samples fall on
grid points. A step in which δ − b or δ + b changes sign is split at the crossing: the
crossing time is first estimated from the cubic Hermite interpolant of δ, then refined by
Newton iterations on RK4 sub-steps, so that no RK4 stage straddles a kink and the method
keeps its fourth order through impacts.

Outputs between grid points come from an RK4 sub-step taken from the preceding grid point
(a dense output that never feeds back into the grid trajectory): sampling a trajectory
more or less often does not change it.

The running extremes of δ (the FMU's ``delta_max``/``delta_min``) are widened segment by
segment with the end values and the interior extremum of the cubic Hermite interpolant.

Speed: a grid step evaluates F at its end point (it needs δ there for the crossing test)
and keeps it as the next step's first stage, so a step costs four evaluations of F; the
time-only terms are computed once per stage time; sin, cos of the gear angles φ1, φ2 come
from libm once per step (at its end, kept for the next step) and are turned to the stages by
the stage's angle increment (Taylor polynomials, |Δφ| ≲ 0.05). States and stages are tuples
(in registers); the runs of grid steps that drive these kernels are in :mod:`gearbox_fmu.runs`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .hermite import _first_crossing
from .model import (
    ALPHA,
    NSTATE,
    OMEGA1,
    OMEGA2,
    B,
    _forcing,
    _mesh_core,
    _mesh_sc,
    _put_row,
    _rhs_sc,
    _rhs_t,
    _row,
)

# status codes of the kernels
OK = 0
DIVERGED = 1

H_MAX = 2.0e-5  # default largest internal step [s] (ω_max h ≈ 0.13 for the 6554.5 rad/s mode)
Y_BOUND = 1.0e3  # |state| beyond this is taken as divergence (m, rad, m/s, rad/s)
_SNAP = 1e-9  # fraction of h within which a time counts as a grid point
_MAX_CROSSINGS = 8  # per step
# a crossing is located when |δ ∓ b| <= _TOL_G (b + 1 µm): with δ̇ >= 1e-3 m/s that puts it
# within ~4e-8 s... in practice δ̇ ~ 0.05 m/s: ~1e-9 s, where the RK4 error of straddling the
# kink, ~(ω ε)³ with ω ~ 6.6e3 rad/s, is below 1e-15 (measured: order 4 kept, tests/test_integrator)
_TOL_G = 1e-6


def grid_step(Tm: float, h_max: float = H_MAX) -> float:
    """Internal step h: the largest divisor of the mesh period not above ``h_max``."""
    if not (h_max > 0 and math.isfinite(h_max)):
        raise ValueError(f"h_max={h_max!r} must be a positive finite step [s]")
    return Tm / math.ceil(Tm / h_max - 1e-9)


# rows of the work array (see :func:`work`); the kernels address states as rows of it, so that
# no array view is made per step (a view costs two atomic reference-count updates)
_K1, _TMP, _YC, _YTRY, _KN, _MY, _MK, _SC, _PQ, _Y0, _OUT = range(11)
_NW = 11
_WCOL = 56  # >= len(pack(p)) + 8 (the copy of p and tq in row _PQ)
# row _SC: [memo valid, memo t, memo δ, memo δ̇, sin α, cos α, p/tq copied, δ max, δ min,
# start of the span of the δ extremes]


@njit(cache=True)
def _prepare(p, tq, w):
    """Check ``w``; if p or tq differ from the copies in ``w``, store them and drop the memo.

    Returns sin α, cos α.
    """
    n = len(p)
    if w.ndim != 2 or w.shape[0] < _NW or w.shape[1] < max(n + 8, NSTATE) or len(tq) != 8:
        raise ValueError("the work array must come from work() and tq must have 8 entries")
    same = w[_SC, 6] == 1.0
    if same:
        for i in range(n):
            if w[_PQ, i] != p[i]:
                same = False
                break
        for i in range(8):
            if w[_PQ, n + i] != tq[i]:
                same = False
                break
    if not same:
        for i in range(n):
            w[_PQ, i] = p[i]
        for i in range(8):
            w[_PQ, n + i] = tq[i]
        w[_SC, 0] = 0.0
        w[_SC, 4] = math.sin(p[ALPHA])
        w[_SC, 5] = math.cos(p[ALPHA])
        w[_SC, 6] = 1.0
    return w[_SC, 4], w[_SC, 5]


@njit(cache=True, inline="always", error_model="numpy")
def _trig(t, w, iy, p):
    """sin, cos of φ1 = ω1 t + θ1 and φ2 = ω2 t + θ2 at the state w[iy] (libm)."""
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    ph1 = w1 * t + w[iy, 3]
    ph2 = w2 * t + w[iy, 6]
    return math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)


@njit(cache=True, inline="always", error_model="numpy")
def _turn(S, C, d):
    """sin(φ + d), cos(φ + d) from S = sin φ, C = cos φ: Taylor polynomials of sin d and cos d
    (to d⁹ and d¹⁰: below 1e-19 for |d| < 0.1, the stage increments ω h ≲ 0.05), libm beyond."""
    if abs(d) < 0.1:
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))))
    else:
        sd, cd = math.sin(d), math.cos(d)
    return S * cd + C * sd, C * cd - S * sd


@njit(cache=True, inline="always", error_model="numpy")
def _terms(t, k, kind, p, tq, tab):
    """Time terms (Td, Tg, e, ė) at t: from the grid table ``tab`` (:func:`forcing_table`) when
    t is grid point k (kind 0) or the midpoint after it (kind 1) and the table exists; else
    computed (:func:`~gearbox_fmu.model._forcing`)."""
    n = tab.shape[1]
    if k < 0 or n == 0:
        return _forcing(t, p, tq)
    row = k % n
    Td = tq[0] + tq[1] * tab[kind, row, 0] if tq[1] != 0.0 else tq[0]
    Tg = tq[4] + tq[5] * tab[kind, row, 1] if tq[5] != 0.0 else tq[4]
    return Td, Tg, tab[kind, row, 2], tab[kind, row, 3]


@njit(cache=True, inline="always", error_model="numpy")
def _axpy(y, a, k):
    """The state tuple y + a k."""
    return (y[0] + a * k[0], y[1] + a * k[1], y[2] + a * k[2], y[3] + a * k[3],
            y[4] + a * k[4], y[5] + a * k[5], y[6] + a * k[6], y[7] + a * k[7],
            y[8] + a * k[8], y[9] + a * k[9], y[10] + a * k[10], y[11] + a * k[11],
            y[12] + a * k[12], y[13] + a * k[13], y[14] + a * k[14], y[15] + a * k[15])


@njit(cache=True, inline="always", error_model="numpy")
def _rk4_sum(y, q, k1, k2, k3, k4):
    """RK4's end state y + q (k1 + 2 k2 + 2 k3 + k4), q = s / 6, component by component."""
    return (y[0] + q * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            y[1] + q * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            y[2] + q * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            y[3] + q * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            y[4] + q * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            y[5] + q * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            y[6] + q * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
            y[7] + q * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
            y[8] + q * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
            y[9] + q * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
            y[10] + q * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
            y[11] + q * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
            y[12] + q * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12]),
            y[13] + q * (k1[13] + 2.0 * k2[13] + 2.0 * k3[13] + k4[13]),
            y[14] + q * (k1[14] + 2.0 * k2[14] + 2.0 * k3[14] + k4[14]),
            y[15] + q * (k1[15] + 2.0 * k2[15] + 2.0 * k3[15] + k4[15]))


@njit(cache=True, inline="always", error_model="numpy")
def _rk4_t(y, k1, s, p, sa, ca, S1, C1, S2, C2, fm, f1):
    """Classical RK4 of size s from the state tuple y given k1 = F there, S1, C1, S2, C2 = sin, cos
    of φ1, φ2 there and the time terms (Td, Tg, e, ė) at the midpoint (``fm``) and at the end
    (``f1``): the end state as a tuple (the stages stay in registers).

    The stages' sin, cos of φ1, φ2 are those turned by the stage's angle increment
    (c s (ω + θ̇) of the stage's slope): one libm call per angle and step instead of four.
    """
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    Td, Tg, e, de = fm
    hs = 0.5 * s
    s1, c1 = _turn(S1, C1, hs * (w1 + k1[3]))
    s2, c2 = _turn(S2, C2, hs * (w2 + k1[6]))
    k2, _, _ = _rhs_t(_axpy(y, hs, k1), p, sa, ca, Td, Tg, e, de, s1, c1, s2, c2)
    s1, c1 = _turn(S1, C1, hs * (w1 + k2[3]))
    s2, c2 = _turn(S2, C2, hs * (w2 + k2[6]))
    k3, _, _ = _rhs_t(_axpy(y, hs, k2), p, sa, ca, Td, Tg, e, de, s1, c1, s2, c2)
    Td, Tg, e, de = f1
    s1, c1 = _turn(S1, C1, s * (w1 + k3[3]))
    s2, c2 = _turn(S2, C2, s * (w2 + k3[6]))
    k4, _, _ = _rhs_t(_axpy(y, s, k3), p, sa, ca, Td, Tg, e, de, s1, c1, s2, c2)
    return _rk4_sum(y, s / 6.0, k1, k2, k3, k4)


@njit(cache=True, error_model="numpy")
def _rk4(t, iy, s, t1, ik1, p, tq, sa, ca, iout, w, S1, C1, S2, C2, fm, f1):
    """:func:`_rk4_t` from (t, w[iy]) with w[ik1] = F there into w[iout] (t1 = t + s)."""
    _put_row(w, iout, _rk4_t(_row(w, iy), _row(w, ik1), s, p, sa, ca, S1, C1, S2, C2, fm, f1))


@njit(cache=True, error_model="numpy")
def _end(t1, p, sa, ca, f, keep, w):
    """δ, δ̇ at the step end w[_OUT] from its time terms f; with ``keep`` also F there into w[_KN]
    and sin, cos of φ1, φ2 there into w[_SC, 10:14] (the next step's start)."""
    s1, c1, s2, c2 = _trig(t1, w, _OUT, p)
    if keep:
        w[_SC, 10] = s1
        w[_SC, 11] = c1
        w[_SC, 12] = s2
        w[_SC, 13] = c2
        return _rhs_sc(w, _OUT, p, sa, ca, f[0], f[1], f[2], f[3], w, _KN, s1, c1, s2, c2)
    return _mesh_sc(w, _OUT, p, sa, ca, f[2], f[3], s1, c1, s2, c2)


@njit(cache=True, error_model="numpy")
def _memo_store(t1, d1, dd1, w):
    """Remember F(t1, w[_OUT]) = w[_KN] and δ, δ̇ there (its sin, cos are in w[_SC, 10:14])."""
    _memo_put(t1, _row(w, _OUT), _row(w, _KN), d1, dd1, w[_SC, 10], w[_SC, 11], w[_SC, 12], w[_SC, 13], w)


@njit(cache=True, inline="always", error_model="numpy")
def _memo_put(t, y, f, d, dd, S1, C1, S2, C2, w):
    """The memo: the state tuple y at t, F there (f), δ, δ̇ and sin, cos of φ1, φ2 there."""
    _put_row(w, _MY, y)
    _put_row(w, _MK, f)
    w[_SC, 0] = 1.0
    w[_SC, 1] = t
    w[_SC, 2] = d
    w[_SC, 3] = dd
    w[_SC, 10] = S1
    w[_SC, 11] = C1
    w[_SC, 12] = S2
    w[_SC, 13] = C2


@njit(cache=True, inline="always", error_model="numpy")
def _memo_holds(t, y, w):
    """Whether the memo in ``w`` is F at (t, y) (the end of the step before)."""
    if not (w[_SC, 0] == 1.0 and w[_SC, 1] == t):
        return False
    for i in range(NSTATE):
        if w[_MY, i] != y[i]:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _extrema(d0, dd0, d1, dd1, s, t0, w):
    """Widen the δ extremes kept in w[_SC, 7:9] by the segment [t0, t0 + s]: its end values and
    the interior extremum of its cubic Hermite interpolant (error O(s⁴), like the integrator's);
    the part before w[_SC, 9] (the start of the span the extremes describe) is left out."""
    u_lo = (w[_SC, 9] - t0) / s
    if u_lo >= 1.0:
        return
    hi = w[_SC, 7]
    lo = w[_SC, 8]
    if u_lo <= 0.0:
        if d0 > hi:
            hi = d0
        if d0 < lo:
            lo = d0
    if d1 > hi:
        hi = d1
    if d1 < lo:
        lo = d1
    if dd0 * dd1 < 0.0:  # the slope changes sign: an interior extremum
        b = s * dd0
        c = -3.0 * d0 - 2.0 * s * dd0 + 3.0 * d1 - s * dd1
        d = 2.0 * d0 + s * dd0 - 2.0 * d1 + s * dd1
        # roots of b + 2c u + 3d u² in (0, 1) (u2 = −1: none)
        u1 = 0.5
        u2 = -1.0
        if abs(3.0 * d) * 1e12 <= abs(c):  # (nearly) quadratic
            if c != 0.0:
                u1 = -b / (2.0 * c)
        else:
            disc = c * c - 3.0 * d * b
            r = math.sqrt(disc) if disc > 0.0 else 0.0
            u1 = (-c + r) / (3.0 * d)
            u2 = (-c - r) / (3.0 * d)
        for u in (u1, u2):
            if u_lo < u < 1.0 and u > 0.0:
                v = d0 + u * (b + u * (c + u * d))
                if v > hi:
                    hi = v
                if v < lo:
                    lo = v
    w[_SC, 7] = hi
    w[_SC, 8] = lo


@njit(cache=True, error_model="numpy")
def _step(t, y, s, t1, p, tq, sa, ca, out, w, keep, k0, k1, tab):
    """One RK4 step of size s from (t, y) to t1 = t + s into ``out``, split at the crossings of δ = ±b.

    ``w`` is the work array (:func:`work`), prepared by :func:`_prepare`. F(t, y) comes from
    its memo when that holds the point (the end of the previous step); with ``keep`` the end
    point's F is stored there for the next step. k0: grid index of t for a whole grid step
    (s = h), else −1; k1: grid index of t1 if it is a grid point, else −1 (time terms there
    from ``tab``). Returns the number of crossings located.
    """
    b = p[B]
    tol = _TOL_G * (b + 1e-6)
    for i in range(NSTATE):
        w[_Y0, i] = y[i]
    if _memo_holds(t, y, w):
        ik1 = _MK
        d0, dd0 = w[_SC, 2], w[_SC, 3]
        S1, C1, S2, C2 = w[_SC, 10], w[_SC, 11], w[_SC, 12], w[_SC, 13]
    else:
        ik1 = _K1
        Td, Tg, e, de = _terms(t, k0, 0, p, tq, tab)
        S1, C1, S2, C2 = _trig(t, w, _Y0, p)
        d0, dd0 = _rhs_sc(w, _Y0, p, sa, ca, Td, Tg, e, de, w, _K1, S1, C1, S2, C2)
    f1 = _terms(t1, k1, 0, p, tq, tab)
    fm = _terms(t + 0.5 * s, k0, 1, p, tq, tab)
    _rk4(t, _Y0, s, t1, ik1, p, tq, sa, ca, _OUT, w, S1, C1, S2, C2, fm, f1)
    d1, dd1 = _end(t1, p, sa, ca, f1, keep, w)
    best, best_c = _first_crossing(d0, dd0, d1, dd1, b, tol, s)
    if best >= 0:  # a crossing: split the step there
        for i in range(NSTATE):
            w[_YC, i] = y[i]
        return _split(t, s, t1, p, tq, sa, ca, out, w, keep, ik1, S1, C1, S2, C2, d0, dd0, d1, dd1,
                      best, best_c, f1)
    _extrema(d0, dd0, d1, dd1, s, t1 - s, w)
    if keep:
        _memo_store(t1, d1, dd1, w)
    for i in range(NSTATE):
        out[i] = w[_OUT, i]
    return 0


@njit(cache=True, error_model="numpy")
def _split(t, s, t1, p, tq, sa, ca, out, w, keep, ik1, S1, C1, S2, C2, d0, dd0, d1, dd1, best, best_c, f1):
    """The rest of :func:`_step` for a step with a crossing (the first at ``best`` from t, of
    δ = ``best_c``): from the start state in w[_YC] (F there in w[ik1]), the step is split at
    each crossing, located by Newton iterations on RK4 sub-steps. Returns the crossings located."""
    b = p[B]
    tol = _TOL_G * (b + 1e-6)
    n = 0
    seg = s  # size of the segment that (d0, dd0) starts
    tc = t
    rem = s
    while True:
        # Newton on the RK4 sub-step size (w[ik1] = F(tc, w[_YC]))
        sub = best
        fresh = False  # whether fe and s1e, c1e, s2e, c2e (sin, cos of φ1, φ2) belong to w[_YTRY]
        sub_eval = sub
        for _ in range(6):
            sub_eval = sub
            fe = _forcing(tc + sub, p, tq)
            _rk4(tc, _YC, sub, tc + sub, ik1, p, tq, sa, ca, _YTRY, w, S1, C1, S2, C2,
                 _forcing(tc + 0.5 * sub, p, tq), fe)
            dg, ddg, s1e, c1e, s2e, c2e = _mesh_core(tc + sub, w, _YTRY, p, sa, ca, fe[2], fe[3])
            g = dg - best_c
            if abs(g) <= tol or ddg == 0.0:
                fresh = True
                break
            corr = g / ddg
            nsub = sub - corr
            if nsub <= 0.0:
                nsub = 0.5 * sub
            elif nsub >= rem:
                nsub = 0.5 * (sub + rem)
            if abs(nsub - sub) <= 1e-14 * s:
                sub = nsub
                _rk4(tc, _YC, sub, tc + sub, ik1, p, tq, sa, ca, _YTRY, w, S1, C1, S2, C2,
                     _forcing(tc + 0.5 * sub, p, tq), _forcing(tc + sub, p, tq))
                break
            sub = nsub
        else:  # no convergence in 6 iterations (not seen in practice): the last state evaluated
            sub = sub_eval
            fresh = True
        n += 1
        for i in range(NSTATE):
            w[_YC, i] = w[_YTRY, i]
        tc += sub
        rem -= sub
        ik1 = _K1
        if fresh:  # the time terms and angles of the last Newton evaluation: the same numbers
            Td, Tg, e, de = fe
            S1, C1, S2, C2 = s1e, c1e, s2e, c2e
        else:
            Td, Tg, e, de = _forcing(tc, p, tq)
            S1, C1, S2, C2 = _trig(tc, w, _YC, p)
        dc, ddc = _rhs_sc(w, _YC, p, sa, ca, Td, Tg, e, de, w, _K1, S1, C1, S2, C2)
        _extrema(d0, dd0, dc, ddc, sub, tc - sub, w)
        d0, dd0, seg = dc, ddc, rem
        if rem <= 1e-13 * s:
            for i in range(NSTATE):
                out[i] = w[_YC, i]
            return n
        fm = _forcing(tc + 0.5 * rem, p, tq)
        _rk4(tc, _YC, rem, t1, ik1, p, tq, sa, ca, _OUT, w, S1, C1, S2, C2, fm, f1)
        if n >= _MAX_CROSSINGS:
            keep = False
            d1, dd1 = _end(t1, p, sa, ca, f1, False, w)
            break
        d1, dd1 = _end(t1, p, sa, ca, f1, keep, w)
        best, best_c = _first_crossing(d0, dd0, d1, dd1, b, tol, rem)
        if best < 0:
            break
    _extrema(d0, dd0, d1, dd1, seg, t1 - seg, w)
    if keep:
        _memo_store(t1, d1, dd1, w)
    for i in range(NSTATE):
        out[i] = w[_OUT, i]
    return n


def work() -> np.ndarray:
    """Scratch array for the kernels (stages, crossing work, the memo of F at the last grid point,
    the running extremes of δ)."""
    w = np.zeros((_NW, _WCOL))
    reset_extrema(w)
    return w


def reset_extrema(w: np.ndarray, d: float | None = None) -> None:
    """Start the running δ extremes of ``w`` afresh (at the value ``d``, or empty)."""
    w[_SC, 7] = -math.inf if d is None else d
    w[_SC, 8] = math.inf if d is None else d
    w[_SC, 9] = -math.inf


def extrema(w: np.ndarray) -> tuple[float, float]:
    """(δ max, δ min) over the segments integrated since :func:`reset_extrema`."""
    return float(w[_SC, 7]), float(w[_SC, 8])
