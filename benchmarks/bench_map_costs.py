"""Benchmark: where a computed map's worker time went, by the kind of point (from its store).

For each map store given, prints the points and the share of the workers' time taken by the
settled points (transient ended once the Poincaré sequence repeated, short record), the
periodic points that did not settle (the studies' fixed cap and full record), and the
non-periodic ones (cap, full record and the LLE), with the mean time of each; and, of the
continued points that settled, the share that needed more than 0.5, 1, 1.5, 2 and 2.5 s of
transient: those a shorter cap than the studies' 3 s would have classified from a state that
had not settled.

    .venv/bin/python benchmarks/bench_map_costs.py results/maps/omega-er results/maps/omega-Tdr
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

CAPS = (0.5, 1.0, 1.5, 2.0, 2.5)  # s of transient


def costs(ds) -> tuple[dict[str, tuple[int, float, float]], dict[float, float]]:
    """({kind: (points, share of the worker time, mean worker time [s])}, {t: share of all points
    continued and settled after more than t seconds of transient})."""
    ok = ds["status"].values == "ok"
    wall = np.where(ok, ds["wall"].values, 0.0)
    settled = ok & (ds["settled"].values > 0)
    periodic = ok & (ds["n"].values > 0)
    kinds = {
        "settled": settled,
        "periodic, not settled": periodic & ~settled,
        "non-periodic": ok & ~periodic & ~settled,
    }
    total = float(wall.sum())
    out = {k: (int(m.sum()), float(wall[m].sum()) / total, float(wall[m].mean()) if m.any() else np.nan)
           for k, m in kinds.items()}
    t_tr = ds["n_transient"].values * ds["T"].values
    late = settled & (ds["position"].values > 0)
    return out, {c: float(np.sum(late & (t_tr > c))) / ok.size for c in CAPS}


def main() -> None:
    from cosim.sweep_result import SweepResult

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stores", type=Path, nargs="+", help="map stores (gearbox-cosim sweep --preset ...)")
    a = ap.parse_args()
    for store in a.stores:
        ds = SweepResult.load(store).ds
        kinds, late = costs(ds)
        print(f"{store}: {int(np.sum(ds['status'].values == 'ok'))} points, "
              f"{float(np.nansum(ds['wall'].values)):.1f} s of worker time")
        for k, (n, share, mean) in kinds.items():
            print(f"  {k:<22s} {n:6d} points  {share:6.1%} of the time  {mean * 1e3:6.1f} ms each")
        shares = ", ".join(f"{c:g} s: {v:.2%}" for c, v in late.items())
        print(f"  continued and settled after more than {shares} of the points")


if __name__ == "__main__":
    main()
