"""2-D maps of motion and impact classes over two swept parameters (e.g. (ω1, er), (ω1, Tdr)).

:data:`PRESETS` define the two maps of the project, each with a full (200 × 100) and a quick
(24 × 12) resolution. Both are continuation maps (:class:`cosim.sweep_spec.SweepSpec` with
``continuation="omega1"``): every row of the second axis is swept along ω up and down, each
point from its neighbour's end state as the studies do, one chunk (one task) per row and
branch, so a map has 2 × 200 × 100 = 40 000 points. The classification settings are the
studies' (:data:`MAP_SETTINGS`; :func:`study_settings` gives the studies' own), with a transient
that ends when the Poincaré sequence has settled (:mod:`cosim.settle`; capped at the studies'
fixed transient, and ended early for motion that is chaotic beyond doubt: a first block whose
neighbour separates faster than e per period, :func:`cosim.settle.chaotic`), a short record for
a settled periodic point, the studies' clock for the free rotation (a settled point's angle ψ
advanced by the periods it skipped), and a step bound of 1e-4 s with at least 12 steps per mesh
period instead of the studies' 2e-5 s::

    gearbox-cosim sweep --preset omega-er --store results/maps/omega-er     # STORE/maps.png
    gearbox-cosim sweep --preset omega-Tdr --store results/maps/omega-Tdr
    gearbox-cosim sweep --preset omega-er --quick --store results/maps/omega-er-quick

``benchmarks/bench_map.py`` measures a map (or some of its rows) against the Fig. 7 sweep at the
map's speeds and the fixed-settings grid, and the class agreement on the row of Table 1's value.

:func:`plot_maps` draws the motion class (1T, 2T, ..., QP, chaos, undecided, failed, one colour
each) and the paper's impact class (I, II, III) side by side, one row per branch, points where
the branches differ marked, with legends and units on the axes (display units: r/min or rad/s,
µm, N·m; the data stay SI).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

from .studies import DEFAULT_FMU, Settings
from .sweep_spec import UNIT_LABELS, SweepSpec, axis_values, si_unit

FULL_SHAPE = (200, 100)
QUICK_SHAPE = (24, 12)
#: the studies' classification settings (the full reproduction's sweeps: 4 s from the equilibrium,
#: 3 s continued, 100 Poincaré periods, 6-period window at T/160, LLE after 20 aligning periods)
#: with a transient that ends when settled (cosim.settle: within 1e-2 × the attractor's size,
#: extrapolated to the fitted fixed point when it converges slowly; the cap is the studies' fixed
#: transient), 16 (at least 8 n) Poincaré periods for a settled nT point, the LLE along the
#: recorded Poincaré states (79 periods counted, the neighbour alone integrated; stopped after 20
#: once above 0.5 per period, ten times the exponent that makes a point chaotic whatever the 0-1
#: test says), and a step bound of 1e-4 s (ω h = 0.66 for the fastest mode, 6554.5 rad/s) but at
#: least 12 steps per mesh period: at 50, 60, 150, 300 and 880 rad/s a 1T orbit's δ extremes
#: move by 4e-5, 7e-5, 1.8e-4, 4.5e-4 and 6.9e-4 of their range against a 4 times finer step
#: (tests/test_sweep_integrity.py asserts < 1e-3, a tenth of the classification's tolerance),
#: with 5 times fewer steps than the studies' 2e-5 s below 262 rad/s; a settled point keeps the
#: studies' clock for the free rotation (cosim.settle), so that it hands on the angle ψ the
#: studies' longer point would have
MAP_SETTINGS = Settings(
    t_transient=4.0, t_transient_cont=3.0, n_poincare=100, n_window=6, samples_per_T=160, lle_periods=100,
    settle_tol=1e-2, n_poincare_min=16, extrapolate=True, lle_on_record=True, h_max=1e-4, mesh_steps=12,
    study_clock=True, lle_stop=0.5, chaos_stop=1.0,
)


def study_row(spec: SweepSpec, value: float | None = None) -> SweepSpec:
    """The studies' 1-D sweep that a map's row stands for: along the map's continuation axis, at
    the map's speeds, chunks and branches, with :func:`study_settings`, on the row ``value`` of
    its second axis (the base parameters' value, Table 1's for a preset, when None)."""
    xname, yname = spec.names
    base = spec.base if value is None else spec.base.replace(**{yname: value})
    return SweepSpec({xname: spec.axes[xname]}, base, study_settings(spec.settings), fmu=spec.fmu,
                     continuation=xname, n_chunks=spec.n_chunks)


def study_settings(st: Settings = MAP_SETTINGS) -> Settings:
    """The studies' fixed settings that the map settings ``st`` stand for: fixed transients, the
    full record, the LLE from the end state, the studies' step (the reference of
    ``benchmarks/bench_map.py``; for :data:`MAP_SETTINGS`, the full reproduction's sweeps)."""
    return dataclasses.replace(st, settle_tol=0.0, extrapolate=False, lle_on_record=False,
                               h_max=Settings.h_max, mesh_steps=0, study_clock=False, lle_stop=0.0,
                               chaos_stop=0.0)


#: fixed colours of the non-periodic classes
SPECIAL = {
    "QP": "#e6b800",
    "chaos": "#b2182b",
    "undecided": "#bdbdbd",
    "failed": "#252525",
    "missing": "#ffffff",
}
IMPACT_COLOURS = {
    "I": "#1a9850",
    "II": "#fdae61",
    "III": "#d73027",
    "failed": "#252525",
    "missing": "#ffffff",
}
#: 1T ... 7T and ≥8T: no colour twice
_NT_COLOURS = ("#2166ac", "#67a9cf", "#5aae61", "#9970ab", "#35978f", "#c51b7d", "#8c510a", "#01665e")


def _preset(x: tuple[str, float, float, str], y: tuple[str, float, float, str]) -> Callable:
    def make(quick: bool = False, fmu: str = str(DEFAULT_FMU)) -> SweepSpec:
        nx, ny = QUICK_SHAPE if quick else FULL_SHAPE
        axes, units = {}, {}
        for (name, a, b, unit), n in ((x, nx), (y, ny)):
            axes[name] = axis_values(name, np.linspace(a, b, n), unit)
            units[name] = unit
        return SweepSpec(axes, Parameters(), MAP_SETTINGS, fmu=fmu, display_units=units, continuation=x[0],
                         n_chunks=1)

    return make


#: name -> function(quick, fmu) -> SweepSpec: rows along ω continued up and down (one chunk per row
#: and branch), ranges of the paper's studies (Figs 7, 11, 15); each second axis holds Table 1's
#: value (e_r = 30 µm: 10, 15, ..., 505 µm; T_dr = 300 N·m: 0, 10, ..., 990 N·m), so that its row
#: is the Fig. 7 sweep at the map's speeds
PRESETS: dict[str, Callable] = {
    "omega-er": _preset(("omega1", 50.0, 900.0, "rad/s"), ("er", 10.0, 505.0, "um")),
    "omega-Tdr": _preset(("omega1", 50.0, 900.0, "rad/s"), ("Tdr", 0.0, 990.0, "N.m")),
}


#: periods from this n on share one map colour ("≥ 8T"): a palette of distinct colours for 1T ... 7T
LONG_PERIOD = 8


def motion_label(motion: str) -> str:
    """Short map label of a motion class ('1T', 'QP', 'chaos', 'failed', ...); periods of
    ``LONG_PERIOD`` and more are one label, '≥8T' (the data keep the period n)."""
    m = str(motion)
    if m.endswith("T") and m[:-1].isdigit() and int(m[:-1]) >= LONG_PERIOD:
        return f"≥{LONG_PERIOD}T"
    return {"quasi-periodic": "QP", "chaotic": "chaos"}.get(m, m)


def motion_classes(labels: np.ndarray) -> list[str]:
    """The classes present, ordered 1T, 2T, ..., QP, chaos, undecided, failed, missing."""
    present = set(np.asarray(labels).ravel().tolist())
    nt = sorted((c for c in present if c.endswith("T") and c[:-1].lstrip("≥").isdigit()),
                key=lambda c: int(c[:-1].lstrip("≥")))
    rest = [c for c in SPECIAL if c in present]
    other = sorted(present - set(nt) - set(rest))
    return nt + other + rest


def motion_colours(classes: list[str]) -> list[str]:
    out, k = [], 0
    for c in classes:
        if c in SPECIAL:
            out.append(SPECIAL[c])
        else:
            out.append(_NT_COLOURS[k % len(_NT_COLOURS)])
            k += 1
    return out


def display_unit(ds, name: str) -> tuple[str, float]:
    """The display unit of an axis (the sweep's ``display_units``, else µm for lengths, else SI)
    and its size in SI."""
    units = json.loads(ds.attrs.get("display_units", "{}"))
    si = si_unit(name)
    unit = units.get(name) or {"m": "um", "N.m": "N.m"}.get(si, si)
    return unit, axis_values(name, [1.0], unit)[0]


def unit_label(ds, name: str) -> str:
    """The printed form of an axis's display unit ('µm', 'N·m', 'rad/s', ...)."""
    unit = display_unit(ds, name)[0]
    return UNIT_LABELS.get(unit, unit)


def axis_display(ds, name: str) -> tuple[np.ndarray, str]:
    """Display values and label of an axis: '<description> <name> [unit]'."""
    f = display_unit(ds, name)[1]
    desc = {f.name: f.metadata["description"] for f in dataclasses.fields(Parameters)}[name]
    return ds[name].values / f, f"{desc} {name} [{unit_label(ds, name)}]"


def cell_edges(v: np.ndarray) -> np.ndarray:
    """Edges of the cells centred on the sorted values ``v`` (for pcolormesh)."""
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    m = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - m[0]], m, [2 * v[-1] - m[-1]]])


def _labels(ds, var: str, x: str, y: str) -> np.ndarray:
    """Map labels of ``var`` (y × x), with 'failed' / 'missing' where the point has no class."""
    status = ds["status"].transpose(y, x).values
    if var == "motion":
        lab = np.vectorize(motion_label, otypes=[object])(ds["motion"].transpose(y, x).values)
    elif var == "impact":
        lab = ds["impact"].transpose(y, x).values.astype(object)
    else:
        raise ValueError(f"var={var!r} must be 'motion' or 'impact'")
    return np.where(status == "failed", "failed", np.where(status == "missing", "missing", lab))


def class_map(ds, var: str, ax=None, x: str | None = None, y: str | None = None, branch: str | None = None):
    """Colour map of ``var`` ('motion' or 'impact') over the two axes of a sweep Dataset; the Axes.

    A continuation map (a ``branch`` dimension) shows ``branch`` (default the first) and marks
    with a black dot every point where the up and down branches' classes differ (coexisting
    branches, or a motion that did not settle the same way).
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    dims = [d for d in ds["status"].dims if d != "branch"]
    if len(dims) != 2:
        raise ValueError(f"a class map needs a 2-D sweep, this one has axes {dims}")
    x = x or dims[0]
    y = y or dims[1]
    differ = None
    every = None  # the labels of all branches: the same colour for a class in every panel
    if "branch" in ds["status"].dims:
        branches = [str(b) for b in ds["branch"].values]
        every = np.stack([_labels(ds.isel(branch=k), var, x, y) for k in range(len(branches))])
        if len(branches) == 2:
            differ = every[0] != every[1]
        ds = ds.sel(branch=branch or branches[0])
    lab = _labels(ds, var, x, y)
    if var == "motion":
        classes = motion_classes(lab if every is None else every)
        colours = motion_colours(classes)
        title = "motion class (Poincaré period nT, QP, chaos)"
    else:
        classes = [c for c in IMPACT_COLOURS if c in set((lab if every is None else every).ravel().tolist())]
        colours = [IMPACT_COLOURS[c] for c in classes]
        title = "impact class (paper: I none, II single-sided, III double-sided)"
    if "branch" in ds.coords:
        title += f", {ds['branch'].item()} branch"
    code = np.vectorize({c: i for i, c in enumerate(classes)}.get)(lab).astype(float)
    if ax is None:
        ax = plt.figure(figsize=(7, 5)).add_subplot(111)
    xv, xl = axis_display(ds, x)
    yv, yl = axis_display(ds, y)
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(classes) + 1) - 0.5, len(classes))
    ax.pcolormesh(cell_edges(xv), cell_edges(yv), code, cmap=cmap, norm=norm, shading="flat")
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=9)
    counts = {c: int((lab == c).sum()) for c in classes}
    handles = [  # the classes of this panel (the colours are those of every panel)
        Patch(facecolor=col, edgecolor="0.3", label=f"{c} ({counts[c]})")
        for c, col in zip(classes, colours, strict=True) if counts[c]
    ]
    if differ is not None and differ.any():
        jy, jx = np.nonzero(differ)
        ax.plot(xv[jx], yv[jy], ".", color="k", ms=max(1.5, min(6.0, 120.0 / len(xv))), mew=0)
        handles.append(Line2D([], [], ls="", marker=".", color="k", label=f"up ≠ down ({int(differ.sum())})"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return ax


def cost_map(ds, ax=None, x: str | None = None, y: str | None = None):
    """Colour map (log scale) of the workers' time per grid cell of a 2-D sweep Dataset, both
    branches of a continuation map summed, in ms; the Axes."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    dims = [d for d in ds["status"].dims if d != "branch"]
    if len(dims) != 2:
        raise ValueError(f"a cost map needs a 2-D sweep, this one has axes {dims}")
    x = x or dims[0]
    y = y or dims[1]
    wall = ds["wall"].where(ds["status"] == "ok")
    cell = (wall.sum("branch", min_count=1) if "branch" in wall.dims else wall).transpose(y, x).values * 1e3
    if ax is None:
        ax = plt.figure(figsize=(7, 5)).add_subplot(111)
    xv, xl = axis_display(ds, x)
    yv, yl = axis_display(ds, y)
    finite = cell[np.isfinite(cell) & (cell > 0)]
    norm = LogNorm(*np.percentile(finite, [1, 99.5])) if finite.size else None
    m = ax.pcolormesh(cell_edges(xv), cell_edges(yv), cell, norm=norm, cmap="magma", shading="flat")
    ax.figure.colorbar(m, ax=ax, label="worker time per grid cell [ms]" + (", both branches"
                                                                         if "branch" in wall.dims else ""))
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    total = float(np.nansum(cell)) / 1e3
    ax.set_title(f"where the time goes: {total:.0f} s of worker time, {int(np.isfinite(wall.values).sum())} "
                 "points", fontsize=9)
    return ax


def plot_maps(ds, path: str | Path, x: str | None = None, y: str | None = None) -> Path:
    """Motion-class and impact-class maps of a 2-D sweep side by side (one row per branch of a
    continuation map), written as PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import save_png

    branches = [str(b) for b in ds["branch"].values] if "branch" in ds["status"].dims else [None]
    fig, axs = plt.subplots(len(branches), 2, figsize=(13, 4.8 * len(branches)), squeeze=False)
    for i, b in enumerate(branches):
        class_map(ds, "motion", axs[i, 0], x, y, branch=b)
        class_map(ds, "impact", axs[i, 1], x, y, branch=b)
    n = ds["status"].size
    if ds.attrs.get("continuation"):
        how = (f"{n} points: rows continued along {ds.attrs['continuation']} up and down;\n"
               f"transients of at most {ds.attrs.get('settings.t_transient_cont')} s")
        if float(ds.attrs.get("settings.settle_tol", 0) or 0) > 0:
            how += f", ended once settled within {ds.attrs['settings.settle_tol']:g} x the attractor size"
            if float(ds.attrs.get("settings.chaos_stop", 0) or 0) > 0:
                how += f" or once chaotic (LLE > {ds.attrs['settings.chaos_stop']:g} per period)"
    else:
        how = f"{n} independent points from equilibrium; transient {ds.attrs.get('settings.t_transient')} s"
    fig.suptitle(f"{how}; up to {ds.attrs.get('settings.n_poincare')} Poincaré periods", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)
