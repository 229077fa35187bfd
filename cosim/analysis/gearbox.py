"""Adapters from the gearbox library (gearbox_fmu) to the generic indicators: the period map for
the Lyapunov exponent, scaled observables free of the free rotation, and one call that
classifies an operating point (a monolithic reference, not the co-simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gearbox_fmu import H_MAX, Parameters, Solution, period_map, solve, state_scales
from gearbox_fmu.model import STATE_NAMES, STATE_UNITS, delta

from .chaos import Lyapunov, largest_lyapunov
from .impact import Impact, impact_class
from .motion import MotionIndicators, classify_motion
from .spectra import Spectrum, amplitude_spectrum

__all__ = ["state_scales", "gearbox_period_map", "observables", "OBSERVABLE_NAMES",
           "GearboxPoint", "analyse_gearbox"]


_BEARINGS = np.array([STATE_NAMES.index(n) for n in ("x1", "y1", "x2", "y2")])
_ANGLES = tuple(STATE_NAMES.index(n) for n in ("theta_d", "theta_1", "theta_2", "theta_g"))


def _length(p: Parameters) -> float:
    return p.b if p.b > 0 else 1e-5


gearbox_period_map = period_map  # the library's period map (gearbox_fmu.period_map)


OBSERVABLE_NAMES = ("delta", "delta_dot", "x1", "y1", "x2", "y2", "x1_dot", "y1_dot", "x2_dot", "y2_dot",
                    "twist_1", "twist_2", "twist_1_dot", "twist_2_dot")


def observables(p: Parameters, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Dimensionless observables (N × 14, names OBSERVABLE_NAMES) free of the free rotation:
    δ and δ̇ (eq. 4), bearing displacements and speeds, shaft twists rb1(θd − θ1), rb2(θ2 − θg) and
    their rates; lengths divided by b, speeds by ω_m b."""
    Y = np.atleast_2d(np.asarray(Y, float))
    d, dd = delta(p, np.asarray(t, float), Y)
    L, w = _length(p), p.omegam
    wL = w * L
    O = np.empty((len(Y), 14))  # (the same elementwise arithmetic as column by column)
    O[:, 0] = d / L
    O[:, 1] = dd / wL
    O[:, 2:6] = Y[:, _BEARINGS] / L
    O[:, 6:10] = Y[:, _BEARINGS + 8] / wL
    td, t1, t2, tg = (Y[:, i] for i in _ANGLES)
    O[:, 10] = p.rb1 * (td - t1) / L
    O[:, 11] = p.rb2 * (t2 - tg) / L
    td, t1, t2, tg = (Y[:, i + 8] for i in _ANGLES)
    O[:, 12] = p.rb1 * (td - t1) / wL
    O[:, 13] = p.rb2 * (t2 - tg) / wL
    return O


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
