"""How a sweep's wall time grows with its points and workers, and where the fixed costs are.

Maps of short points (rows along ω continued up and down, ``--transient`` s and ``--periods``
Poincaré periods per point: the engine's costs, not the physics') of 100, 1 000 and 10 000
points, each on 1 and 2 local workers, into fresh stores. Printed per run: wall time, points/s,
the workers' summed point time, and the rest (pool start, FMU instantiation, store writes and
consolidation: the fixed and per-point costs of the engine). A least-squares fit
``wall = fixed + points x cost / workers`` gives the fixed cost and the cost per point; the
figure (``--figure``) shows wall time against points for each number of workers.

    .venv/bin/python benchmarks/bench_sweep_cost.py [--points 100 1000 10000] [--workers 1 2]
        [--figure docs/sweep_cost.png]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def shape_for(n: int) -> tuple[int, int]:
    """(ω values, rows) with 2 x ω x rows = n (two branches)."""
    rows = max(1, int(round(np.sqrt(n / 2 / 4))))
    return max(2, n // (2 * rows)), rows


def main() -> None:
    from cosim.studies import DEFAULT_FMU, Settings
    from cosim.sweep import run_sweep
    from cosim.sweep_spec import SweepSpec

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--transient", type=float, default=0.05, help="transient of every point [s]")
    ap.add_argument("--periods", type=int, default=10, help="Poincaré periods per point")
    ap.add_argument("--figure", type=Path, default=None)
    a = ap.parse_args()
    st = Settings(t_transient=a.transient, t_transient_cont=a.transient, n_poincare=a.periods, n_window=1,
                  samples_per_T=32, steps_per_T=1, lle_periods=0)
    print(f"cpu_count {os.cpu_count()}, load {os.getloadavg()[0]:.1f}; "
          f"points of {a.transient} s + {a.periods} T")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-cost-") as tmp:
        for n in a.points:
            nx, ny = shape_for(n)
            axes = {"omega1": tuple(np.linspace(300.0, 900.0, nx)),
                    "er": tuple(np.linspace(20e-6, 60e-6, ny))}
            spec = SweepSpec(axes, settings=st, fmu=str(DEFAULT_FMU), continuation="omega1", n_chunks=1)
            for w in a.workers:
                t0 = time.perf_counter()
                rep = run_sweep(spec, Path(tmp) / f"s{n}-{w}", workers=w, progress=False)
                t_run = time.perf_counter() - t0
                t1 = time.perf_counter()
                ds = rep.result().ds
                t_load = time.perf_counter() - t1
                busy = float(np.nansum(ds["wall"].values))
                rows.append((spec.n_points, w, t_run, busy, t_load))
                print(f"{spec.n_points:6d} points ({nx} x {ny} x 2), {w} worker(s): {t_run:7.1f} s wall, "
                      f"{spec.n_points / t_run:6.1f} points/s; workers busy {busy / w:7.1f} s each; engine "
                      f"and pool rest {t_run - busy / w:5.1f} s; consolidation {t_load:5.1f} s")
    R = np.array(rows)
    A = np.column_stack([np.ones(len(R)), R[:, 0] / R[:, 1]])
    (fixed, per), *_ = np.linalg.lstsq(A, R[:, 2], rcond=None)
    print(f"fit: wall = {fixed:.1f} s + points x {per * 1e3:.2f} ms / workers")
    for w in a.workers:
        sel = R[:, 1] == w
        if sel.sum() >= 1:
            print(f"  {w} worker(s): {np.mean(R[sel, 0] / R[sel, 2]):.1f} points/s on average")
    if a.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for w in a.workers:
            sel = R[:, 1] == w
            ax[0].loglog(R[sel, 0], R[sel, 2], "o-", label=f"{w} worker(s), measured")
            x = np.logspace(np.log10(R[:, 0].min()), np.log10(R[:, 0].max()), 50)
            ax[0].loglog(x, fixed + x * per / w, "--", lw=0.8, label=f"{w} worker(s), fit")
        ax[0].set_xlabel("points [1]")
        ax[0].set_ylabel("wall time [s]")
        ax[0].set_title(f"fit: {fixed:.1f} s fixed + {per * 1e3:.1f} ms per point / workers", fontsize=9)
        ax[0].legend(fontsize=8)
        n_max = R[:, 0].max()
        sel = R[:, 0] == n_max
        ax[1].plot(R[sel, 1], R[sel, 2], "o-", label=f"{int(n_max)} points, measured")
        ax[1].plot(R[sel, 1], fixed + n_max * per / R[sel, 1], "--", label="fit")
        ax[1].set_xlabel("workers [1]")
        ax[1].set_ylabel("wall time [s]")
        ax[1].legend(fontsize=8)
        fig.suptitle(f"sweep engine cost (points of {a.transient} s + {a.periods} T; machine load "
                     f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", fontsize=9)
        fig.tight_layout()
        a.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.figure, dpi=100)
        print(f"wrote {a.figure}")


if __name__ == "__main__":
    main()
