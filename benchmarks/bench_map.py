"""Benchmark: a paper-grade 2-D map (cosim.maps preset) through the FMU, against the studies' costs.

Runs the map (rows along ω continued up and down, settling transients, the studies'
classification settings; all 100 rows, or ``--rows`` of them around Table 1's value) into a
resumable store, then in the same run and on the same workers:

- the Fig. 7 sweep at the map's speeds (the 1-D up/down continuation of the studies, fixed 3 s
  transients and 100 Poincaré periods: the Table 1 row of the map, by the studies' method), and
  the share of points where the map's motion and impact classes equal the study's (both branches),
  in all and split by coexistence (:func:`cosim.map_agreement.agreement_by_coexistence`: at the
  speeds where neither sweep's up and down branches differ, where both do, where only one does);
- the Fig. 7 sweep again with a 0.1 s longer transient: how far the reference reproduces itself
  where attractors coexist (the ceiling of any agreement with it), and the map's agreement at
  the points where the reference keeps its classes;
- the fixed-settings grid: ``--grid`` independent points from the equilibrium (4 s + 100 T);

and prints the cost per point of each (wall x workers / points), the map's points/s, the
simulated time per point (transient, record, LLE) beside the floor the classification needs
whatever the transient, and the estimated time of the full 200 x 100 map and of a 1000 x 500 map
on N workers.

With ``--reset-angle`` the map and both references start every continued point with the free
rotation's angle ψ at 0 (:func:`cosim.free_rotation.continue_state`): the history variable that
differs between a map and a sweep whose points ran for different times.

    .venv/bin/python benchmarks/bench_map.py [--preset omega-er] [--rows 100] [--workers 2]
        [--store results/maps/omega-er] [--scheduler tcp://host:8786] [--figure map.png]
        [--reset-angle]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def lle_periods(lle: np.ndarray, n_rec: np.ndarray, T: np.ndarray | None = None,
                stop: float = 0.0) -> np.ndarray:
    """Periods the LLE's neighbour integrates at each point (``lle`` [1/s] finite: it was computed)
    along a record of ``n_rec`` periods: all but the last, an upper bound with
    ``Settings.lle_stop`` (the store does not keep the count); with ``stop`` > 0 and the periods
    ``T``, an estimate of the stop instead: 40 periods (20 aligning + 20 counted, the least before
    it stops) where the exponent exceeds ``stop`` per period."""
    n = np.isfinite(lle) * np.maximum(np.asarray(n_rec) - 1, 0)
    if stop > 0 and T is not None:
        n = np.where(np.isfinite(lle) & (lle * T > stop), np.minimum(n, 40), n)
    return n


def simulated_work(ds, stop: float = 0.0) -> dict[str, float]:
    """Simulated seconds per point of a map store: transient, Poincaré record, LLE neighbour (the
    LLE along the record integrates the neighbour over the record), and the floor the
    classification needs whatever the transient (the record and LLE of the non-periodic points,
    max(16, 8 n) periods of an nT point); with ``Settings.lle_stop`` the LLE, the total and the
    floor are upper bounds, or estimates with ``stop`` (:func:`lle_periods`). ``one block``: the
    transient cut to one block (``cosim.settle.SAMPLED`` periods) at every settled and every
    non-periodic point, the least the settle test allows."""
    from cosim.settle import SAMPLED

    dims = ds["motion"].dims
    T = (2 * np.pi / ds["omega1"]).broadcast_like(ds["motion"]).transpose(*dims).values
    ok = ds["status"].values == "ok"
    n_tr = np.where(ds["n_transient"].values >= 0, ds["n_transient"].values, 0)
    n_rec = np.where(ds["n_periods"].values >= 0, ds["n_periods"].values, 0)
    lle = lle_periods(ds["lle"].values, n_rec, T, stop)
    periodic = ds["n"].values > 0
    floor = np.where(periodic, np.maximum(16, 8 * ds["n"].values), 100 + lle)
    block = np.where((ds["settled"].values > 0) | ~periodic, np.minimum(n_tr, SAMPLED), n_tr)
    out = {k: float(np.mean((v * T)[ok])) for k, v in
           (("transient", n_tr), ("record", n_rec), ("lle", lle), ("floor", floor), ("one block", block))}
    out["total"] = out["transient"] + out["record"] + out["lle"]
    return out


def main() -> None:
    from cosim.map_agreement import agreement, coexistence_summary
    from cosim.maps import FULL_SHAPE, PRESETS
    from cosim.studies import DEFAULT_FMU
    from cosim.sweep import run_sweep
    from cosim.sweep_spec import SweepSpec
    from gearbox_fmu.parameters import Parameters

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", choices=sorted(PRESETS), default="omega-er")
    ap.add_argument(
        "--rows", type=int, default=FULL_SHAPE[1], help="rows of the second axis (around Table 1's value)"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--store", type=Path, default=None, help="map store (default: a temporary folder)")
    ap.add_argument("--figure", type=Path, default=None, help="write the map PNG here")
    ap.add_argument("--grid", type=int, default=24, help="points of the fixed-settings grid (0: skip)")
    ap.add_argument("--no-compare", action="store_true", help="skip the Fig. 7 sweep at the map's speeds")
    ap.add_argument("--reset-angle", action="store_true",
                    help="map and references start every continued point with the free rotation's angle at 0")
    ap.add_argument("--no-self-check", dest="self_check", action="store_false",
                    help="skip the Fig. 7 sweep rerun with a 0.1 s longer transient (the reference's spread)")
    a = ap.parse_args()
    full = PRESETS[a.preset](fmu=str(DEFAULT_FMU))
    xname, yname = full.names
    y_all = np.asarray(full.axes[yname])
    y_ref = getattr(Parameters(), yname)
    i_ref = int(np.argmin(np.abs(y_all - y_ref)))
    lo = max(0, min(i_ref - a.rows // 2, len(y_all) - a.rows))
    rows = tuple(y_all[lo : lo + a.rows])
    spec = dataclasses.replace(full, axes={xname: full.axes[xname], yname: rows})
    if a.reset_angle:
        spec = dataclasses.replace(spec, settings=dataclasses.replace(spec.settings, reset_angle=True))
    tmp = tempfile.TemporaryDirectory(prefix="bench-map-")
    store = a.store or Path(tmp.name) / "map"
    print(f"map {a.preset}: {spec.shape[1]} x {spec.shape[2]} points x 2 branches = {spec.n_points}; "
          f"{a.workers if a.scheduler is None else 'Dask'} workers; cpu_count {os.cpu_count()}; "
          f"load {os.getloadavg()[0]:.1f}")
    t0 = time.perf_counter()
    rep = run_sweep(spec, store, scheduler=a.scheduler, workers=a.workers, desc=f"map {a.preset}")
    t_map = time.perf_counter() - t0
    print(rep)
    res = rep.result()
    ds = res.ds
    n_w = rep.workers
    per_map = float(np.nansum(ds["wall"].values)) / max(rep.computed, 1)
    print(f"map: {t_map:.1f} s wall, {rep.computed / t_map:.2f} points/s on {n_w} workers; "
          f"{per_map * 1e3:.1f} ms per point in the workers (transient periods: median "
          f"{np.nanmedian(np.where(ds.n_transient.values >= 0, ds.n_transient.values, np.nan)):.0f}; "
          f"settled {np.mean(ds.settled.values > 0):.0%} of the points)")
    work = simulated_work(ds)
    lle_note = " at most: the LLE stops early once clearly positive" if spec.settings.lle_stop > 0 else ""
    print(f"simulated time per point: {work['total']:.2f} s (transient {work['transient']:.2f} s, Poincaré "
          f"record {work['record']:.2f} s, LLE neighbour {work['lle']:.2f} s{lle_note}); "
          f"{1e3 * per_map / work['total']:.1f} ms of worker time per simulated second")
    t_floor = work["floor"] * per_map / work["total"] * 2 * FULL_SHAPE[0] * FULL_SHAPE[1] / n_w
    print(f"floor of the classification itself (no transient; 100 periods + LLE where not periodic, "
          f"max(16, 8n) where nT): {work['floor']:.2f} s per point = {t_floor:.0f} s for the full map on "
          f"{n_w} workers at this cost per simulated second")
    if a.figure:
        print(f"wrote {res.plot_maps(a.figure)}")
    from cosim.maps import study_row

    ref = study_row(spec)  # Table 1's row; the same chunks: the same history along ω
    fixed = ref.settings  # the studies' settings, also those of the fixed-settings grid
    per_fig7 = per_grid = float("nan")
    if not a.no_compare:
        t1 = time.perf_counter()
        ref_store = a.store.parent / (a.store.name + "-fig7") if a.store else Path(tmp.name) / "fig7"
        r7 = run_sweep(ref, ref_store, scheduler=a.scheduler, workers=a.workers,
                       desc="Fig. 7 sweep at the map's speeds")
        t7 = time.perf_counter() - t1
        per_fig7 = float(np.nansum(r7.result().ds["wall"].values)) / r7.computed
        st = r7.result().ds
        row = ds.sel({yname: y_all[i_ref]})
        print(f"Fig. 7 sweep at the map's {len(full.axes[xname])} speeds (fixed 3 s transients): "
              f"{t7:.1f} s wall; {per_fig7 * 1e3:.1f} ms per point")
        print(f"classes at the shared points ({yname} = {y_all[i_ref]:g}, both branches): "
              f"{agreement(row, st)} (goal >= 98 %)")
        print(coexistence_summary(row, st))
        if a.self_check:  # how reproducible the reference is: the same sweep, a 0.1 s longer transient
            other = dataclasses.replace(fixed, t_transient_cont=fixed.t_transient_cont + 0.1)
            ref2 = dataclasses.replace(ref, settings=other)
            s2 = run_sweep(ref2, Path(tmp.name) / "fig7-self", scheduler=a.scheduler, workers=a.workers,
                           desc="Fig. 7 sweep, transient + 0.1 s").result().ds
            print(f"the Fig. 7 sweep against itself with a {other.t_transient_cont:g} s transient: "
                  f"{agreement(s2, st)} (the reference's own reproducibility: a ceiling for the map's "
                  "agreement)")
            # points whose classes the reference keeps when its history changes
            robust = (s2.motion.values == st.motion.values) & (s2.impact.values == st.impact.values)
            print(f"where the reference keeps its classes with the longer transient: map "
                  f"{agreement(row, st, robust)}; at the other {(~robust).sum()}: motion "
                  f"{agreement(row, st, ~robust).motion:.1%}")
        up_down = np.mean(ds.motion.sel(branch="up").values != ds.motion.sel(branch="down").values)
        print(f"up and down branches differ (coexisting or unsettled) at {up_down:.1%} of the map's points")
    if a.grid > 0:
        w = np.linspace(full.axes[xname][0], full.axes[xname][-1], a.grid)
        g = SweepSpec({xname: tuple(w)}, Parameters(), fixed, fmu=spec.fmu)
        t2 = time.perf_counter()
        rg = run_sweep(g, Path(tmp.name) / "grid", scheduler=a.scheduler, workers=a.workers,
                       desc="fixed-settings grid")
        tg = time.perf_counter() - t2
        per_grid = float(np.nansum(rg.result().ds["wall"].values)) / rg.computed
        print(f"fixed-settings grid ({a.grid} independent points, 4 s + 100 T from equilibrium): "
              f"{tg:.1f} s wall; {per_grid * 1e3:.1f} ms per point")
    fixed_s = max(t_map - per_map * rep.computed / n_w, 0.0)
    n_full = 2 * FULL_SHAPE[0] * FULL_SHAPE[1]
    print(f"per point [ms]: map {per_map * 1e3:.1f} | Fig. 7 sweep {per_fig7 * 1e3:.1f} | fixed grid "
          f"{per_grid * 1e3:.1f}")
    print(f"full {FULL_SHAPE[0]} x {FULL_SHAPE[1]} map (x 2 branches = {n_full} points): "
          f"{fixed_s + per_map * n_full / n_w:.0f} s estimated on {n_w} workers (measured per-point cost "
          f"x points / workers + {fixed_s:.1f} s fixed); goal 300 s, at most 600 s")
    for n in (2, 8, 32, 128):
        print(f"  1000 x 500 map on {n:3d} workers: {(fixed_s + per_map * 2 * 1000 * 500 / n) / 60:.0f} min")


if __name__ == "__main__":
    main()
