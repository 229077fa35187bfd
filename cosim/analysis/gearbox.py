"""Adapters from the gearbox library (gearbox_fmu) to the generic indicators: the period map for
the Lyapunov exponent, scaled observables free of the free rotation, and one call that
classifies an operating point (a monolithic reference, not the co-simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gearbox_fmu.integrate import DIVERGED, H_MAX, Solution, forcing_table, grid_step, sample, solve, work
from gearbox_fmu.model import NSTATE, STATE_NAMES, delta, harmonic_torques, pack
from gearbox_fmu.parameters import Parameters

from .chaos import Lyapunov, largest_lyapunov
from .impact import Impact, impact_class
from .motion import MotionIndicators, classify_motion
from .spectra import Spectrum, amplitude_spectrum

__all__ = ["state_scales", "GearboxPeriodMap", "gearbox_period_map", "observables", "OBSERVABLE_NAMES",
           "GearboxPoint", "analyse_gearbox"]

_ANGLES = [STATE_NAMES.index(n) for n in ("theta_d", "theta_1", "theta_2", "theta_g")]


def _length(p: Parameters) -> float:
    return p.b if p.b > 0 else 1e-5


def state_scales(p: Parameters) -> np.ndarray:
    """Scales of the 16 states for norms: b [m] for displacements, b/rb [rad] for angles,
    and ω_m times those for the rates [m/s, rad/s] (a unit deviation is one backlash)."""
    L = _length(p)
    pos = np.array([L / p.rb1, L, L, L / p.rb1, L, L, L / p.rb2, L / p.rb2])
    return np.concatenate([pos, pos * p.omegam])


def _rigid_vectors(p: Parameters) -> np.ndarray:
    """Free rotation (θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2) in angle and in rate, 2 × 16."""
    r = np.zeros((2, NSTATE))
    n = p.rb1 / p.rb2
    r[0, _ANGLES] = [1.0, 1.0, n, n]
    r[1, [i + 8 for i in _ANGLES]] = [1.0, 1.0, n, n]
    return r


@dataclass
class GearboxPeriodMap:
    """y(kT) ↦ y((k+1)T) for the gearbox under the eq. (7) torques; pass it to largest_lyapunov.

    The forcing (ω1, ω2, ωm) has the same phase at every multiple of T, so each period starts
    at t = 0 exactly. ``project`` removes the free-rotation directions (angle and rate, a neutral
    direction with zero exponent and linear growth) from a scaled separation.
    """

    p: Parameters
    h_max: float = H_MAX
    tq: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.T = self.p.T
        self.h = grid_step(self.p.Tm, self.h_max)
        self.n_steps = int(round(self.T / self.h))
        self._pk = pack(self.p)
        self._tq = harmonic_torques(self.p) if self.tq is None else np.asarray(self.tq, float)
        self._w = work()
        self._tab = forcing_table(self._pk, self._tq, self.h)
        self._Y = np.empty((0, NSTATE))
        self.norm_scale = state_scales(self.p)
        r = _rigid_vectors(self.p) / self.norm_scale
        self._Q, _ = np.linalg.qr(r.T)  # orthonormal basis (16 × 2) in scaled coordinates

    def __call__(self, y: np.ndarray) -> np.ndarray:
        y = np.array(y, float)
        _, status = sample(0.0, y, self.h, self.n_steps, np.empty(0), self._pk, self._tq, self._Y, self._w,
                           self._tab)
        if status == DIVERGED:
            raise FloatingPointError("gearbox integration diverged within one period")
        return y

    def project(self, s: np.ndarray) -> np.ndarray:
        """Scaled separation without its free-rotation components."""
        return s - self._Q @ (self._Q.T @ s)


def gearbox_period_map(params: Parameters, h_max: float = H_MAX,
                       tq: np.ndarray | None = None) -> GearboxPeriodMap:
    """The gearbox's period-T map (see :class:`GearboxPeriodMap`). Its exponent from
    ``largest_lyapunov(m, y0, n, norm_scale=m.norm_scale, project=m.project, period=m.T)`` is
    per second (the sum of logarithms divided by n·T)."""
    return GearboxPeriodMap(params, h_max, tq)


OBSERVABLE_NAMES = ("delta", "delta_dot", "x1", "y1", "x2", "y2", "x1_dot", "y1_dot", "x2_dot", "y2_dot",
                    "twist_1", "twist_2", "twist_1_dot", "twist_2_dot")


def observables(p: Parameters, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Dimensionless observables (N × 14, names OBSERVABLE_NAMES) free of the free rotation:
    δ and δ̇ (eq. 4), bearing displacements and speeds, shaft twists rb1(θd − θ1), rb2(θ2 − θg) and
    their rates; lengths divided by b, speeds by ω_m b."""
    Y = np.atleast_2d(np.asarray(Y, float))
    d, dd = delta(p, np.asarray(t, float), Y)
    L, w = _length(p), p.omegam
    c = {n: Y[:, i] for i, n in enumerate(STATE_NAMES)}
    cols = [d / L, dd / (w * L)]
    cols += [c[n] / L for n in ("x1", "y1", "x2", "y2")]
    cols += [c[n + "_dot"] / (w * L) for n in ("x1", "y1", "x2", "y2")]
    cols += [p.rb1 * (c["theta_d"] - c["theta_1"]) / L, p.rb2 * (c["theta_2"] - c["theta_g"]) / L]
    cols += [p.rb1 * (c["theta_d_dot"] - c["theta_1_dot"]) / (w * L),
             p.rb2 * (c["theta_2_dot"] - c["theta_g_dot"]) / (w * L)]
    return np.column_stack(cols)


@dataclass
class GearboxPoint:
    """Everything measured at one operating point."""

    params: Parameters
    motion: MotionIndicators
    impact: Impact
    lyapunov: Lyapunov | None
    solution: Solution  # window after the transient (samples every dt, Poincaré samples every T)
    poincare: np.ndarray  # Poincaré observables (n_periods+1 × 14)

    def spectrum(self, name: str = "x1") -> Spectrum:
        """Amplitude spectrum of a state (or 'delta', 'Fm') over the window."""
        s, p = self.solution, self.params
        if name == "delta":
            x, unit = s.mesh()[0], "m"
        elif name == "Fm":
            x, unit = s.Fm(), "N"
        else:
            from gearbox_fmu.model import STATE_UNITS

            x, unit = s[name], STATE_UNITS[STATE_NAMES.index(name)]
        return amplitude_spectrum(x, float(s.t[1] - s.t[0]), f_r=p.omega1 / (2 * math.pi), z1=p.z1,
                                  unit=unit, name=name)

    def summary(self) -> str:
        m, i = self.motion, self.impact
        lle = "n/a" if m.lle is None else f"{m.lle:.4g} 1/s ({m.lle_per_period:.4g}/period)"
        return (f"omega1={self.params.omega1:.4g} rad/s: {m.cls} [n={m.n}, clusters={m.n_clusters}, "
                f"LLE={lle}, K={m.k01:.3f}, d2={m.d2:.2f}, tol={m.tol:g}×size]; "
                f"impact {i.paper} / {i.contact} (δmax={i.delta_max * 1e6:.2f} µm, "
                f"δmin={i.delta_min * 1e6:.2f} µm, b={i.b * 1e6:.1f} µm); "
                f"{m.reason}")


def analyse_gearbox(p: Parameters, t_transient: float = 3.0, n_periods: int = 300, lle_periods: int = 100,
                    h_max: float = H_MAX, tol: float = 1e-2, n_max: int = 32, dt: float | None = None,
                    d0: float = 1e-6, n_align: int = 20, progress: bool = False) -> GearboxPoint:
    """Run the library model (eq. 7 torques, spec initial state) for ``t_transient`` + n_periods·T
    and classify motion (Poincaré observables, LLE over ``lle_periods`` from the first section
    after the transient, the first ``n_align`` not counted; 0-1 test on δ/b at the sections) and
    impact (δ over the window, extremes between the samples too).
    ``lle_periods=0`` skips the exponent (then K decides)."""
    if n_periods < 100:
        raise ValueError("n_periods must be ≥ 100 (0-1 test and period detection)")
    t_end = t_transient + n_periods * p.T
    sol = solve(p, t_end, t_transient=t_transient, dt=p.Tm / 16 if dt is None else dt, h_max=h_max)
    if not sol.success:
        raise FloatingPointError(f"gearbox integration diverged at omega1={p.omega1} rad/s")
    PO = observables(p, sol.tP, sol.yP)
    size = np.ptp(observables(p, sol.t, sol.y), axis=0)  # per-observable range over the window
    lyap = None
    if lle_periods > 0:
        m = gearbox_period_map(p, h_max)
        lyap = largest_lyapunov(m, sol.yP[0], lle_periods, d0=d0, norm_scale=m.norm_scale, period=m.T,
                                project=m.project, n_align=n_align, progress=progress)
    motion = classify_motion(PO, size=size, tol=tol, n_max=n_max, lle=None if lyap is None else lyap.lle,
                             lle_per_period=None if lyap is None else lyap.lle_per_period,
                             observable=PO[:, 0])
    imp = impact_class(sol.mesh()[0], p.b, extremes=(sol.delta_max, sol.delta_min))
    return GearboxPoint(p, motion, imp, lyap, sol, PO)
