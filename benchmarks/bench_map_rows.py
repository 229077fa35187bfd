"""Benchmark: a computed map's rows against the studies' sweep at the same row.

For each row value given (of the map's second axis), runs the 1-D continuation sweep along ω at
the map's speeds with the studies' settings (:func:`cosim.maps.study_settings`: fixed 3 s
transients, 100 Poincaré periods, the studies' step; same chunks, both branches) and prints the
share of points where the map's motion and impact classes equal the sweep's, in all and split by
coexistence (:func:`cosim.map_agreement.agreement_by_coexistence`). The Table-1 row
is what ``bench_map.py`` checks; other rows show whether the agreement holds away from it.

    .venv/bin/python benchmarks/bench_map_rows.py results/maps/omega-er --rows 20e-6 300e-6
        [--preset omega-er] [--workers 2] [--t-transient 3 6] [--study-step 1]
        [--figure docs/map_agreement.png] [--orbits [all]]

``--study-step``: also the studies' sweep on its own grid along ω (every DW rad/s, the Fig. 7
study's 1 rad/s: a finer continuation than the map's), compared with the map at the speed of that
grid nearest each of the map's.

``--orbits``: at the points where neither sweep's branches differ and the motion classes do,
each nT class is checked by its orbit's Floquet multipliers, shot through the FMU from the end
state its sweep stored (:func:`cosim.map_verdicts.orbit_checks`): which class the point's own
dynamics supports, whatever the transients; and the share of those points where each sweep's
class is the point's (equal classes, or a stable orbit of the point). ``--orbits all``: at every
point, coexisting branches included (there a stable orbit is one of the point's attractors).

``--t-transient``: the studies' sweep once per continued transient given (s; default: the studies'
own 3 s), each against the map, the sweeps against each other, and the map against the longest
at the points where all the sweeps agree: whether a difference is the map's or the reference's
own transient (the lightly damped modes, τ up to 0.95 s, have not died out after 3 s everywhere).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np


def main() -> None:
    import json

    from cosim.map_agreement import (
        GROUPS,
        agreement,
        agreement_by_coexistence,
        coexistence_summary,
        group_texts,
        plot_row_agreement,
        pooled,
    )
    from cosim.maps import PRESETS, axis_display, study_row, unit_label
    from cosim.studies import DEFAULT_FMU
    from cosim.sweep import run_sweep
    from cosim.sweep_result import SweepResult

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("store", type=Path, help="a map's store (gearbox-cosim sweep --preset ... --store)")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="omega-er", help="the preset that made it")
    ap.add_argument("--rows", type=float, nargs="+", required=True, help="values of the second axis (SI)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-transient", type=float, nargs="+", default=None, metavar="S",
                    help="continued transients of the studies' sweeps (s; default: the studies' own)")
    ap.add_argument("--study-step", type=float, default=None, metavar="DW",
                    help="also the studies' sweep on its own ω grid with this step (rad/s; the Fig. 7 "
                         "study's is 1), compared at the speed nearest each of the map's")
    ap.add_argument("--orbits", nargs="?", const="neither", choices=("neither", "all"), default=None,
                    help="check the differing classes by the Floquet multipliers of the nT orbits, shot "
                         "through the FMU: where neither sweep's branches differ (default), or at all points")
    ap.add_argument("--figure", type=Path, default=None,
                    help="PNG of the first row's classes along ω: the map's and each sweep's branches")
    a = ap.parse_args()
    if a.t_transient is not None and not all(0 < t < 100 for t in a.t_transient):
        raise SystemExit(f"--t-transient {a.t_transient}: each must be in (0, 100) s")
    if a.study_step is not None and not 0 < a.study_step <= 100:
        raise SystemExit(f"--study-step {a.study_step}: must be in (0, 100] rad/s")
    spec = PRESETS[a.preset](fmu=str(DEFAULT_FMU))
    if json.loads((a.store / "manifest.json").read_text())["hash"] != spec.digest():
        raise SystemExit(f"{a.store} was not made by --preset {a.preset} with this code and FMU")
    ds = SweepResult.load(a.store).ds
    xname, yname = spec.names
    by_group: dict[str, list] = {g: [] for g in ("all", *GROUPS)}  # the map against the first sweep
    verdicts: Counter = Counter()  # the Floquet checks' verdicts, over the rows
    with tempfile.TemporaryDirectory(prefix="map-rows-") as tmp:
        for i, v in enumerate(a.rows):
            row = ds.sel({yname: v}, method="nearest")
            y = float(row[yname])
            if abs(y - v) > 1e-9 * max(abs(v), 1.0):
                raise SystemExit(f"{yname}={v:g} is not a row of the map (nearest: {y:g})")
            refs = {}
            for t in a.t_transient or [None]:
                ref = study_row(spec, y)
                if t is not None:
                    st = dataclasses.replace(ref.settings, t_transient_cont=t)
                    ref = dataclasses.replace(ref, settings=st)
                t_ref = ref.settings.t_transient_cont
                t0 = time.perf_counter()
                d = run_sweep(ref, Path(tmp) / f"row{i}-{t_ref:g}", workers=a.workers,
                              desc=f"studies' sweep, {yname}={y:g}, {t_ref:g} s").result().ds
                if not refs:
                    for g, ag in agreement_by_coexistence(row, d).items():
                        by_group[g].append(ag)
                    if a.orbits:
                        verdicts += _orbit_checks(spec, yname, y, row, d, a.workers, a.orbits)
                refs[t_ref] = d
                print(f"{yname} = {y:g}, the studies' sweep with {t_ref:g} s continued transients: "
                      f"{agreement(row, d)} (the sweep: {time.perf_counter() - t0:.1f} s)")
                print(coexistence_summary(row, d))
            for (ta, da), (tb, db) in itertools.combinations(refs.items(), 2):
                print(f"  the {ta:g} s and the {tb:g} s sweeps against each other: {agreement(da, db)}")
                print(coexistence_summary(da, db, (f"the {ta:g} s sweep", f"the {tb:g} s sweep")))
            if len(refs) > 1:
                first = next(iter(refs.values())).motion.values
                same = np.logical_and.reduce([d.motion.values == first for d in refs.values()])
                print(f"  where all {len(refs)} sweeps have the same motion class ({same.sum()} of "
                      f"{same.size} points): the map {agreement(row, refs[max(refs)], same)}")
            if a.study_step is not None:  # the studies' own grid, each map speed at its nearest
                ref = study_row(spec, y)
                w = np.asarray(ref.axes[xname])
                grid = np.arange(w[0], w[-1] + 0.5 * a.study_step, a.study_step)
                ref = dataclasses.replace(ref, axes={xname: tuple(float(g) for g in grid)})
                t0 = time.perf_counter()
                d = run_sweep(ref, Path(tmp) / f"row{i}-grid", workers=a.workers,
                              desc=f"studies' sweep, {yname}={y:g}, every {a.study_step:g} rad/s").result().ds
                near = d.sel({xname: w}, method="nearest")
                off = float(np.max(np.abs(near[xname].values - w)))
                near = near.assign_coords({xname: w})
                print(f"{yname} = {y:g}, the studies' sweep on their own grid ({len(grid)} speeds, every "
                      f"{a.study_step:g} rad/s; {time.perf_counter() - t0:.1f} s), at the nearest speed (at "
                      f"most {off:.2f} rad/s away): the map {agreement(row, near)}")
                print(coexistence_summary(row, near, ("the map", f"the {a.study_step:g} rad/s sweep")))
                first = next(iter(refs.values()))  # the studies' sweep at the map's speeds
                print(f"  that sweep against the one at the map's speeds: {agreement(near, first)}")
            if a.figure and i == 0:
                strips = {"the map": row} | {f"the studies' {t:g} s sweep": d for t, d in refs.items()}
                yv, ylab = axis_display(row, yname)  # the row's value in the map's display unit
                label = f"{yname} = {float(yv):.4g} {unit_label(row, yname)}"
                print(f"wrote {plot_row_agreement(strips, a.figure, title=f'the {a.preset} map at {label}')}")
    if a.orbits:
        print(f"Floquet checks over {len(a.rows)} row(s): {_tally(verdicts)}")
        print(f"  {_right(verdicts)}")
    if len(a.rows) > 1:
        t_first = (a.t_transient or [study_row(spec).settings.t_transient_cont])[0]
        print(f"all {len(a.rows)} rows, the map against the {t_first:g} s sweeps: {pooled(by_group['all'])}")
        for g, text in group_texts(("the map", "the studies")).items():
            print(f"  where {text} in motion: {pooled(by_group[g])}")


_NAMES = ("the map", "the studies")


#: the verdicts of cosim.map_verdicts.point_verdicts, in words
_VERDICTS = {"first": _NAMES[0], "second": _NAMES[1], "both": "both (coexisting attractors)",
             "neither": "neither"}


def _tally(c) -> str:
    """Verdict counts (:func:`cosim.map_verdicts.verdict_counts`) in words."""
    n = sum(c[k] for k in _VERDICTS)
    if not n:
        return "no point to check (no nT class differs)"
    return (f"{n} points and branches; the point's own orbits support "
            + ", ".join(f"{w} at {c[k]}" for k, w in _VERDICTS.items() if c[k]))


def _right(c) -> str:
    """The shares of the checked points where each sweep's motion class is the point's: equal
    classes, or a stable orbit of the point; the differences no orbit decides counted both ways."""
    n, ok, und = c["points"], c["agree"], c["undecided"]
    if not n:
        return "no points"

    def share(k: str) -> str:
        lo = (ok + c[k] + c["both"]) / n
        return f"{lo:.1%}" if not und else f"{lo:.1%}-{lo + und / n:.1%}"

    return (f"by the points' own orbits, over {n} points: {_NAMES[0]}'s motion class is right at "
            f"{share('first')}, {_NAMES[1]}' at {share('second')} ({und} differences with no nT class "
            "on either side: undecided)")


def _orbit_checks(spec, yname: str, y: float, row, ref, workers: int, where: str) -> Counter:
    """The Floquet checks of the row's differing classes (where neither sweep's branches differ,
    or everywhere); their verdicts counted (:func:`cosim.map_verdicts.verdict_counts`), with the
    points checked, the points of equal class and the differences no orbit decides."""
    from cosim.map_agreement import marked
    from cosim.map_verdicts import orbit_checks, period_of, verdict_counts

    shape = row.motion.transpose("branch", ...).shape
    mask = np.ones(shape, bool) if where == "all" else np.broadcast_to(~marked(row) & ~marked(ref), shape)
    a = row.motion.transpose("branch", ...).values
    b = ref.motion.transpose("branch", ...).values
    periodic = np.vectorize(lambda m: period_of(m) is not None)
    t0 = time.perf_counter()
    out = orbit_checks(spec.fmu, spec.base.replace(**{yname: y}), row, ref, mask, workers=workers)
    for c in out:
        print("  " + c.text(_NAMES))
    counts = verdict_counts(out)
    print(f"  {len(out)} orbits shot in {time.perf_counter() - t0:.1f} s: {_tally(counts)}")
    counts.update(points=int(mask.sum()), agree=int((mask & (a == b)).sum()),
                  undecided=int((mask & (a != b) & ~periodic(a) & ~periodic(b)).sum()))
    print(f"  {_right(counts)}")
    return counts

if __name__ == "__main__":
    main()
