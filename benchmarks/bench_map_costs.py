"""Benchmark: where a computed map's worker time went, by the kind of point (from its store).

For each map store given, prints the points and the share of the workers' time taken by the
settled points (transient ended once the Poincaré sequence repeated, short record), the
periodic points that did not settle (the studies' fixed cap and full record), and the
non-periodic ones (cap, full record and the LLE), with the mean time of each; and, of the
continued points that settled, the share that needed more than 0.5, 1, 1.5, 2 and 2.5 s of
transient: those a shorter cap than the studies' 3 s would have classified from a state that
had not settled; and, at the map's own worker time per simulated second, the wall time of the
classification alone and of the least transient the settle test allows (:func:`least_work`).

    .venv/bin/python benchmarks/bench_map_costs.py results/maps/omega-er results/maps/omega-Tdr \
        --figure docs/map_costs.png

``--figure``: for each map, the worker time per grid cell (:func:`cosim.maps.cost_map`) and the
time along the first axis by kind of point.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_map import simulated_work

CAPS = (0.5, 1.0, 1.5, 2.0, 2.5)  # s of transient
#: the issue's goal for one map: 5 min of wall time on 2 workers (the budget lines of --figure)
GOAL_WALL, GOAL_WORKERS = 300.0, 2


def costs(ds) -> tuple[dict[str, tuple[int, float, float]], dict[float, float]]:
    """({kind: (points, share of the worker time, mean worker time [s])}, {t: share of all points
    continued and settled after more than t seconds of transient})."""
    ok = ds["status"].values == "ok"
    wall = np.where(ok, ds["wall"].values, 0.0)
    masks = kinds(ds)
    settled = masks["settled"]
    total = float(wall.sum())
    out = {k: (int(m.sum()), float(wall[m].sum()) / total, float(wall[m].mean()) if m.any() else np.nan)
           for k, m in masks.items()}
    t_tr = ds["n_transient"].values * ds["T"].values
    late = settled & (ds["position"].values > 0)
    return out, {c: float(np.sum(late & (t_tr > c))) / ok.size for c in CAPS}


def _along(ax, ds, kinds_of: dict[str, np.ndarray]) -> None:
    """Worker time per value of the first axis (the other axis and the branches summed), stacked
    by kind of point, in s."""
    from cosim.maps import axis_display

    x = [d for d in ds["status"].dims if d != "branch"][0]
    xv, xl = axis_display(ds, x)
    wall = np.where(ds["status"].values == "ok", ds["wall"].values, 0.0)
    axes = tuple(i for i, d in enumerate(ds["status"].dims) if d != x)
    parts = [np.where(m, wall, 0.0).sum(axis=axes) for m in kinds_of.values()]
    ax.stackplot(xv, parts, labels=list(kinds_of), colors=("#4575b4", "#91bfdb", "#d73027"), alpha=0.9)
    budget = GOAL_WALL * GOAL_WORKERS / len(xv)
    ax.axhline(budget, color="k", ls="--", lw=1.2,
               label=f"{GOAL_WALL / 60:g} min on {GOAL_WORKERS} workers: {budget:.1f} s a column")
    ax.set_xlabel(xl)
    ax.set_ylabel("worker time per grid column [s]")
    ax.set_xlim(xv[0], xv[-1])
    ax.set_ylim(0, 1.3 * float(np.sum(parts, axis=0).max()))  # room for the legend
    ax.legend(fontsize=8, frameon=False, loc="upper center", ncol=2)
    ax.set_title("per column (the other axis and both branches summed), by kind of point", fontsize=9)


def figure(datasets: list, path: Path) -> Path:
    """Per map: the cost map and the time along its first axis by kind of point (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.maps import cost_map
    from cosim.plots import save_png

    fig, axs = plt.subplots(len(datasets), 2, figsize=(13, 4.6 * len(datasets)), squeeze=False,
                            gridspec_kw={"width_ratios": (1.25, 1)})
    for row, ds in zip(axs, datasets, strict=True):
        cost_map(ds, row[0])
        _along(row[1], ds, kinds(ds))
    return save_png(fig, path)


def least_work(ds) -> dict[str, float]:
    """Seconds of wall time on ``GOAL_WORKERS`` workers at the map's own worker time per simulated
    second (the LLE's neighbour counted as ``Settings.lle_stop`` would end it, an estimate:
    :func:`bench_map.simulated_work`), for less simulated work than the map did:

    - ``floor``: the classification alone, no transient (100 periods and the LLE at non-periodic
      points, max(16, 8 n) at nT points);
    - ``one block``: the floor, plus a transient of at most one block (``cosim.settle.SAMPLED``
      periods) at every settled and every non-periodic point; the other points keep their
      transients. No settled point can stop sooner (the settle test and the jump's fit take one
      block), and none of those runs to the cap. Like the rate, it leaves out the chaos checks'
      neighbours (the store does not say which point had one);
    - ``now``: the map's own work at the same rate: its worker time summed over the workers.

    Also ``rate``, the worker time per simulated second [s/s]."""
    w = simulated_work(ds, float(ds.attrs.get("settings.lle_stop", 0.0) or 0.0))
    n_ok = int(np.sum(ds["status"].values == "ok"))
    rate = float(np.sum(ds["wall"].values[ds["status"].values == "ok"])) / (w["total"] * n_ok)
    per = rate * n_ok / GOAL_WORKERS  # simulated seconds a point -> wall seconds of the map
    return {"floor": per * w["floor"], "one block": per * (w["floor"] + w["one block"]),
            "now": per * w["total"], "rate": rate}


def kinds(ds) -> dict[str, np.ndarray]:
    """Masks of the kinds of point of :func:`costs` (ok points only)."""
    ok = ds["status"].values == "ok"
    settled = ok & (ds["settled"].values > 0)
    periodic = ok & (ds["n"].values > 0)
    return {"settled": settled, "periodic, not settled": periodic & ~settled,
            "non-periodic": ok & ~periodic & ~settled}


def main() -> None:
    from cosim.sweep_result import SweepResult

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stores", type=Path, nargs="+", help="map stores (gearbox-cosim sweep --preset ...)")
    ap.add_argument("--figure", type=Path, help="also draw the costs (PNG)")
    a = ap.parse_args()
    datasets = []
    for store in a.stores:
        ds = SweepResult.load(store).ds
        datasets.append(ds)
        by_kind, late = costs(ds)
        print(f"{store}: {int(np.sum(ds['status'].values == 'ok'))} points, "
              f"{float(np.nansum(ds['wall'].values)):.1f} s of worker time")
        for k, (n, share, mean) in by_kind.items():
            print(f"  {k:<22s} {n:6d} points  {share:6.1%} of the time  {mean * 1e3:6.1f} ms each")
        shares = ", ".join(f"{c:g} s: {v:.2%}" for c, v in late.items())
        print(f"  continued and settled after more than {shares} of the points")
        lw = least_work(ds)
        print(f"  at this map's {lw['rate'] * 1e3:.2f} ms of worker time per simulated second, on "
              f"{GOAL_WORKERS} workers: its own work {lw['now']:.0f} s; the classification alone "
              f"{lw['floor']:.0f} s; with at most one block of transient at every settled and "
              f"non-periodic point {lw['one block']:.0f} s (goal {GOAL_WALL:.0f} s)")
    if a.figure:
        print(f"figure: {figure(datasets, a.figure)}")


if __name__ == "__main__":
    main()
