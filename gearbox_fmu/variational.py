"""Variational equations of the SGRBS: the monodromy matrix integrated with the state.

Φ' = A(t, y) Φ with A = ∂F/∂y of the spec's equations of motion (:mod:`gearbox_fmu.model`), whose
tangent is written out here by the chain rule through the same terms (δ and δ̇ of eq. 4, Fm of
eq. 5 with f'(δ) = 1 in contact and 0 inside the backlash, the two 3×3 mass blocks' closed-form
inverse). The state and Φ take the same classical RK4 steps on the integrator's grid
(:func:`gearbox_fmu.integrate.grid_step`); a step in which δ − b or δ + b changes sign is split at
the crossing (located to the integrator's tolerance), so that no stage straddles a kink.

At each located crossing of the switching surface h = δ ∓ b = 0 the saltation matrix
S = I + (F⁺ − F⁻) ∇hᵀ / (∇h · F⁻ + ∂h/∂t) is applied to Φ. Because f(δ) is continuous at ±b,
F⁺ = F⁻ on the surface and S = I up to the crossing's location error: the kinks enter the
monodromy only through A's jump, not through a jump of Φ. :class:`Variational` reports the largest
‖S − I‖ met (the check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .integrate import H_MAX, grid_step
from .model import (
    ALPHA,
    CM,
    CT1,
    CT2,
    CX1,
    CX2,
    CY1,
    CY2,
    IJ1,
    IJ2,
    IJD,
    IJG,
    IM1,
    IM2,
    KM,
    KT1,
    KT2,
    KX1,
    KX2,
    KY1,
    KY2,
    M1,
    M2,
    NSTATE,
    OMEGA1,
    OMEGA2,
    RB1,
    RB2,
    RHO1,
    RHO2,
    B,
    G,
    _forcing,
    _mesh_core,
    _rhs_core,
    harmonic_torques,
    pack,
)
from .parameters import Parameters

_TOL = 1e-6  # crossing tolerance, fraction of (b + 1 µm) (the integrator's)
_MAX_CROSSINGS = 8


@njit(cache=True, error_model="numpy")
def _region(d, b):
    return 1 if d > b else (-1 if d < -b else 0)


@njit(cache=True, error_model="numpy")
def tangent(t, y, p, tq, region, Phi, out, dfm):
    """out = A(t, y) Φ (16 × k) with f'(δ) of ``region`` (0: inside the backlash); returns δ, δ̇.

    ``dfm`` (k) is added to the tangent of Fm of each column (a unit seed gives ∂F/∂Fm).
    """
    sa, ca = math.sin(p[ALPHA]), math.cos(p[ALPHA])
    w1, w2 = p[OMEGA1], p[OMEGA2]
    s1, c1 = math.sin(w1 * t + y[3]), math.cos(w1 * t + y[3])
    s2, c2 = math.sin(w2 * t + y[6]), math.cos(w2 * t + y[6])
    r1, r2 = p[RHO1], p[RHO2]
    dph1, dph2 = w1 + y[11], w2 + y[14]
    Td, Tg, e, de = _forcing(t, p, tq)
    Y = y.reshape(1, NSTATE)
    d, dd, _, _, _, _ = _mesh_core(t, Y, 0, p, sa, ca, e, de)
    Fm = p[CM] * dd + p[KM] * (d - p[B] if d > p[B] else (d + p[B] if d < -p[B] else 0.0))
    fp = 0.0 if region == 0 else 1.0
    tw1 = p[KT1] * (y[0] - y[3]) + p[CT1] * (y[8] - y[11])
    tw2 = p[KT2] * (y[6] - y[7]) + p[CT2] * (y[14] - y[15])
    # gear 1 and gear 2 values (as in model._rhs_sc)
    m, r = p[M1], r1
    D1 = dph1 * dph1
    rx1 = m * r * D1 * c1 - p[CX1] * y[9] - p[KX1] * y[1] - Fm * sa
    ry1 = -m * r * D1 * s1 - m * p[G] - p[CY1] * y[10] - p[KY1] * y[2] - Fm * ca
    at1 = (tw1 - Fm * p[RB1] + r * (s1 * rx1 + c1 * ry1)) * p[IJ1]
    m, r = p[M2], r2
    D2 = dph2 * dph2
    rx2 = m * r * D2 * c2 - p[CX2] * y[12] - p[KX2] * y[4] + Fm * sa
    ry2 = m * r * D2 * s2 - m * p[G] - p[CY2] * y[13] - p[KY2] * y[5] + Fm * ca
    at2 = (-tw2 + Fm * p[RB2] + r * (s2 * rx2 - c2 * ry2)) * p[IJ2]
    for k in range(Phi.shape[1]):
        v = Phi[:, k]
        ds1, dc1 = c1 * v[3], -s1 * v[3]
        ds2, dc2 = c2 * v[6], -s2 * v[6]
        dD = (
            p[RB1] * v[3]
            - p[RB2] * v[6]
            + (v[1] - v[4] + r1 * dc1 - r2 * dc2) * sa
            + (v[2] - v[5] - r1 * ds1 - r2 * ds2) * ca
        )
        dDD = (
            p[RB1] * v[11]
            - p[RB2] * v[14]
            + (v[9] - v[12] - r1 * (ds1 * dph1 + s1 * v[11]) + r2 * (ds2 * dph2 + s2 * v[14])) * sa
            + (v[10] - v[13] - r1 * (dc1 * dph1 + c1 * v[11]) - r2 * (dc2 * dph2 + c2 * v[14])) * ca
        )
        dFm = p[CM] * dDD + p[KM] * fp * dD + dfm[k]
        dtw1 = p[KT1] * (v[0] - v[3]) + p[CT1] * (v[8] - v[11])
        dtw2 = p[KT2] * (v[6] - v[7]) + p[CT2] * (v[14] - v[15])
        for i in range(8):
            out[i, k] = v[8 + i]
        out[8, k] = -dtw1 * p[IJD]
        out[15, k] = dtw2 * p[IJG]
        # gear 1
        m, r = p[M1], r1
        dD1 = 2.0 * dph1 * v[11]
        drx = m * r * (dD1 * c1 + D1 * dc1) - p[CX1] * v[9] - p[KX1] * v[1] - dFm * sa
        dry = -m * r * (dD1 * s1 + D1 * ds1) - p[CY1] * v[10] - p[KY1] * v[2] - dFm * ca
        dat = (dtw1 - dFm * p[RB1] + r * (ds1 * rx1 + s1 * drx + dc1 * ry1 + c1 * dry)) * p[IJ1]
        out[11, k] = dat
        out[9, k] = drx * p[IM1] + r * (ds1 * at1 + s1 * dat)
        out[10, k] = dry * p[IM1] + r * (dc1 * at1 + c1 * dat)
        # gear 2
        m, r = p[M2], r2
        dD2 = 2.0 * dph2 * v[14]
        drx = m * r * (dD2 * c2 + D2 * dc2) - p[CX2] * v[12] - p[KX2] * v[4] + dFm * sa
        dry = m * r * (dD2 * s2 + D2 * ds2) - p[CY2] * v[13] - p[KY2] * v[5] + dFm * ca
        dat = (-dtw2 + dFm * p[RB2] + r * (ds2 * rx2 + s2 * drx - dc2 * ry2 - c2 * dry)) * p[IJ2]
        out[14, k] = dat
        out[12, k] = drx * p[IM2] + r * (ds2 * at2 + s2 * dat)
        out[13, k] = dry * p[IM2] - r * (dc2 * at2 + c2 * dat)
    return d, dd


@njit(cache=True, error_model="numpy")
def mesh_gradient_at(t, y, p):
    """∇δ (16) at (t, y), eccentric terms included (eq. 4)."""
    sa, ca = math.sin(p[ALPHA]), math.cos(p[ALPHA])
    s1, c1 = math.sin(p[OMEGA1] * t + y[3]), math.cos(p[OMEGA1] * t + y[3])
    s2, c2 = math.sin(p[OMEGA2] * t + y[6]), math.cos(p[OMEGA2] * t + y[6])
    g = np.zeros(NSTATE)
    g[1], g[2], g[4], g[5] = sa, ca, -sa, -ca
    g[3] = p[RB1] - p[RHO1] * s1 * sa - p[RHO1] * c1 * ca
    g[6] = -p[RB2] + p[RHO2] * s2 * sa - p[RHO2] * c2 * ca
    return g


@njit(cache=True, error_model="numpy")
def _f(t, y, p, tq, dy):
    Td, Tg, e, de = _forcing(t, p, tq)
    sa, ca = math.sin(p[ALPHA]), math.cos(p[ALPHA])
    return _rhs_core(t, y.reshape(1, NSTATE), 0, p, sa, ca, Td, Tg, e, de, dy.reshape(1, NSTATE), 0)


@njit(cache=True, error_model="numpy")
def _rk4(t, y, Phi, s, p, tq, yo, Po, w, region):
    """One RK4 step of size s of (y, Φ) into (yo, Po), A on the backlash side ``region`` (the
    segment's: a stage that lands on the kink at a crossing belongs to the segment it ends or
    starts); w: scratch (4, 16) and (4, 16, 16)."""
    k, K, yt, Pt = w
    zero = np.zeros(Phi.shape[1])
    for st in range(4):
        if st == 0:
            ts = t
            yt[:] = y
            Pt[:] = Phi
        else:
            c = 0.5 * s if st < 3 else s
            ts = t + c
            for i in range(NSTATE):
                yt[i] = y[i] + c * k[st - 1, i]
            for i in range(NSTATE):
                for j in range(Phi.shape[1]):
                    Pt[i, j] = Phi[i, j] + c * K[st - 1, i, j]
        _f(ts, yt, p, tq, k[st])
        tangent(ts, yt, p, tq, region, Pt, K[st], zero)
    for i in range(NSTATE):
        yo[i] = y[i] + s / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
        for j in range(Phi.shape[1]):
            Po[i, j] = Phi[i, j] + s / 6.0 * (K[0, i, j] + 2.0 * K[1, i, j] + 2.0 * K[2, i, j] + K[3, i, j])


@njit(cache=True, error_model="numpy")
def _delta(t, y, p, tq):
    Td, Tg, e, de = _forcing(t, p, tq)
    d, dd, _, _, _, _ = _mesh_core(
        t, y.reshape(1, NSTATE), 0, p, math.sin(p[ALPHA]), math.cos(p[ALPHA]), e, de
    )
    return d, dd


@njit(cache=True, error_model="numpy")
def _saltation(t, y, p, tq, c, side_before, side_after, Phi):
    """Apply S = I + (F⁺ − F⁻) ∇hᵀ / ḣ at a crossing of δ = c; returns ‖S − I‖ (max entry)."""
    d, dd = _delta(t, y, p, tq)
    b = p[B]
    # f on either side at this state: f = δ − b (δ > b), 0 (|δ| ≤ b), δ + b (δ < −b)
    f_before = 0.0 if side_before == 0 else d - side_before * b
    f_after = 0.0 if side_after == 0 else d - side_after * b
    seed = np.ones(1)
    unit = np.zeros((NSTATE, 1))
    dF = np.zeros((NSTATE, 1))
    tangent(t, y, p, tq, 0, unit, dF, seed)  # ∂F/∂Fm (unit Fm seed, zero state tangent)
    jump = p[KM] * (f_after - f_before)
    g = mesh_gradient_at(t, y, p)
    worst = 0.0
    if dd == 0.0:
        return worst
    for i in range(NSTATE):
        a = jump * dF[i, 0] / dd
        for j in range(NSTATE):
            worst = max(worst, abs(a * g[j]))
    row = np.zeros(Phi.shape[1])
    for j in range(Phi.shape[1]):
        acc = 0.0
        for m in range(NSTATE):
            acc += g[m] * Phi[m, j]
        row[j] = acc
    for i in range(NSTATE):
        a = jump * dF[i, 0] / dd
        for j in range(Phi.shape[1]):
            Phi[i, j] += a * row[j]
    return worst


@njit(cache=True, error_model="numpy")
def _side(d, dd, b, tol):
    """Backlash side of a segment starting at δ with slope δ̇ (on a surface: where it moves to)."""
    if abs(d - b) <= tol or abs(d + b) <= tol:
        return _region(d + 10 * tol * (1.0 if dd > 0 else -1.0), b)
    return _region(d, b)


@njit(cache=True, error_model="numpy")
def _step(t, y, Phi, h, p, tq, yo, Po, w):
    """A grid step of (y, Φ), split at the crossings of δ = ±b; returns (crossings, max ‖S − I‖)."""
    b = p[B]
    tol = _TOL * (b + 1e-6)
    d0, dd0 = _delta(t, y, p, tq)
    _rk4(t, y, Phi, h, p, tq, yo, Po, w, _side(d0, dd0, b, tol))
    d1, dd1 = _delta(t + h, yo, p, tq)
    n = 0
    worst = 0.0
    tc = t
    rem = h
    yc = y.copy()
    Pc = Phi.copy()
    while n < _MAX_CROSSINGS:
        best = -1.0
        cb = 0.0
        for c in (b, -b):
            g0, g1 = d0 - c, d1 - c
            s0 = 1.0 if (g0 > tol or (abs(g0) <= tol and dd0 > 0)) else -1.0
            if s0 * g1 < 0:
                u = g0 / (g0 - g1) if g0 != g1 else 0.5
                tau = min(max(u * rem, 1e-12 * rem), rem * (1 - 1e-12))
                if best < 0 or tau < best:
                    best, cb = tau, c
        if best < 0:
            break
        sub = best
        side_before = _side(d0, dd0, b, tol)
        ytry = np.empty(NSTATE)
        Ptry = np.empty_like(Phi)
        for _ in range(30):  # Newton (secant-safeguarded) on the sub-step size
            _rk4(tc, yc, Pc, sub, p, tq, ytry, Ptry, w, side_before)
            dg, ddg = _delta(tc + sub, ytry, p, tq)
            gval = dg - cb
            if abs(gval) <= 1e-3 * tol or ddg == 0.0:
                break
            nsub = sub - gval / ddg
            if nsub <= 0.0:
                nsub = 0.5 * sub
            elif nsub >= rem:
                nsub = 0.5 * (sub + rem)
            if abs(nsub - sub) <= 1e-15 * h:
                sub = nsub
                _rk4(tc, yc, Pc, sub, p, tq, ytry, Ptry, w, side_before)
                break
            sub = nsub
        dg, ddg = _delta(tc + sub, ytry, p, tq)
        side_after = _side(dg, ddg, b, tol)
        worst = max(worst, _saltation(tc + sub, ytry, p, tq, cb, side_before, side_after, Ptry))
        n += 1
        yc[:] = ytry
        Pc[:] = Ptry
        tc += sub
        rem -= sub
        d0, dd0 = dg, ddg
        if rem <= 1e-13 * h:
            yo[:] = yc
            Po[:] = Pc
            return n, worst
        _rk4(tc, yc, Pc, rem, p, tq, yo, Po, w, side_after)
        d1, dd1 = _delta(tc + rem, yo, p, tq)
    return n, worst


@njit(cache=True)
def _integrate(y, Phi, h, n_steps, p, tq):
    w = (
        np.empty((4, NSTATE)),
        np.empty((4, NSTATE, Phi.shape[1])),
        np.empty(NSTATE),
        np.empty((NSTATE, Phi.shape[1])),
    )
    yo = np.empty(NSTATE)
    Po = np.empty_like(Phi)
    nc = 0
    worst = 0.0
    dmax = -1e300
    dmin = 1e300
    for k in range(n_steps):
        c, s = _step(k * h, y, Phi, h, p, tq, yo, Po, w)
        nc += c
        worst = max(worst, s)
        y[:] = yo
        Phi[:] = Po
        d, _ = _delta((k + 1) * h, y, p, tq)
        dmax = max(dmax, d)
        dmin = min(dmin, d)
        for i in range(NSTATE):
            if not abs(y[i]) < 1e3:
                return nc, worst, dmax, dmin, False
    return nc, worst, dmax, dmin, True


@dataclass
class Variational:
    """y(nT) and Φ = ∂y(nT)/∂y(0) from the variational equations, with the crossings' check."""

    y: np.ndarray
    Phi: np.ndarray
    crossings: int
    saltation_deviation: float  # largest entry of S − I over the crossings (0 in exact arithmetic)
    delta_max: float  # δ extremes on the grid points [m]
    delta_min: float


def monodromy(
    p: Parameters, y0: np.ndarray, n: int = 1, h_max: float = H_MAX, tq: np.ndarray | None = None
) -> Variational:
    """State and monodromy after n periods T from ``y0`` at t = 0 (eq. 7 torques unless ``tq``)."""
    h = grid_step(p.Tm, h_max)
    n_steps = int(round(n * p.T / h))
    y = np.array(y0, float)
    if y.shape != (NSTATE,) or not np.all(np.isfinite(y)):
        raise ValueError("y0 must be 16 finite numbers")
    Phi = np.eye(NSTATE)
    law = harmonic_torques(p) if tq is None else np.asarray(tq, float)
    nc, worst, dmax, dmin, ok = _integrate(y, Phi, h, n_steps, pack(p), law)
    if not ok:
        raise FloatingPointError(
            f"the integration diverged within {n} period(s) at omega1={p.omega1:.6g} rad/s"
        )
    return Variational(y, Phi, int(nc), float(worst), float(dmax), float(dmin))


def jacobian(p: Parameters, t: float, y: np.ndarray, tq: np.ndarray | None = None) -> np.ndarray:
    """A = ∂F/∂y (16 × 16) at (t, y), on the side of the backlash δ(t, y) is on."""
    pk = pack(p)
    law = harmonic_torques(p) if tq is None else np.asarray(tq, float)
    y = np.asarray(y, float)
    d, _ = _delta(float(t), y, pk, law)
    A = np.empty((NSTATE, NSTATE))
    tangent(float(t), y, pk, law, _region(d, pk[B]), np.eye(NSTATE), A, np.zeros(NSTATE))
    return A
