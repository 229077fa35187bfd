"""Throughput of cosim.sweep.run_sweep on this machine: points/s per worker, speed-up 1 -> 2 workers.

The same small grid (ω1 × Tdr, independent points from equilibrium, short transients) is swept
into a fresh store with a local pool of 1 and then 2 worker processes ('spawn'). Printed for each:
the wall time including the pool start (spawn, imports, FMU instantiation, numba cache load),
the steady rate (points after each worker's first one), and the ratio of the two runs.

    .venv/bin/python benchmarks/bench_sweep_scale.py [--nx 8 --ny 4] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

import cosim  # noqa: F401  (its one documented preload, before any pythonfmu FMU)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cosim.studies import DEFAULT_FMU, Settings  # noqa: E402
from cosim.sweep import SweepSpec, run_sweep  # noqa: E402


def steady_rate(ds) -> tuple[float, int]:
    """Points per second per worker from the points' own wall times, each worker's first point excluded."""
    wall = ds["wall"].values.ravel()
    worker = ds["worker"].values.ravel()
    keep = np.ones(wall.size, bool)
    t0 = ds["t_start"].values.ravel()
    for w in set(worker):  # the first point of a worker pays the FMU instantiation
        idx = np.flatnonzero(worker == w)
        keep[idx[np.argmin(t0[idx])]] = False
    return float(keep.sum() / wall[keep].sum()), int(keep.sum())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nx", type=int, default=12, help="omega1 values (50..400 rad/s)")
    ap.add_argument("--ny", type=int, default=8, help="Tdr values (0..600 N.m)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--t-transient", type=float, default=1.0)
    ap.add_argument("--periods", type=int, default=100)
    args = ap.parse_args(argv)
    st = Settings(
        t_transient=args.t_transient, n_poincare=args.periods, n_window=4, samples_per_T=160
    )
    spec = SweepSpec(
        {"omega1": tuple(np.linspace(50, 400, args.nx)), "Tdr": tuple(np.linspace(0, 600, args.ny))},
        settings=st,
        fmu=str(DEFAULT_FMU),
    )
    print(
        f"grid {args.nx} x {args.ny} = {spec.n_points} points, transient {st.t_transient} s, "
        f"{st.n_poincare} Poincaré periods; {os.cpu_count()} CPUs"
    )
    res = {}
    for w in args.workers:
        d = Path(tempfile.mkdtemp(prefix=f"bench_sweep_{w}w_"))
        try:
            load = os.getloadavg()[0]
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            rep = run_sweep(spec, d / "store", workers=w, progress=False)
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's processes, reaped
            cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
            ds = rep.dataset()
            rate, n = steady_rate(ds)
            res[w] = rep.wall
            print(
                f"{w} worker(s): {rep.computed} points ({rep.failed} failed) in {rep.wall:.2f} s wall "
                f"-> {rep.computed / rep.wall:.2f} points/s, {rep.computed / rep.wall / w:.2f} points/s per "
                f"worker (incl. start); steady {rate:.2f} points/s per worker ({n} points); workers' CPU "
                f"{cpu:.1f} s = {cpu / rep.wall:.2f} cores busy; load average before {load:.2f}"
            )
        finally:
            shutil.rmtree(d, ignore_errors=True)
    if 1 in res and 2 in res:
        print(f"speed-up 1 -> 2 workers (wall, same grid): {res[1] / res[2]:.2f}x")
        if os.getloadavg()[0] > (os.cpu_count() or 1):
            print("note: the load average exceeds the CPU count: other processes share the CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
