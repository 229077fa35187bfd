"""Periodic orbits through the FMU: ``gearbox-cosim orbits``, the branch figure, the report section.

Computes the nT orbits of the gearbox FMU over a parameter range (:func:`compute`: shooting
:mod:`cosim.shooting`, continuation and special points :mod:`cosim.continuation`, data
:mod:`cosim.orbit_branch`), draws them over the brute-force up/down sweep of the same range
(:func:`plot`; the sweep from :func:`cosim.sweep.sweep`) and renders an HTML fragment for
the report (:func:`report_section`). Stable orbits are solid lines, unstable dashed, special
points marked.
"""

from __future__ import annotations

import argparse
import base64
import html
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters, info

from .orbit_branch import KINDS, Branch, load, save
from .studies import DEFAULT_FMU

__all__ = ["compute", "plot", "report_section", "seeds_from_sweep", "fig7_sweep", "save", "load"]

_MARKERS = {"LP": ("o", "C3"), "PD": ("s", "C2"), "NS": ("D", "C4"), "GR": ("x", "k"), "BP": ("^", "C1")}


def sweep_dataset(sweep):
    """The brute-force sweep as a Dataset over (branch, value): a :class:`~cosim.sweep_result.SweepResult`
    (from :func:`cosim.sweep.sweep`) or its Dataset, the continuation axis renamed ``value``."""
    from .sweep_result import SweepResult

    return (sweep if isinstance(sweep, SweepResult) else SweepResult(sweep)).along()


def seeds_from_sweep(ds, n: int = 1) -> list[tuple[float, np.ndarray]]:
    """(value, end state) of the sweep points classified nT (both branches), sorted by value."""
    ds = sweep_dataset(ds)
    out = []
    for b in range(ds.sizes["branch"]):
        for i, v in enumerate(ds["value"].values):
            if int(ds["n"].values[b, i]) == n:
                out.append((float(v), np.array(ds["y_end"].values[b, i], float)))
    return sorted(out, key=lambda s: s[0])


def fig7_sweep(
    quick: bool = True,
    workers: int = 2,
    fmu: str | Path = DEFAULT_FMU,
    progress: bool = True,
    lo: float | None = None,
    hi: float | None = None,
):
    """The up/down brute-force sweep of Fig. 7 (ω1, the reproduction plan's grid and settings)."""
    from .reproduce import make_plan
    from .sweep import sweep

    plan = make_plan(quick)
    spec = next(s for s in plan.sweeps if s.name == "fig7")
    v = np.array(spec.values)
    v = v[(v >= (lo if lo is not None else -np.inf)) & (v <= (hi if hi is not None else np.inf))]
    return sweep(
        spec.control,
        v,
        None,
        plan.sweep_settings,
        workers=workers,
        fmu=fmu,
        progress=progress,
        desc="brute-force sweep",
    )


def compute(
    param: str,
    lo: float,
    hi: float,
    *,
    base: Parameters | None = None,
    n: int = 1,
    fmu: str | Path = DEFAULT_FMU,
    sweep=None,
    switch_pd: bool = True,
    workers: int = 1,
    settings=None,
    progress: bool = True,
    t_transient: float = 2.0,
) -> list[Branch]:
    """The nT orbits of the gearbox FMU over ``param`` ∈ [lo, hi] (SI), seeded by the nT points of
    a brute-force ``sweep`` when given (else transients), with the 2nT branches from the period
    doublings when ``switch_pd``."""
    from .orbit_driver import follow
    from .orbit_fmu import PeriodMapFMU
    from .shooting import ShootingMap

    base = Parameters() if base is None else base
    seeds = seeds_from_sweep(sweep, n) if sweep is not None else None
    if seeds is not None:
        seeds = [s for s in seeds if lo <= s[0] <= hi] or None
    t0 = time.perf_counter()
    fm = PeriodMapFMU(fmu)
    pm = ShootingMap(fm, workers=workers)
    try:
        out = follow(
            pm,
            base,
            param,
            lo,
            hi,
            n=n,
            seeds=seeds,
            t_transient=t_transient,
            settings=settings,
            progress=progress,
            switch_pd=switch_pd,
        )
    finally:
        pm.close()
        fm.close()
    for b in out:
        b.attrs.setdefault("total_wall_s", time.perf_counter() - t0)
        b.attrs["fmu"] = Path(fmu).name
    return out


# ------------------------------------------------------------------------ figure
def _runs(stable: np.ndarray) -> list[tuple[int, int, bool]]:
    """Index ranges [i, j] of equal stability (neighbouring ranges share their end point)."""
    out, i = [], 0
    for j in range(1, len(stable) + 1):
        if j == len(stable) or stable[j] != stable[i]:
            out.append((i, min(j, len(stable) - 1), bool(stable[i])))
            i = j
    return out


def plot(branches: list[Branch], sweep=None, axes=None, unit: str | None = None):
    """δ max/min and x1 at the Poincaré section along the branches, over the brute-force sweep.

    ``unit``: display unit of the parameter (e.g. 'rpm'; default SI). Returns the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .sweep import UNIT_FACTORS

    param = branches[0].param if branches else "omega1"
    si = info(param)["unit"]
    f = 1.0 / UNIT_FACTORS[unit][1] if unit else 1.0
    ulabel = unit or si
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True)
    fig = axes[0].figure
    if sweep is not None:
        sweep = sweep_dataset(sweep)
        v = sweep["value"].values * f
        for k, (b, mk, col) in enumerate(
            zip(sweep["branch"].values, ("^", "v"), ("0.55", "0.75"), strict=False)
        ):
            axes[0].scatter(
                v,
                sweep["delta_max"].values[k] * 1e6,
                s=9,
                marker=mk,
                color=col,
                zorder=1,
                label=f"brute force, {b} sweep",
            )
            axes[0].scatter(v, sweep["delta_min"].values[k] * 1e6, s=9, marker=mk, color=col, zorder=1)
            ix = list(sweep["var"].values).index("x1")
            P = sweep["poincare"].values[k, :, :, ix] * 1e6
            axes[1].scatter(
                np.repeat(v, P.shape[1]),
                P.ravel(),
                s=2,
                marker=mk,
                color=col,
                zorder=1,
                label=f"brute force, {b} sweep (Poincaré points)",
            )
    b_ = branches[0].attrs.get("base", {}).get("b") if branches else None
    if b_:
        for ax_v in (b_, -b_):
            axes[0].axhline(ax_v * 1e6, color="0.3", lw=0.6, ls=":")
    for bi, br in enumerate(branches):
        if not len(br):
            continue
        a = br.arrays()
        lam = a["lam"] * f
        y0 = np.array(br.y0)
        col = f"C{bi % 10 if br.n == 1 else 1}" if br.n > 1 else "C0"
        for i, j, st in _runs(br.stable):
            sl = slice(i, j + 1)
            ls = "-" if st else "--"
            lab = f"{br.n}T orbits, {'stable' if st else 'unstable'}"
            axes[0].plot(lam[sl], a["delta_max"][sl] * 1e6, ls, color=col, lw=1.2, zorder=3, label=lab)
            axes[0].plot(lam[sl], a["delta_min"][sl] * 1e6, ls, color=col, lw=1.2, zorder=3)
            axes[1].plot(lam[sl], y0[sl, 1] * 1e6, ls, color=col, lw=1.2, zorder=3, label=lab)
        for e in br.events:
            if e.kind not in _MARKERS:
                continue
            mk, c = _MARKERS[e.kind]
            lab = KINDS[e.kind]
            axes[0].scatter(
                [e.lam * f] * 2,
                [e.delta_max * 1e6, e.delta_min * 1e6],
                marker=mk,
                s=40,
                facecolor="none" if mk != "x" else c,
                edgecolor=None if mk == "x" else c,
                zorder=4,
                label=lab,
            )
            axes[1].scatter(
                [e.lam * f],
                [e.y0[1] * 1e6],
                marker=mk,
                s=40,
                facecolor="none" if mk != "x" else c,
                edgecolor=None if mk == "x" else c,
                zorder=4,
                label=lab,
            )
    axes[0].set_ylabel("δ max and min over the orbit [µm]")
    axes[1].set_ylabel("x1 at the Poincaré section [µm]")
    axes[1].set_xlabel(f"{param} [{ulabel}]")
    for ax in axes:
        h, lab = ax.get_legend_handles_labels()
        seen = dict(zip(lab, h, strict=True))
        ax.legend(seen.values(), seen.keys(), fontsize=7, loc="best", ncol=2)
        ax.grid(alpha=0.3)
    axes[0].set_title(
        "periodic orbits through the FMU (solid stable, dashed unstable) over the brute-force sweep",
        fontsize=9,
    )
    return fig


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def agreement(branches: list[Branch], sweep, n: int = 1, tol: float = 0.05) -> dict:
    """The brute-force nT points (up and down sweeps) at whose value a stable nT orbit exists
    ("exists"), and those where one also has the point's δ max within ``tol`` × b ("matches": a
    short sweep transient leaves the lightly damped modes undecayed, so this one also measures the
    sweep's own convergence); and the values where the up and down sweeps differ (δ max by > b/10)."""
    b = Parameters().b if not branches else branches[0].attrs.get("base", {}).get("b", Parameters().b)
    total, exists, matches, missing = 0, 0, 0, []
    sweep = sweep_dataset(sweep)
    for k in range(sweep.sizes["branch"]):
        for i, v in enumerate(sweep["value"].values):
            if int(sweep["n"].values[k, i]) != n:
                continue
            total += 1
            dm = float(sweep["delta_max"].values[k, i])
            cand = [c for br in branches if br.n == n for c in br.stable_at(float(v))]
            exists += bool(cand)
            matches += any(abs(c - dm) <= tol * b for c in cand)
            if not cand:
                missing.append(float(v))
    dmax = sweep["delta_max"].values
    jumps = [float(v) for i, v in enumerate(sweep["value"].values) if abs(dmax[0, i] - dmax[-1, i]) > 0.1 * b]
    frac = lambda x: x / total if total else math.nan
    return {
        "total": total,
        "exists": exists,
        "fraction": frac(exists),
        "matches": matches,
        "match_fraction": frac(matches),
        "missing": missing,
        "up_down_differ": jumps,
    }


def report_section(branches: list[Branch], sweep=None, unit: str | None = None) -> str:
    """An HTML fragment: the figure, the branches' summaries, the special points, the agreement
    with the brute-force sweep (when given)."""
    img = base64.b64encode(_png(plot(branches, sweep, unit=unit))).decode()
    rows = []
    for br in branches:
        for e in br.events:
            if e.kind == "END":
                continue
            mu = ", ".join(f"{m.real:.3f}{m.imag:+.3f}j" for m in sorted(e.mu, key=lambda m: -abs(m))[:2])
            rows.append(
                f"<tr><td>{br.n}T</td><td>{html.escape(KINDS[e.kind])}</td><td>{e.lam:.5g}</td>"
                f"<td>{e.delta_max * 1e6:.2f}</td><td>{e.delta_min * 1e6:.2f}</td>"
                f"<td>{html.escape(mu)}</td><td>{html.escape(e.note)}</td></tr>"
            )
    param = branches[0].param if branches else ""
    unit_si = branches[0].unit if branches else ""
    parts = [
        "<section id='orbits'><h2>Periodic orbits through the FMU</h2>",
        "<p>Shooting on the n-period map of the gearbox FMU (state set through its x0_* start "
        "parameters, one FMU run per evaluation), Floquet multipliers from the finite-difference "
        "monodromy, pseudo-arclength continuation with located folds (LP), period doublings (PD), "
        "Neimark-Sacker points (NS) and grazing (GR). The free rotation's two multipliers are kept "
        "apart; stability is decided by the other 14.</p>",
        f"<img alt='orbit branches' src='data:image/png;base64,{img}'/>",
        "<ul>",
    ]
    parts += [f"<li>{html.escape(br.summary())}</li>" for br in branches]
    parts.append("</ul>")
    if sweep is not None and branches:
        ag = agreement(branches, sweep)
        parts.append(
            f"<p>Brute-force 1T points with a stable 1T orbit at the same {param}: {ag['exists']} of "
            f"{ag['total']} ({100 * ag['fraction']:.1f} %); with δ max within 5 % of b too: {ag['matches']} "
            f"({100 * ag['match_fraction']:.1f} %). Up and down "
            f"sweeps differ at: {', '.join(f'{v:g}' for v in ag['up_down_differ']) or 'none'} "
            f"{unit_si}.</p>"
        )
    if rows:
        parts.append(
            f"<table><tr><th>branch</th><th>point</th><th>{html.escape(param)} [{unit_si}]</th>"
            "<th>δ max [µm]</th><th>δ min [µm]</th><th>leading multipliers</th><th>note</th></tr>"
            + "".join(rows)
            + "</table>"
        )
    parts.append("</section>")
    return "\n".join(parts)


# --------------------------------------------------------------------------- CLI
def add_parser(subparsers) -> argparse.ArgumentParser:
    ap = subparsers.add_parser(
        "orbits",
        help="periodic orbits through the FMU: shooting, Floquet multipliers, continuation",
        description="Follow the nT orbits of the gearbox FMU over a parameter range, locate folds, "
        "period doublings, Neimark-Sacker points and grazing; draw them over the brute-force sweep.",
    )
    ap.add_argument("--param", default="omega1", help="continuation parameter (a Parameters field)")
    ap.add_argument(
        "--range",
        nargs=2,
        type=float,
        default=(50.0, 900.0),
        metavar=("LO", "HI"),
        help="parameter range in --unit (default 50 900 rad/s: Fig. 7)",
    )
    ap.add_argument("--unit", default=None, help="unit of --range (e.g. rpm, um; default SI)")
    ap.add_argument("--n", type=int, default=1, help="period of the orbits in T")
    ap.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="base parameter (SI), repeatable"
    )
    ap.add_argument(
        "--sweep",
        default="none",
        help="brute-force sweep to draw and seed from: 'none', 'quick' (Fig. 7 grid, omega1 "
        "only), or a netCDF file of a sweep (cosim.sweep)",
    )
    ap.add_argument("--no-switch", action="store_true", help="no branch switching at period doublings")
    ap.add_argument(
        "--lam-scale",
        type=float,
        default=None,
        help="parameter scale of the arclength, SI (default 1 %% of the range)",
    )
    ap.add_argument("--workers", type=int, default=1, help="processes for the perturbed FMU runs")
    ap.add_argument("--fmu", type=Path, default=DEFAULT_FMU)
    ap.add_argument("--out", type=Path, default=Path("results") / "orbits.nc")
    ap.add_argument("--figure", type=Path, default=None, help="PNG (default: --out with .png)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(args: argparse.Namespace) -> int:
    from .sweep import _kv, axis_values

    try:
        base = Parameters().replace(**dict(_kv(s) for s in args.set))
        lo, hi = axis_values(args.param, args.range, args.unit)
        if not lo < hi:
            raise ValueError(f"--range {args.range[0]} {args.range[1]}: LO must be below HI")
        if not Path(args.fmu).exists():
            raise FileNotFoundError(f"{args.fmu}: build it with `make fmu`")
        sweep = None
        if args.sweep == "quick":
            if args.param != "omega1":
                raise ValueError("--sweep quick is the Fig. 7 sweep in omega1")
            sweep = fig7_sweep(True, workers=2, fmu=args.fmu, progress=not args.no_progress, lo=lo, hi=hi)
        elif args.sweep != "none":
            import xarray as xr

            sweep = xr.load_dataset(args.sweep)
        from .continuation import ContinuationSettings

        branches = compute(
            args.param,
            lo,
            hi,
            base=base,
            n=args.n,
            fmu=args.fmu,
            sweep=sweep,
            switch_pd=not args.no_switch,
            workers=args.workers,
            progress=not args.no_progress,
            settings=ContinuationSettings(lam_scale=args.lam_scale),
        )
    except (ValueError, KeyError, FileNotFoundError) as exc:
        print(f"gearbox-cosim orbits: error: {exc}", file=sys.stderr)
        return 2
    out = save(branches, args.out)
    fig = args.figure or Path(args.out).with_suffix(".png")
    from .plots import save_png

    save_png(plot(branches, sweep, unit=args.unit), fig)
    section = Path(args.out).with_suffix(".html")  # the report's section (cosim.report reads it)
    section.write_text(report_section(branches, sweep, unit=args.unit), encoding="utf-8")
    for b in branches:
        print(b.summary())
    print(f"wrote {out}, {fig} and {section}")
    return 0 if any(len(b) for b in branches) else 1
