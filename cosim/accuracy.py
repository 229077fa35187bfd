"""Accuracy of the co-simulation against the continuous library solution.

Reference: :func:`gearbox_fmu.integrate.solve` with the harmonic torque law (eq. 7) inside the
right-hand side. Co-simulated: the gearbox FMU fed by two :class:`cosim.sources.HarmonicTorque`
sources (drive ``Tdm + Tdr sin(ω1 t + φd)``, load ``Tgm + Tgr sin(ω2 t + φg)``; the model applies
``−Tg``, so the load source outputs ``Tg`` itself). Both start from the spec's initial state (the
FMU's ``init_mode`` 0 with the sources' Tdr, Tgr, φd, φg). The communication step is ``H = T/N`` so
that the communication points include the Poincaré section ``t = jT``.

Error measure: at every Poincaré point in the window, each of the 16 states' difference is divided
by that state's largest magnitude on the reference trajectory in the window; the error is the
largest of these ratios (an ∞-norm relative error).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from fmu_src import fmu_path
from gearbox_fmu import solve
from gearbox_fmu.model import STATE_NAMES
from gearbox_fmu.parameters import RPM, Parameters

from .master import Master
from .sources import HarmonicTorque
from .torques import connect_torque

GEARBOX_FMU = fmu_path("GearRotorBearing")


@dataclass(frozen=True)
class Case:
    """One operating point of the accuracy study: speed, horizon and comparison window."""

    rpm: float
    t_end: float  # s
    t_from: float  # s, start of the comparison window (after the transient)


#: 500 r/min: periodic motion, compare over [0.48, 0.96] s (4T..8T); 5000 r/min: possibly chaotic
#: (errors grow), so a short horizon, [0.048, 0.096] s (4T..8T).
CASES = {500: Case(500.0, 0.96, 0.48), 5000: Case(5000.0, 0.096, 0.048)}


def parameters(rpm: float, base: Parameters | None = None) -> Parameters:
    return (base or Parameters()).replace(omega1=rpm * RPM)


def fmu_params(p: Parameters) -> dict[str, float]:
    """Every physical parameter of ``p`` as FMU parameters (init_mode 0: drift-free start)."""
    return {f.name: getattr(p, f.name) for f in fields(p)}


def add_harmonic_gearbox(m: Master, p: Parameters, fmu: str | Path = GEARBOX_FMU) -> Master:
    """Gearbox FMU + drive and load HarmonicTorque sources for the torque law of ``p`` (eq. 7)."""
    m.add_fmu("gearbox", fmu, params=fmu_params(p))
    m.add_source("drive", HarmonicTorque(Tm=p.Tdm, Tr=p.Tdr, omega=p.omega1, phi=p.phid))
    m.add_source("load", HarmonicTorque(Tm=p.Tgm, Tr=p.Tgr, omega=p.omega2, phi=p.phig))
    # the sampled signals (whole=False): what this module measures is the master's input handling
    connect_torque(m, "drive.T", "gearbox.Td", whole=False)
    connect_torque(m, "load.T", "gearbox.Tg", whole=False)
    return m


@dataclass
class Reference:
    p: Parameters
    tP: np.ndarray
    yP: np.ndarray
    scale: np.ndarray  # per state: max |y| on the window


def reference(p: Parameters, case: Case) -> Reference:
    """The continuous solution's Poincaré points in the window and the per-state scales."""
    sol = solve(p, case.t_end, dt=p.T / 256, t_transient=case.t_from)
    scale = np.max(np.abs(sol.y), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return Reference(p, sol.tP, sol.yP, scale)


def cosim_poincare(
    p: Parameters,
    case: Case,
    n_per_T: int,
    order: str = "gauss-seidel",
    inputs: str = "midpoint",
    fmu: str | Path = GEARBOX_FMU,
    master: Master | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Co-simulate with H = T / n_per_T; the states at the Poincaré points of the window."""
    H = p.T / n_per_T
    own = master is None
    m = master or Master(step=H, order=order, inputs=inputs)
    try:
        if own:
            add_harmonic_gearbox(m, p, fmu)
            m.record("gearbox", list(STATE_NAMES))
        ds = m.run(case.t_end, progress=False)
        stats = dict(m.last_loop_stats)
    finally:
        if own:
            m.close()
    t = ds["time"].values
    j0 = math.ceil(case.t_from / p.T - 1e-9)
    j1 = math.floor(case.t_end / p.T + 1e-9)
    idx = np.arange(j0, j1 + 1) * n_per_T
    idx = idx[idx < len(t)]
    Y = np.column_stack([ds[f"gearbox.{n}"].values[idx] for n in STATE_NAMES])
    return t[idx], Y, stats


def poincare_error(ref: Reference, tP: np.ndarray, yP: np.ndarray) -> float:
    """Largest scaled state difference over the Poincaré points common to both (see module doc)."""
    k = min(len(ref.tP), len(tP))
    if k == 0:
        raise ValueError("no Poincaré point in the comparison window")
    if not np.allclose(ref.tP[:k], tP[:k], rtol=0, atol=1e-9 * max(1.0, ref.tP[-1])):
        raise ValueError("Poincaré times of the reference and the co-simulation differ")
    return float(np.max(np.abs(yP[:k] - ref.yP[:k]) / ref.scale))


@dataclass
class AccuracyRow:
    rpm: float
    inputs: str
    order: str
    n_per_T: int
    H: float
    error: float
    observed_order: float  # log(e_prev/e)/log(H_prev/H) against the previous (coarser) row; nan first
    master_us_per_step: float
    fmu_us_per_step: float


def accuracy_table(
    rpms: Iterable[float] = (500, 5000),
    n_per_T: Sequence[int] = (120, 240, 600, 1200, 2400),
    modes: Iterable[str] = ("hold", "midpoint"),
    order: str = "gauss-seidel",
    fmu: str | Path = GEARBOX_FMU,
    cases: dict | None = None,
) -> list[AccuracyRow]:
    """Error of the co-simulated Poincaré points against the reference, per step and input mode.

    ``n_per_T``: communication steps per forcing period T (H = T / n); for 5000 r/min the same
    numbers divided by 10 are used (T is ten times shorter), floored at 12.
    """
    rows: list[AccuracyRow] = []
    cases = cases or CASES
    for rpm in rpms:
        case = cases.get(rpm) or Case(float(rpm), 8 * 60.0 / rpm, 4 * 60.0 / rpm)
        p = parameters(rpm)
        ref = reference(p, case)
        ns = list(n_per_T) if rpm < 1000 else sorted({max(12, n // 10) for n in n_per_T})
        for mode in modes:
            prev = None
            for n in ns:
                tP, yP, st = cosim_poincare(p, case, n, order=order, inputs=mode, fmu=fmu)
                e = poincare_error(ref, tP, yP)
                H = p.T / n
                q = (
                    math.log(prev[1] / e) / math.log(prev[0] / H)
                    if prev and e > 0 and prev[1] > 0
                    else math.nan
                )
                rows.append(
                    AccuracyRow(
                        float(rpm),
                        mode,
                        order,
                        n,
                        H,
                        e,
                        q,
                        st["master_us_per_step"],
                        st["fmu_doStep_us_per_step"] + st["fmu_io_us_per_step"],
                    )
                )
                prev = (H, e)
    return rows


def format_table(rows: Sequence[AccuracyRow]) -> str:
    out = [
        f"{'r/min':>6} {'inputs':>8} {'order':>12} {'N/T':>5} {'H [s]':>10} {'rel. error':>11} "
        f"{'obs. order':>10} {'master µs/step':>14} {'FMU µs/step':>11}"
    ]
    for r in rows:
        out.append(
            f"{r.rpm:6.0f} {r.inputs:>8} {r.order:>12} {r.n_per_T:5d} {r.H:10.3e} {r.error:11.3e} "
            f"{r.observed_order:10.2f} {r.master_us_per_step:14.1f} {r.fmu_us_per_step:11.1f}"
        )
    return "\n".join(out)


def rows_as_dicts(rows: Sequence[AccuracyRow]) -> list[dict]:
    return [asdict(r) for r in rows]


__all__ = [
    "CASES",
    "Case",
    "AccuracyRow",
    "accuracy_table",
    "add_harmonic_gearbox",
    "cosim_poincare",
    "fmu_params",
    "format_table",
    "poincare_error",
    "reference",
]
