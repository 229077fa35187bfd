"""The free rotation (spec "The free rotation"): the rigid-body mode of the four angles, which no
stiffness holds, in the states a sweep hands on from point to point.

:func:`rigid_coordinate` reads its angle ψ or speed ψ̇ from a state, :func:`turn_free_rotation`
moves them along the rigid mode, :func:`continue_state` resets them for the next point of a
sweep, and :func:`advance_free_rotation` moves a settled map point's ψ on by the periods it did
not run (the studies' clock of :mod:`cosim.settle`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from gearbox_fmu.model import drift_free_speed, rigid_mode_speeds
from gearbox_fmu.parameters import Parameters

_ANGLES, _RATES = [0, 3, 6, 7], [8, 11, 14, 15]  # θd, θ1, θ2, θg and their rates in a state


@functools.lru_cache(maxsize=8)
def _weights(p: Parameters) -> tuple[np.ndarray, float]:
    """The weights J_i n_i of :func:`rigid_coordinate` and their sum with n_i, Σ J_i n_i²."""
    n = p.rb1 / p.rb2
    J = np.array([p.Jd, p.J1 + p.m1 * p.rho1**2, p.J2 + p.m2 * p.rho2**2, p.Jg])
    w = J * np.array([1.0, 1.0, n, n])
    w.setflags(write=False)  # (shared by every call)
    return w, w @ np.array([1.0, 1.0, n, n])


def rigid_coordinate(p: Parameters, y: np.ndarray, rates: bool = True) -> float:
    """The free rotation's speed ψ̇ (``rates``) or angle ψ (input side) in the state ``y``: the
    inertia-weighted mean Σ J_i n_i q_i / Σ J_i n_i² over (θd, θ1, θ2, θg), n = (1, 1, rb1/rb2,
    rb1/rb2), which is exact for a pure rigid-body motion."""
    w, den = _weights(p)
    return float(w @ np.asarray(y, float)[_RATES if rates else _ANGLES] / den)


def rigid_coordinates(p: Parameters, Y: np.ndarray, rates: bool = True) -> np.ndarray:
    """:func:`rigid_coordinate` of each row of ``Y``, the same numbers (one dot product a row:
    a matrix product would sum them in another order)."""
    w, den = _weights(p)
    Q = np.ascontiguousarray(np.asarray(Y, float)[:, _RATES if rates else _ANGLES])  # (contiguous rows)
    return np.array([w @ q for q in Q]) / den


def turn_free_rotation(p: Parameters, y: np.ndarray, d_psi: float, d_rate: float = 0.0) -> np.ndarray:
    """A copy of the state ``y`` with the free rotation's angle ψ moved by ``d_psi`` and its speed
    by ``d_rate`` (input side), along the rigid mode: the elastic coordinates stay."""
    out = np.array(y, float)
    out[:8] += rigid_mode_speeds(p, d_psi)  # (the same shape for angles)
    out[8:] += rigid_mode_speeds(p, d_rate)
    return out


def continue_state(y_end: np.ndarray, p_new: Parameters, reset_angle: bool = False) -> np.ndarray:
    """Start state for the next point of a sweep: the previous end state, with the free rotation
    reset: its speed set to the new parameters' drift-free value, and its angle ψ brought back
    by whole turns when rb1 = rb2 and z1 = z2 (every angle then has period 2π), or with
    ``reset_angle`` set to 0. The elastic coordinates (bearings, twists, δ) are passed on
    unchanged.

    Without the reset the free rotation carries, from point to point, the speed the eccentric
    inertia terms give it at large amplitudes (measured: up to ~40 rad/s near ω = 650 rad/s),
    and the angle then grows without bound along a long sweep. Within a point the same terms
    still accelerate it, so ψ, the phase of the gears against the time-based excitations (e(t),
    the torques), changes by a t²/2 per point: a history variable that depends on how long each
    point ran, and that selects the attractor where several coexist (``benchmarks/bench_map.py
    --reset-angle``).
    """
    dw = drift_free_speed(p_new) - rigid_coordinate(p_new, y_end, rates=True)
    y = turn_free_rotation(p_new, y_end, 0.0, dw)
    if reset_angle:
        return turn_free_rotation(p_new, y, -rigid_coordinate(p_new, y, rates=False))
    if p_new.rb1 == p_new.rb2 and p_new.z1 == p_new.z2:
        k = round(rigid_coordinate(p_new, y, rates=False) / (2 * math.pi))
        return turn_free_rotation(p_new, y, -2 * math.pi * k)
    return y


def advance_free_rotation(p: Parameters, P: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """``y`` with its free rotation moved on by ``n`` periods T: ψ at the Poincaré instants of the
    states ``P`` (rows one period apart, the last one ``y``'s instant) fitted by a quadratic in
    time, extrapolated n T on; the angle and the speed shifted along the rigid mode."""
    if n <= 0 or len(P) < 4:
        return np.array(y, float)
    k = np.arange(len(P)) - (len(P) - 1)  # periods before the last instant
    c2, c1, _ = np.polyfit(k, rigid_coordinates(p, P, rates=False), 2)
    return turn_free_rotation(p, y, c1 * n + c2 * n * n, 2.0 * c2 * n / p.T)  # ψ(n) − ψ(0), its rate
