"""Table-1 variants: every single change and symmetric-pair change the issue's misprint search
admits (each parameter and pair ×10^±1, 10^±2, 2^±1, 3^±1), the Fig. 7(a) linear screen, and a
variant's operating points through the library back end (the FMU's integrator) on a worker pool.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

from .studies import Settings

FACTORS = ((10.0, "×10"), (0.1, "/10"), (100.0, "×100"), (0.01, "/100"), (2.0, "×2"), (0.5, "/2"),
           (3.0, "×3"), (1 / 3, "/3"))
#: Table 1's parameters (the controls ω1, e_r, T_dr and the tooth numbers excluded)
SINGLES = ("rb1", "rb2", "m1", "m2", "J1", "J2", "Jd", "Jg", "alpha", "km", "cm", "rho1", "rho2",
           "kt1", "kt2", "ct1", "ct2", "kx1", "ky1", "kx2", "ky2", "cx1", "cy1", "cx2", "cy2", "b", "em",
           "Tdm", "Tgm", "Tgr")
#: symmetric pairs (and the bearing stiffnesses as one group)
GROUPS = (("kt1", "kt2"), ("J1", "J2"), ("Jd", "Jg"), ("m1", "m2"), ("rb1", "rb2"), ("rho1", "rho2"),
          ("kx1", "ky1", "kx2", "ky2"), ("cx1", "cy1", "cx2", "cy2"), ("ct1", "ct2"), ("Tdm", "Tgm"))
def variants() -> list[tuple[str, dict]]:
    """(label, Parameters changes) of every single change and pair change that Table 1 admits."""
    base = Parameters()
    out = []
    for names in [(n,) for n in SINGLES] + list(GROUPS):
        for f, lab in FACTORS:
            ch = {n: getattr(base, n) * f for n in names}
            try:
                base.replace(**ch)
            except ValueError:
                continue  # e.g. α × 10 (no pressure angle)
            if "alpha" in ch and not ch["alpha"] < np.pi / 2:
                continue
            out.append(("+".join(names) + " " + lab, ch))
    return out


def linear_peak(p: Parameters, lo: float = 50.0, hi: float = 900.0) -> float:
    """ω1 [rad/s] of the largest |δ/e| of the linear mesh response with ωm = z1 ω1."""
    from gearbox_fmu.modes import mesh_response

    w1 = np.linspace(lo, hi, 1701)
    d, _ = mesh_response(p, p.z1 * w1)
    return float(w1[int(np.argmax(np.abs(d)))])


def run_variant_task(task: tuple, emit) -> None:
    """One operating point of a variant in a worker, through the library (the FMU's own integrator,
    which the FMU path follows to 1e-9): emits (task, Dataset), or (task, None) when it diverges."""
    from gearbox_fmu.model import equations

    from .scans import case_point

    ct, fmu, eq = task
    st = dict(ct.settings)
    st["backend"] = "library"
    try:
        with equations(eq):
            lib = dataclasses.replace(ct, settings=tuple(sorted(st.items())))
            emit((ct, case_point((lib, fmu))[1]))
    except (RuntimeError, ValueError, FloatingPointError):
        emit((ct, None))


def variant_task(t, ch: dict, st: Settings):
    """The primary operating point ``t`` (a :class:`cosim.scans.CaseTask`) with the Table-1
    changes ``ch`` and the settings ``st`` (its own transient kept)."""
    from .scans import CaseTask

    return CaseTask.make(t.name, {**dict(t.changes), **ch}, dataclasses.replace(
        st, t_transient=dict(t.settings)["t_transient"]), t.init)


def run_points(tasks: list, pool, fmu: Path, eq: str, desc: str, progress: bool) -> dict:
    from .scans import run_on

    todo = list(dict.fromkeys(tasks))
    return run_on(pool, run_variant_task, [(t, str(fmu), eq) for t in todo], desc, progress)


