"""The measured cause of each verdict other than "reproduced", computed for that claim.

In order: the scanned conditions that flip the claim (:mod:`cosim.scans`), the printed-equation
variant and the Table-1 misprints that do (:mod:`cosim.forensics`), else the claim's own measured
quantity over every scanned run (its range against the threshold), plus evidence particular to a
claim where a measurement explains it (the Fig. 7(a) peak: the f_m amplitude against ω of each
signal, the linear response and the modal participation in the mesh). No fixed sentences: a text
only says what these measurements gave.
"""

from __future__ import annotations

import math

import numpy as np

from .assumptions import BY_NAME
from .checks import REPRODUCED, Data


def _fmt(x: float) -> str:
    return "∞" if math.isinf(x) else f"{x:.3g}"


def from_scans(cid: str, scan) -> tuple[str, list[float]]:
    """What the scans say of claim ``cid``: values that flip it, and its margins over all runs."""
    flips, margins = [], []
    for name, per_value in (scan.rows if scan else {}).items():
        a = BY_NAME[name]
        ok = []
        for v, rows in per_value.items():
            for r in rows:
                if r.claim.id != cid:
                    continue
                margins.append(r.outcome.margin)
                if r.verdict == REPRODUCED:
                    ok.append(v)
        if ok:
            chosen = scan.choice.get(name)
            n_c = scan.held[name].get(chosen, 0)
            n_of = len(per_value[chosen]) if chosen in per_value else 0
            best = max(ok, key=lambda v: scan.held[name][v])
            flips.append(
                f"holds with {a.name} = {', '.join(a.label(v) for v in ok)} (at {a.label(best)}: "
                f"{scan.held[name][best]} of the {n_of} affected claims hold, against {n_c} at the "
                f"chosen {a.label(chosen)})"
            )
    return "; ".join(flips), [m for m in margins if np.isfinite(m) or math.isinf(m)]


def from_sweep_scans(cid: str, sweep_scans: dict | None) -> str:
    """What the transient and initial-state scans of the sweeps (:func:`cosim.scans.scan_sweeps`)
    say of claim ``cid``: the values that flip it, else its margin at every scanned value."""
    rows = [r for r in (sweep_scans or {}).get("rows", []) if r["claim"] == cid]
    if not rows:
        return ""
    ok = [f"{r['assumption']} {r['value']}" for r in rows if r["verdict"] == REPRODUCED]
    if ok:
        return (f"on the quick plan's sweeps through the FMU it holds with {', '.join(ok)} ("
                + "; ".join(r["measured"] for r in rows if r["verdict"] == REPRODUCED) + ")")
    per = ", ".join(f"{r['value']} {_fmt(r['margin'])}" for r in rows)
    return (f"no scanned transient or initial state flips it on the quick plan's sweeps ({len(rows)} sweeps "
            f"through the FMU; {rows[0]['quantity']}: {per})")


def screen_text(cid: str, e: dict) -> str:
    """One variant's numbers on the sweep screen of claim ``cid`` (:mod:`cosim.forensics_sweeps`),
    and on the refined screen where it had one."""
    txt = _screen_numbers(cid, e)
    r = e.get("refined")
    if r:
        txt += "; refined: " + _screen_numbers(cid, r)
    return txt


def _screen_numbers(cid: str, e: dict) -> str:
    if e.get("m") is None:
        return "diverged"
    x = e.get("x", {})
    if cid == "fig7a-peak":
        lin = f", linear {e['linear_peak']:g}" if "linear_peak" in e else ""
        return f"peak {x.get('omega_peak', float('nan')):g}{lin} rad/s"
    if cid == "fig7a-jump":
        at = f" at {x['at']:g} rad/s" if math.isfinite(x.get("at", float("nan"))) else ""
        return f"ratio {x.get('ratio_max', float('nan')):.2f}{at}"
    if "ranges_ok" in x:
        return f"{x['ranges_ok']}/{x['ranges']} ranges, share {x['mean_share']:.2f}"
    if "present" in x:
        n = round(3 * e["m"]) if x.get("ordered") else None
        return f"{n} of I, II, III in order" if n is not None else "classes out of order"
    return f"margin {_fmt(e['m'])}"


def sweep_rows(forensics: dict | None, n_near: int = 5) -> dict | None:
    """The sweep search of :mod:`cosim.forensics_sweeps` as the report's table rows."""
    from .forensics_sweeps import nearest, passes

    if not forensics or "sweep_search" not in forensics:
        return None
    rows = []
    for k, f in forensics["claims"].items():
        if f.get("search") != "sweeps":
            continue
        var = {lab: e for lab, e in f["screen"].items() if lab != "Table 1"}
        ok = [lab for lab, e in var.items() if e.get("m") is not None and not e.get("failed")]
        fin = [f"{x['change']}: {x['verdict']}" + (f" ({x['measured']})" if "measured" in x else "")
               for x in f["finalists"]]
        rows.append({
            "id": k, "tried": f["tried"], "base": screen_text(k, f["screen"].get("Table 1", {"m": None})),
            "passed": sum(passes(var[lab]) for lab in ok), "diverged": len(var) - len(ok),
            "relaxed": sum(passes(var[lab], refined=False) for lab in ok),
            "refined": forensics["sweep_search"].get("refined", {}).get(k),
            "nearest": "; ".join(f"{lab}: {screen_text(k, var[lab])}" for lab in nearest(var, n_near)),
            "finalists": "; ".join(fin),
            "flips": "; ".join(f"{x['change']} ({', '.join(x['breaks']) or 'breaks none'})"
                               for x in f["flips"]) or "none",
            "printed": f"{f['printed']['verdict']} ({f['printed']['measured']})" if "printed" in f else "",
        })
    return {"info": forensics["sweep_search"], "rows": rows}


def _sweep_forensics(cid: str, f: dict) -> str:
    from .forensics_sweeps import passes

    scr = f.get("screen", {})
    var = {k: e for k, e in scr.items() if k != "Table 1"}
    ok = [k for k, e in var.items() if e.get("m") is not None and not e.get("failed")]
    passed, div = [k for k in ok if passes(var[k])], len(var) - len(ok)
    base = scr.get("Table 1")
    near = ", ".join(f"{x['change']} ({screen_text(cid, x['screen'])})" for x in f.get("finalists", [])
                     if "screen" in x)
    relaxed = sum(passes(var[k], refined=False) for k in ok)
    txt = (f"screen of {f['tried']} Table-1 changes on coarse sweeps: {relaxed} pass it"
           + (f" ({len(passed)} of them the refined screen)" if relaxed != len(passed) else "")
           + f", {div} diverge or fail at a point"
           + (f" (Table 1 itself: {screen_text(cid, base)})" if base else "")
           + (f"; nearest: {near}" if near else ""))
    fin = [x for x in f.get("finalists", []) if "measured" in x]
    if fin:
        txt += "; on the full quick sweep: " + "; ".join(f"{x['change']} {x['verdict']} ({x['measured']})"
                                                        for x in fin)
    flips = f.get("flips", [])
    if flips:
        txt += "; reproduced by " + ", ".join(
            f"{x['change']} (" + ("breaks " + ", ".join(x["breaks"]) if x.get("breaks")
                                  else "no holding claim broken") + ")" for x in flips)
    else:
        txt += f"; none of the {f['tried']} reproduces it"
    pv = f.get("printed")
    if pv:
        txt += f"; printed equations (quick sweep): {pv['verdict']} ({pv['measured']})"
    return txt


def from_forensics(cid: str, forensics: dict | None) -> str:
    """The misprint search and the printed-equation variant for ``cid`` (:mod:`cosim.forensics`;
    the sweep claims: :mod:`cosim.forensics_sweeps`)."""
    if not forensics or cid not in forensics.get("claims", {}):
        return ""
    f = forensics["claims"][cid]
    if f.get("search") == "sweeps":
        return _sweep_forensics(cid, f)
    parts = []
    pv = f.get("printed")
    if pv:
        parts.append(f"printed equations: {pv['verdict']} ({pv['measured']})")
    flips = f.get("flips", [])
    if flips:
        ok = [x for x in flips if not x.get("breaks")]
        bad = [x for x in flips if x.get("breaks")]
        txt = f"of {f['tried']} Table-1 changes {len(flips)} flip it on its own study"
        if ok:
            txt += "; without breaking a holding claim: " + ", ".join(x["change"] for x in ok)
        if bad:
            txt += "; breaking holding claims: " + ", ".join(
                f"{x['change']} (breaks {', '.join(x['breaks'])})" for x in bad[:4])
        parts.append(txt)
    elif "tried" in f:
        best = f.get("best")
        parts.append(f"none of {f['tried']} Table-1 changes flips it"
                     + (f" (closest: {best['change']}, {best['measured']})" if best else ""))
    return "; ".join(parts)


def forensics_summary(f: dict) -> str:
    """One paragraph of what :mod:`cosim.forensics` found (the report prints it)."""
    parts = [f"{f['variants']} Table-1 changes tried on the operating points through the library "
             f"(the FMU's integrator); {len(f.get('diverged', []))} diverged."]
    for k, c in f["claims"].items():
        if "tried" not in c:
            continue
        ok = [x["change"] for x in c.get("flips", []) if not x.get("breaks")]
        n = len(c.get("flips", []))
        tail = (f", {len(ok)} without breaking a holding claim ({', '.join(ok[:6])})" if ok
                else (", each breaking a holding claim" if n else ""))
        parts.append(f"{k}: {n} changes flip it{tail}.")
    sw = f.get("sweep_search")
    if sw:
        n_fin = sum(len(c.get("finalists", [])) for c in f["claims"].values() if c.get("search") == "sweeps")
        was = (f"; the screen reused from an earlier run of {sw['reused_wall_s']['total']:.0f} s"
               if "reused_wall_s" in sw else "")
        parts.append(f"Sweep claims (gearbox-cosim forensics --sweeps, {sw['wall_s']['total']:.0f} s{was}): "
                     f"a screen ({sw['screen']}), then the full quick sweep for {n_fin} finalists "
                     f"({sw['finalists']} per claim: those that pass the screen, then the nearest); a change "
                     "that reproduces a sweep claim reruns the operating points and the sweeps of the "
                     "holding claims.")
    else:
        parts.append("(Holding claims re-checked: the operating points'; the sweep claims are searched by "
                     "`gearbox-cosim forensics --sweeps`.)")
    best: dict[str, list] = {}
    for k, c in f["claims"].items():
        for x in c.get("flips", []):
            if not x.get("breaks") and x.get("confirmed", True):
                best.setdefault(x["change"], []).append(k)
    if best:
        top = max(len(v) for v in best.values())
        parts.append(f"Most differing claims flipped by one change without breaking a holding "
                     f"operating-point claim: {top}, by " + "; ".join(
                         f"{ch} ({', '.join(v)})" for ch, v in best.items() if len(v) == top) + ".")
    if sw:
        flip, brk = ", ".join(sw["printed_flips"]) or "none", ", ".join(sw["printed_breaks"]) or "none"
        parts.append(f"Printed equations on the quick sweeps: reproduce {flip} of the differing sweep "
                     f"claims; break {brk} of the holding ones.")
    if "printed_breaks" in f:
        parts.append("Printed equations: reproduce " + (", ".join(f["printed_flips"]) or "none")
                     + " of the differing; break " + (", ".join(f["printed_breaks"]) or "none")
                     + " of the holding operating-point claims.")
    return " ".join(parts)


def fig7_peak_evidence(d: Data) -> str:
    """f_m amplitude peak against ω per signal, the linear response and the mesh modes."""
    from gearbox_fmu.modes import mesh_modes, mesh_response

    from .claims import fm_amplitude

    ds = d.sweeps.get("fig7")
    if ds is None:
        return ""
    from .checks import params

    p = params(ds.isel(value=0).assign_attrs(**{"param.omega1": float(ds.value.values[0])}))
    parts = []
    for sig in ("x1", "theta_1", "delta"):
        if "A_" + sig in ds:
            w, up, down = fm_amplitude(ds, sig)
            parts.append(f"{sig} {w[int(np.nanargmax(np.fmax(up, down)))]:g}")
    w1 = np.linspace(50.0, 900.0, 1701)
    dl, q = mesh_response(p, p.z1 * w1)
    lin = {"δ": np.abs(dl), "x1": np.abs(q[:, 1]), "y1": np.abs(q[:, 2]), "θ1": np.abs(q[:, 3]),
           "Fm": np.abs((p.km + 1j * p.z1 * w1 * p.cm) * dl)}
    lin_pk = ", ".join(f"{k} {w1[int(np.argmax(v))]:.0f}" for k, v in lin.items())
    m = mesh_modes(p)
    order = np.argsort(-m.mesh_share)[:3]
    shares = ", ".join(f"{m.omega[i]:.1f} rad/s {m.mesh_share[i]:.1%} (ω = {m.omega[i] / p.z1:.0f})"
                       for i in order)
    i330 = int(np.argmin(np.abs(w1 - 330.0)))
    i_pk = int(np.argmax(lin["δ"]))
    i_p = int(np.argmin(np.abs(m.omega - 6554.5)))
    rank = int(np.flatnonzero(np.argsort(-m.mesh_share) == i_p)[0]) + 1
    named = (f"the mode nearest the paper's 6554.5 rad/s ({m.omega[i_p]:.1f} rad/s) ranks {rank} of "
             f"{len(m.omega)} by its share")
    return (f"f_m amplitude peaks (nonlinear sweep, rad/s): {', '.join(parts)}; linear response "
            f"|·/e| peaks: {lin_pk}; at 330 rad/s |δ/e| is {lin['δ'][i330] / lin['δ'][i_pk]:.2f} of its "
            f"peak. Mesh-compliance shares of the modes: {shares}; {named}")


def twist_evidence(d: Data) -> str:
    """Fig. 3(a): how much of θd and θ1 is the input shaft's twist and how much their common motion."""
    from gearbox_fmu.model import natural_frequencies

    from .checks import params, ptp

    ds = d.cases.get("500rpm")
    if ds is None:
        return ""
    p = params(ds)
    tw = ptp(ds.assign(tw=ds.theta_d - ds.theta_1), "tw")
    w = natural_frequencies(p)
    t1 = ptp(ds, "theta_1")
    w_e = float(w[w > 1][0])
    return (f"the input shaft's twist θd − θ1 is {tw * 1e3:.3g} mrad peak-to-peak against "
            f"{t1 * 1e3:.3g} mrad of θ1 ({tw / t1:.2f} of it) at ω1 = {p.omega1:.0f} rad/s, "
            f"{w_e / p.omega1:.3g} times below the first elastic mode ({w_e:.0f} rad/s)")


def jump_evidence(d: Data) -> str:
    """Fig. 7(a) jumps: where the branches differ at all, and their f_m amplitudes there."""
    from .checks import periodic
    from .claims import fm_amplitude

    ds = d.sweeps.get("fig7")
    if ds is None:
        return ""
    w, up, down = fm_amplitude(ds, d.waterfall_signal)
    mu, md = ds.motion.sel(branch="up").values, ds.motion.sel(branch="down").values
    diff = mu != md
    r = np.fmax(up, down) / np.fmin(up, down)
    per = np.array([periodic(a) and periodic(b) for a, b in zip(mu, md, strict=True)])
    band = per & (w >= 165 - 1e-9) & (w <= 330 + 1e-9)
    r_in = float(np.nanmax(r[band])) if band.any() else float("nan")
    out = per & ~band & (r >= 1.5)
    return (f"the branches' classes differ at {int(diff.sum())} of {len(w)} speeds "
            f"({', '.join(f'{x:g}' for x in w[diff][:8])}{' …' if diff.sum() > 8 else ''}); where both are "
            f"periodic in 165-330 rad/s their f_m amplitudes differ by a ratio ≤ {r_in:.2f}"
            + (f"; outside that range by ≥ 1.5 at {', '.join(f'{x:g}' for x in w[out])} rad/s" if out.any()
               else ""))


def ranges_evidence(key: str):
    def ev(d: Data) -> str:
        from .claims import SWEEP_RANGES, range_table

        ds = d.sweeps.get(key)
        if ds is None:
            return ""
        ranges, factor, _, lab = SWEEP_RANGES[key]
        bad = [r for r in range_table(ds, ranges, factor) if r["n"] and r["share"] < 0.5]
        return "ranges where our classes differ: " + "; ".join(
            f"{r['range']} (paper {r['paper']}; ours {r['ours']})" for r in bad)

    return ev


def no_impact_evidence(d: Data) -> str:
    """Fig. 15: why class I (no impact) does not occur."""
    ds = d.sweeps.get("fig15")
    if ds is None:
        return ""
    i = int(np.argmin(ds.value.values))
    b = float(ds.attrs.get("param.b", 40e-6))
    dmin = float(np.nanmin(ds.delta_min.values[:, i]))
    dmax = float(np.nanmax(ds.delta_max.values[:, i]))
    imp = ", ".join(sorted(set(str(x) for x in ds.impact.values.ravel())))
    txt = (f"at the lowest T_dr ({ds.value.values[i]:g} N·m) δ stays in [{dmin * 1e6:.1f}, "
           f"{dmax * 1e6:.1f}] µm with b = {b * 1e6:.0f} µm; impact classes over the sweep: {imp}")
    if dmin > b:
        txt += (": the drive flanks never separate there (δmin > b), which the paper's definition counts as "
                "class II; class I needs δmax < b")
    return txt


EVIDENCE = {"fig7a-peak": fig7_peak_evidence, "fig3a": twist_evidence, "fig7a-jump": jump_evidence,
            "fig7b": ranges_evidence("fig7"), "fig11b": ranges_evidence("fig11"),
            "fig15b": ranges_evidence("fig15"), "fig15-impacts": no_impact_evidence}


def cause(row, d: Data, scan=None, forensics: dict | None = None, beside: list | None = None) -> str:
    """The cause text of one row (empty for a reproduced claim); ``beside``: the claim's rows on
    the studies run at an assumption's other value ({"label", "row"}); ``forensics``: also the
    sweep scans (its ``sweep_scans``)."""
    if row.verdict == REPRODUCED:
        return ""
    cid = row.claim.id
    flips, margins = from_scans(cid, scan)
    ss = from_sweep_scans(cid, (forensics or {}).get("sweep_scans"))
    parts = [f"{b['label']}: {b['row'].verdict} ({b['row'].outcome.measured})." for b in beside or []]
    if flips:
        parts.append("Scans: " + flips + ".")
    elif margins:
        mm = [m for m in margins if not math.isnan(m)]
        if mm:
            parts.append(f"No scanned condition flips it ({len(margins)} runs): {row.outcome.quantity} "
                         f"ranges {_fmt(min(mm))}-{_fmt(max(mm))} (1 meets the paper's words).")
    else:
        m = row.outcome.margin
        if row.outcome.quantity and not math.isnan(m):
            parts.append(f"{row.outcome.quantity} = {_fmt(m)} (1 meets the paper's words)"
                         + ("." if beside or ss else "; no scan of its open conditions in this run."))
    if ss:
        parts.append("Sweep scans: " + ss + ".")
    fx = from_forensics(cid, forensics)
    if fx:
        parts.append("Forensics: " + fx + ".")
    ev = EVIDENCE.get(cid)
    if ev is not None:
        txt = ev(d)
        if txt:
            parts.append(txt + ".")
    return " ".join(parts)
