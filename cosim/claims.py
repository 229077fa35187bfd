"""The paper's claims of section 3 (Figs 3-15) as data: one record per claim.

Each :class:`Claim` names the figure, quotes the paper, says which study it reads (operating
points ``case:...`` or sweeps ``sweep:...``), which open conditions (:mod:`cosim.assumptions`)
change it, its check (:mod:`cosim.checks`) and the threshold in words. :func:`evaluate` runs
every check on a run's Datasets; the causes of what differs are computed in :mod:`cosim.causes`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import checks as ck
from .checks import DIFFERS, PARTLY, REPRODUCED, UNDECIDED, Data, Outcome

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
#: sweep name -> (paper ranges, SI -> shown factor, section, axis label)
SWEEP_RANGES = {
    "fig7": (PAPER_RANGES_OMEGA, 1.0, "3.2", "ω [rad/s]"),
    "fig11": (PAPER_RANGES_ER, 1e6, "3.3", "e_r [µm]"),
    "fig15": (PAPER_RANGES_TDR, 1.0, "3.4", "T_dr [N·m]"),
}


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and how we check it."""

    id: str
    section: str
    figure: str
    statement: str  # the paper's words (quoted or closely paraphrased)
    study: str  # what it reads: "case:500rpm", "case:500rpm+5000rpm", "sweep:fig7"
    check: Callable[[Data], Outcome]
    threshold: str  # the check in words, thresholds included
    assumptions: tuple[str, ...] = ()  # open conditions that change it (cosim.assumptions)


@dataclass
class Row:
    """A claim's evaluation on one run."""

    claim: Claim
    outcome: Outcome
    cause: str = ""

    @property
    def verdict(self) -> str:
        return self.outcome.verdict


# ------------------------------------------------------------ composite checks
def _fig4b(d: Data) -> Outcome:
    ds = ck.case(d, "500rpm")
    pk = ck.top_labels(ds, "x1", 8)
    labs = [lab for lab, _ in pk]
    a_fm = dict(pk).get("f_m", 0.0)
    others = [a for lab, a in pk[2:]]
    rest = max(others, default=0.0) / a_fm if a_fm else np.inf
    ok = labs[:2] == ["f_r", "f_m"] and rest < ck.NOT_OBSERVED
    return Outcome(REPRODUCED if ok else DIFFERS,
                   f"largest peaks of x1: {ck.fmt_peaks(pk, 'm')}; third largest / f_m = {rest:.2f}",
                   {"top2": "+".join(labs[:2]), "rest_over_fm": rest},
                   (ck.NOT_OBSERVED / rest if rest > 0 else np.inf) if labs[:2] == ["f_r", "f_m"] else 0.0,
                   "the 10 % bound over the third peak / f_m (ranking f_r, f_m required)")


def _fig5b(d: Data) -> Outcome:
    ds = ck.case(d, "5000rpm")
    sig = d.spectrum_signal
    pk = ck.top_labels(ds, sig, 12)
    labs = [lab for lab, _ in pk]
    a_max = pk[0][1] if pk else 0.0
    frac = [lab for lab, a in pk if lab in ("0.5f_m", "1.5f_m") and a >= 0.01 * a_max]
    main = "f_r" in labs[:3] and "f_m" in labs[:3]
    v = (REPRODUCED if frac else PARTLY) if main else DIFFERS
    return Outcome(v, f"largest peaks of {sig}: {ck.fmt_peaks(pk, ds[sig].attrs.get('units', '1'))}; "
                   f"fractional ≥ 1 % of the largest: {', '.join(frac) or 'none'}",
                   {"fractional": ",".join(frac), "main": main, "signal": sig},
                   float(len(frac) > 0) + float(main), "f_r, f_m among the 3 largest + a fractional peak")


def _fig6(d: Data) -> Outcome:
    f5, f50 = ck.case(d, "500rpm").Fm.values, ck.case(d, "5000rpm").Fm.values
    r = float(np.std(f50) / np.std(f5))
    neg = -float(f50.min()) / float(f50.max())
    ok = r >= ck.OBVIOUS and neg >= ck.NEGATIVE
    return Outcome(REPRODUCED if ok else DIFFERS,
                   f"Fm range [{f5.min() / 1e3:.3g}, {f5.max() / 1e3:.3g}] kN at 500 r/min, "
                   f"[{f50.min() / 1e3:.3g}, {f50.max() / 1e3:.3g}] kN at 5000; std ratio {r:.2f}; "
                   f"−min/max at 5000 = {neg:.2f}",
                   {"std_ratio": r, "neg": neg}, min(r / ck.OBVIOUS, neg / ck.NEGATIVE),
                   "min(std ratio / 1.5, −min/max / 0.1)")


def _fig9b(d: Data) -> Outcome:
    ds = ck.case(d, "er80")
    sig = d.spectrum_signal
    pk = ck.top_labels(ds, sig, 12)
    labs = [lab for lab, _ in pk]
    listed = ("2f_r", "3f_r", "4f_r", "2f_m", "f_m+f_r", "f_m-f_r", "2f_m+f_r", "2f_m-f_r")
    seen = [x for x in listed if x in labs]
    top = bool(labs) and labs[0] == "f_r"
    v = (REPRODUCED if len(seen) >= 4 else PARTLY) if top else DIFFERS
    return Outcome(v, f"largest peaks of {sig}: {ck.fmt_peaks(pk, ds[sig].attrs.get('units', '1'))}; "
                   f"of the listed components among the 12 largest: {', '.join(seen) or 'none'}",
                   {"top": labs[0] if labs else "", "listed": len(seen), "signal": sig},
                   float(top) * (1 + len(seen)) / 5.0, "f_r largest and ≥ 4 of the 8 listed components")


def _fig10(d: Data) -> Outcome:
    n20 = float(np.mean(ck.case(d, "er20").Fm.values < 0))
    n80 = float(np.mean(ck.case(d, "er80").Fm.values < 0))
    ok = n20 < ck.ALMOST and n80 >= 2 * ck.ALMOST
    return Outcome(REPRODUCED if ok else DIFFERS,
                   f"time fraction with Fm < 0: {n20:.1%} (20 µm), {n80:.1%} (80 µm)",
                   {"neg20": n20, "neg80": n80},
                   min(ck.ALMOST / n20 if n20 > 0 else np.inf, n80 / (2 * ck.ALMOST)),
                   "min(5 % / negative share at 20 µm, negative share at 80 µm / 10 %)")


def _fig14(d: Data) -> Outcome:
    t1, t5 = ck.case(d, "Tdr100"), ck.case(d, "Tdr500")
    r = float(np.std(t5.Fm.values) / np.std(t1.Fm.values))
    imp = (ck.cls(t1, "impact"), ck.cls(t5, "impact"))
    ok_r, ok_i = r >= ck.OBVIOUS, imp == ("II", "III")
    v = REPRODUCED if ok_r and ok_i else (PARTLY if ok_r or ok_i else DIFFERS)
    return Outcome(v, f"std Fm ratio (500 / 100 N·m) {r:.2f}; impact {imp[0]} → {imp[1]}",
                   {"std_ratio": r, "impacts": "→".join(imp)}, r / ck.OBVIOUS, "the std ratio of Fm over 1.5")


def range_table(ds, ranges, factor: float) -> list[dict]:
    """Per paper range: our classes (both branches) and the share that matches the paper's."""
    v = ds.value.values * factor
    rows = []
    for lo, hi, paper, note in ranges:
        sel = (v >= lo - 1e-9) & (v <= hi + 1e-9)
        row = {"range": f"{lo:g}-{hi:g}", "paper": paper, "note": note, "ours": "no points",
               "share": float("nan"), "n": 0}
        if np.any(sel):
            cl = ds.motion.values[:, sel].ravel()
            u, c = np.unique(cl, return_counts=True)
            order = np.argsort(-c)
            row.update(ours=", ".join(f"{u[i]} {c[i] / cl.size:.0%}" for i in order[:4]),
                       share=float(np.mean([ck.matches(x, paper) for x in cl])), n=int(cl.size))
        rows.append(row)
    return rows


def _ranges(key: str):
    def check(d: Data) -> Outcome:
        ranges, factor, _, _ = SWEEP_RANGES[key]
        rows = [r for r in range_table(ck.sweep(d, key), ranges, factor) if r["n"]]
        n_ok = sum(r["share"] >= 0.5 for r in rows)
        v = REPRODUCED if rows and n_ok == len(rows) else (PARTLY if n_ok else DIFFERS)
        return Outcome(v, f"{n_ok} of {len(rows)} paper ranges have a majority of matching points "
                       "(both branches; range table below)",
                       {"ranges_ok": n_ok, "ranges": len(rows)}, n_ok / max(len(rows), 1),
                       "the share of the paper's ranges with a matching majority")

    return check


def fm_amplitude(ds, signal: str = "x1"):
    """The f_m (order z1) amplitude of ``signal`` on both branches: (ω values, up, down)."""
    z1 = int(ds.attrs.get("param.z1", 20))
    o = ds.order.values
    A = ds["A_" + signal].sel(order=o[int(np.argmin(np.abs(o - z1)))])
    return ds.value.values, A.sel(branch="up").values, A.sel(branch="down").values


def _fig7_peak(d: Data) -> Outcome:
    ds = ck.sweep(d, "fig7")
    sig = d.waterfall_signal
    w, up, down = fm_amplitude(ds, sig)
    A = np.fmax(up, down)
    w_pk = float(w[int(np.nanargmax(A))])
    ok = abs(w_pk - 330.0) <= ck.PEAK_TOL
    return Outcome(REPRODUCED if ok else DIFFERS,
                   f"largest f_m amplitude of {sig} (either branch) at ω = {w_pk:g} rad/s",
                   {"omega_peak": w_pk, "signal": sig}, ck.PEAK_TOL / max(abs(w_pk - 330.0), 1e-9),
                   "±15 rad/s over the distance of our peak from 330 rad/s")


def _fig7_jump(d: Data) -> Outcome:
    ds = ck.sweep(d, "fig7")
    sig = d.waterfall_signal
    w, up, down = fm_amplitude(ds, sig)
    mu, md = ds.motion.sel(branch="up").values, ds.motion.sel(branch="down").values
    per = np.array([ck.periodic(a) and ck.periodic(b) for a, b in zip(mu, md, strict=True)])
    r = np.fmax(up, down) / np.fmin(up, down)
    sel = per & (w >= 165 - 1e-9) & (w <= 330 + 1e-9)
    jumps = w[sel & (r >= ck.JUMP)]
    r_max = float(np.nanmax(r[sel])) if np.any(sel) else float("nan")
    anywhere = w[per & (r >= ck.JUMP)]
    return Outcome(REPRODUCED if jumps.size else DIFFERS,
                   f"f_m amplitude of {sig}, up vs down, both branches periodic, 165-330 rad/s: "
                   f"largest ratio {r_max:.2f} ({int(sel.sum())} such speeds); ratio ≥ {ck.JUMP} at "
                   f"{', '.join(f'{x:g}' for x in jumps) or 'none'} (anywhere: {anywhere.size} speeds)",
                   {"jumps": int(jumps.size), "ratio_max": r_max, "signal": sig}, r_max / ck.JUMP,
                   "the largest up/down ratio of the f_m amplitude (both periodic, 165-330) over 1.5")


def _fig7_impacts(d: Data) -> Outcome:
    imp = ck.sweep(d, "fig7").impact.values
    seen = {c: float(np.mean(imp == c)) for c in ("I", "II", "III")}
    ok = seen["II"] > 0 and seen["III"] > 0
    return Outcome(REPRODUCED if ok else DIFFERS,
                   "impact classes of the sweep points: "
                   + ", ".join(f"{c} {f:.0%}" for c, f in seen.items()),
                   {f"share_{c}": f for c, f in seen.items()}, float(ok), "II and III both present")


def _fig15_order(d: Data) -> Outcome:
    ds = ck.sweep(d, "fig15")
    imp, v = ds.impact.values, ds.value.values
    first = {c: float(v[np.any(imp == c, axis=0)].min()) for c in ("I", "II", "III") if np.any(imp == c)}
    present = [c for c in ("I", "II", "III") if c in first]
    ordered = all(first[a] <= first[b] for a, b in zip(present, present[1:], strict=False))
    ok = len(present) == 3 and ordered
    return Outcome(REPRODUCED if ok else (PARTLY if ordered and len(present) > 1 else DIFFERS),
                   "first T_dr of each impact class: " + ", ".join(f"{c} {first[c]:g}" for c in present),
                   {"present": "".join(present), "ordered": ordered}, len(present) / 3 * float(ordered),
                   "the share of I, II, III present in that order")


S, W, ER, T0 = ("spectrum_signal",), ("waterfall_signal",), ("er_speed",), ("transient", "initial_state")
_R = f"ratio ≥ {ck.OBVIOUS}"
CLAIMS: tuple[Claim, ...] = (
    Claim("fig3a", "3.1", "Fig. 3(a)", "θd is obviously larger than that of θ1 (500 r/min)", "case:500rpm",
          ck.ratio_check(("500rpm", "theta_d"), ("500rpm", "theta_1"), ck.OBVIOUS, "θd / θ1", "mrad"),
          f"'obviously larger': peak-to-peak {_R}", T0),
    Claim("fig3b", "3.1", "Fig. 3(b)", "the vibration amplitude in y direction is far greater than in x",
          "case:500rpm", ck.ratio_check(("500rpm", "y1"), ("500rpm", "x1"), ck.FAR, "y1 / x1", "µm"),
          f"'far greater': peak-to-peak ratio ≥ {ck.FAR}", T0),
    Claim("fig4b", "3.2", "Fig. 4(b)", "x spectrum at 500 r/min: f_m second largest after f_r; combination "
          "and multiplication components can't be observed", "case:500rpm", _fig4b,
          "largest peaks f_r then f_m; every other peak < 10 % of f_m", T0),
    Claim("fig4c", "3.2", "Fig. 4(c)", "regular motion at 500 r/min", "case:500rpm",
          ck.motion_check("500rpm", "regular"), "measured class not chaotic", T0),
    Claim("fig4d", "3.2", "Fig. 4(d)", "single-sided impact (δmax > b, δmin > −b) at 500 r/min",
          "case:500rpm", ck.impact_check("500rpm", "II"), "class II from δmax, δmin over all periods", T0),
    Claim("fig5a", "3.2", "Fig. 5(a)", "the vibration amplitude obviously higher at 5000 r/min",
          "case:500rpm+5000rpm",
          ck.ratio_check(("5000rpm", "x1"), ("500rpm", "x1"), ck.OBVIOUS, "x1 5000 / 500 r/min", "µm"),
          f"'obviously higher': peak-to-peak x1 {_R}", T0),
    Claim("fig5b", "3.2", "Fig. 5(b)", "peaks at 83.33 Hz (f_r) and 1666.67 Hz (f_m); 2f_m, 3f_m, "
          "1.5f_m±f_r, 2f_m±f_r and fractional 0.5f_m, 1.5f_m appear", "case:5000rpm", _fig5b,
          "f_r, f_m among the 3 largest; a fractional peak ≥ 1 % of the largest (else partly)", S + T0),
    Claim("fig5c", "3.2", "Fig. 5(c)", "slight irregular motion at 5000 r/min", "case:5000rpm",
          ck.motion_check("5000rpm", "nonperiodic"), "measured class quasi-periodic or chaotic", T0),
    Claim("fig5d", "3.2", "Fig. 5(d)", "double-sided impact (δmax > b, δmin < −b) at 5000 r/min",
          "case:5000rpm", ck.impact_check("5000rpm", "III"), "class III", T0),
    Claim("fig6", "3.2", "Fig. 6", "the mesh force fluctuates more and has significant negative values "
          "at 5000 r/min", "case:500rpm+5000rpm", _fig6,
          f"std Fm ratio ≥ {ck.OBVIOUS} and min Fm ≤ −{ck.NEGATIVE:.0%} of max Fm at 5000 r/min", T0),
    Claim("fig8b", "3.3", "Fig. 8(b)", "e_r = 20 µm: the rotational frequency f_r dominates the spectrum",
          "case:er20", ck.dominant_check("er20", "f_r"), "f_r is the largest peak", S + ER + T0),
    Claim("fig8d", "3.3", "Fig. 8(d)", "e_r = 20 µm: single-sided impact only", "case:er20",
          ck.impact_check("er20", "II"), "class II", ER + T0),
    Claim("fig9a", "3.3", "Fig. 9(a)", "e_r = 80 µm: the torsional vibration significantly larger than at "
          "20 µm", "case:er20+er80",
          ck.ratio_check(("er80", "theta_1"), ("er20", "theta_1"), ck.OBVIOUS, "θ1 80 / 20 µm", "mrad"),
          f"'significantly larger': peak-to-peak θ1 {_R}", ER + T0),
    Claim("fig9b", "3.3", "Fig. 9(b)", "e_r = 80 µm: f_r still dominant; 2f_r, 3f_r, 4f_r, 2f_m, f_m±f_r, "
          "2f_m±f_r and continuous components appear", "case:er80", _fig9b,
          "f_r the largest peak and ≥ 4 of the 8 listed components among the 12 largest (else partly)",
          S + ER + T0),
    Claim("fig9c", "3.3", "Fig. 9(c)", "e_r = 80 µm: irregular motion", "case:er80",
          ck.motion_check("er80", "nonperiodic"), "measured class quasi-periodic or chaotic", ER + T0),
    Claim("fig9d", "3.3", "Fig. 9(d)", "e_r = 80 µm: double-sided impact", "case:er80",
          ck.impact_check("er80", "III"), "class III", ER + T0),
    Claim("fig10", "3.3", "Fig. 10", "the mesh force is almost positive at e_r = 20 µm; positive and "
          "negative values alternate at 80 µm", "case:er20+er80", _fig10,
          f"Fm < 0 less than {ck.ALMOST:.0%} of the time at 20 µm, at least {2 * ck.ALMOST:.0%} at 80 µm",
          ER + T0),
    Claim("fig12a", "3.4", "Fig. 12(a)", "T_dr = 100 N·m: periodic motion", "case:Tdr100",
          ck.motion_check("Tdr100", "periodic"), "measured class nT", T0),
    Claim("fig12b", "3.4", "Fig. 12(b)", "T_dr = 100 N·m: f_m dominates, f_r smaller", "case:Tdr100",
          ck.dominant_check("Tdr100", "f_m", "f_r"), "f_m the largest peak, f_r among the 8 largest", S + T0),
    Claim("fig12d", "3.4", "Fig. 12(d)", "T_dr = 100 N·m: single-sided impact", "case:Tdr100",
          ck.impact_check("Tdr100", "II"), "class II", T0),
    Claim("fig13ac", "3.4", "Fig. 13(a, c)", "T_dr = 500 N·m: seems nonperiodic; phase diagram highly "
          "disordered", "case:Tdr500", ck.motion_check("Tdr500", "nonperiodic"),
          "measured class quasi-periodic or chaotic", T0),
    Claim("fig13b", "3.4", "Fig. 13(b)", "T_dr = 500 N·m: f_r dominates, f_m smaller", "case:Tdr500",
          ck.dominant_check("Tdr500", "f_r", "f_m"), "f_r the largest peak, f_m among the 8 largest", S + T0),
    Claim("fig13d", "3.4", "Fig. 13(d)", "T_dr = 500 N·m: double-sided impact", "case:Tdr500",
          ck.impact_check("Tdr500", "III"), "class III", T0),
    Claim("fig14", "3.4", "Fig. 14", "stronger vibration of the mesh force at T_dr = 500 N·m; the "
          "single-sided impact transits to double-sided", "case:Tdr100+Tdr500", _fig14,
          f"std Fm ratio ≥ {ck.OBVIOUS} and impact II → III (one of them: partly)", T0),
    Claim("fig7a-peak", "3.2", "Fig. 7(a)", "the mesh frequency component reaches a response peak at "
          "ω = 330 rad/s", "sweep:fig7", _fig7_peak, f"largest f_m amplitude within ±{ck.PEAK_TOL:g} rad/s "
          "of 330", W + T0),
    Claim("fig7a-jump", "3.2", "Fig. 7(a)", "the mesh frequency appears strongly jump discontinuous "
          "phenomena (165-330 rad/s)", "sweep:fig7", _fig7_jump,
          f"f_m amplitude up vs down at the same ω (both branches nT) differs by ≥ {ck.JUMP}x in 165-330",
          W + T0),
    Claim("fig7b", "3.2", "Fig. 7(b)", "motion classes over ω ∈ [50, 900] rad/s (range table)", "sweep:fig7",
          _ranges("fig7"), "each paper range: ≥ 50 % of our points (both branches) in the paper's class", T0),
    Claim("fig7-impacts", "3.2", "Fig. 7 / concl. (2)", "over the speed range single-sided and "
          "double-sided impacts occur", "sweep:fig7", _fig7_impacts, "classes II and III both present", T0),
    Claim("fig11b", "3.3", "Fig. 11(b)", "motion classes over e_r ∈ [10, 500] µm (range table)",
          "sweep:fig11", _ranges("fig11"), "each paper range: ≥ 50 % of our points in the paper's class",
          ER + T0),
    Claim("fig15b", "3.4", "Fig. 15(b)", "motion classes over T_dr ∈ [0, 900] N·m (range table)",
          "sweep:fig15", _ranges("fig15"), "each paper range: ≥ 50 % of our points in the paper's class", T0),
    Claim("fig15-impacts", "3.4", "Fig. 15 / concl. (4)", "with increasing T_dr: no impact, then "
          "single-sided, then double-sided impact", "sweep:fig15", _fig15_order,
          "I, II, III all present, first occurrences in that order (ordered but incomplete: partly)", T0),
)
BY_ID = {c.id: c for c in CLAIMS}


def evaluate(d: Data, claims=CLAIMS) -> list[Row]:
    """Every claim whose studies are in ``d``, checked (claims on missing studies are left out)."""
    out = []
    for c in claims:
        try:
            out.append(Row(c, c.check(d)))
        except ck.Missing:
            continue
    return out


def counts(rows: list[Row]) -> dict[str, int]:
    return {v: sum(r.verdict == v for r in rows) for v in (REPRODUCED, PARTLY, DIFFERS, UNDECIDED)}


def table(rows: list[Row]) -> list[dict]:
    """The claim table as plain records (reference data, README)."""
    return [{"id": r.claim.id, "figure": r.claim.figure, "paper": r.claim.statement,
             "measured": r.outcome.measured, "verdict": r.verdict, "threshold": r.claim.threshold,
             "values": {k: (v if isinstance(v, (str, bool, int)) else float(v))
                        for k, v in r.outcome.values.items()},
             "cause": r.cause} for r in rows]
