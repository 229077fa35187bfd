"""One operating point's result as an xarray Dataset (the studies' and the scans' points)."""

from __future__ import annotations

import xarray as xr

from .studies import POINCARE_VARS, STATE_NAMES, UNITS, WINDOW_VARS, PointResult, Settings


def case_dataset(name: str, r: PointResult, cls: dict, st: Settings) -> xr.Dataset:
    """One operating point as a Dataset: window signals and states, Poincaré samples, classes."""
    dv = {n: ("time", r.w[n], {"units": UNITS.get(n, "1")}) for n in WINDOW_VARS}
    dv["states"] = (("time", "state"), r.Yw)
    dv["poincare"] = (("tP", "var"), r.P)
    attrs = {
        "case": name,
        "wall_time_s": r.wall,
        **{f"param.{k}": v for k, v in r.params.as_dict().items()},
        **{f"settings.{k}": v for k, v in st.as_dict().items()},
        **{f"class.{k}": (v if isinstance(v, str) else float(v)) for k, v in cls.items()},
    }
    return xr.Dataset(
        dv,
        coords={
            "time": ("time", r.t, {"units": "s"}),
            "tP": ("tP", r.tP, {"units": "s"}),
            "var": list(POINCARE_VARS),
            "state": list(STATE_NAMES),
        },
        attrs=attrs,
    )
