"""A branch of periodic orbits as data: its points, multipliers, stability and special points.

Made by :mod:`cosim.continuation`, saved to netCDF (one group per branch) and read back by
:func:`save` / :func:`load`; plotted and reported by :mod:`cosim.orbits`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearbox_fmu.model import STATE_NAMES

#: kinds of special points: fold (a multiplier through +1), period doubling (through -1),
#: Neimark-Sacker (a complex pair through the unit circle), grazing (δ max or min reaching ±b),
#: branch switch (the first point of a branch switched onto), end (range boundary)
KINDS = {
    "LP": "fold",
    "PD": "period doubling",
    "NS": "Neimark-Sacker",
    "GR": "grazing",
    "BP": "branch switch",
    "END": "end of range",
}


@dataclass
class Event:
    """A located special point."""

    kind: str  # a key of KINDS
    lam: float  # parameter value (SI)
    index: int  # the branch point it follows
    y0: np.ndarray
    mu: np.ndarray  # the 14 elastic multipliers there (empty for grazing points located without them)
    delta_max: float
    delta_min: float
    note: str = ""  # e.g. which surface a grazing touches

    def label(self) -> str:
        return f"{self.kind} at {self.lam:.6g}" + (f" ({self.note})" if self.note else "")


@dataclass
class Branch:
    """Periodic orbits of period n T along parameter ``param`` (SI values ``lam``)."""

    param: str
    unit: str
    n: int
    lam: list[float] = field(default_factory=list)
    y0: list[np.ndarray] = field(default_factory=list)
    delta_max: list[float] = field(default_factory=list)
    delta_min: list[float] = field(default_factory=list)
    x1_max: list[float] = field(default_factory=list)
    x1_min: list[float] = field(default_factory=list)
    mu: list[np.ndarray] = field(default_factory=list)  # 14 elastic multipliers, by modulus
    mu_rigid: list[np.ndarray] = field(default_factory=list)  # the free rotation's 2
    psidot_residual: list[float] = field(default_factory=list)  # rad/s
    events: list[Event] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)  # why it stopped, failures met
    attrs: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.lam)

    @property
    def radius(self) -> np.ndarray:
        return np.array([np.max(np.abs(m)) for m in self.mu])

    @property
    def stable(self) -> np.ndarray:
        return self.radius < 1.0

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            k: np.asarray(getattr(self, k), float)
            for k in ("lam", "delta_max", "delta_min", "x1_max", "x1_min", "psidot_residual")
        }

    def stable_at(self, lam: float, key: str | None = None) -> list[float]:
        """Values of ``key`` (default δ max) of the stable orbits at ``lam``, linearly interpolated
        within every stable segment of the branch that covers it (a fold gives several)."""
        a = np.asarray(self.lam, float)
        v = np.asarray(getattr(self, key or "delta_max"), float)
        s = self.stable
        out = []
        for i in range(len(a) - 1):
            lo, hi = sorted((a[i], a[i + 1]))
            if s[i] and s[i + 1] and lo <= lam <= hi:
                u = 0.0 if hi == lo else (lam - a[i]) / (a[i + 1] - a[i])
                out.append(float(v[i] + u * (v[i + 1] - v[i])))
        if not out:
            out = [float(v[i]) for i in range(len(a)) if s[i] and a[i] == lam]
        return out

    def summary(self) -> str:
        if not self.lam:
            return f"{self.n}T branch in {self.param}: no points ({'; '.join(self.messages)})"
        a = np.asarray(self.lam)
        ev = ", ".join(e.label() for e in self.events if e.kind != "END") or "none"
        return (
            f"{self.n}T branch in {self.param} [{self.unit}]: {len(a)} points over "
            f"[{a.min():.6g}, {a.max():.6g}], {int(np.sum(self.stable))} stable; special points: {ev}"
            + (f"; {self.messages[-1]}" if self.messages else "")
        )

    # -------------------------------------------------------------- netCDF
    def to_dataset(self):
        import xarray as xr

        N = len(self.lam)
        mu = np.array(self.mu).reshape(N, 14) if N else np.zeros((0, 14), complex)
        mr = np.array(self.mu_rigid).reshape(N, 2) if N else np.zeros((0, 2), complex)
        ev = self.events
        dv = {
            "y0": (
                ("point", "state"),
                np.array(self.y0).reshape(N, 16),
                {"description": "state at t = 0 (a multiple of T) on the orbit"},
            ),
            "mu_re": (("point", "mult"), mu.real, {"description": "elastic Floquet multipliers, real part"}),
            "mu_im": (
                ("point", "mult"),
                mu.imag,
                {"description": "elastic Floquet multipliers, imaginary part"},
            ),
            "mu_rigid_re": (
                ("point", "rigid"),
                mr.real,
                {"description": "free rotation's multipliers, real"},
            ),
            "mu_rigid_im": (
                ("point", "rigid"),
                mr.imag,
                {"description": "free rotation's multipliers, imag"},
            ),
            "stable": (("point",), self.stable.astype(np.int8), {"description": "1: all elastic |mu| < 1"}),
            "event_kind": (("event",), np.array([e.kind for e in ev], dtype=str)),
            "event_lam": (("event",), np.array([e.lam for e in ev], float), {"units": self.unit}),
            "event_index": (("event",), np.array([e.index for e in ev], int)),
            "event_y0": (("event", "state"), np.array([e.y0 for e in ev], float).reshape(len(ev), 16)),
            "event_delta_max": (("event",), np.array([e.delta_max for e in ev], float), {"units": "m"}),
            "event_delta_min": (("event",), np.array([e.delta_min for e in ev], float), {"units": "m"}),
            "event_note": (("event",), np.array([e.note for e in ev], dtype=str)),
        }
        units = {
            "lam": self.unit,
            "delta_max": "m",
            "delta_min": "m",
            "x1_max": "m",
            "x1_min": "m",
            "psidot_residual": "rad/s",
        }
        for k, v in self.arrays().items():
            dv[k] = (("point",), v, {"units": units[k]})
        attrs = {
            "param": self.param,
            "unit": self.unit,
            "n": self.n,
            "messages": json.dumps(self.messages),
            "event_mu": json.dumps([[[float(m.real), float(m.imag)] for m in e.mu] for e in ev]),
            "attrs": json.dumps(self.attrs),
        }
        return xr.Dataset(dv, coords={"state": list(STATE_NAMES)}, attrs=attrs)

    @classmethod
    def from_dataset(cls, ds) -> Branch:
        b = cls(str(ds.attrs["param"]), str(ds.attrs["unit"]), int(ds.attrs["n"]))
        N = ds.sizes.get("point", 0)
        b.lam = [float(v) for v in ds["lam"].values]
        for k in ("delta_max", "delta_min", "x1_max", "x1_min", "psidot_residual"):
            setattr(b, k, [float(v) for v in ds[k].values])
        b.y0 = [np.array(r) for r in ds["y0"].values]
        b.mu = [ds["mu_re"].values[i] + 1j * ds["mu_im"].values[i] for i in range(N)]
        b.mu_rigid = [ds["mu_rigid_re"].values[i] + 1j * ds["mu_rigid_im"].values[i] for i in range(N)]
        emu = json.loads(ds.attrs["event_mu"])
        for j in range(ds.sizes.get("event", 0)):
            b.events.append(
                Event(
                    str(ds["event_kind"].values[j]),
                    float(ds["event_lam"].values[j]),
                    int(ds["event_index"].values[j]),
                    np.array(ds["event_y0"].values[j]),
                    np.array([complex(a, c) for a, c in emu[j]]),
                    float(ds["event_delta_max"].values[j]),
                    float(ds["event_delta_min"].values[j]),
                    str(ds["event_note"].values[j]),
                )
            )
        b.messages = json.loads(ds.attrs["messages"])
        b.attrs = json.loads(ds.attrs["attrs"])
        return b


def save(branches: list[Branch], path: str | Path) -> Path:
    """Write branches to one netCDF-4 file, one group ``branch<i>`` each."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    for i, b in enumerate(branches):
        b.to_dataset().to_netcdf(path, group=f"branch{i}", mode="a" if i else "w", engine="h5netcdf")
    return path


def load(path: str | Path) -> list[Branch]:
    """Branches written by :func:`save`."""
    import h5py
    import xarray as xr

    with h5py.File(path, "r") as f:
        groups = sorted((g for g in f if g.startswith("branch")), key=lambda g: int(g[6:]))
    out = []
    for g in groups:
        with xr.open_dataset(path, group=g, engine="h5netcdf") as ds:
            out.append(Branch.from_dataset(ds.load()))
    return out
