"""Runs of grid steps: :func:`advance` (the FMU's stepper) and :func:`sample` (``solve``).

A run (:func:`_grid_run`) keeps the state, its F and the angles' sin, cos in registers from step
to step and writes them to the work array (the memo of :func:`~gearbox_fmu.integrate._step`)
only where the run ends; a step with a crossing of δ = ±b is split by
:func:`~gearbox_fmu.integrate._split` and the run goes on from there. The arithmetic is that of
a step taken alone (:func:`~gearbox_fmu.integrate._step`), in the same order: the trajectory
does not depend on where runs begin and end (1.5x fewer ns a step without crossings than one
``_step`` per grid step, 1.2x with a crossing every 7 steps).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .hermite import _first_crossing
from .integrate import (
    _K1,
    _MK,
    _MY,
    _SC,
    _SNAP,
    _TMP,
    _TOL_G,
    _YC,
    DIVERGED,
    OK,
    Y_BOUND,
    _extrema,
    _memo_holds,
    _memo_put,
    _prepare,
    _rk4_t,
    _split,
    _step,
    _terms,
)
from .model import NSTATE, OMEGA1, OMEGA2, OUTPUT_NAMES, B, _put_row, _rhs_t, _row, output_vector


@njit(cache=True, error_model="numpy")
def _grid_run(k, k_stop, h, y, p, tq, sa, ca, w, tab):
    """Whole grid steps from grid point k to k_stop (state ``y``, updated in place), as
    :func:`_step` takes them: returns (grid point reached, crossings located, status).

    While no step crosses δ = ±b, the state, F and sin, cos of φ1, φ2 stay in registers from
    step to step (the memo of :func:`_step` is written when the run ends); a step with a
    crossing, or one that starts without the memo, goes through :func:`_step`. The same
    arithmetic in the same order: the results are those of :func:`_step` step by step.
    """
    b = p[B]
    tol = _TOL_G * (b + 1e-6)
    ncross = 0
    buf = w[_TMP, :NSTATE]  # (one view per call, not per step)
    while k < k_stop:
        t = k * h
        if not _memo_holds(t, y, w):  # no memo of F here: one step through _step (it leaves the memo)
            ncross += _step(t, y, h, (k + 1) * h, p, tq, sa, ca, buf, w, True, k, k + 1, tab)
            for i in range(NSTATE):
                y[i] = buf[i]
            k += 1
            if _bad(y):
                return k, ncross, DIVERGED
            continue
        ys = _row(w, _MY)
        k1 = _row(w, _MK)
        d0, dd0 = w[_SC, 2], w[_SC, 3]
        S1, C1, S2, C2 = w[_SC, 10], w[_SC, 11], w[_SC, 12], w[_SC, 13]
        memo = True  # whether the run ends holding the memo in registers (else y holds the state)
        while k < k_stop:
            t = k * h
            t1 = (k + 1) * h
            f1 = _terms(t1, k + 1, 0, p, tq, tab)
            fm = _terms(t + 0.5 * h, k, 1, p, tq, tab)
            yn = _rk4_t(ys, k1, h, p, sa, ca, S1, C1, S2, C2, fm, f1)
            ph1 = p[OMEGA1] * t1 + yn[3]
            ph2 = p[OMEGA2] * t1 + yn[6]
            s1, c1, s2, c2 = math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)
            kn, d1, dd1 = _rhs_t(yn, p, sa, ca, f1[0], f1[1], f1[2], f1[3], s1, c1, s2, c2)
            best, best_c = _first_crossing(d0, dd0, d1, dd1, b, tol, h)
            k += 1
            if best >= 0:  # split the step (as _step), then on from its memo if it left one
                _put_row(w, _YC, ys)
                _put_row(w, _K1, k1)
                ncross += _split(t, h, t1, p, tq, sa, ca, buf, w, True, _K1, S1, C1, S2, C2,
                                 d0, dd0, d1, dd1, best, best_c, f1)
                for i in range(NSTATE):
                    y[i] = buf[i]
                if _bad(y):
                    return k, ncross, DIVERGED
                if not _memo_holds(t1, y, w):  # the next step goes through _step
                    memo = False
                    break
                ys = _row(w, _MY)
                k1 = _row(w, _MK)
                d0, dd0 = w[_SC, 2], w[_SC, 3]
                S1, C1, S2, C2 = w[_SC, 10], w[_SC, 11], w[_SC, 12], w[_SC, 13]
                continue
            _extrema(d0, dd0, d1, dd1, h, t1 - h, w)
            ys, k1, d0, dd0, S1, C1, S2, C2 = yn, kn, d1, dd1, s1, c1, s2, c2
            if _bad(ys):
                for i in range(NSTATE):
                    y[i] = ys[i]
                return k, ncross, DIVERGED
        if memo:  # the memo at grid point k (where the run stopped), the state into y
            _memo_put(k * h, ys, k1, d0, dd0, S1, C1, S2, C2, w)
            for i in range(NSTATE):
                y[i] = ys[i]
    return k, ncross, OK


@njit(cache=True, error_model="numpy")
def _copy(src, dst):
    for i in range(NSTATE):
        dst[i] = src[i]


@njit(cache=True, error_model="numpy")
def _put(src, Y, j):
    for i in range(NSTATE):
        Y[j, i] = src[i]


@njit(cache=True, error_model="numpy")
def _bad(y):
    for i in range(NSTATE):
        v = y[i]
        if not (abs(v) < Y_BOUND):  # catches NaN too
            return True
    return False


@njit(cache=True)
def advance(t_a, y_a, t_b, h, p, tq, y_b, w, tab):
    """Move the anchor (t_a, y_a) to the last grid point ≤ t_b; write the state at t_b.

    ``y_a`` is updated in place; returns (new t_a, status). The state at t_b is an RK4
    sub-step from the new anchor, so it never alters the grid trajectory.
    """
    sa, ca = _prepare(p, tq, w)
    eps = _SNAP * h
    k = math.floor(t_a / h + _SNAP)
    t = t_a
    if abs(t - k * h) > eps:  # anchor off the grid (an input changed there)
        if (k + 1) * h <= t_b + eps:
            _step(t, y_a, (k + 1) * h - t, (k + 1) * h, p, tq, sa, ca, y_b, w, True, -1, k + 1, tab)
            _copy(y_b, y_a)
            k += 1
            t = k * h
            if _bad(y_a):
                return t, DIVERGED
        else:
            _step(t, y_a, t_b - t, t_b, p, tq, sa, ca, y_b, w, False, -1, -1, tab)
            return t_a, DIVERGED if _bad(y_b) else OK
    else:
        t = k * h
    # the last grid point j >= k with j h <= t_b + eps: from below (floor − 1 never overshoots)
    k_stop = max(k, math.floor((t_b + eps) / h) - 1)
    while (k_stop + 1) * h <= t_b + eps:
        k_stop += 1
    k, _, status = _grid_run(k, k_stop, h, y_a, p, tq, sa, ca, w, tab)
    if status != OK:
        return k * h, DIVERGED
    t = k * h
    if t_b - t > eps:
        _step(t, y_a, t_b - t, t_b, p, tq, sa, ca, y_b, w, False, -1, -1, tab)
    else:
        _copy(y_a, y_b)
    return t, DIVERGED if _bad(y_b) else OK


_O_DELTA, _O_MAX, _O_MIN = (OUTPUT_NAMES.index(n) for n in ("delta", "delta_max", "delta_min"))


@njit(cache=True)
def advance_outputs(t_a, y_a, t_now, t_b, h, p, tq, y_b, w, tab, out):
    """:func:`advance`, then the outputs at t_b into ``out`` (:func:`~gearbox_fmu.model.output_vector`)
    with δ max, δ min over [t_now, t_b], starting from δ in ``out`` (the outputs at t_now).

    One compiled call per communication step; ``out`` is left as it was when the step diverges.
    """
    d = out[_O_DELTA]
    w[_SC, 7] = d
    w[_SC, 8] = d
    w[_SC, 9] = t_now
    t_a, status = advance(t_a, y_a, t_b, h, p, tq, y_b, w, tab)
    if status == OK:
        output_vector(t_b, y_b, p, out)
        out[_O_MAX] = w[_SC, 7]
        out[_O_MIN] = w[_SC, 8]
    return t_a, status


@njit(cache=True)
def sample(t0, y, h, n_steps, t_eval, p, tq, Y, w, tab):
    """Integrate n_steps grid steps from grid time t0, recording the state at t_eval.

    ``t_eval`` (sorted, within [t0, t0 + n_steps h]) is filled into Y (len(t_eval) × 16).
    ``y`` ends at the last grid point. Returns (number of crossings, status).
    """
    sa, ca = _prepare(p, tq, w)
    eps = _SNAP * h
    ybuf = np.empty(NSTATE)
    j = 0
    ne = len(t_eval)
    ncross = 0
    k0 = math.floor(t0 / h + _SNAP)
    t = k0 * h
    while j < ne and t_eval[j] < t - eps:  # before the start: from t0 − h with y
        _step(t - h, y, t_eval[j] - (t - h), t_eval[j], p, tq, sa, ca, ybuf, w, False, -1, -1, tab)
        _put(ybuf, Y, j)
        j += 1
    i = 0
    while True:
        t = (k0 + i) * h
        while j < ne and t_eval[j] <= t + eps:  # on this grid point
            _put(y, Y, j)
            j += 1
        if i == n_steps:
            break
        t1 = (k0 + i + 1) * h
        while j < ne and t_eval[j] < t1 - eps:  # strictly inside the step: sub-step from t
            _step(t, y, t_eval[j] - t, t_eval[j], p, tq, sa, ca, ybuf, w, False, -1, -1, tab)
            _put(ybuf, Y, j)
            j += 1
        # whole steps up to the grid point of the next sample time (on it, or in the step after it)
        m = 1
        while i + m < n_steps and (j >= ne or t_eval[j] >= (k0 + i + m + 1) * h - eps):
            m += 1
        k, nc, status = _grid_run(k0 + i, k0 + i + m, h, y, p, tq, sa, ca, w, tab)
        ncross += nc
        if status != OK:
            return ncross, DIVERGED
        i += m
    return ncross, OK
