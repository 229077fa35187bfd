"""Measurements on the studies' Datasets and the checks of the paper's claims.

A check reads the operating points (``case_*`` Datasets of :func:`cosim.points.case_dataset`)
and the sweeps (:meth:`cosim.sweep_result.SweepResult.along` Datasets) and returns an :class:`Outcome`: the
verdict, what we measured (text), the measured numbers (pinned by the tests) and a *margin*
(measured over required, ≥ 1 when the paper's words are met) that the causes compare across
the assumption scans. Every threshold is a named constant stated in the claim's row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from gearbox_fmu.parameters import Parameters

REPRODUCED, DIFFERS, PARTLY, UNDECIDED = "reproduced", "differs", "partly", "undecided"
VERDICTS = (REPRODUCED, PARTLY, DIFFERS, UNDECIDED)

#: "obviously larger", "significantly larger", "higher", "stronger": the ratio we read them as
OBVIOUS = 1.5
#: "far greater": a larger ratio
FAR = 2.0
#: "can't be observed" / "dominates": no other peak above this share of the reference peak
NOT_OBSERVED = 0.10
#: "significant negative values": min Fm below −this × max Fm
NEGATIVE = 0.10
#: "almost always positive": Fm < 0 for less than this time fraction; "alternate": at least twice it
ALMOST = 0.05
#: a jump: f_m amplitudes of the up and down branches at the same ω differ by at least this ratio
JUMP = 1.5
#: the f_m response peak: within this distance of the paper's ω [rad/s]
PEAK_TOL = 15.0


@dataclass
class Data:
    """What the checks read: operating points, sweeps, and the signal choices (assumptions)."""

    cases: dict[str, xr.Dataset]
    sweeps: dict[str, xr.Dataset]
    spectrum_signal: str = "x1"  # operating-point spectra the text leaves open
    waterfall_signal: str = "x1"  # Fig. 7(a) spectra (the sweep keeps x1, theta_1, delta)


@dataclass
class Outcome:
    verdict: str
    measured: str
    values: dict = field(default_factory=dict)
    margin: float = float("nan")  # measured / required (≥ 1: the words are met)
    quantity: str = ""  # what the margin measures (the cause texts quote it)


class Missing(KeyError):
    """A study the check reads is not in the run."""


# ------------------------------------------------------------------ measurements
def params(ds: xr.Dataset) -> Parameters:
    vals = {k[6:]: ds.attrs[k] for k in ds.attrs if k.startswith("param.")}
    for n in ("z1", "z2"):
        if n in vals:
            vals[n] = int(vals[n])
    return Parameters(**vals)


def case(d: Data, name: str) -> xr.Dataset:
    if name not in d.cases:
        raise Missing(name)
    return d.cases[name]


def sweep(d: Data, name: str) -> xr.Dataset:
    if name not in d.sweeps:
        raise Missing(name)
    return d.sweeps[name]


def case_spectrum(ds: xr.Dataset, name: str = "x1"):
    from .analysis import amplitude_spectrum

    p = params(ds)
    t = ds.time.values
    unit = ds[name].attrs.get("units", "1")
    return amplitude_spectrum(
        ds[name].values, float(t[1] - t[0]), f_r=p.omega1 / (2 * math.pi), z1=p.z1, unit=unit, name=name
    )


def top_labels(ds: xr.Dataset, name: str = "x1", n: int = 6) -> list[tuple[str, float]]:
    """The n largest spectral peaks (label, amplitude), largest first (below 0.5 f_r excluded).

    Peaks that are no combination of f_r and f_m but lie within 1 % of an elastic natural
    frequency of the linearised model (mesh in contact) are named after that mode.
    """
    from gearbox_fmu.model import natural_frequencies

    sp = case_spectrum(ds, name)
    wn = natural_frequencies(params(ds))
    wn = wn[wn > 1.0]
    pk = [q for q in sp.peaks(n=3 * n, rel_height=1e-3) if q.f > 0.5 * sp.f_r]
    pk.sort(key=lambda q: -q.amplitude)
    out = []
    for q in pk[:n]:
        lab = q.label
        if not lab:
            w = 2 * math.pi * q.f
            near = wn[np.argmin(np.abs(wn - w))] if wn.size else np.inf
            lab = f"{q.f:.1f} Hz" + (f" (mode {near:.0f} rad/s)" if abs(near - w) < 0.01 * near else "")
        out.append((lab, q.amplitude))
    return out


def ptp(ds: xr.Dataset, name: str) -> float:
    x = ds[name].values
    return float(np.max(x) - np.min(x))


def cls(ds: xr.Dataset, key: str) -> str:
    return str(ds.attrs.get(f"class.{key}"))


def periodic(c: str) -> bool:
    return c.endswith("T") and c[:-1].isdigit()


def matches(ours: str, paper: str) -> bool:
    return periodic(ours) if paper == "nT" else ours == paper


def fmt_peaks(peaks: list[tuple[str, float]], unit: str) -> str:
    k, u = {"m": (1e6, "µm"), "rad": (1e3, "mrad"), "N": (1e-3, "kN")}.get(unit, (1.0, unit))
    return ", ".join(f"{lab} ({a * k:.3g} {u})" for lab, a in peaks)


def motion_text(ds: xr.Dataset) -> str:
    lle = ds.attrs.get("class.lle")
    lle_s = "not computed" if lle is None or not np.isfinite(lle) else f"{lle:.3g} 1/s"
    return (
        f"{cls(ds, 'motion')} (K = {ds.attrs.get('class.k01', float('nan')):.2f}, LLE = {lle_s}, "
        f"distinct Poincaré points {int(ds.attrs.get('class.n_clusters', -1))})"
    )


def impact_values(ds: xr.Dataset) -> tuple[float, float, float]:
    """δmax, δmin over every period after the transient, and b [m]."""
    p = params(ds)
    dmax = float(ds.attrs.get("class.delta_max", ds.delta.values.max()))
    dmin = float(ds.attrs.get("class.delta_min", ds.delta.values.min()))
    return dmax, dmin, p.b


def impact_text(ds: xr.Dataset) -> str:
    dmax, dmin, b = impact_values(ds)
    note = ""
    if cls(ds, "impact") == "II" and cls(ds, "contact") == "permanent contact":
        note = " — class II by the paper's definition, though the teeth never separate (δ > b throughout)"
    return (
        f"class {cls(ds, 'impact')} ({cls(ds, 'contact')}){note}: δmax = {dmax * 1e6:.1f} µm, "
        f"δmin = {dmin * 1e6:.1f} µm, b = {b * 1e6:.0f} µm"
    )


# ---------------------------------------------------------------- check builders
def ratio_check(num: tuple[str, str], den: tuple[str, str], k: float, label: str, unit: str):
    """Peak-to-peak of signal num[1] in case num[0] ≥ k × that of den[1] in case den[0]."""
    f = {"mrad": 1e3, "µm": 1e6, "kN": 1e-3}[unit]

    def check(d: Data) -> Outcome:
        a, b = ptp(case(d, num[0]), num[1]), ptp(case(d, den[0]), den[1])
        r = a / b if b > 0 else math.inf
        return Outcome(
            REPRODUCED if r >= k else DIFFERS,
            f"peak-to-peak {label}: {a * f:.3g} vs {b * f:.3g} {unit} (ratio {r:.2f})",
            {"ratio": r},
            r / k,
            f"the peak-to-peak ratio {label}",
        )

    return check


def impact_check(name: str, expected: str):
    """The paper's impact class (I/II/III) of one operating point."""

    def check(d: Data) -> Outcome:
        ds = case(d, name)
        dmax, dmin, b = impact_values(ds)
        got = cls(ds, "impact")
        # margin: how far δ reaches towards what the class needs (1 = at the boundary)
        need_back = expected == "III"
        m = (-dmin / b) if need_back else (dmax / b if dmin > -b else b / -dmin)
        return Outcome(
            REPRODUCED if got == expected else DIFFERS,
            impact_text(ds),
            {"impact": got, "delta_max": dmax, "delta_min": dmin},
            m,
            "−δmin / b (the back flank is reached at 1)" if need_back else "δmax / b with δmin > −b",
        )

    return check


def motion_check(name: str, want: str):
    """Motion of one operating point from its measured indicators: want 'periodic', 'nonperiodic'
    (quasi-periodic or chaotic) or 'regular' (not chaotic)."""

    def check(d: Data) -> Outcome:
        ds = case(d, name)
        c = cls(ds, "motion")
        vals = {"motion": c, "k01": float(ds.attrs.get("class.k01", np.nan))}
        if c == "undecided":
            return Outcome(UNDECIDED, motion_text(ds), vals, float("nan"), "the motion class")
        ok = {"periodic": periodic(c), "nonperiodic": not periodic(c), "regular": c != "chaotic"}[want]
        return Outcome(REPRODUCED if ok else DIFFERS, motion_text(ds), vals, 1.0 if ok else 0.0,
                       "the motion class")

    return check


def dominant_check(name: str, first: str, second: str | None = None, stated: str | None = None):
    """The largest spectral peak is ``first`` (and ``second``, when given, is present and smaller).

    ``stated``: the signal the paper names; otherwise the spectrum signal is an assumption.
    """

    def check(d: Data) -> Outcome:
        ds = case(d, name)
        sig = stated or d.spectrum_signal
        pk = top_labels(ds, sig, 8)
        labs = [lab for lab, _ in pk]
        amp = dict(reversed(pk))
        ok = bool(pk) and labs[0] == first and (second is None or second in labs)
        ref = amp.get(first, 0.0)
        other = max([a for lab, a in pk if lab != first], default=0.0)
        return Outcome(
            REPRODUCED if ok else DIFFERS,
            f"largest peaks of {sig}: {fmt_peaks(pk, ds[sig].attrs.get('units', '1'))}",
            {"top": labs[0] if labs else "", "signal": sig},
            ref / other if other > 0 else math.inf,
            f"the {first} peak over the largest other peak of {sig}",
        )

    return check
