"""Switching-surface crossings on the cubic Hermite interpolant of δ over one step (kernels).

The integrator (:mod:`gearbox_fmu.integrate`) splits a step where δ − b or δ + b changes sign
(the kinks of f(δ), eq. 6): these find the first such crossing from δ, δ̇ at the step's ends.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy")
def _side(g, dg, tol):
    """Side of a switching surface, taking the direction of motion when on it."""
    if g > tol:
        return 1.0
    if g < -tol:
        return -1.0
    return 1.0 if dg > 0 else -1.0


@njit(cache=True, error_model="numpy")
def _hermite_root(g0, dg0, g1, dg1, s):
    """Root in (0, s) of the cubic Hermite interpolant (g0 and g1 of opposite signs): Newton
    steps kept inside a shrinking bracket (bisection when a step leaves it)."""
    a = g0
    b = s * dg0
    c = -3.0 * g0 - 2.0 * s * dg0 + 3.0 * g1 - s * dg1
    d = 2.0 * g0 + s * dg0 - 2.0 * g1 + s * dg1
    lo, hi = 0.0, 1.0
    pos_lo = g0 > 0
    u = g0 / (g0 - g1)  # secant start
    for _ in range(40):
        gu = a + u * (b + u * (c + u * d))
        if (gu > 0) == pos_lo:
            lo = u
        else:
            hi = u
        du = b + u * (2.0 * c + 3.0 * u * d)
        un = u - gu / du if du != 0.0 else 0.5 * (lo + hi)
        if not (lo < un < hi):
            un = 0.5 * (lo + hi)
        if abs(un - u) <= 1e-15 or hi - lo <= 1e-15:
            u = un
            break
        u = un
    return u * s


@njit(cache=True, error_model="numpy")
def _first_crossing(d0, dd0, d1, dd1, b, tol, s):
    """Earliest sign change of δ − b or δ + b over a step of size s: (time from start, c), or (−1, 0)."""
    best = -1.0
    best_c = 0.0
    for c in (b, -b):
        sa = _side(d0 - c, dd0, tol)
        sb = 1.0 if d1 - c > 0 else -1.0
        if sa != sb:
            tau = _hermite_root(d0 - c, dd0, d1 - c, dd1, s)
            if best < 0 or tau < best:
                best = tau
                best_c = c
    return best, best_c
