"""Benchmark: a computed map's rows against the studies' sweep at the same row.

For each row value given (of the map's second axis), runs the 1-D continuation sweep along ω at
the map's speeds with the studies' settings (:func:`cosim.maps.study_settings`: fixed 3 s
transients, 100 Poincaré periods, the studies' step; same chunks, both branches) and prints the
share of points where the map's motion and impact classes equal the sweep's. The Table-1 row
is what ``bench_map.py`` checks; other rows show whether the agreement holds away from it.

    .venv/bin/python benchmarks/bench_map_rows.py results/maps/omega-er --rows 20e-6 300e-6
        [--preset omega-er] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    import json

    from cosim.maps import PRESETS, study_row
    from cosim.studies import DEFAULT_FMU
    from cosim.sweep import run_sweep
    from cosim.sweep_result import SweepResult

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("store", type=Path, help="a map's store (gearbox-cosim sweep --preset ... --store)")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="omega-er", help="the preset that made it")
    ap.add_argument("--rows", type=float, nargs="+", required=True, help="values of the second axis (SI)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    spec = PRESETS[a.preset](fmu=str(DEFAULT_FMU))
    if json.loads((a.store / "manifest.json").read_text())["hash"] != spec.digest():
        raise SystemExit(f"{a.store} was not made by --preset {a.preset} with this code and FMU")
    ds = SweepResult.load(a.store).ds
    yname = spec.names[1]
    with tempfile.TemporaryDirectory(prefix="map-rows-") as tmp:
        for i, v in enumerate(a.rows):
            row = ds.sel({yname: v}, method="nearest")
            y = float(row[yname])
            if abs(y - v) > 1e-9 * max(abs(v), 1.0):
                raise SystemExit(f"{yname}={v:g} is not a row of the map (nearest: {y:g})")
            t0 = time.perf_counter()
            r = run_sweep(study_row(spec, y), Path(tmp) / f"row{i}", workers=a.workers,
                          desc=f"studies' sweep, {yname}={y:g}")
            d = r.result().ds
            sm = row.motion.values == d.motion.values
            si = row.impact.values == d.impact.values
            print(f"{yname} = {y:g}: {sm.size} points, motion {sm.mean():.1%}, impact {si.mean():.1%}, both "
                  f"{(sm & si).mean():.1%} (the sweep: {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
