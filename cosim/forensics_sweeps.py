"""Paper forensics of the claims read from the sweeps (Figs 7, 11, 15): a two-stage search.

A full quick-plan sweep per Table-1 variant (318 of them, :func:`cosim.forensics.variants`) costs
too much; the search runs in stages, every sweep through the project's sweep engine
(:func:`cosim.sweep.sweep`, both cores, the library back end: the FMU's own integrator, where a
diverging variant fails cleanly) at the run's chosen conditions:

1. **Screen**, every variant and Table 1 itself: one coarse up/down sweep per figure
   (:data:`SCREEN_GRIDS`: at least one value in every paper range of the figure's range table,
   the 165-330 rad/s band of the Fig. 7(a) jump every 20 rad/s; one chunk per branch), the quick
   plan's transients and a short record (:data:`SCREEN_PERIODS` Poincaré periods, no Lyapunov
   exponent). The claims that need no chaos indicator are checked as they are (f_m amplitudes,
   up/down ratios, impact classes); a range claim is checked with relaxed classes, since a
   short record cannot tell chaos from quasi-periodic motion: a point that does not repeat
   within the record counts as compatible with both (a point that repeats is periodic), so the
   screen can only let through more variants than the full check. The Fig. 7(a) peak is
   also screened linearly (the linear mesh response's peak, :func:`cosim.forensics.linear_peak`;
   at Table 1 it lies within 5 rad/s of the nonlinear sweep's).
2. **Full check**: the variants that pass a claim's screen, then the nearest (by the screen's
   margin; for the peak by the linear one), :data:`FINALISTS` per claim in all, run the quick
   plan's sweep of their figure (the plan's grid and settings); the claim's own check decides.
3. **What a flip breaks**: a variant that reproduces a claim in stage 2 reruns the six
   operating points and the sweeps that carry a holding claim of the run; the holding claims
   that no longer hold are listed.

The printed equations (:data:`gearbox_fmu.model.EQUATIONS`) run the three quick-plan sweeps
directly (stage 2 and 3). ``gearbox-cosim forensics --run results --sweeps`` runs this and
merges it into ``results/forensics.json``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from gearbox_fmu.parameters import Parameters

from . import claims as cl
from .checks import DIFFERS, JUMP, PARTLY, REPRODUCED, Data, Outcome, matches, periodic
from .variants import linear_peak, run_points, variant_task, variants

#: coarse screen grids (SI): every paper range of the figure's table gets a value
SCREEN_GRIDS = {
    "fig7": (75.0, 130.0, *(float(w) for w in range(170, 331, 20)), 390.0, 490.0, 555.0, 650.0, 820.0),
    "fig11": (10e-6, 20e-6, 60e-6, 200e-6, 500e-6),
    "fig15": (50.0, 250.0, 400.0, 550.0, 700.0, 850.0),
}
SCREEN_PERIODS = 20
FINALISTS = 3
RANGE_CLAIMS = {"fig7b": "fig7", "fig11b": "fig11", "fig15b": "fig15"}


def figure_claims(ids) -> dict[str, list[str]]:
    """figure -> the claims (of ``ids``) read from its sweep."""
    out: dict[str, list[str]] = {}
    for k in ids:
        kind, what = cl.BY_ID[k].study.split(":")
        if kind == "sweep":
            out.setdefault(what, []).append(k)
    return out


def screen_ranges(ds, key: str) -> Outcome:
    """A range claim on a short record: a point that does not repeat within it counts as
    compatible with chaotic and quasi-periodic motion (the screen of a range table)."""
    ranges, factor, _, _ = cl.SWEEP_RANGES[key]
    v = ds.value.values * factor
    n_ok, n, shares = 0, 0, []
    for lo, hi, paper, _ in ranges:
        sel = (v >= lo - 1e-9) & (v <= hi + 1e-9)
        if not sel.any():
            continue
        c = ds.motion.values[:, sel].ravel()
        ok = [matches(x, paper) or (paper != "nT" and not periodic(x) and x != "failed") for x in c]
        share = float(np.mean(ok))
        n += 1
        n_ok += share >= 0.5
        shares.append(share)
    m = n_ok / max(n, 1)
    mean = float(np.mean(shares)) if shares else 0.0
    return Outcome(REPRODUCED if n and n_ok == n else PARTLY,
                   f"{n_ok} of {n} paper ranges compatible on the screen (mean share {mean:.2f})",
                   {"ranges_ok": n_ok, "ranges": n, "mean_share": mean}, m,
                   "the share of the paper's ranges compatible on the screen")


def screen_jump(ds, sig: str) -> Outcome:
    """The Fig. 7(a) jump on a short record: the up/down ratio of the f_m amplitude at every
    speed of 165-330 rad/s, periodic or not (a point may not settle within the record)."""
    w, up, down = cl.fm_amplitude(ds, sig)
    r = np.fmax(up, down) / np.fmin(up, down)
    sel = (w >= 165 - 1e-9) & (w <= 330 + 1e-9) & np.isfinite(r)
    r_max = float(np.max(r[sel])) if sel.any() else float("nan")
    at = w[sel][int(np.argmax(r[sel]))] if sel.any() else float("nan")
    return Outcome(REPRODUCED if r_max >= JUMP else DIFFERS,
                   f"largest up/down f_m amplitude ratio of {sig} in 165-330 rad/s on the screen {r_max:.2f} "
                   f"(at {at:g} rad/s)", {"ratio_max": r_max, "at": float(at)}, r_max / JUMP,
                   "the largest up/down ratio of the f_m amplitude on the screen over 1.5")


def check(cid: str, ds, sig: str, screen: bool) -> Outcome:
    """Claim ``cid`` on the sweep ``ds`` (its figure's; the relaxed range and jump checks on a screen)."""
    if screen and cid in RANGE_CLAIMS:
        return screen_ranges(ds, RANGE_CLAIMS[cid])
    if screen and cid == "fig7a-jump":
        return screen_jump(ds, sig)
    fig = cl.BY_ID[cid].study.split(":")[1]
    return cl.BY_ID[cid].check(Data({}, {fig: ds}, waterfall_signal=sig))


def _key(m: float) -> float:
    return -1.0 if not np.isfinite(m) and not np.isinf(m) else float(m)


def _values(o: Outcome) -> dict:
    return {k: (v if isinstance(v, (str, bool, int)) else round(float(v), 4)) for k, v in o.values.items()}


def refine_grid(cid: str, sp, base) -> tuple[tuple, list]:
    """Where the relaxed screen of ``cid`` is loose, the part of the quick grid (of the sweep
    ``sp``) its check needs: the jump's 165-330 rad/s; a range claim's paper ranges that the run's
    own sweep ``base`` fails. Returns (values, those ranges)."""
    v = np.asarray(sp.values, float)
    if cid == "fig7a-jump":
        return tuple(v[(v >= 165 - 1e-9) & (v <= 330 + 1e-9)]), []
    ranges, factor, _, _ = cl.SWEEP_RANGES[RANGE_CLAIMS[cid]]
    bad = [rg for rg, r in zip(ranges, cl.range_table(base, ranges, factor), strict=True)
           if r["n"] and r["share"] < 0.5]
    sel = np.zeros(v.size, bool)
    for lo, hi, _, _ in bad:
        sel |= (v * factor >= lo - 1e-9) & (v * factor <= hi + 1e-9)
    return tuple(v[sel]), bad


def refined_check(cid: str, ds, sig: str, bad: list) -> Outcome:
    """``cid`` on the refined screen's sweep: the jump's own check; a range claim's ranges ``bad``
    (those the run fails), each needing a matching majority as in the claim."""
    if cid == "fig7a-jump":
        return check(cid, ds, sig, screen=False)
    rows = [r for r in cl.range_table(ds, bad, cl.SWEEP_RANGES[RANGE_CLAIMS[cid]][1]) if r["n"]]
    n_ok = sum(r["share"] >= 0.5 for r in rows)
    mean = float(np.mean([r["share"] for r in rows])) if rows else 0.0
    return Outcome(REPRODUCED if rows and n_ok == len(rows) else PARTLY,
                   f"{n_ok} of the run's {len(rows)} failing ranges matched at the quick record "
                   f"(share {mean:.2f})",
                   {"ranges_ok": n_ok, "ranges": len(rows), "mean_share": mean}, n_ok / max(len(rows), 1),
                   "the share of the run's failing ranges matched")


def passes(e: dict, refined: bool = True) -> bool:
    """A variant's screen entry passes its claim's screen (or, for the peak, the linear one; where
    the claim had the refined screen and ``refined``, that one)."""
    if refined and "refined" in e:
        return e["refined"]["v"] == REPRODUCED
    return e.get("v") == REPRODUCED or e.get("linear_m", 0.0) >= 1.0


def nearest(per: dict, n: int) -> list[str]:
    """The ``n`` variants of a claim's screen entries ``per`` that pass or come closest: passing
    first, then by the linear margin (the peak) or the screen's margin, then the mean share of a
    range claim; variants with a failed point on the screen left out (they fail the full check)."""
    def rank(lab):
        e = per[lab]
        r = e.get("refined", {})
        rm = r.get("m")
        return (passes(e), -2.0 if rm is None else _key(rm), r.get("x", {}).get("mean_share", 0.0),
                e.get("linear_m", e["m"]), e["m"], e.get("x", {}).get("mean_share", 0.0))

    cand = [lab for lab, e in per.items() if lab != "Table 1" and e["m"] is not None and not e.get("failed")]
    return sorted(cand, key=rank, reverse=True)[:n]


def _reusable(previous: dict | None, scr_st, choice: dict, labels: set, by_fig: dict) -> dict:
    """The claims of an earlier forensics.json whose sweep screen this search can reuse: {claim:
    entry}, and "_printed" (printed breaks, flips) when its printed equations were swept."""
    info = (previous or {}).get("sweep_search")
    if not info or info.get("screen_settings") != scr_st.as_dict() or previous.get("choices") != choice:
        return {}
    out = {}
    for f, ks in by_fig.items():
        if info.get("grids", {}).get(f) != list(SCREEN_GRIDS[f]):
            continue
        for k in ks:
            c = previous.get("claims", {}).get(k, {})
            if c.get("search") == "sweeps" and set(c.get("screen", {})) == labels:
                out[k] = c
    if "printed_breaks" in info:
        out["_printed"] = (info["printed_breaks"], info["printed_flips"])
    return out


def search_sweeps(run_dir, ref: dict, plan, fmu, workers: int = 2, progress: bool = True,
                  only: list[str] | None = None, limit: int | None = None,
                  finalists: int = FINALISTS, previous: dict | None = None) -> dict:
    """The two-stage search for the sweep claims of the run ``ref`` (its claims.json) that are not
    reproduced, on the sweeps and settings of ``plan`` (the quick plan,
    :func:`cosim.reproduce.make_plan`): the forensics.json entries (``claims``, ``sweep_search``).

    ``previous``: an earlier forensics.json of the same run; its screen (same settings, grids,
    conditions and variants), its finalists' full checks and the printed equations' are reused,
    so that a rerun computes only what changed (e.g. a refined screen, more finalists)."""
    import xarray as xr

    from .executor import Executor
    from .scans import primary_tasks, run_sweeps, study_sweeps
    from .sweep_result import SweepResult
    from .sweep_tasks import close_runner

    t0 = time.perf_counter()
    choice = ref.get("choices") or {"transient": 1.5, "initial_state": "equilibrium", "er_speed": 500.0}
    sig, ssig = choice.get("waterfall_signal", "x1"), choice.get("spectrum_signal", "x1")
    verdict = {c["id"]: c["verdict"] for c in ref["claims"]}
    holding = {k for k, v in verdict.items() if v == REPRODUCED}
    targets = [k for k, v in verdict.items() if v != REPRODUCED and (only is None or k in only)]
    by_fig = figure_claims(targets)
    sps = study_sweeps(plan, choice)
    full_st = dataclasses.replace(plan.sweep_settings, backend="library")
    scr_st = dataclasses.replace(full_st, n_poincare=SCREEN_PERIODS, lle_periods=0)
    vs = [("Table 1", {})] + variants()[:limit]
    prim = primary_tasks(plan, choice, plan.case_settings.t_transient)
    base_cases = {p.stem[5:]: xr.load_dataset(p) for p in sorted((run_dir / "data").glob("case_*.nc"))}
    wall = {}
    prev = _reusable(previous, scr_st, choice, {lab for lab, _ in vs}, by_fig)
    with Executor(workers) as pool:
        # 1. the screen: every variant, one coarse sweep per figure
        jobs = [((lab, f), sps[f], SCREEN_GRIDS[f], ch, scr_st, 1, None) for lab, ch in vs for f in by_fig
                if not all(k in prev for k in by_fig[f])]
        scr = run_sweeps(pool, jobs, progress, "sweep forensics: screen")
        wall["screen"] = time.perf_counter() - t0
        screened: dict[str, dict] = {k: {lab: dict(e) for lab, e in prev[k]["screen"].items()} if k in prev
                                     else {} for fig in by_fig.values() for k in fig}
        for (lab, f), ds in scr.items():
            for k in by_fig[f]:
                if ds is None:
                    screened[k][lab] = {"m": None, "v": "diverged"}
                    continue
                o = check(k, ds, sig, screen=True)
                screened[k][lab] = {"m": round(_key(o.margin), 4), "v": o.verdict, "x": _values(o)}
                if ds.attrs.get("failed_points"):
                    screened[k][lab]["failed"] = ds.attrs["failed_points"]
        if "fig7a-peak" in screened:  # the linear screen of the peak
            for lab, ch in vs:
                e = screened["fig7a-peak"].setdefault(lab, {"m": None, "v": "diverged"})
                try:
                    w = linear_peak(Parameters().replace(**ch))
                except (ValueError, np.linalg.LinAlgError):
                    continue
                e["linear_peak"] = w
                e["linear_m"] = round(15.0 / max(abs(w - 330.0), 1e-9), 4)
        # 1b. where more variants pass the relaxed screen than there are finalists: the refined
        # screen of those passers (the needed part of the quick grid at the quick record, no LLE)
        ref_st = dataclasses.replace(full_st, lle_periods=0)
        base_sw = {}
        for p in sorted((run_dir / "data").glob("sweep_*.nc")):
            ds = SweepResult.load(p).along()
            base_sw[ds.attrs.get("figure", "")] = ds
        refine = {}
        for k, per in screened.items():
            ok = [lab for lab in nearest(per, len(per)) if passes(per[lab], refined=False)]
            f = cl.BY_ID[k].study.split(":")[1]
            if len(ok) > finalists and (k == "fig7a-jump" or k in RANGE_CLAIMS) and f in base_sw:
                vals, bad = refine_grid(k, sps[f], base_sw[f])
                if vals:
                    refine[k] = (ok, vals, bad)
        jobs = [((lab, k), sps[cl.BY_ID[k].study.split(":")[1]], vals, dict(vs)[lab], ref_st, 1, None)
                for k, (ok, vals, _) in refine.items() for lab in ok if "refined" not in screened[k][lab]]
        rs = run_sweeps(pool, jobs, progress, "sweep forensics: refined screen")
        for (lab, k), ds in rs.items():
            e = screened[k][lab]
            if ds is None or ds.attrs.get("failed_points"):
                e["refined"] = {"m": None, "v": "diverged"}
                continue
            o = refined_check(k, ds, sig, refine[k][2])
            e["refined"] = {"m": round(_key(o.margin), 4), "v": o.verdict, "x": _values(o)}
        wall["refined"] = time.perf_counter() - t0 - wall["screen"]
        # 2. the full quick sweep of each claim's finalists
        pick = {k: nearest(per, finalists) for k, per in screened.items()}
        chs = dict(vs)
        old_fin = {k: {x["change"]: x for x in prev[k].get("finalists", []) if "verdict" in x}
                   for k in prev if not k.startswith("_")}
        todo = {(lab, f) for f, ks in by_fig.items() for k in ks for lab in pick[k]
                if lab not in old_fin.get(k, {})}
        p_old = all(k in prev and "printed" in prev[k] for k in screened) and prev.get("_printed")
        if not p_old:
            todo |= {("printed", f) for f in sps}
        jobs = [(key, sps[key[1]], sps[key[1]].values, chs.get(key[0], {}), full_st, plan.n_chunks,
                 {"equations": "printed"} if key[0] == "printed" else None) for key in sorted(todo)]
        full = run_sweeps(pool, jobs, progress, "sweep forensics: finalists' quick sweeps")
        wall["full"] = time.perf_counter() - t0 - wall["screen"] - wall["refined"]
        flips: dict[str, list] = {k: [] for k in screened}
        fin: dict[str, list] = {k: [] for k in screened}
        for k in screened:
            f = cl.BY_ID[k].study.split(":")[1]
            for lab in pick[k]:
                if lab in old_fin.get(k, {}):  # the earlier run's full check of this finalist
                    fin[k].append({**old_fin[k][lab], "screen": screened[k][lab]})
                    flips[k] += [dict(x) for x in prev[k].get("flips", []) if x["change"] == lab]
                    continue
                ds = full[(lab, f)]
                if ds is None:
                    fin[k].append({"change": lab, "verdict": "diverged"})
                    continue
                o = check(k, ds, sig, screen=False)
                fin[k].append({"change": lab, "verdict": o.verdict, "measured": o.measured,
                               "margin": round(_key(o.margin), 4), "screen": screened[k][lab],
                               "failed_points": ds.attrs.get("failed_points", 0)})
                if o.verdict == REPRODUCED:
                    flips[k].append({"change": lab, "measured": o.measured})
        # 3. what each flipping change breaks among the holding claims
        flipping = sorted({x["change"] for v in flips.values() for x in v if "breaks" not in x})
        hold_figs = sorted(figure_claims(holding))
        jobs = [((lab, f), sps[f], sps[f].values, chs[lab], full_st, plan.n_chunks, None)
                for lab in flipping for f in hold_figs if (lab, f) not in full]
        full.update(run_sweeps(pool, jobs, progress, "sweep forensics: flips, holding sweeps"))
        cst = plan.case_settings
        pts = run_points([variant_task(prim[n], chs[lab], cst) for lab in flipping for n in prim], pool,
                         fmu, "spec", "sweep forensics: flips, operating points", progress)
        broken = {}
        for lab in flipping:
            cases = {n: pts[variant_task(prim[n], chs[lab], cst)] for n in prim}
            sw = {f: full.get((lab, f)) for f in sps}
            if any(x is None for x in cases.values()) or any(sw[f] is None for f in hold_figs):
                broken[lab] = ["diverged"]
                continue
            rows = cl.evaluate(Data(cases, {f: x for f, x in sw.items() if x is not None},
                                    spectrum_signal=ssig, waterfall_signal=sig))
            broken[lab] = sorted(r.claim.id for r in rows
                                 if r.claim.id in holding and r.verdict != REPRODUCED)
        # the printed equations on the three sweeps (its operating points: the point forensics)
        p_rows = {} if p_old else {r.claim.id: r for r in cl.evaluate(Data(base_cases, {
            f: full[("printed", f)] for f in sps if full[("printed", f)] is not None},
            spectrum_signal=ssig, waterfall_signal=sig)) if r.claim.study.startswith("sweep:")}
    close_runner()
    out_claims = {}
    for k in screened:
        for x in flips[k]:
            x.setdefault("breaks", broken.get(x["change"], []))
        c = {"tried": len(vs) - 1, "search": "sweeps", "screen": screened[k], "finalists": fin[k],
             "flips": flips[k]}
        if not flips[k]:
            done = [x for x in fin[k] if "margin" in x]
            if done:
                b = max(done, key=lambda x: x["margin"])
                c["best"] = {"change": b["change"], "margin": b["margin"], "measured": b["measured"]}
        if k in p_rows:
            c["printed"] = {"verdict": p_rows[k].verdict, "measured": p_rows[k].outcome.measured}
        elif p_old:
            c["printed"] = prev[k]["printed"]
        out_claims[k] = c
    ok = {k for k, r in p_rows.items() if r.verdict == REPRODUCED}
    info = {
        "screen": (f"one coarse up/down sweep per figure and variant (library back end, sweep engine, "
                   f"{workers} workers), the quick plan's transients, {SCREEN_PERIODS} Poincaré periods, "
                   "no LLE; range claims with relaxed classes (a point that does not repeat within the "
                   "record is compatible with chaotic and quasi-periodic); the Fig. 7(a) peak also "
                   "linearly"),
        "grids": {f: list(SCREEN_GRIDS[f]) for f in by_fig},
        "refined": {k: {"passers": len(ok), "values": list(vals),
                        "ranges": [f"{lo:g}-{hi:g}" for lo, hi, _, _ in bad]}
                    for k, (ok, vals, bad) in refine.items()},
        "screen_settings": scr_st.as_dict(), "check_settings": full_st.as_dict(), "finalists": finalists,
        "sweeps": {"screen": len(scr), "full": len(full)},
        "diverged": {f: sorted(lab for (lab, g), ds in scr.items() if g == f and ds is None) for f in by_fig},
        "failed_points": {f: {lab: x.attrs["failed_points"] for (lab, g), x in scr.items()
                              if g == f and x is not None and x.attrs.get("failed_points")} for f in by_fig},
        "printed_breaks": prev["_printed"][0] if p_old else sorted(k for k in p_rows
                                                                   if k in holding and k not in ok),
        "printed_flips": prev["_printed"][1] if p_old else sorted(k for k in ok if k not in holding),
        "reused": sorted(k for k in prev if not k.startswith("_")),
        "wall_s": {**wall, "total": time.perf_counter() - t0},
    }
    if prev:  # the reused screen's counts, and its cost beside this run's
        was = previous["sweep_search"]
        for f in by_fig:
            if all(k in prev for k in by_fig[f]):
                info["diverged"][f] = was["diverged"].get(f, [])
                info["failed_points"][f] = was["failed_points"].get(f, {})
        info["reused_wall_s"] = was["wall_s"]
        info["sweeps"]["reused screen"] = was["sweeps"]["screen"]
    return {"claims": out_claims, "sweep_search": info}
