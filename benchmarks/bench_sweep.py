"""Benchmark: the full Fig. 7 sweep through the FMU on 2 cores, and the same sweep on the library.

851 speeds ω ∈ [50, 900] rad/s at 1 rad/s, continued upward (one branch; the report runs both),
each point ≥ 3 s of transient then 100 Poincaré points (plus the sampled window of the last
periods). Both paths use the same chunking on the same number of worker processes ('spawn').
Goal: FMU path ≤ 60 s (at most 120 s); FMU / library ≤ 1.3.

    .venv/bin/python benchmarks/bench_sweep.py [--points 851] [--workers 2] [--steps-per-T 64]

``--points`` takes a subset of the speeds (evenly spaced) for a quick look; the times printed
are measured in this run.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import cosim  # noqa: F401  (its one documented preload, before any pythonfmu FMU)


def main() -> None:
    from cosim.studies import DEFAULT_FMU, Settings
    from cosim.sweep import sweep

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=851, help="speeds (default 851 = 1 rad/s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunks", type=int, default=None, help="chunks (default = workers)")
    ap.add_argument("--steps-per-T", type=int, default=1, help="communication steps per forcing period")
    ap.add_argument("--samples-per-T", type=int, default=160, help="window sampling per period (to 4 f_m)")
    ap.add_argument(
        "--n-window", type=int, default=6, help="finely sampled periods at the end of each point (f_r/6 bins)"
    )
    ap.add_argument("--h-max", type=float, default=2e-5, help="internal step bound [s]")
    ap.add_argument("--transient", type=float, default=3.0, help="transient of every point [s] (>= 3)")
    ap.add_argument("--skip-library", action="store_true")
    a = ap.parse_args()
    values = np.linspace(50.0, 900.0, 851)
    if a.points < 851:
        values = values[np.unique(np.linspace(0, 850, a.points).round().astype(int))]
    chunks = a.chunks or a.workers
    st = Settings(
        t_transient=a.transient,
        t_transient_cont=a.transient,
        n_poincare=100,
        n_window=a.n_window,
        samples_per_T=a.samples_per_T,
        steps_per_T=a.steps_per_T,
        h_max=a.h_max,
        lle_periods=0,
    )
    sim_time = sum(
        np.ceil(a.transient * w / (2 * np.pi) - 1e-9) * 2 * np.pi / w + 100 * 2 * np.pi / w for w in values
    )
    print(
        f"Fig. 7 sweep: {len(values)} speeds, up branch, {chunks} chunks on {a.workers} workers "
        f"(cpu_count {os.cpu_count()}); {a.transient} s transient + 100 Poincaré points per point; "
        f"{sim_time:.0f} s simulated; communication step T/{a.steps_per_T}, window {a.n_window} T at "
        f"T/{a.samples_per_T}; h_max {a.h_max:g} s"
    )
    # warm-up here, untimed: numba compiles (or loads) the kernels into its on-disk cache, which
    # the workers then load; without it a stale cache would be compiled inside the first path's time
    from dataclasses import replace as _replace

    from cosim.studies import make_runner, run_case
    from gearbox_fmu.parameters import Parameters

    for backend in ("fmu", "library"):
        warm = _replace(st, backend=backend, t_transient=0.01, n_poincare=2, n_window=1)
        r = make_runner(warm, DEFAULT_FMU)
        try:
            run_case(r, Parameters(omega1=float(values[0])), warm)
        finally:
            r.close()
    res = {}
    for backend in ("fmu",) + (() if a.skip_library else ("library",)):
        from dataclasses import replace

        t0 = time.perf_counter()
        ds = sweep(
            "omega1",
            values,
            st=replace(st, backend=backend),
            branches=("up",),
            n_chunks=chunks,
            workers=a.workers,
            fmu=DEFAULT_FMU,
            desc=f"{backend} path",
        ).ds
        res[backend] = time.perf_counter() - t0
        pts = float(ds.wall.sum())
        per_chunk = [float(ds.wall.where(ds.chunk_id == k).sum()) for k in range(chunks)]
        print(
            f"{backend:8s}: {res[backend]:7.1f} s wall ({pts:.1f} s summed over points; "
            f"{pts / len(values) * 1e3:.1f} ms per point; per chunk "
            f"{', '.join(f'{x:.1f}' for x in per_chunk)} s)"
        )
        res[backend + "_ds"] = ds
    if "library" in res:
        ratio = res["fmu"] / res["library"]
        a_f = res["fmu_ds"].poincare.sel(var="x1").values
        a_l = res["library_ds"].poincare.sel(var="x1").values
        err = np.nanmax(np.abs(a_f - a_l)) / np.nanmax(np.abs(a_l))
        same = float(np.mean(res["fmu_ds"].motion.values == res["library_ds"].motion.values))
        print(f"ratio FMU / library: {ratio:.2f} (goal <= 1.3)")
    if len(values) == 851:
        t_full, what = res["fmu"], "measured"
    else:  # the points' time scaled to 851 speeds over the workers, plus this run's fixed part
        pts = float(res["fmu_ds"].wall.sum())
        fixed = max(res["fmu"] - pts / a.workers, 0.0)
        t_full = fixed + pts * 851 / len(values) / a.workers
        what = (f"estimated from {len(values)} speeds: point time x {851 / len(values):.1f} / workers "
                f"+ {fixed:.1f} s")
    print(
        f"FMU path, full 851-speed sweep: {t_full:.0f} s ({what}); goal 60 s, at most 120 s: "
        f"{'met' if t_full <= 60 else ('within the maximum' if t_full <= 120 else 'missed')}"
    )
    if "library" in res:
        print(
            f"max |x1 FMU - x1 library| at the sections / max |x1|: {err:.2e}; same motion class at "
            f"{same:.0%} of the speeds"
        )


if __name__ == "__main__":
    main()
