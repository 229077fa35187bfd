"""Paper forensics for the claims that still differ: Table-1 misprints and the printed equations.

For each claim of a reproduction run (its ``claims.json``) that is not reproduced:

- every single Table-1 change (each parameter and each symmetric pair, ×10^±1, 10^±2, 2^±1,
  3^±1) is evaluated first on the claim's own study (its operating points through the library
  back end, the integrator the FMU runs, so a diverging variant fails cleanly; or
  for the Fig. 7(a) peak the linear mesh response of :mod:`gearbox_fmu.modes` as the screen);
- a change that flips it is rerun on every operating point at the quick plan's settings, and
  the claims that held in the run and no longer hold are listed (what it breaks);
- the paper's printed equations (:data:`gearbox_fmu.model.EQUATIONS`, library back end) are
  run on every operating point.

Usage: ``gearbox-cosim forensics --run results`` (writes ``results/forensics.json``; rebuild the
report with ``gearbox-cosim reproduce --report-only --out results``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

from . import claims as cl
from .causes import forensics_summary as summary
from .checks import REPRODUCED, Data
from .studies import DEFAULT_FMU, Settings
from .variants import linear_peak, run_points, variant_task, variants

#: claims read from the motion class need the full Poincaré record; the others a short one
MOTION = {"fig4c", "fig5c", "fig9c", "fig12a", "fig13ac"}


def _cases_of(claim: cl.Claim) -> list[str]:
    kind, what = claim.study.split(":")
    return what.split("+") if kind == "case" else []


def search(run_dir: Path, fmu: Path = DEFAULT_FMU, workers: int = 2, progress: bool = True,
           only: list[str] | None = None, limit: int | None = None) -> dict:
    """The forensics of the run in ``run_dir`` (its claims.json and case Datasets)."""
    import xarray as xr

    from .executor import Executor
    from .reproduce import make_plan
    from .scans import primary_tasks
    from .sweep_tasks import close_runner

    ref = json.loads((run_dir / "claims.json").read_text(encoding="utf-8"))
    choice = ref.get("choices") or {"transient": 1.5, "initial_state": "equilibrium", "er_speed": 500.0}
    verdict = {c["id"]: c["verdict"] for c in ref["claims"]}
    holding = {k for k, v in verdict.items() if v == REPRODUCED}
    targets = [k for k, v in verdict.items() if v != REPRODUCED and (only is None or k in only)]
    plan = make_plan(True)
    prim = primary_tasks(plan, choice, plan.case_settings.t_transient)
    base_cases = {p.stem[5:]: xr.load_dataset(p) for p in sorted((run_dir / "data").glob("case_*.nc"))}
    sig = choice.get("spectrum_signal", "x1")
    short = dataclasses.replace(plan.case_settings, n_poincare=30, n_window=20, lle_periods=0)
    vs = variants()[:limit]
    out: dict = {"variants": len(vs), "choices": choice, "claims": {}, "settings": {
        "screen": short.as_dict(), "check": plan.case_settings.as_dict()}}
    t0 = time.perf_counter()

    def task(name: str, ch: dict, st: Settings):
        return variant_task(prim[name], ch, st)

    case_claims = [cl.BY_ID[k] for k in targets if _cases_of(cl.BY_ID[k])]
    with Executor(workers) as pool:
        # 1. each variant on the differing claims' own operating points
        need = sorted({n for c in case_claims for n in _cases_of(c)})
        st_of = {n: plan.case_settings if any(n in _cases_of(c) and c.id in MOTION for c in case_claims)
                 else short for n in need}
        screen = run_points([task(n, ch, st_of[n]) for _, ch in vs for n in need], pool, fmu, "spec",
                      "forensics: variants on their studies", progress)
        flips: dict[str, list] = {c.id: [] for c in case_claims}
        best: dict[str, tuple] = {}
        diverged = []
        for lab, ch in vs:
            mine = {n: screen[task(n, ch, st_of[n])] for n in need}
            if any(x is None for x in mine.values()):
                diverged.append(lab)
                continue
            for r in cl.evaluate(Data({**base_cases, **mine}, {}, spectrum_signal=sig), case_claims):
                if r.verdict == REPRODUCED:
                    flips[r.claim.id].append({"change": lab, "changes": ch, "measured": r.outcome.measured})
                m = r.outcome.margin
                if np.isfinite(m) and (r.claim.id not in best or m > best[r.claim.id][0]):
                    best[r.claim.id] = (m, lab, r.outcome.measured)
        # 2. what each flipping change breaks among the claims that hold (every operating point)
        flipping = {x["change"]: x["changes"] for f in flips.values() for x in f}
        full = run_points([task(n, ch, plan.case_settings) for ch in flipping.values() for n in prim], pool,
                          fmu, "spec", "forensics: flipping changes, all points", progress)
        broken, confirmed = {}, {}
        for lab, ch in flipping.items():
            mine = {n: full[task(n, ch, plan.case_settings)] for n in prim}
            if any(x is None for x in mine.values()):
                broken[lab], confirmed[lab] = ["diverged"], set()
                continue
            rows = cl.evaluate(Data(mine, {}, spectrum_signal=sig))
            broken[lab] = sorted(r.claim.id for r in rows
                                 if r.claim.id in holding and r.verdict != REPRODUCED)
            confirmed[lab] = {r.claim.id for r in rows if r.verdict == REPRODUCED}
        # 3. the printed equations on every operating point (library back end)
        printed = run_points([task(n, {}, plan.case_settings) for n in prim], pool, fmu, "printed",
                       "forensics: printed equations", progress)
        p_cases = {n: printed[task(n, {}, plan.case_settings)] for n in prim}
        p_rows = {r.claim.id: r for r in cl.evaluate(Data(
            {n: x for n, x in p_cases.items() if x is not None}, {}, spectrum_signal=sig))}
    close_runner()
    for c in case_claims:
        f = flips[c.id]
        for x in f:
            x["breaks"] = broken[x["change"]]
            x["confirmed"] = c.id in confirmed[x["change"]]  # still holds at the quick settings
            x.pop("changes")
        out["claims"][c.id] = {"tried": len(vs), "flips": f}
        if c.id in best and not f:
            m, lab, meas = best[c.id]
            out["claims"][c.id]["best"] = {"change": lab, "margin": m, "measured": meas}
    for k, r in p_rows.items():
        out["claims"].setdefault(k, {})["printed"] = {"verdict": r.verdict, "measured": r.outcome.measured}
    ok = {k for k, r in p_rows.items() if r.verdict == REPRODUCED}
    out["printed_breaks"] = sorted(k for k in p_rows if k in holding and k not in ok)
    out["printed_flips"] = sorted(k for k in ok if k not in holding)
    # the Fig. 7(a) peak: the linear mesh response of every variant
    if "fig7a-peak" in targets:
        peaks = sorted(((abs(linear_peak(Parameters().replace(**ch)) - 330.0), lab) for lab, ch in vs))
        near = [lab for dist, lab in peaks if dist <= 15.0]
        out["claims"]["fig7a-peak"] = {"tried": len(vs), "flips": [], "linear_screen": {
            "within_15": near, "closest": [{"change": lab, "distance": d} for d, lab in peaks[:3]]}}
        if not near:
            out["claims"]["fig7a-peak"]["best"] = {
                "change": peaks[0][1], "margin": 15.0 / peaks[0][0],
                "measured": f"linear peak {peaks[0][0]:.0f} rad/s from 330"}
    for k in targets:
        out["claims"].setdefault(k, {"note": "a sweep claim: searched by `gearbox-cosim forensics --sweeps`"})
    out["diverged"] = diverged
    out["wall_s"] = time.perf_counter() - t0
    out["summary"] = summary(out)
    return out


def add_parser(subparsers) -> argparse.ArgumentParser:
    ap = subparsers.add_parser("forensics", help="misprint search and printed equations for what differs",
                               description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=Path("results"), help="a reproduction's output folder")
    ap.add_argument("--fmu", type=Path, default=DEFAULT_FMU)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--claims", nargs="*", help="only these claim ids")
    ap.add_argument("--sweeps", action="store_true",
                    help="the sweep claims (Figs 7, 11, 15): the two-stage search of cosim.forensics_sweeps "
                    "instead of the operating points' search")
    ap.add_argument("--sweep-scans", action="store_true",
                    help="the transient and initial-state scans on the quick plan's sweeps (through the "
                    "FMU); alone or with --sweeps")
    ap.add_argument("--finalists", type=int, default=None,
                    help="with --sweeps: variants per claim given the full quick sweep (default 3)")
    ap.add_argument("--limit", type=int, help=argparse.SUPPRESS)
    ap.set_defaults(func=main)
    return ap


def merge(old: dict | None, new: dict, sweeps: bool) -> dict:
    """``new`` (of the sweep search, ``sweeps``, or of the operating points' search) merged into an
    earlier forensics.json: each search keeps the other's entries."""
    if not old:
        return new
    if sweeps:
        out = {**old, **{k: v for k, v in new.items() if k != "claims"}}
        out["claims"] = {**old.get("claims", {}), **new["claims"]}
        return out
    out = {**new, **{k: old[k] for k in ("sweep_search", "sweep_scans") if k in old}}
    out["claims"] = {**new["claims"], **{k: c for k, c in old.get("claims", {}).items()
                                         if c.get("search") == "sweeps"}}
    return out


def main(args: argparse.Namespace) -> int:
    import scipy.linalg  # noqa: F401  (before any pythonfmu FMU)

    run = Path(args.run)
    if not (run / "claims.json").exists():
        raise SystemExit(f"{run}/claims.json: run `gearbox-cosim reproduce --out {run}` first")
    path = run / "forensics.json"
    old = json.loads(path.read_text(encoding="utf-8")) if path.exists() else None
    t0 = time.perf_counter()
    if args.sweeps or args.sweep_scans:
        from .forensics_sweeps import FINALISTS, search_sweeps
        from .reproduce import make_plan

        ref = json.loads((run / "claims.json").read_text(encoding="utf-8"))
        f: dict = {"claims": {}}
        if args.sweep_scans:
            from .scans import scan_sweeps

            f["sweep_scans"] = scan_sweeps(make_plan(True), ref, Path(args.fmu), args.workers)
        if args.sweeps:
            f.update(search_sweeps(run, ref, make_plan(True), Path(args.fmu), args.workers, only=args.claims,
                                   limit=args.limit, finalists=args.finalists or FINALISTS, previous=old))
        if args.claims and old and "sweep_search" in old and "sweep_search" in f:  # a rerun of some claims
            new = f["sweep_search"]
            f["sweep_search"] = {**old["sweep_search"], "reruns": old["sweep_search"].get("reruns", []) + [
                {"claims": args.claims, "finalists": new["finalists"], "sweeps": new["sweeps"],
                 "wall_s": new["wall_s"], "refined": new.get("refined", {})}]}
        f = merge(old, f, sweeps=True)
        f.setdefault("variants", len(variants()))
        f.setdefault("choices", ref.get("choices", {}))
    else:
        new = search(run, Path(args.fmu), args.workers, only=args.claims, limit=args.limit)
        f = merge(old, new, sweeps=False)
    f["summary"] = summary(f)
    path.write_text(json.dumps(f, indent=1, ensure_ascii=False), encoding="utf-8")
    print(f["summary"])
    print(f"forensics: {path} ({time.perf_counter() - t0:.0f} s)")
    return 0
