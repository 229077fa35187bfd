"""The gearbox's period map y(kT) ↦ y((k+n)T) on the library's kernel (a public entry point).

The forcing (ω1, ω2, ωm and the eq. (7) torques) has the same phase at every multiple of the
Poincaré period T (spec: T = 2π/ω1, a whole number of mesh periods), so every evaluation starts
at t = 0 exactly and reuses one forcing table. The free rotation (θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2,
spec "free rotation") is a neutral direction of the map: ``project`` removes it from a scaled
separation, as Lyapunov exponents and Floquet analyses need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .forcing import forcing_table
from .integrate import DIVERGED, H_MAX, grid_step, work
from .model import NSTATE, STATE_NAMES, harmonic_torques, pack
from .parameters import Parameters
from .runs import sample

__all__ = ["PeriodMap", "period_map", "state_scales", "rigid_vectors"]

_NO_TIMES = np.empty(0)
#: the status of :meth:`PeriodMap.separations` beyond the periods it counted: the integration
#: diverged, or a separation was not a positive finite number
SEP_DIVERGED, SEP_BAD = -1, -2

_ANGLES = [STATE_NAMES.index(n) for n in ("theta_d", "theta_1", "theta_2", "theta_g")]


def state_scales(p: Parameters) -> np.ndarray:
    """Scales of the 16 states for norms: b [m] for displacements, b/rb [rad] for angles,
    and ω_m times those for the rates [m/s, rad/s] (a unit deviation is one backlash; 10 µm
    where b = 0)."""
    L = p.b if p.b > 0 else 1e-5
    pos = np.array([L / p.rb1, L, L, L / p.rb1, L, L, L / p.rb2, L / p.rb2])
    return np.concatenate([pos, pos * p.omegam])


def rigid_vectors(p: Parameters) -> np.ndarray:
    """The free rotation in angle and in rate (2 × 16): θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2."""
    r = np.zeros((2, NSTATE))
    n = p.rb1 / p.rb2
    r[0, _ANGLES] = [1.0, 1.0, n, n]
    r[1, [i + 8 for i in _ANGLES]] = [1.0, 1.0, n, n]
    return r


@dataclass
class PeriodMap:
    """y(0) ↦ y(n T) under the torque law ``tq`` (default: eq. (7), ``harmonic_torques``)."""

    p: Parameters
    h_max: float = H_MAX
    tq: np.ndarray | None = None
    n: int = 1

    def __post_init__(self) -> None:
        if int(self.n) != self.n or self.n < 1:
            raise ValueError(f"n={self.n!r} periods must be a whole number >= 1")
        self.T = self.p.T
        self.h = grid_step(self.p.Tm, self.h_max)
        self.n_steps = int(round(self.n * self.T / self.h))
        self._pk = pack(self.p)
        self._tq = harmonic_torques(self.p) if self.tq is None else np.asarray(self.tq, float)
        self._w = work()
        self._tab = forcing_table(self._pk, self._tq, self.h)
        self._Y = np.empty((0, NSTATE))
        self.norm_scale = state_scales(self.p)
        r = rigid_vectors(self.p) / self.norm_scale
        self._Q, _ = np.linalg.qr(r.T)  # orthonormal basis (16 × 2) in scaled coordinates

    def __call__(self, y: np.ndarray) -> np.ndarray:
        """The state n periods after ``y`` (a new array); FloatingPointError if it diverges."""
        y = np.array(y, float)
        _, status = sample(0.0, y, self.h, self.n_steps, _NO_TIMES, self._pk, self._tq, self._Y, self._w,
                           self._tab)
        if status == DIVERGED:
            raise FloatingPointError(f"gearbox integration diverged within {self.n} period(s) "
                                     f"at omega1={self.p.omega1!r} rad/s")
        return y

    def project(self, s: np.ndarray) -> np.ndarray:
        """Scaled separation without its free-rotation components."""
        return s - self._Q @ (self._Q.T @ s)

    def separations(self, reference: np.ndarray, z: np.ndarray, d0: float, n_align: int, n_periods: int,
                    stop_above: float = math.inf, n_min: int = 0,
                    scale: np.ndarray | None = None) -> np.ndarray:
        """Benettin's neighbour along a recorded trajectory, in compiled code: ``z`` (a state near
        ``reference[0]``; rows one period apart, at least n_align + n_periods + 1) is advanced one
        period at a time, and its scaled, projected (:meth:`project`) separation d from the next
        reference row is pulled back to ``d0`` along itself (scaled by ``scale``, default
        :attr:`norm_scale`); the first ``n_align`` periods only pull back. Returns ln(d/d0) of
        the counted periods, at most ``n_periods``: fewer when ``n_min`` are counted and their
        mean exceeds ``stop_above``. FloatingPointError when a period diverges or gives no
        positive finite d. The arithmetic of a loop over :meth:`__call__` and :meth:`project`
        (NumPy's products, in the same order), bit for bit."""
        ref = np.ascontiguousarray(reference, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != NSTATE or len(ref) < n_align + n_periods + 1:
            raise ValueError(f"reference must hold >= {n_align + n_periods + 1} states of {NSTATE}")
        logs = np.empty(n_periods)
        scale = self.norm_scale if scale is None else np.ascontiguousarray(scale, float)
        n, code, i, d = _separations(ref, np.array(z, float), float(d0), int(n_align), int(n_periods),
                                     float(stop_above), int(n_min), scale, self._Q, self.h, self.n_steps,
                                     self._pk, self._tq, self._Y, self._w, self._tab, logs)
        if code == SEP_DIVERGED:
            raise FloatingPointError(f"gearbox integration diverged within {self.n} period(s) "
                                     f"at omega1={self.p.omega1!r} rad/s")
        if code == SEP_BAD:
            raise FloatingPointError(f"separation {d!r} after {i + 1} periods: reduce d0 or check the map")
        return logs[:n]


@njit(cache=True)
def _project(Q, s):
    """:meth:`PeriodMap.project` in compiled code, bit for bit: the same BLAS calls on ``Q.T`` as
    a transposed view (a contiguous copy of it gives other roundings)."""
    return s - np.dot(Q, np.dot(Q.T, s))


@njit(cache=True)
def _separations(ref, z, d0, n_align, n_periods, stop_above, n_min, scale, Q, h, n_steps, pk, tq, Y, w,
                 tab, logs):
    """:meth:`PeriodMap.separations`: (periods counted, 0 or an error code, the period, d)."""
    total = 0.0
    t = np.empty(z.size)
    for i in range(-n_align, n_periods):
        y = ref[i + n_align + 1]
        _, status = sample(0.0, z, h, n_steps, _NO_TIMES, pk, tq, Y, w, tab)
        if status == DIVERGED:
            return max(i, 0), SEP_DIVERGED, i, 0.0
        for k in range(z.size):
            t[k] = (z[k] - y[k]) / scale[k]
        s = _project(Q, t)
        d = math.sqrt(np.dot(s, s))
        if not (d > 0 and math.isfinite(d)):
            return max(i, 0), SEP_BAD, i, d
        for k in range(z.size):
            z[k] = y[k] + (d0 / d) * s[k] * scale[k]
        if i >= 0:
            logs[i] = math.log(d / d0)
            total += logs[i]
            if i + 1 >= n_min and total / (i + 1) > stop_above:
                return i + 1, 0, i, d
    return n_periods, 0, n_periods, 0.0


def period_map(p: Parameters, h_max: float = H_MAX, tq: np.ndarray | None = None, n: int = 1) -> PeriodMap:
    """The gearbox's n-period map (see :class:`PeriodMap`). Its exponent from
    ``largest_lyapunov(m, y0, k, norm_scale=m.norm_scale, project=m.project, period=m.T)`` is
    per second (the sum of logarithms divided by k·T)."""
    return PeriodMap(p, h_max, tq, n)
