"""Benchmark: periodic orbits through the gearbox FMU.

Prints (1) one orbit's Floquet multipliers at ω1 = 300 rad/s: the finite-difference monodromy
through the FMU (16 perturbed FMU runs of one period) against the library's variational
equations (baseline, same run); (2) the 1T branch over ω1 ∈ [50, 900] rad/s through the FMU,
multipliers and special points included, against the brute-force up/down sweep of the same
range (Fig. 7's quick grid, :func:`cosim.orbits.fig7_sweep`; baseline, same run; skipped with
``--no-sweep``). Goals: ≤ 1 s for (1), ≤ 60 s on 2 cores for (2).

Usage: ``python benchmarks/bench_orbits.py [--lo 50 --hi 900] [--workers 1] [--no-sweep]``
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMU = ROOT / "build" / "GearRotorBearing.fmu"


def main() -> None:
    import numpy as np
    import scipy.linalg  # noqa: F401  (before any pythonfmu FMU)

    from cosim.orbit_fmu import PeriodMapFMU
    from cosim.orbits import compute, fig7_sweep, seeds_from_sweep
    from cosim.shooting import ShootingMap, shoot, transient_guess
    from gearbox_fmu.parameters import Parameters
    from gearbox_fmu.variational import monodromy

    ap = argparse.ArgumentParser()
    ap.add_argument("--lo", type=float, default=50.0)
    ap.add_argument("--hi", type=float, default=900.0)
    ap.add_argument("--workers", type=int, default=1, help="processes for the perturbed runs")
    ap.add_argument("--no-sweep", action="store_true", help="no brute-force baseline; transient starts")
    ap.add_argument(
        "--sweep",
        default=None,
        help="a saved sweep (netCDF) instead of running it: its own recorded wall time is the baseline",
    )
    a = ap.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")

    # (1) one orbit's multipliers
    p = Parameters(omega1=300.0)
    fm = PeriodMapFMU(FMU)
    pm = ShootingMap(fm)
    orbit = shoot(pm, p, transient_guess(pm, p, 1.0), 1)
    monodromy(p, orbit.y0, 1)  # compile (cached)
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        pm.monodromy(p, orbit.z0, 1)
    t_fd = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        v = monodromy(p, orbit.y0, 1)
    t_var = (time.perf_counter() - t0) / reps
    print(
        f"one orbit's multipliers (omega1 = 300 rad/s, {v.crossings} crossings of +-b a period): "
        f"FMU finite differences {t_fd:.3f} s (goal <= 1 s), library variational {t_var:.3f} s, "
        f"ratio {t_fd / t_var:.2f}"
    )
    pm.close()
    fm.close()

    # (2) the 1T branch over the range
    sweep = None
    t_sweep = float("nan")
    if a.sweep:
        import xarray as xr

        from cosim.orbits import sweep_dataset

        sweep = xr.load_dataset(a.sweep)
        t_sweep = float(sweep.attrs["wall_time_s"])
        sweep = sweep_dataset(sweep).sel(value=slice(a.lo, a.hi))
        print(
            f"brute-force up/down sweep from {a.sweep}: {sweep.sizes['value']} values x 2 branches, "
            f"{t_sweep:.1f} s when it ran ({len(seeds_from_sweep(sweep))} 1T points seed the continuation)"
        )
    elif not a.no_sweep:
        t0 = time.perf_counter()
        from cosim.orbits import sweep_dataset

        sweep = sweep_dataset(fig7_sweep(True, workers=2, fmu=FMU, progress=False, lo=a.lo, hi=a.hi))
        t_sweep = time.perf_counter() - t0
        print(
            f"brute-force up/down sweep, {sweep.sizes['value']} values x 2 branches: {t_sweep:.1f} s "
            f"({len(seeds_from_sweep(sweep))} 1T points seed the continuation)"
        )
    t0 = time.perf_counter()
    branches = compute(
        "omega1", a.lo, a.hi, sweep=sweep, fmu=FMU, switch_pd=False, workers=a.workers, progress=False
    )
    t_br = time.perf_counter() - t0
    pts = sum(len(b) for b in branches)
    ev = sum(b.attrs.get("evaluations", 0) for b in branches)
    cover = sum(max(b.lam) - min(b.lam) for b in branches if len(b))
    print(
        f"1T orbits over omega1 in [{a.lo:g}, {a.hi:g}] rad/s through the FMU: {t_br:.1f} s (goal <= 60 s), "
        f"{len(branches)} piece(s), {pts} points, {ev} FMU runs ({ev / max(pts, 1):.1f} a point, "
        f"{1e3 * t_br / max(ev, 1):.2f} ms/run), {cover:.0f} rad/s covered, {a.workers} worker(s)"
        + (f"; ratio to the sweep {t_br / t_sweep:.2f}" if sweep is not None else "")
        + f"; load average now {os.getloadavg()[0]:.1f}"
    )
    if sweep is not None:
        from cosim.orbits import agreement

        ag = agreement(branches, sweep)
        print(
            f"brute-force 1T points with a stable 1T orbit at their omega1: {ag['exists']} of {ag['total']} "
            f"({100 * ag['fraction']:.0f} %)"
        )
    for b in branches:
        print("  " + b.summary())
    _ = np


if __name__ == "__main__":
    main()
