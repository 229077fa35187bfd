"""Which of two sweeps is right where their motion classes differ: the Floquet test of the orbits.

Where a map's row and the studies' sweep give a point different motion classes and at least one
of them says nT, the nT orbit is looked for by shooting through the FMU
(:func:`cosim.shooting.shoot`) from the end state that sweep stored there, and its elastic
Floquet multipliers are measured. That is a property of the point, not of a transient's length:

- a stable orbit (every elastic |μ| < 1) is an attractor there; the other sweep, if it found no
  period, had not settled onto it (how slowly it is approached: |μ|max per period), unless its
  motion is a coexisting attractor (its own branch);
- an nT orbit that shooting finds to close after fewer periods d is the dT orbit: the nT class
  is a slowly decaying transient of it (a flip, |μ| near 1);
- an unstable orbit, or none found, leaves the other sweep's class standing.

:func:`orbit_checks` makes the checks for the differing points of a row; :func:`point_verdicts`
gives each point one verdict (both, where each sweep's class is a stable orbit of its own:
coexisting attractors), :func:`verdict_counts` tallies them.
"""

from __future__ import annotations

import math
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import xarray as xr

from gearbox_fmu.parameters import Parameters

#: residual in the free coordinates (scaled, those of the shooting) below which an orbit closes
#: after d periods
CLOSES = 1e-6


def period_of(motion: str) -> int | None:
    """n of an 'nT' class, else None."""
    m = str(motion)
    return int(m[:-1]) if m.endswith("T") and m[:-1].isdigit() else None


@dataclass(frozen=True)
class OrbitCheck:
    """The shooting of one sweep's nT orbit at a point where two sweeps' classes differ."""

    omega1: float
    branch: str
    classes: tuple[str, str]  # (first sweep, second sweep)
    shot: int  # which sweep's state and period were shot (0, 1)
    n: int
    found: bool
    radius: float  # largest elastic |μ| (NaN when not found)
    closes_after: int | None  # d < n after which the orbit found closes (it is the dT orbit)
    note: str = ""
    #: when the other sweep's class has no period: |μ|max of the nT orbit that shooting finds from
    #: the other sweep's end state (NaN: none found)
    from_other: float | None = None

    @property
    def verdict(self) -> str:
        """Whose class the orbit supports: 'first', 'second' or 'neither'."""
        mine, other = ("first", "second") if self.shot == 0 else ("second", "first")
        if not self.found or not self.radius < 1.0:
            return other if period_of(self.classes[1 - self.shot]) is None else "neither"
        if self.closes_after is not None:  # the nT "orbit" is a dT orbit
            d = self.closes_after
            return other if period_of(self.classes[1 - self.shot]) == d else "neither"
        return mine

    def text(self, names: tuple[str, str]) -> str:
        who = names[self.shot]
        head = (f"{self.omega1:7.2f} rad/s {self.branch:>4}: {names[0]} {self.classes[0]}, "
                f"{names[1]} {self.classes[1]}; {who}'s {self.n}T orbit")
        if not self.found:
            return f"{head} not found ({self.note})"
        s = f"{head}: {orbit_text(self.radius, self.closes_after)}"
        if self.closes_after is None and self.radius < 1:
            if self.from_other is not None:
                r = self.from_other
                s += f"; from {names[1 - self.shot]}' state: " + (
                    f"{'a stable' if r < 1 else 'an unstable'} {self.n}T orbit too (|μ|max {r:.4f})"
                    if math.isfinite(r) else "no orbit found")
        v = self.verdict
        return f"{s} -> {names[0] if v == 'first' else names[1] if v == 'second' else 'neither'}"


def orbit_checks(fmu_path, base: Parameters, first: xr.Dataset, second: xr.Dataset, where: np.ndarray,
                 x: str = "omega1", workers: int = 1, h_max: float = 2.0e-5) -> list[OrbitCheck]:
    """The Floquet checks at the points ``where`` (a mask like the rows' motion, (branch, x))
    whose motion classes differ in the two rows (Datasets over branch and ``x``, with ``y_end``):
    each nT class of the two is shot from its own sweep's end state at ``base`` with ``x`` set
    (at the studies' step ``h_max``); a point where both say nT is shot for each."""
    a = first.transpose("branch", x, ...)
    b = second.transpose("branch", x, ...)
    out: list[OrbitCheck] = []
    with shooting_map(fmu_path, h_max, workers, "verdicts") as pm:
        differ = np.asarray(where) & (a.motion.values != b.motion.values)
        for i, j in zip(*np.nonzero(differ), strict=True):
            br = str(a.branch.values[i])
            w = float(a[x].values[j])
            p = base.replace(**{x: w})
            classes = (str(a.motion.values[i, j]), str(b.motion.values[i, j]))
            for k, ds in enumerate((a, b)):
                n = period_of(classes[k])
                if n is None:
                    continue
                found, radius, d_closes, note = check_orbit(pm, p, ds.y_end.values[i, j], n)
                other = None
                if found and d_closes is None and period_of(classes[1 - k]) is None:
                    other = check_orbit(pm, p, (b, a)[k].y_end.values[i, j], n)[1]
                out.append(OrbitCheck(w, br, classes, k, n, found, radius, d_closes, note, other))
    return out


@contextmanager
def shooting_map(fmu_path, h_max: float = 2.0e-5, workers: int = 1, name: str = "orbits"):
    """A :class:`cosim.shooting.ShootingMap` over a period-map instance of the FMU at ``fmu_path``
    (step bound ``h_max``, ``workers`` processes for the perturbed runs), closed on exit."""
    from .orbit_fmu import PeriodMapFMU
    from .shooting import ShootingMap

    with PeriodMapFMU(fmu_path, h_max=h_max, name=name) as fmu:
        pm = ShootingMap(fmu, workers=workers)
        try:
            yield pm
        finally:
            pm.close()


def orbit_text(radius: float, closes_after: int | None) -> str:
    """What an orbit found by :func:`check_orbit` is, in words."""
    s = f"|μ|max {radius:.4f} ({'stable' if radius < 1 else 'unstable'})"
    if closes_after is not None:
        return s + f", closes after {closes_after} period(s): the {closes_after}T orbit"
    if radius < 1:
        s += f", a deviation decays to {radius ** 100:.2g} of itself in 100 periods"
    return s


def check_orbit(pm, p: Parameters, y: np.ndarray, n: int) -> tuple[bool, float, int | None, str]:
    """The nT orbit that shooting (:func:`cosim.shooting.shoot`, on the period map ``pm``) finds
    from the state ``y`` at ``p``: (found, largest elastic |μ| or NaN, the d < n after which it
    closes or None, why none was found)."""
    from .shooting import ShootingError, residual, shoot

    try:
        o = shoot(pm, p, np.asarray(y, float), n, where=f"omega1={p.omega1:.6g}")
    except ShootingError as exc:
        return False, math.nan, None, str(exc)
    for d in range(1, n):
        # (the free coordinates: the free rotation's drift is fixed over nT only)
        if n % d == 0 and np.linalg.norm(residual(pm, p, o.z0, d)[0][:14]) <= CLOSES:
            return True, o.floquet.radius, d, ""
    return True, o.floquet.radius, None, ""


def point_verdicts(checks: list[OrbitCheck]) -> dict[tuple[float, str], str]:
    """One verdict per point and branch from its checks: 'first', 'second', 'both' (each sweep's
    class a stable orbit of its own: coexisting attractors) or 'neither'."""
    by: dict[tuple[float, str], set[str]] = {}
    for c in checks:
        by.setdefault((c.omega1, c.branch), set()).add(c.verdict)
    out = {}
    for key, v in by.items():
        v.discard("neither")
        out[key] = "both" if v == {"first", "second"} else (v.pop() if v else "neither")
    return out


def verdict_counts(checks: list[OrbitCheck]) -> Counter:
    """How many points (and branches) the checks give to the first sweep, the second, both or neither."""
    return Counter(point_verdicts(checks).values())
