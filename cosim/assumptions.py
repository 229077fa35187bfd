"""The conditions the paper leaves open, in one place, and how the reproduction picks each value.

Every :class:`Assumption` names what section 3 does not state, where, the value the project
assumed before (``prior``) and the values scanned (:mod:`cosim.scans` runs them through the
FMU). For each scanned value the claims the assumption touches (``Claim.assumptions``) are
checked; :func:`choose` takes the value at which most of them hold (ties: the middle of the
longest run of such neighbouring values), and the report runs the studies at that value as its
primary result and shows the scanned values beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

from gearbox_fmu.parameters import RPM

from .checks import REPRODUCED


def _grid_rpm(lo: int, hi: int, step: int) -> tuple[float, ...]:
    return tuple(float(v) for v in range(lo, hi + 1, step))


@dataclass(frozen=True)
class Assumption:
    name: str
    question: str  # what the paper leaves open
    where: str  # the paper's place
    prior: object  # the value assumed before the scan
    values: tuple  # scanned values (the prior among them)
    unit: str
    kind: str  # "cases": re-runs operating points; "signal": re-reads the recorded signals
    cases: tuple[str, ...] = ()  # operating points it re-runs (kind "cases")
    note: str = ""

    def label(self, v) -> str:
        return f"{v:g} {self.unit}".strip() if isinstance(v, float) else str(v)


#: initial states of an operating point (kind "cases"): the spec's, and two readings of "from rest"
INITIAL_STATES = {
    "equilibrium": "static equilibrium under the mean torques and gravity, drift-free rigid-body speed "
                   "(spec)",
    "undeformed": "all displacements and rates zero but the drift-free rigid-body speed",
    "zero": "all 16 states zero (the free rotation then takes the mean speed the harmonics give it)",
}
ALL_CASES = ("500rpm", "5000rpm", "er20", "er80", "Tdr100", "Tdr500")

ASSUMPTIONS: tuple[Assumption, ...] = (
    Assumption(
        "er_speed",
        "the input speed of the e_r study (Figs 8-11)",
        "section 3.3 states e_r only; Figs 3-6 and 15 state 500 r/min",
        500.0, _grid_rpm(300, 1500, 50), "r/min", "cases", ("er20", "er80"),
        "scanned on the operating points of Figs 8-10; the Fig. 11 sweep runs at the chosen speed "
        "(and at the prior beside it)",
    ),
    Assumption(
        "spectrum_signal",
        "the response signal of the spectra of Figs 5(b), 8(b), 9(b), 12(b), 13(b)",
        "Fig. 4(b) names x (kept); Fig. 13(a) names y for the waveform; the others name none",
        "x1", ("x1", "y1", "theta_1", "delta", "Fm"), "", "signal",
    ),
    Assumption(
        "waterfall_signal",
        "the response signal of the 3-D spectrum of Fig. 7(a)",
        "section 3.2 names none (Fig. 11 names θ1 for its own diagrams)",
        "x1", ("x1", "theta_1", "delta"), "", "signal",
        note="the signals whose spectra the sweep keeps",
    ),
    Assumption(
        "transient",
        "the transient discarded before the recorded periods of an operating point",
        "not stated anywhere in the paper",
        1.5, (0.5, 1.5, 3.0, 6.0), "s", "cases", ALL_CASES,
        "the prior is the run's own setting (1.5 s quick, 3 s full); on the sweeps (every point's "
        "transient) by `gearbox-cosim forensics --sweep-scans`",
    ),
    Assumption(
        "initial_state",
        "the initial state of an operating point",
        "not stated anywhere in the paper",
        "equilibrium", tuple(INITIAL_STATES), "", "cases", ALL_CASES,
        "; ".join(f"{k}: {v}" for k, v in INITIAL_STATES.items())
        + "; on the sweeps (each chunk's first point) by `gearbox-cosim forensics --sweep-scans`",
    ),
)
BY_NAME = {a.name: a for a in ASSUMPTIONS}


def speed_changes(case_changes: dict, rpm: float) -> dict:
    """An e_r operating point's Parameters changes at input speed ``rpm``."""
    return {**case_changes, "omega1": rpm * RPM}


def holding(rows) -> int:
    return sum(r.verdict == REPRODUCED for r in rows)


def choose(a: Assumption, held: dict) -> tuple[object, str]:
    """The best-supported value and how it was chosen.

    The values at which most affected claims hold; for a numeric scan, of those the middle of
    the longest run of neighbouring such values (the choice the claims support on both sides),
    longer runs first, then the run nearest the prior; for named values, the one first in scan
    order from the prior.
    """
    vals = [v for v in a.values if v in held]
    if not vals:
        return a.prior, "not scanned: the prior"
    best = max(held[v] for v in vals)
    top = [v for v in vals if held[v] == best]
    i0 = vals.index(a.prior) if a.prior in vals else 0
    how = f"{best} of the affected claims hold at {', '.join(a.label(v) for v in top)}"
    if len(top) == 1:
        return top[0], how
    if not isinstance(vals[0], float):
        pick = min(top, key=lambda v: abs(vals.index(v) - i0))
        return pick, how + f"; of those the nearest to the prior ({a.label(a.prior)})"
    runs: list[list] = []
    for v in top:
        if runs and vals.index(v) == vals.index(runs[-1][-1]) + 1:
            runs[-1].append(v)
        else:
            runs.append([v])
    run = min(runs, key=lambda r: (-len(r), min(abs(vals.index(v) - i0) for v in r)))
    pick = run[(len(run) - 1) // 2]
    return pick, how + (f"; the middle of the longest run of neighbouring values "
                        f"({a.label(run[0])} to {a.label(run[-1])})")
