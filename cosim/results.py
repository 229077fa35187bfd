"""Results of a co-simulation run: the recorded values as an xarray Dataset, netCDF files.

:func:`dataset` builds the Dataset (time × "component.variable", units and descriptions from the
components, the master's settings, connections and parameters in the attributes); :func:`save`
and :func:`load` write and read it as netCDF-4.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr


def version() -> str:
    """The project's version (from the installed metadata: importing gearbox_fmu here would make
    the gearbox FMU use the host's copy of the library instead of its bundled one)."""
    try:
        from importlib.metadata import version as _v

        return _v("gearbox-fmu")
    except Exception:  # pragma: no cover
        return "unknown"


def dataset(
    columns: Mapping[str, np.ndarray],
    times: np.ndarray,
    components: Mapping[str, Any],
    settings: Mapping[str, Any],
) -> xr.Dataset:
    """The Dataset of a run: one variable per recorded "comp.var" column (integer-typed ones as
    int32), the communication points as coordinate ``time`` [s]; ``settings`` (step, order, …)
    first among the attributes, then every component's scalar parameter as ``param.comp.name``."""
    dvars = {}
    for key, col in columns.items():
        cn, vn = key.split(".", 1)
        v = components[cn].vars[vn]
        if v.type in ("Integer", "Enumeration", "Boolean"):
            col = col.astype(np.int32)
        attrs = {"component": cn, "variable": vn, "causality": v.causality}
        if v.unit:
            attrs["units"] = v.unit
        if v.description:
            attrs["description"] = v.description
        dvars[key] = ("time", col, attrs)
    params = {}
    for cn, c in components.items():
        for k, val in c.params.items():
            if val is None:
                continue
            if isinstance(val, bool):
                val = int(val)
            if isinstance(val, (int, float, str, np.integer, np.floating)):
                params[f"param.{cn}.{k}"] = val
    return xr.Dataset(
        dvars,
        coords={"time": ("time", times, {"units": "s", "description": "communication point"})},
        attrs={**settings, **params},
    )


def _engine() -> str:
    """h5netcdf when its HDF5 backend (h5py) is importable, else netCDF4 (same file format)."""
    import importlib.util

    return "h5netcdf" if importlib.util.find_spec("h5py") is not None else "netcdf4"


def save(ds: xr.Dataset, path: str | Path) -> Path:
    """Write a result Dataset to netCDF-4 (h5netcdf engine; netCDF4 where h5py is missing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(path, engine=_engine())
    return path


def load(path: str | Path) -> xr.Dataset:
    """Read a result Dataset written by :func:`save` (fully loaded, file closed)."""
    with xr.open_dataset(path, engine=_engine()) as ds:
        return ds.load()


__all__ = ["dataset", "load", "save", "version"]
