"""The reproduction report: the paper's claims of sections 3.1-3.4, our measurements, verdicts.

Every verdict is computed here from the indicators of the runs (spectral peaks, motion and
impact classes, amplitudes, the up/down branches); nothing is hard-coded but the paper's
statements and the thresholds named in each check. Figures are saved as PNG and embedded
(base64) in one self-contained HTML file.
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from gearbox_fmu.parameters import RPM, Parameters

from .sweep_result import SweepResult

REPRODUCED, DIFFERS, PARTLY, UNDECIDED = "reproduced", "differs", "partly", "undecided"

#: the paper's ω ranges of each motion class (section 3.2, Fig. 7 text) [rad/s]
PAPER_RANGES_OMEGA = [
    (50, 100, "nT", "nT-periodic (ω ≤ 100)"),
    (100, 165, "chaotic", "continuous spectrum, 'transits to chaotic behaviors'"),
    (165, 330, "nT", "'different periodic motions'; f_m peak at 330 with jumps"),
    (330, 450, "chaotic", "continuous spectrum ('nT-periodic through chaotic motion bifurcation')"),
    (450, 535, "nT", "discrete spectrum, 0.5 f_m appears"),
    (535, 580, "chaotic", "continuous frequency components"),
    (580, 735, "quasi-periodic", "discrete components; 'reverts from chaotic to quasi-periodic'"),
    (735, 900, "quasi-periodic", "'chaotic motion is replaced by quasi-periodic motion'"),
]
#: section 3.3, Fig. 11 text [µm]
PAPER_RANGES_ER = [
    (10, 30, "quasi-periodic", "'there is only quasi-periodic motion' (e_r ≤ 30 µm)"),
    (30, 500, "chaotic", "'the chaotic behavior is clearly visible'"),
]
#: section 3.4, Fig. 15 text [N·m]
PAPER_RANGES_TDR = [
    (0, 105, "nT", "nT-periodic, only f_r and f_m"),
    (105, 395, "chaotic", "'the system begins to execute the chaotic behavior'"),
    (395, 405, "quasi-periodic", "'chaotic motion is replaced by quasi-periodic motion'"),
    (405, 630, "chaotic", "'the chaotic behavior can be seen'"),
    (630, 805, "nT", "'transits from chaotic to periodic motion'"),
    (805, 835, "quasi-periodic", "quasi-periodic"),
    (835, 900, "nT", "periodic"),
]


@dataclass
class Claim:
    section: str
    figure: str
    statement: str  # the paper's
    measured: str  # ours
    verdict: str
    why: str = ""


# ------------------------------------------------------------------ measurements
def _params(ds: xr.Dataset) -> Parameters:
    vals = {k[6:]: ds.attrs[k] for k in ds.attrs if k.startswith("param.")}
    for n in ("z1", "z2"):
        if n in vals:
            vals[n] = int(vals[n])
    return Parameters(**vals)


def case_spectrum(ds: xr.Dataset, name: str = "x1"):
    from .analysis import amplitude_spectrum

    p = _params(ds)
    t = ds.time.values
    unit = ds[name].attrs.get("units", "1")
    return amplitude_spectrum(
        ds[name].values, float(t[1] - t[0]), f_r=p.omega1 / (2 * math.pi), z1=p.z1, unit=unit, name=name
    )


def top_labels(ds: xr.Dataset, name: str = "x1", n: int = 6) -> list[tuple[str, float]]:
    """The n largest spectral peaks (label, amplitude), largest first (0 Hz excluded).

    Peaks that are no combination of f_r and f_m but lie within 1 % of an elastic natural
    frequency of the linearised model (mesh in contact) are named after that mode.
    """
    from gearbox_fmu.model import natural_frequencies

    sp = case_spectrum(ds, name)
    wn = natural_frequencies(_params(ds))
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


def _fmt_peaks(peaks: list[tuple[str, float]], unit_k: float = 1e6, unit: str = "µm") -> str:
    return ", ".join(f"{lab} ({a * unit_k:.3g} {unit})" for lab, a in peaks)


def _motion_text(ds: xr.Dataset) -> str:
    lle = ds.attrs.get("class.lle")
    lle_s = "not computed" if lle is None or not np.isfinite(lle) else f"{lle:.3g} 1/s"
    return (
        f"{cls(ds, 'motion')} (K = {ds.attrs.get('class.k01', float('nan')):.2f}, LLE = {lle_s}, "
        f"distinct Poincaré points {int(ds.attrs.get('class.n_clusters', -1))})"
    )


def _impact_text(ds: xr.Dataset) -> str:
    p = _params(ds)
    note = ""
    if cls(ds, "impact") == "II" and cls(ds, "contact") == "permanent contact":
        note = " — class II by the paper's definition, though the teeth never separate (δ > b throughout)"
    return (
        f"class {cls(ds, 'impact')} ({cls(ds, 'contact')}){note}: "
        f"δmax = {ds.delta.values.max() * 1e6:.1f} µm, "
        f"δmin = {ds.delta.values.min() * 1e6:.1f} µm, b = {p.b * 1e6:.0f} µm"
    )


IMPACT_WHY = (
    "the spec's consistent equations and the free rotation (drift-free start) change the "
    "response; the class is read from the extremes of δ over every period after the transient"
)


def _impact_claim(section: str, figure: str, paper: str, ds: xr.Dataset, expected: str) -> Claim:
    """A claim on the paper's impact class (I/II/III) of one run."""
    ok = cls(ds, "impact") == expected
    return Claim(section, figure, paper, _impact_text(ds), REPRODUCED if ok else DIFFERS,
                 "" if ok else IMPACT_WHY)


def _periodic(c: str) -> bool:
    return c.endswith("T") and c[:-1].isdigit()


def _mv(c: str, ok: bool, why: str = "") -> tuple[str, str]:
    """Verdict of a motion claim: undecided when the indicators could not decide."""
    if c == "undecided":
        return UNDECIDED, "too few Poincaré points for the 0-1 test and no LLE"
    return (REPRODUCED, "") if ok else (DIFFERS, why or "the measured indicators say otherwise")


def _match(ours: str, paper: str) -> bool:
    return _periodic(ours) if paper == "nT" else ours == paper


def case_claims(cases: dict[str, xr.Dataset]) -> list[Claim]:
    """Claims of Figs 3-6, 8-10, 12-14, each checked on our runs."""
    out: list[Claim] = []
    c5, c50 = cases.get("500rpm"), cases.get("5000rpm")
    if c5 is not None:
        a_d, a_1 = ptp(c5, "theta_d"), ptp(c5, "theta_1")
        out.append(
            Claim(
                "3.1",
                "Fig. 3(a)",
                "θd is obviously larger than θ1 at 500 r/min",
                f"peak-to-peak θd = {a_d * 1e3:.3g} mrad, θ1 = {a_1 * 1e3:.3g} mrad",
                REPRODUCED if a_d > a_1 else DIFFERS,
                "" if a_d > a_1 else "the free rotation carries θd and θ1 together",
            )
        )
        ax_, ay_ = ptp(c5, "x1"), ptp(c5, "y1")
        my = abs(float(np.mean(c5.y1.values)))
        mx = abs(float(np.mean(c5.x1.values)))
        ok = ay_ > 2 * ax_
        out.append(
            Claim(
                "3.1",
                "Fig. 3(b)",
                "the vibration amplitude in y is far greater than in x (gravity)",
                f"peak-to-peak x1 = {ax_ * 1e6:.3g} µm, y1 = {ay_ * 1e6:.3g} µm; mean |x1| = "
                f"{mx * 1e6:.3g} µm, |y1| = {my * 1e6:.3g} µm",
                REPRODUCED if ok else DIFFERS,
                ""
                if ok
                else "gravity shifts y1's mean (static sag), it does not enlarge the "
                "oscillation; check: 'far greater' taken as > 2x peak-to-peak",
            )
        )
        pk = top_labels(c5, "x1")
        ok = len(pk) >= 2 and pk[0][0] == "f_r" and pk[1][0] == "f_m"
        out.append(
            Claim(
                "3.2",
                "Fig. 4(b)",
                "x spectrum at 500 r/min: f_r largest, f_m second; no combination or multiple frequencies",
                f"largest peaks of x1: {_fmt_peaks(pk)}",
                REPRODUCED if ok else DIFFERS,
                "" if ok else "our spectrum's ranking differs",
            )
        )
        m = cls(c5, "motion")
        out.append(
            Claim(
                "3.2", "Fig. 4(c)", "regular motion at 500 r/min", _motion_text(c5), *_mv(m, m != "chaotic")
            )
        )
        out.append(_impact_claim("3.2", "Fig. 4(d)", "single-sided impact at 500 r/min (δmax > b, δmin > −b)",
                                 c5, "II"))
    if c5 is not None and c50 is not None:
        a5, a50 = ptp(c5, "x1"), ptp(c50, "x1")
        out.append(
            Claim(
                "3.2",
                "Fig. 5(a)",
                "the vibration amplitude is higher at 5000 r/min",
                f"peak-to-peak x1: {a5 * 1e6:.3g} µm (500 r/min), {a50 * 1e6:.3g} µm (5000 r/min)",
                REPRODUCED if a50 > a5 else DIFFERS,
            )
        )
    if c50 is not None:
        pk = top_labels(c50, "x1", 8)
        labs = [lab for lab, _ in pk]
        frac = [lab for lab in labs if lab in ("0.5f_m", "1.5f_m")]
        ok = "f_r" in labs[:3] and "f_m" in labs[:3]
        out.append(
            Claim(
                "3.2",
                "Fig. 5(b)",
                "peaks at 83.33 Hz (f_r) and 1666.67 Hz (f_m); 2f_m, 3f_m, "
                "1.5f_m±f_r, 2f_m±f_r and fractional 0.5f_m, 1.5f_m appear",
                f"largest peaks of x1: {_fmt_peaks(pk)}; fractional among them: {frac or 'none'}",
                (REPRODUCED if frac else PARTLY) if ok else DIFFERS,
                ""
                if ok and frac
                else "no fractional (0.5 f_m) component among our largest peaks: "
                "our motion at 5000 r/min is " + cls(c50, "motion"),
            )
        )
        m = cls(c50, "motion")
        out.append(
            Claim(
                "3.2",
                "Fig. 5(c)",
                "slightly irregular motion at 5000 r/min",
                _motion_text(c50),
                *_mv(m, not _periodic(m), "our Poincaré points repeat (periodic)"),
            )
        )
        out.append(_impact_claim("3.2", "Fig. 5(d)", "double-sided impact at 5000 r/min", c50, "III"))
    if c5 is not None and c50 is not None:
        f5, f50 = c5.Fm.values, c50.Fm.values
        ok = f50.min() < -0.1 * f50.max() and f50.min() < f5.min()
        out.append(
            Claim(
                "3.2",
                "Fig. 6",
                "the mesh force fluctuates more and has significant negative values at 5000 r/min",
                f"Fm range: [{f5.min() / 1e3:.3g}, {f5.max() / 1e3:.3g}] kN at 500 r/min, "
                f"[{f50.min() / 1e3:.3g}, {f50.max() / 1e3:.3g}] kN at 5000 r/min",
                REPRODUCED if ok else DIFFERS,
                "check: min Fm < −10 % of max Fm at 5000 r/min",
            )
        )
    e20, e80 = cases.get("er20"), cases.get("er80")
    if e20 is not None:
        pk = top_labels(e20, "x1")
        out.append(
            Claim(
                "3.3",
                "Fig. 8(b)",
                "e_r = 20 µm: f_r dominates the spectrum",
                f"largest peaks of x1: {_fmt_peaks(pk)}",
                REPRODUCED if pk and pk[0][0] == "f_r" else DIFFERS,
            )
        )
        out.append(_impact_claim("3.3", "Fig. 8(d)", "e_r = 20 µm: single-sided impact", e20, "II"))
    if e20 is not None and e80 is not None:
        a20, a80 = ptp(e20, "theta_1"), ptp(e80, "theta_1")
        out.append(
            Claim(
                "3.3",
                "Fig. 9(a)",
                "e_r = 80 µm: torsional vibration significantly larger than at 20 µm",
                f"peak-to-peak θ1: {a20 * 1e3:.3g} mrad (20 µm), {a80 * 1e3:.3g} mrad (80 µm)",
                REPRODUCED if a80 > 1.2 * a20 else DIFFERS,
                "check: > 1.2x",
            )
        )
    if e80 is not None:
        pk = top_labels(e80, "x1", 8)
        out.append(
            Claim(
                "3.3",
                "Fig. 9(b)",
                "e_r = 80 µm: f_r still dominant, with 2f_r..4f_r, 2f_m, f_m±f_r, "
                "2f_m±f_r and continuous components",
                f"largest peaks of x1: {_fmt_peaks(pk)}",
                REPRODUCED if pk and pk[0][0] == "f_r" else DIFFERS,
            )
        )
        m = cls(e80, "motion")
        out.append(
            Claim(
                "3.3",
                "Fig. 9(c)",
                "e_r = 80 µm: irregular motion",
                _motion_text(e80),
                *_mv(m, not _periodic(m)),
            )
        )
        out.append(_impact_claim("3.3", "Fig. 9(d)", "e_r = 80 µm: double-sided impact", e80, "III"))
    if e20 is not None and e80 is not None:
        n20, n80 = float(np.mean(e20.Fm.values < 0)), float(np.mean(e80.Fm.values < 0))
        ok = n20 < 0.05 and n80 > n20
        out.append(
            Claim(
                "3.3",
                "Fig. 10",
                "mesh force almost always positive at e_r = 20 µm; positive and negative alternate at 80 µm",
                f"time fraction with Fm < 0: {n20:.1%} (20 µm), {n80:.1%} (80 µm)",
                REPRODUCED if ok else DIFFERS,
                "check: < 5 % at 20 µm, more at 80",
            )
        )
    t1, t5 = cases.get("Tdr100"), cases.get("Tdr500")
    if t1 is not None:
        m = cls(t1, "motion")
        out.append(
            Claim(
                "3.4",
                "Fig. 12(a)",
                "T_dr = 100 N·m: periodic motion",
                _motion_text(t1),
                *_mv(m, _periodic(m)),
            )
        )
        pk = top_labels(t1, "x1")
        ok = bool(pk) and pk[0][0] == "f_m" and any(lab == "f_r" for lab, _ in pk)
        out.append(
            Claim(
                "3.4",
                "Fig. 12(b)",
                "T_dr = 100 N·m: f_m dominates, f_r smaller",
                f"largest peaks of x1: {_fmt_peaks(pk)}",
                REPRODUCED if ok else DIFFERS,
            )
        )
        out.append(_impact_claim("3.4", "Fig. 12(d)", "T_dr = 100 N·m: single-sided impact", t1, "II"))
    if t5 is not None:
        m = cls(t5, "motion")
        out.append(
            Claim(
                "3.4",
                "Fig. 13(a, c)",
                "T_dr = 500 N·m: nonperiodic, highly disordered",
                _motion_text(t5),
                *_mv(m, not _periodic(m)),
            )
        )
        pk = top_labels(t5, "x1")
        out.append(
            Claim(
                "3.4",
                "Fig. 13(b)",
                "T_dr = 500 N·m: f_r dominates, f_m smaller",
                f"largest peaks of x1: {_fmt_peaks(pk)}",
                REPRODUCED if pk and pk[0][0] == "f_r" else DIFFERS,
            )
        )
        out.append(_impact_claim("3.4", "Fig. 13(d)", "T_dr = 500 N·m: double-sided impact", t5, "III"))
    if t1 is not None and t5 is not None:
        s1, s5 = float(np.std(t1.Fm.values)), float(np.std(t5.Fm.values))
        out.append(
            Claim(
                "3.4",
                "Fig. 14",
                "stronger mesh-force vibration at T_dr = 500 N·m; single-sided impact turns double-sided",
                f"std Fm: {s1 / 1e3:.3g} kN (100), {s5 / 1e3:.3g} kN (500); "
                f"impact {cls(t1, 'impact')} → {cls(t5, 'impact')}",
                REPRODUCED
                if s5 > s1 and (cls(t1, "impact"), cls(t5, "impact")) == ("II", "III")
                else (PARTLY if s5 > s1 else DIFFERS),
            )
        )
    return out


def range_table(res: SweepResult, ranges, factor: float) -> list[dict]:
    """Per paper range: our classes (both branches) and the share that matches the paper's."""
    ds = res.ds
    v = res.values * factor
    rows = []
    for lo, hi, paper, note in ranges:
        sel = (v >= lo - 1e-9) & (v <= hi + 1e-9)
        if not np.any(sel):
            rows.append(
                {
                    "range": f"{lo:g}-{hi:g}",
                    "paper": paper,
                    "note": note,
                    "ours": "no points",
                    "share": float("nan"),
                    "n": 0,
                }
            )
            continue
        cl = ds.motion.values[:, sel].ravel()
        u, c = np.unique(cl, return_counts=True)
        order = np.argsort(-c)
        ours = ", ".join(f"{u[i]} {c[i] / cl.size:.0%}" for i in order[:4])
        share = float(np.mean([_match(x, paper) for x in cl]))
        rows.append(
            {
                "range": f"{lo:g}-{hi:g}",
                "paper": paper,
                "note": note,
                "ours": ours,
                "share": share,
                "n": int(cl.size),
            }
        )
    return rows


def our_ranges(res: SweepResult, factor: float, branch: str = "up") -> list[tuple[float, float, str]]:
    """Contiguous ranges of one motion family (nT / quasi-periodic / chaotic) along a branch."""
    v = res.values * factor
    c = ["nT" if _periodic(x) else x for x in res.branch(branch).motion.values]
    out = []
    start = 0
    for i in range(1, len(c) + 1):
        if i == len(c) or c[i] != c[start]:
            out.append((v[start], v[i - 1], c[start]))
            start = i
    return out


def sweep_claims(sweeps: dict[str, SweepResult]) -> tuple[list[Claim], dict[str, list[dict]]]:
    claims: list[Claim] = []
    tables: dict[str, list[dict]] = {}
    spec = {
        "fig7": (PAPER_RANGES_OMEGA, 1.0, "3.2", "ω [rad/s]"),
        "fig11": (PAPER_RANGES_ER, 1e6, "3.3", "e_r [µm]"),
        "fig15": (PAPER_RANGES_TDR, 1.0, "3.4", "T_dr [N·m]"),
    }
    for key, res in sweeps.items():
        ds = res.ds
        ranges, factor, sec, lab = spec[key]
        rows = range_table(res, ranges, factor)
        tables[key] = rows
        good = [r for r in rows if r["n"]]
        n_ok = sum(r["share"] >= 0.5 for r in good)
        verdict = REPRODUCED if good and n_ok == len(good) else (PARTLY if n_ok else DIFFERS)
        claims.append(
            Claim(
                sec,
                f"Fig. {key[3:]}(b)",
                f"motion classes over {lab}: see the range table",
                f"{n_ok} of {len(good)} paper ranges have a majority of matching points",
                verdict,
                "classes from Poincaré clustering, 0-1 test and LLE (not from the look "
                "of a plot); the spec's corrected equations and the drift-free free rotation",
            )
        )
        # jumps / coexisting branches
        m = ds.poincare.sel(var="x1").mean("k")
        diff = np.abs(m.sel(branch="up") - m.sel(branch="down")).values
        scale = float(np.nanmax(np.abs(ds.poincare.sel(var="x1").values))) or 1.0
        cls_diff = ds.motion.sel(branch="up").values != ds.motion.sel(branch="down").values
        n_co = int(np.sum((diff > 0.05 * scale) | cls_diff))
        if key == "fig7":
            A = ds.A_x1.sel(order=ds.order.values[np.argmin(np.abs(ds.order.values - 20))]).max("branch")
            w_pk = float(res.values[int(np.argmax(A.values))])
            ok = abs(w_pk - 330) <= 30
            claims.append(
                Claim(
                    sec,
                    "Fig. 7(a)",
                    "the mesh-frequency component of the response peaks at ω = 330 rad/s "
                    "(the mode z1 ω1 ≈ 6554.5 rad/s)",
                    f"largest f_m amplitude of x1 at ω = {w_pk:g} rad/s",
                    REPRODUCED if ok else DIFFERS,
                    "check: within ±30 rad/s",
                )
            )
            claims.append(
                Claim(
                    sec,
                    "Fig. 7(a)",
                    "the mesh frequency shows strong jump discontinuities",
                    f"{n_co} of {len(res.values)} speeds differ between the up and down branches "
                    f"(class, or mean Poincaré x1 by > 5 % of its range)",
                    REPRODUCED if n_co > 0 else DIFFERS,
                    "coexisting branches show as up/down differences",
                )
            )
        for r in rows:
            r["coexisting"] = n_co
        imp = ds.impact.values
        seen = {c: float(np.mean(imp == c)) for c in ("I", "II", "III")}
        seen_s = ", ".join(f"{c} {f:.0%}" for c, f in seen.items())
        if key == "fig7":
            ok = seen["II"] > 0 and seen["III"] > 0
            claims.append(
                Claim(
                    sec,
                    "Fig. 7 / concl. (2)",
                    "over the speed range the system shows single-sided and "
                    "double-sided impacts (and separation)",
                    f"impact classes of the sweep points: {seen_s}",
                    REPRODUCED if ok else DIFFERS,
                )
            )
        if key == "fig15":
            v = res.values
            first = {
                c: (float(v[np.any(imp == c, axis=0)].min()) if np.any(imp == c) else None)
                for c in ("I", "II", "III")
            }
            present = [c for c in ("I", "II", "III") if first[c] is not None]
            ordered = all(first[a] <= first[b] for a, b in zip(present, present[1:], strict=False))
            ok = len(present) == 3 and ordered
            claims.append(
                Claim(
                    sec,
                    "Fig. 15 / concl. (4)",
                    "with increasing T_dr: no impact, then single-sided, then double-sided impact",
                    f"impact classes: {seen_s}; first T_dr of each: "
                    + ", ".join(f"{c} {first[c]:g}" for c in present),
                    REPRODUCED if ok else (PARTLY if ordered and len(present) > 1 else DIFFERS),
                )
            )
    return claims, tables


# --------------------------------------------------------------------- figures
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def case_figures(cases: dict[str, xr.Dataset]) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plots

    figs: dict[str, bytes] = {}
    c5 = cases.get("500rpm")
    if c5 is not None:
        p = _params(c5)
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
        n = int(round(3 * p.T / float(c5.time[1] - c5.time[0])))
        t = c5.time.values[:n]
        ax[0].plot(t, c5.theta_d.values[:n] * 1e3, label="θd")
        ax[0].plot(t, c5.theta_1.values[:n] * 1e3, label="θ1")
        ax[0].set_xlabel("time t [s]")
        ax[0].set_ylabel("rotation deviation [mrad]")
        ax[0].legend()
        ax[1].plot(t, c5.x1.values[:n] * 1e6, label="x1")
        ax[1].plot(t, c5.y1.values[:n] * 1e6, label="y1")
        ax[1].set_xlabel("time t [s]")
        ax[1].set_ylabel("displacement [µm]")
        ax[1].legend()
        fig.suptitle("Fig. 3: waveforms at 500 r/min (FMU)")
        figs["fig3"] = _png(fig)
    titles = {
        "500rpm": "Fig. 4: 500 r/min",
        "5000rpm": "Fig. 5: 5000 r/min",
        "er20": "Fig. 8: e_r = 20 µm",
        "er80": "Fig. 9: e_r = 80 µm",
        "Tdr100": "Fig. 12: T_dr = 100 N·m",
        "Tdr500": "Fig. 13: T_dr = 500 N·m",
    }
    for name, title in titles.items():
        ds = cases.get(name)
        if ds is None:
            continue
        p = _params(ds)
        fig, ax = plt.subplots(2, 2, figsize=(11, 7))
        t = ds.time.values
        n = min(len(t), int(round(4 * p.T / float(t[1] - t[0]))))
        ax[0, 0].plot(t[:n], ds.x1.values[:n] * 1e6, lw=0.7)
        ax[0, 0].set_xlabel("time t [s]")
        ax[0, 0].set_ylabel("x1 [µm]")
        plots.spectrum(
            case_spectrum(ds, "x1"), ax=ax[0, 1], f_max=3.2 * p.z1 * p.omega1 / (2 * math.pi), log=True
        )
        plots.phase_portrait(
            t, ds.x1.values, ds.x1_dot.values, ax=ax[1, 0], name="x1", T=p.T, t_transient=t[0]
        )
        plots.delta_band(t[:n], ds.delta.values[:n], p.b, ax=ax[1, 1])
        fig.suptitle(
            f"{title} — waveform, spectrum, phase portrait, δ (FMU); motion {cls(ds, 'motion')}, "
            f"impact {cls(ds, 'impact')}"
        )
        fig.tight_layout()
        figs[title.split(":")[0].replace(". ", "").lower()] = _png(fig)
    for key, (a, b, lab) in {
        "fig6": ("500rpm", "5000rpm", ("500 r/min", "5000 r/min")),
        "fig10": ("er20", "er80", ("e_r = 20 µm", "e_r = 80 µm")),
        "fig14": ("Tdr100", "Tdr500", ("T_dr = 100 N·m", "T_dr = 500 N·m")),
    }.items():
        if a in cases and b in cases:
            fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
            for k, nm in enumerate((a, b)):
                ds = cases[nm]
                p = _params(ds)
                t = ds.time.values
                n = min(len(t), int(round(4 * p.T / float(t[1] - t[0]))))
                plots.mesh_force(t[:n], ds.Fm.values[:n], ax=ax[k])
                ax[k].set_title(lab[k])
            fig.suptitle(f"Fig. {key[3:]}: mesh force (FMU)")
            fig.tight_layout()
            figs[key] = _png(fig)
    return figs


def sweep_figures(sweeps: dict[str, SweepResult]) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plots

    figs = {}
    labels = {"fig7": ("ω", "rad/s", 1.0), "fig11": ("e_r", "µm", 1e6), "fig15": ("T_dr", "N·m", 1.0)}
    for key, res in sweeps.items():
        name, unit, factor = labels[key]
        fig, ax = plt.subplots(2, 2, figsize=(12, 9))
        for j, br in enumerate(("up", "down")):
            wf = res.waterfall(br, "x1", "order" if key == "fig7" else "Hz", name, unit, factor)
            f_max = 3 * 20 + 2  # orders: to 3 f_m (z1 = 20), the paper's range
            f_max = f_max if key == "fig7" else f_max * np.nanmean(wf.f_r)
            plots.waterfall(wf, ax=ax[0, j], x="Hz", f_max=f_max)
            if key == "fig7":
                ax[0, j].set_ylabel("frequency f / f_r [1]")
            ax[0, j].set_title(f"{br} sweep: spectrum of x1")
            bif = res.bifurcation(br, "x1", name, unit, factor)
            P = np.array(bif.values, float)
            plots.bifurcation_diagram(bif, ax=ax[1, j])
            y = P[np.isfinite(P)] * 1e6  # µm, as displayed
            lo, hi = np.percentile(y, [1, 99]) if y.size else (0.0, 1.0)
            pad = 0.2 * (hi - lo) + 1e-9
            clipped = y.size and (y.min() < lo - pad or y.max() > hi + pad)
            if clipped:
                ax[1, j].set_ylim(lo - pad, hi + pad)
            ax[1, j].set_title(
                f"{br}: bifurcation, x1 at t = kT"
                + ("\n(axis clipped to 1-99 % of the points)" if clipped else ""), fontsize=10
            )
        fig.suptitle(
            f"Fig. {key[3:]}: waterfall and bifurcation diagram over {name} (FMU, up/down continuation)"
        )
        fig.tight_layout()
        figs[key] = _png(fig)
    return figs


# ------------------------------------------------------------------------ HTML
_CSS = """body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em;line-height:1.4}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;vertical-align:top}
th{background:#eee}.undecided{background:#e8e8f8}.reproduced{background:#d8f5d8}.differs{background:#f8d8d8}.partly{background:#f8f0c8}
img{max-width:100%}code{background:#f4f4f4}"""


def _table(rows: list[list[str]], head: list[str], classes: list[str] | None = None) -> str:
    h = "".join(f"<th>{html.escape(x)}</th>" for x in head)
    body = []
    for i, r in enumerate(rows):
        c = f' class="{classes[i]}"' if classes else ""
        body.append(f"<tr{c}>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>")
    return f"<table><tr>{h}</tr>{''.join(body)}</table>"


def write_report(cases: dict[str, xr.Dataset], sweeps: dict[str, SweepResult], meta: dict, out: Path) -> Path:
    """Figures (PNG files and embedded), claims with verdicts, range tables: ``out/report.html``."""
    out = Path(out)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    claims = case_claims(cases)
    sc, tables = sweep_claims(sweeps)
    claims += sc
    claims.sort(key=lambda c: c.section)
    figs = {**case_figures(cases), **sweep_figures(sweeps)}
    for k, png in figs.items():
        (figdir / f"{k}.png").write_bytes(png)
    parts = [
        "<html><head><meta charset='utf-8'><title>SGRBS reproduction</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Reproduction of the SGRBS paper's parametric studies (section 3)</h1>",
        f"<p>Mode <b>{html.escape(meta.get('mode', '?'))}</b>, "
        f"back end <b>{html.escape(meta.get('backend', '?'))}"
        "</b> (the gearbox FMU driven by harmonic torque sources through the co-simulation master), "
        f"{meta.get('workers', '?')} worker process(es). Wall times [s]: "
        + ", ".join(f"{k} {v:.1f}" for k, v in meta.get("timings", {}).items())
        + "</p>",
    ]
    cs, ss = meta.get("case_settings", {}), meta.get("sweep_settings", {})
    parts.append(
        "<h2>Method</h2><ul>"
        f"<li>Operating points start at the spec's static equilibrium with the drift-free rigid-body speed "
        f"(the FMU's Tdr/Tgr/φd/φg parameters set to the sources' values), run {cs.get('t_transient')} s of "
        f"transient, then {cs.get('n_poincare')} forcing periods T (Poincaré section at every kT); the last "
        f"{cs.get('n_window')} periods are sampled {cs.get('samples_per_T')} times per T.</li>"
        f"<li>Sweeps run up and down; each point starts from the previous point's state at a multiple of T "
        f"(init_mode 1, x0_* = that state, rigid-body speed moved to the new drift-free value). Each branch "
        f"is split into {meta.get('n_chunks')} chunks run in parallel worker processes ('spawn'); a chunk's "
        f"first point starts at equilibrium after {ss.get('t_transient')} s, the others after "
        f"{ss.get('t_transient_cont')} s; {ss.get('n_poincare')} Poincaré points per point"
        + (
            " (quick mode: shorter transients than the ≥ 3 s of the full run)"
            if meta.get("mode") != "full"
            else ""
        )
        + ".</li>"
        "<li>The harmonic torque sources pass their whole signal (mean, amplitude, frequency, phase) to "
        "the FMU's torque inputs, so the communication step does not change the trajectory: each point "
        f"is one run with the transient as one step, the Poincaré periods at T/{ss.get('steps_per_T')} "
        f"and the last {ss.get('n_window')} periods at T/{ss.get('samples_per_T')} (spectra, waveforms); "
        f"internal step ≤ {ss.get('h_max')} s.</li>"
        "<li>Motion class: Poincaré observables free of the free rotation (δ, bearing motions, "
        f"shaft twists); nT when they repeat with a period n ≤ 32 within {ss.get('tol')} × the attractor "
        "size; otherwise the "
        "0-1 test K on δ at the sections and, where computed, the largest Lyapunov exponent (LLE) of the "
        f"library's period map ({ss.get('lle_periods')} periods at sweep points, {cs.get('lle_periods')} at "
        "single points; the LLE decides when they disagree). Impact: the paper's I/II/III and the contact "
        "reading, from the FMU's δ extremes over every period after the transient (delta_max, "
        "delta_min: between the samples too).</li>"
        "<li>The model is the spec's (shared/spec/model.md): the paper's typos and sign inconsistency "
        "corrected, which changes responses; so do the free rotation's initial speed and the classification "
        "method. θ1 contains the free rotation, so bifurcation diagrams use x1.</li></ul>"
    )
    counts = {v: sum(c.verdict == v for c in claims) for v in (REPRODUCED, PARTLY, DIFFERS, UNDECIDED)}
    parts.append(
        f"<h2>Claims and verdicts</h2><p>{counts[REPRODUCED]} reproduced, {counts[PARTLY]} partly, "
        f"{counts[DIFFERS]} differ, {counts[UNDECIDED]} undecided (of {len(claims)}).</p>"
    )
    parts.append(
        _table(
            [[c.section, c.figure, c.statement, c.measured, c.verdict, c.why] for c in claims],
            ["section", "figure", "paper", "measured (ours)", "verdict", "why / check"],
            [c.verdict for c in claims],
        )
    )
    names = {"fig7": ("ω [rad/s]", 1.0), "fig11": ("e_r [µm]", 1e6), "fig15": ("T_dr [N·m]", 1.0)}
    for key, rows in tables.items():
        lab, factor = names[key]
        parts.append(f"<h3>Fig. {key[3:]}: motion classes over {lab}, paper beside ours (both branches)</h3>")
        parts.append(
            _table(
                [
                    [
                        r["range"],
                        r["paper"],
                        r["note"],
                        r["ours"],
                        f"{r['share']:.0%}" if r["n"] else "-",
                        r["n"],
                    ]
                    for r in rows
                ],
                ["paper range", "paper class", "paper's words", "our classes", "matching", "points"],
                [REPRODUCED if r["n"] and r["share"] >= 0.5 else DIFFERS for r in rows],
            )
        )
        n_co = rows[0].get("coexisting", 0) if rows else 0
        parts.append(
            f"<p>Up and down branches differ (class, or mean Poincaré x1 by > 5 % of its range) at "
            f"{n_co} of {len(sweeps[key].values)} values.</p>"
        )
        ours = our_ranges(sweeps[key], factor)
        parts.append(
            "<p>Our ranges (up branch): " + "; ".join(f"{a:g}-{b:g}: {c}" for a, b, c in ours) + "</p>"
        )
    parts.append("<h2>Figures</h2>")
    for k in sorted(figs, key=lambda s: int("".join(ch for ch in s if ch.isdigit()) or 0)):
        b64 = base64.b64encode(figs[k]).decode()
        parts.append(f"<h3>{html.escape(k)}</h3><img src='data:image/png;base64,{b64}' alt='{k}'>")
    parts.append(
        "<h2>Data</h2><p>netCDF-4 files (xarray) in <code>data/</code>: one per operating point "
        "(window signals, Poincaré samples, classes in the attributes) and one per sweep (Poincaré samples, "
        "order spectra, classes and indicators per branch and value).</p></body></html>"
    )
    path = out / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


_ = RPM
