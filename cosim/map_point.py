"""One grid point of a sweep store, every branch: what the map says there and why.

:func:`select` picks the grid point nearest to the given axis values (SI) and refuses a name that
is not an axis, a missing axis and a value off the grid; the :class:`MapPoint` it returns prints
each branch's classes, the indicators behind them (the reason, the LLE per period, K of the 0-1
test, d2), its transient and record (periods and seconds, settled or not, jumps), the δ extremes
against the backlash b and the worker time, and draws the stored Poincaré section of each branch
(:meth:`MapPoint.plot`: x1 against ẋ1, and x1 against the period: a repeating, drifting,
turning or scattered sequence).
:meth:`MapPoint.orbits` shoots each branch's nT class as an orbit through the FMU and prints its
Floquet multipliers (:func:`cosim.map_verdicts.check_orbit`): whether the class is an attractor
of the point. ``gearbox-cosim sweep --store S --at NAME=VALUE[@UNIT] ...`` prints it (with
``--orbit`` the orbits, with ``--figure`` the section).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from gearbox_fmu.parameters import Parameters

from .maps import axis_display, cell_edges, display_unit, motion_label, unit_label

#: the paper's impact classes (section 3)
IMPACT_TEXT = {"I": "no impact", "II": "single-sided impact", "III": "double-sided impact"}


def _axes(ds: xr.Dataset) -> tuple[str, ...]:
    return tuple(d for d in ds["status"].dims if d != "branch")


def select(ds: xr.Dataset, at: dict[str, float]) -> MapPoint:
    """The grid point of the sweep Dataset ``ds`` nearest to ``at`` (axis name → SI value) on each
    axis; an axis of one value may be left out. ValueError for a name that is not an axis, a
    missing axis, or a value more than half a cell beyond the grid's ends."""
    axes = _axes(ds)
    unknown = sorted(set(at) - set(axes))
    if unknown:
        raise ValueError(f"{', '.join(unknown)}: not an axis of this sweep (its axes: {', '.join(axes)})")
    missing = [a for a in axes if a not in at and ds.sizes[a] > 1]
    if missing:
        raise ValueError(f"give a value for every axis: missing {', '.join(missing)}")
    index = {}
    for a in axes:
        v = np.asarray(ds[a].values, float)
        if a not in at:
            index[a] = 0
            continue
        x = float(at[a])
        order = np.sort(v)
        lo, hi = cell_edges(order)[[0, -1]]
        if not lo <= x <= hi:
            shown, label = axis_display(ds, a)
            f = display_unit(ds, a)[1]
            raise ValueError(f"{a} = {x / f:g} is off the grid: {label} runs from {shown.min():g} to "
                             f"{shown.max():g}")
        index[a] = int(np.argmin(np.abs(v - x)))
    return MapPoint(ds.isel(index), dict(at), axes)


@dataclass(frozen=True)
class MapPoint:
    """A grid point of a sweep (``ds``: its fields, over ``branch`` for a continuation)."""

    ds: xr.Dataset
    asked: dict[str, float]
    axes: tuple[str, ...]

    @property
    def branches(self) -> list[str]:
        return [str(b) for b in self.ds["branch"].values] if "branch" in self.ds.dims else [""]

    def branch(self, name: str) -> xr.Dataset:
        return self.ds.sel(branch=name) if name else self.ds

    def parameters(self) -> Parameters:
        """The point's parameters: the sweep's base values (its ``param.*`` attributes, Table 1's
        for the rest) with the axes' values."""
        base = {k[len("param."):]: v for k, v in self.ds.attrs.items() if k.startswith("param.")}
        ints = {k for k, v in Parameters().as_dict().items() if isinstance(v, int)}
        base = {k: int(v) if k in ints else float(v) for k, v in base.items()}
        return Parameters().replace(**base).replace(**{a: float(self.ds[a].values) for a in self.axes})

    def orbits(self, fmu_path, workers: int = 1, h_max: float = 2.0e-5) -> str:
        """Each branch's nT class shot as an orbit through the FMU from the end state it stored
        (:func:`cosim.map_verdicts.check_orbit`, at the studies' step ``h_max``), its Floquet
        multipliers: whether the class is an attractor of the point. One line a branch."""
        from .map_verdicts import check_orbit, orbit_text, period_of, shooting_map

        p = self.parameters()
        lines = []
        with shooting_map(fmu_path, h_max, workers, "point") as pm:
            for name in self.branches:
                d = self.branch(name)
                head = f"{name} branch" if name else "the point"
                n = period_of(str(d["motion"].values)) if str(d["status"].values) == "ok" else None
                if n is None:
                    lines.append(f"{head}: {d['motion'].values}, no periodic orbit to shoot")
                    continue
                found, r, closes, note = check_orbit(pm, p, d["y_end"].values, n)
                lines.append(f"{head}: the {n}T orbit has {orbit_text(r, closes)}" if found
                             else f"{head}: no {n}T orbit found from its end state ({note})")
        return "\n".join(lines)

    def where(self) -> str:
        """The point's axis values in display units (and the asked value where the grid's differs)."""
        parts = []
        for a in self.axes:
            shown, label = axis_display(self.ds, a)
            s = f"{label.rsplit(' [', 1)[0]} = {float(shown):.6g} {unit_label(self.ds, a)}"
            if a in self.asked:
                asked = self.asked[a] / display_unit(self.ds, a)[1]
                if not np.isclose(asked, float(shown), rtol=1e-9, atol=0.0):
                    s += f" (nearest to {asked:g})"
            parts.append(s)
        return ", ".join(parts)

    def text(self) -> str:
        """Each branch's classes, their reasons and indicators, its transient, record and cost."""
        b_m = self.parameters().b
        lines = [f"point: {self.where()}"]
        for name in self.branches:
            d = self.branch(name)
            head = f"{name} branch" if name else "the point"
            status = str(d["status"].values)
            if status != "ok":
                err = str(d["error"].values) if "error" in d else ""
                lines.append(f"{head}: {status}" + (f" ({err})" if err else ""))
                continue
            imp = str(d["impact"].values)
            lines.append(f"{head}: {d['motion'].values}, impact {imp} "
                         f"({IMPACT_TEXT.get(imp, imp)}; {d['contact'].values})")
            lines.append(f"  why: {d['reason'].values}")
            T = float(d["T"].values)
            lines.append("  " + self._history(d, T))
            lo, hi = float(d["delta_min"].values), float(d["delta_max"].values)
            lines.append(f"  δ from {lo * 1e6:.2f} to {hi * 1e6:.2f} µm over the record "
                         f"(b = {b_m * 1e6:.3g} µm); worker time {float(d['wall'].values) * 1e3:.1f} ms")
        if len(self.branches) == 2:
            a, b = (self.branch(n) for n in self.branches)
            same = [v for v in ("motion", "impact") if str(a[v].values) == str(b[v].values)]
            differ = [v for v in ("motion", "impact") if v not in same]
            lines.append("the branches " + (f"differ in the {' and '.join(differ)} class" if differ
                                            else "agree in both classes"))
        return "\n".join(lines)

    __str__ = text

    @staticmethod
    def _history(d: xr.Dataset, T: float) -> str:
        """The transient and record of a point (the settle test's fields where the store has them)."""
        finite = np.isfinite(d["poincare"].values[:, 0])
        n_rec = int(d["n_periods"].values) if "n_periods" in d else int(finite.sum())
        rec = f"record {n_rec} periods ({n_rec * T:.3g} s, T = {T * 1e3:.4g} ms)"
        if "n_transient" not in d or int(d["n_transient"].values) < 0:
            return rec
        n_tr = int(d["n_transient"].values)
        settled = int(d["settled"].values) if "settled" in d else -1
        jumps = int(d["jumps"].values) if "jumps" in d else 0
        after = f" after {jumps} jump" + ("s" if jumps > 1 else "") if jumps else ""
        how = (f"settled as {settled}T{after}" if settled > 0
               else "not settled (the cap or the chaos check ended it)")
        return f"transient {n_tr} periods ({n_tr * T:.3g} s), {how}; " + rec

    def plot(self, path: str | Path | None = None, axes=None):
        """The stored Poincaré section of each branch: x1 against ẋ1, and x1 against the record's
        period k. Returns the path written (``path``) or the two Axes."""
        import matplotlib.pyplot as plt

        from .plots import save_png

        if axes is None:
            fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        else:
            fig = axes[0].figure
        style = {"up": ("#2166ac", "o"), "down": ("#b2182b", "x"), "": ("#2166ac", "o")}
        for name in self.branches:
            d = self.branch(name)
            if str(d["status"].values) != "ok":
                continue
            P = d["poincare"]
            x = P.sel(var="x1").values
            v = P.sel(var="x1_dot").values
            keep = np.isfinite(x)
            col, mk = style.get(name, ("k", "."))
            cls = f"{motion_label(str(d['motion'].values))}, {d['impact'].values}"
            lab = f"{name}: {cls}" if name else cls
            axes[0].plot(x[keep] * 1e6, v[keep] * 1e3, mk, color=col, ms=4, mfc="none", label=lab)
            k = np.flatnonzero(keep)
            axes[1].plot(k + 1, x[keep] * 1e6, mk + "-", color=col, ms=4, mfc="none", lw=0.5, label=lab)
        axes[0].set_xlabel("x1 at the Poincaré sections [µm]")
        axes[0].set_ylabel("dx1/dt at the Poincaré sections [mm/s]")
        axes[1].set_xlabel("Poincaré period k of the record [1]")
        axes[1].set_ylabel("x1 at the Poincaré sections [µm]")
        for ax in axes:
            ax.legend(fontsize=8)
        fig.suptitle(self.where(), fontsize=9)
        if path is None:
            return axes
        return save_png(fig, path)
