"""The result of a sweep: one object over the consolidated Dataset of a store (:mod:`cosim.store`).

:class:`SweepResult` wraps the Dataset (dims: ``branch`` for a continuation, then the axes; the
fields of :data:`cosim.store.SCHEMA`) and gives what the report and the maps read:
:meth:`~SweepResult.bifurcation` and :meth:`~SweepResult.waterfall` along the continued axis
(paper Figs 7, 11, 15), :meth:`~SweepResult.class_map` / :meth:`~SweepResult.plot_maps` over two
axes (:mod:`cosim.maps`), :meth:`~SweepResult.point` at one grid point (:mod:`cosim.map_point`),
:meth:`~SweepResult.save` / :meth:`SweepResult.load` (netCDF-4).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .analysis import Bifurcation, Waterfall
from .store import Store, write_netcdf
from .studies import CONTROLS


@dataclass
class SweepResult:
    """A sweep's points on its grid (``ds``: the store's consolidated Dataset)."""

    ds: xr.Dataset

    # ------------------------------------------------------------------ I/O
    @classmethod
    def load(cls, path: str | Path) -> SweepResult:
        """From a netCDF file written by :meth:`save`, or from a store folder."""
        path = Path(path)
        if path.is_dir():
            return cls(Store.read(path).load())
        return cls(xr.load_dataset(path, engine="h5netcdf"))

    def save(self, path: str | Path) -> Path:
        """Write the Dataset as netCDF-4 (atomically)."""
        return write_netcdf(self.ds, path)

    # ------------------------------------------------------------------ grid
    @property
    def control(self) -> str:
        """The continued axis ('' for independent points)."""
        return str(self.ds.attrs.get("continuation", ""))

    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(d for d in self.ds["status"].dims if d != "branch")

    @property
    def values(self) -> np.ndarray:
        """SI values of the continued axis (or of the only axis)."""
        name = self.control or self.axes[0]
        return self.ds[name].values

    def __getitem__(self, name: str) -> xr.DataArray:
        return self.ds[name]

    def branch(self, branch: str) -> xr.Dataset:
        return self.ds.sel(branch=branch) if "branch" in self.ds.dims else self.ds

    def along(self) -> xr.Dataset:
        """The Dataset with its continued (or only) axis named ``value``: the (branch, value) form
        the claims, causes and orbit tools read whatever the parameter."""
        if "value" in self.ds.dims:  # already in that form
            return self.ds
        return self.ds.rename({self.control or self.axes[0]: "value"})

    def _label(self, name: str | None, unit: str | None, factor: float | None) -> tuple[str, str, float]:
        c = self.control or self.axes[0]
        _, u, f = CONTROLS.get(c, (c, self.ds[c].attrs.get("units", "1"), 1.0))
        return name or c, unit or u, f if factor is None else factor

    # ------------------------------------------------------------------ figures' data
    def bifurcation(
        self, branch: str = "up", var: str = "x1", name: str | None = None, unit: str | None = None,
        factor: float | None = None,
    ) -> Bifurcation:
        """Poincaré samples of ``var`` against the continued axis (shown as ``factor`` × SI in ``unit``)."""
        name, unit, factor = self._label(name, unit, factor)
        b = self.branch(branch)
        P = b["poincare"].sel(var=var).values
        return Bifurcation(self.values * factor, list(P), name, unit, var, "m",
                           [str(c) for c in b["motion"].values])

    def waterfall(
        self, branch: str = "up", var: str = "x1", f_axis: str = "order", name: str | None = None,
        unit: str | None = None, factor: float | None = None,
    ) -> Waterfall:
        """Window spectra of ``var`` against the continued axis (paper's 3-D frequency spectrum).

        ``f_axis``: 'order' (f / f_r, the stored grid) or 'Hz' (orders × the mean f_r of the sweep).
        """
        name, unit, factor = self._label(name, unit, factor)
        b = self.branch(branch)
        if "A_" + var not in b:
            raise KeyError(f"no spectrum of {var!r} in this sweep (kept: "
                           f"{', '.join(k[2:] for k in b.data_vars if k.startswith('A_')) or 'none'})")
        fr = 1.0 / b["T"].values  # z1 = z2: T = 2π/ω1 = 1/f_r
        order = self.ds["order"].values
        if f_axis == "order":
            f = order
        elif f_axis == "Hz":
            f = order * float(np.nanmean(fr))
        else:
            raise ValueError(f"f_axis={f_axis!r} must be 'order' or 'Hz'")
        return Waterfall(self.values * factor, f, b["A_" + var].values, name, unit, "m", var, fr)

    def class_map(self, var: str = "motion", ax=None, branch: str | None = None):
        """Colour map of the motion or impact class over the two axes (:func:`cosim.maps.class_map`)."""
        from .maps import class_map

        ds = self.ds if branch is None else self.branch(branch)
        return class_map(ds, var, ax)

    def point(self, **at: float):
        """The grid point nearest to ``at`` (axis name → SI value), every branch: a
        :class:`cosim.map_point.MapPoint` that prints what the sweep says there and why, and
        draws its Poincaré section (:func:`cosim.map_point.select`)."""
        from .map_point import select

        return select(self.ds, at)

    def plot_maps(self, path: str | Path) -> Path:
        """Motion and impact class maps side by side, as PNG (:func:`cosim.maps.plot_maps`)."""
        from .maps import plot_maps

        return plot_maps(self.ds, path)
