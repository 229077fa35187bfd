"""The gearbox's period map y(kT) ↦ y((k+n)T) on the library's kernel (a public entry point).

The forcing (ω1, ω2, ωm and the eq. (7) torques) has the same phase at every multiple of the
Poincaré period T (spec: T = 2π/ω1, a whole number of mesh periods), so every evaluation starts
at t = 0 exactly and reuses one forcing table. The free rotation (θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2,
spec "free rotation") is a neutral direction of the map: ``project`` removes it from a scaled
separation, as Lyapunov exponents and Floquet analyses need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .forcing import forcing_table
from .integrate import DIVERGED, H_MAX, grid_step, work
from .model import NSTATE, STATE_NAMES, harmonic_torques, pack
from .parameters import Parameters
from .runs import sample

__all__ = ["PeriodMap", "period_map", "state_scales", "rigid_vectors"]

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
        _, status = sample(0.0, y, self.h, self.n_steps, np.empty(0), self._pk, self._tq, self._Y, self._w,
                           self._tab)
        if status == DIVERGED:
            raise FloatingPointError(f"gearbox integration diverged within {self.n} period(s) "
                                     f"at omega1={self.p.omega1!r} rad/s")
        return y

    def project(self, s: np.ndarray) -> np.ndarray:
        """Scaled separation without its free-rotation components."""
        return s - self._Q @ (self._Q.T @ s)


def period_map(p: Parameters, h_max: float = H_MAX, tq: np.ndarray | None = None, n: int = 1) -> PeriodMap:
    """The gearbox's n-period map (see :class:`PeriodMap`). Its exponent from
    ``largest_lyapunov(m, y0, k, norm_scale=m.norm_scale, project=m.project, period=m.T)`` is
    per second (the sum of logarithms divided by k·T)."""
    return PeriodMap(p, h_max, tq, n)
