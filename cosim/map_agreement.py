"""Class agreement of a map's row with the studies' 1-D sweep, and where the branches coexist.

A continuation sweep (branch × speed) marks a speed where its up and down branches end in
different classes: coexisting attractors, or a transient that has not died out. There the class
of a branch follows its history along ω, and two procedures that both follow it (the map's
settling transients, the studies' fixed 3 s ones) part where either one's history does.
:func:`agreement_by_coexistence` splits a row's speeds by who marks them:

- *neither*: both sweeps find one class on both branches; the class is a property of the
  point, and this is where a map can be asked to equal the studies;
- *both*: both find two branches; the agreement is branch by branch;
- *first only* / *second only*: one sweep finds one class on both branches, the other two; at
  most one branch can agree, by construction (50 % at best).

Used by ``benchmarks/bench_map.py`` and ``benchmarks/bench_map_rows.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

CLASSES = ("motion", "impact")


@dataclass(frozen=True)
class Agreement:
    """Shares of points with equal classes (motion, impact, both) among ``n`` points."""

    motion: float
    impact: float
    both: float
    n: int

    def __str__(self) -> str:
        if self.n == 0:
            return "no points"
        return (f"motion {self.motion:.1%}, impact {self.impact:.1%}, both {self.both:.1%} of "
                f"{self.n} points")


def pooled(parts: list[Agreement]) -> Agreement:
    """The :class:`Agreement` of the union of disjoint point sets, from each set's own."""
    n = sum(a.n for a in parts)
    if n == 0:
        return Agreement(float("nan"), float("nan"), float("nan"), 0)
    share = {k: sum(getattr(a, k) * a.n for a in parts if a.n) / n for k in ("motion", "impact", "both")}
    return Agreement(share["motion"], share["impact"], share["both"], n)


def _values(ds: xr.Dataset, var: str) -> np.ndarray:
    """The class labels of ``var`` as (branch, speed), or (speed,) without branches."""
    da = ds[var]
    if "branch" in da.dims:
        da = da.transpose("branch", ...)
    return np.asarray(da.values)


def agreement(a: xr.Dataset, b: xr.Dataset, where: np.ndarray | None = None) -> Agreement:
    """Shares of points where the sweep Datasets ``a`` and ``b`` (the same dims and points) have
    equal motion and impact classes, over ``where`` (a mask of their points) if given."""
    eq = {}
    for var in CLASSES:
        va, vb = _values(a, var), _values(b, var)
        if va.shape != vb.shape:
            raise ValueError(f"{var}: the sweeps have {va.shape} and {vb.shape} points; must be the same")
        eq[var] = va == vb
    m, i = eq["motion"], eq["impact"]
    if where is not None:
        where = np.asarray(where, dtype=bool)
        if where.shape != m.shape:
            raise ValueError(f"where has shape {where.shape}, the points {m.shape}")
        m, i = m[where], i[where]
    n = int(m.size)
    if n == 0:
        return Agreement(float("nan"), float("nan"), float("nan"), 0)
    return Agreement(float(m.mean()), float(i.mean()), float((m & i).mean()), n)


def marked(ds: xr.Dataset, var: str = "motion") -> np.ndarray:
    """Speeds (a mask along the continued axis) where the up and down branches' ``var`` differ."""
    v = _values(ds, var)
    if v.ndim != 2 or v.shape[0] != 2:
        raise ValueError(f"{var}: a continuation row (up and down branches) is needed, got shape {v.shape}")
    return v[0] != v[1]


#: the groups of :func:`agreement_by_coexistence`, in order
GROUPS = ("neither", "both", "first only", "second only")


def speed_groups(a: xr.Dataset, b: xr.Dataset, var: str = "motion") -> dict[str, np.ndarray]:
    """For each group of :data:`GROUPS`, its speeds (a mask along the continued axis) by whether
    the up and down branches of neither, both, only ``a`` or only ``b`` differ in ``var``."""
    ma, mb = marked(a, var), marked(b, var)
    return dict(zip(GROUPS, (~ma & ~mb, ma & mb, ma & ~mb, ~ma & mb), strict=True))


def agreement_by_coexistence(a: xr.Dataset, b: xr.Dataset, var: str = "motion") -> dict[str, Agreement]:
    """:func:`agreement` of two continuation rows ``a`` and ``b`` (up and down branch over the same
    speeds: a map's row and the studies' sweep) in each group of speeds of :data:`GROUPS`, by
    whether the branches of neither, both, only ``a`` or only ``b`` differ in ``var``; "all" is
    every point."""
    speeds = speed_groups(a, b, var)
    out = {"all": agreement(a, b)}
    for g in GROUPS:
        out[g] = agreement(a, b, np.broadcast_to(speeds[g], (2, speeds[g].size)))
    return out


def group_texts(names: tuple[str, str]) -> dict[str, str]:
    """What each group of :data:`GROUPS` holds, the two rows called ``names``."""
    first, second = (n + ("'" if n.endswith("s") else "'s") for n in names)
    return {"neither": "neither row's branches differ", "both": "both rows' branches differ",
            "first only": f"only {first} branches differ", "second only": f"only {second} branches differ"}


def coexistence_summary(
    a: xr.Dataset, b: xr.Dataset, names: tuple[str, str] = ("the map", "the studies")
) -> str:
    """Lines of :func:`agreement_by_coexistence` for printing, ``a`` and ``b`` called ``names``."""
    groups = agreement_by_coexistence(a, b)
    return "\n".join(f"  where {t} in motion: {groups[g]}" for g, t in group_texts(names).items())


#: colours of the groups of :data:`GROUPS` in :func:`plot_row_agreement`
GROUP_COLOURS = {"neither": "#f0f0f0", "both": "#525252", "first only": "#f4a582", "second only": "#bababa"}


def plot_row_agreement(rows: dict[str, xr.Dataset], path: str | Path, title: str = "") -> Path:
    """A figure of continuation rows' motion classes along ω, branch by branch, one strip each
    (the first of ``rows`` is the map's row, the second the reference it is compared with, any
    further ones other references), under them the speeds' coexistence group
    (:func:`agreement_by_coexistence` of the first two) and a tick where their classes differ on
    a branch; written to ``path`` (PNG); ``title`` goes before the figure's own."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    from .maps import axis_display, cell_edges, motion_classes, motion_colours, motion_label
    from .plots import save_png

    if len(rows) < 2:
        raise ValueError("give the map's row and at least one reference")
    names = list(rows)
    first, second = rows[names[0]], rows[names[1]]
    x = next(d for d in first["motion"].dims if d != "branch")
    xv, xl = axis_display(first, x)
    label = np.vectorize(motion_label, otypes=[object])
    strips = [(f"{n}, {b}", label(_values(rows[n], "motion")[k]))
              for n in names for k, b in enumerate(("up", "down"))]
    classes = motion_classes(np.concatenate([s for _, s in strips]))
    colours = motion_colours(classes)
    code = {c: i for i, c in enumerate(classes)}
    group = np.select(list(speed_groups(first, second).values()), np.arange(len(GROUPS)))
    differ = _values(first, "motion") != _values(second, "motion")
    fig, ax = plt.subplots(figsize=(11, 0.4 * (len(strips) + 2) + 2.1))
    grid = np.array([[code[c] for c in s] for _, s in strips], float)
    ax.pcolormesh(cell_edges(xv), np.arange(len(strips) + 1), grid, cmap=ListedColormap(colours),
                  norm=BoundaryNorm(np.arange(len(classes) + 1) - 0.5, len(classes)), shading="flat")
    gcol = ListedColormap([GROUP_COLOURS[g] for g in GROUPS])
    n = len(strips)
    ax.pcolormesh(cell_edges(xv), [n + 0.15, n + 1.15], group[None, :].astype(float), cmap=gcol,
                  norm=BoundaryNorm(np.arange(5) - 0.5, 4), shading="flat")
    for k in range(2):  # the branches of the first two rows differ here
        j = np.nonzero(differ[k])[0]
        ax.plot(xv[j], np.full(j.size, n + 1.55 + 0.35 * k), "|", color="k", ms=6, mew=1.2)
    ax.set_yticks(np.r_[np.arange(n) + 0.5, n + 0.65, n + 1.55, n + 1.9])
    ax.set_yticklabels([s for s, _ in strips] + ["coexistence", "differ, up", "differ, down"], fontsize=8)
    ax.set_ylim(n + 2.15, 0)
    ax.set_xlabel(xl)
    groups = agreement_by_coexistence(first, second)
    texts = group_texts((names[0], names[1]))
    handles = [Patch(facecolor=col, edgecolor="0.3", label=c)
               for c, col in zip(classes, colours, strict=True)]
    handles.append(Patch(facecolor="none", edgecolor="none", label=f"coexistence ({names[0]}, {names[1]}):"))
    handles += [Patch(facecolor=GROUP_COLOURS[g], edgecolor="0.3",
                      label=f"{texts[g]}: motion equal at {groups[g].motion:.1%} of {groups[g].n}")
                for g in GROUPS if groups[g].n]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=7,
              frameon=False)
    g = groups["all"]
    head = f"{names[0]} against {names[1]}: motion equal at {g.motion:.1%} of {g.n} points"
    ax.set_title(f"{title}; {head}" if title else head, fontsize=9)
    return save_png(fig, path, dpi=130)
