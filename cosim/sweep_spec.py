"""What a sweep computes: its axes, parameters and settings, and the list of tasks that compute it.

A :class:`SweepSpec` names one or more axes (any :class:`~gearbox_fmu.parameters.Parameters`
field: ``omega1``, ``er``, ``Tdr``, ``b``, ...), SI values, the base parameters and the
:class:`~cosim.studies.Settings` of a point. Units other than SI (r/min, µm, kN·m, ...) are
converted at the edge by :func:`axis_values`. Two kinds of sweep, one definition:

- **independent points** (``continuation=None``): every grid point starts at the spec's
  equilibrium (FMU ``init_mode`` 0) and runs ``Settings.t_transient`` before its Poincaré
  periods; one task per point;
- **up/down continuation** along one axis (``continuation="omega1"``, the paper's Figs 7, 11, 15):
  the grid gains a leading ``branch`` dimension (``branches``, default up and down); every row
  of the other axes and every branch visits the continued axis in increasing ("up") or
  decreasing ("down") order, each point starting from the previous point's end state
  (:func:`cosim.free_rotation.continue_state`, transient ``Settings.t_transient_cont``), so that jumps
  and coexisting branches show. The parallel unit is a *chunk*: each row's branch is split into
  ``n_chunks`` contiguous pieces of about equal cost (:func:`point_cost`), whose first point
  starts at the equilibrium with ``Settings.t_transient``.

:meth:`SweepSpec.tasks` turns the spec (and what a store already holds) into :class:`Task`\\ s,
run by :func:`cosim.sweep_tasks.run_task`. Definitions that cannot run (a non-finite or absurd
setting is refused by :class:`~cosim.studies.Settings`, an axis or grid of more points than a
store can hold here), before any work, with a message naming the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import RPM, Parameters

from .studies import DEFAULT_FMU, Settings, periods, point_params

#: unit conversions at the edge: unit -> (SI unit, factor to SI)
UNIT_FACTORS: dict[str, tuple[str, float]] = {
    "rad/s": ("rad/s", 1.0),
    "rpm": ("rad/s", RPM),
    "r/min": ("rad/s", RPM),
    "m": ("m", 1.0),
    "mm": ("m", 1e-3),
    "um": ("m", 1e-6),
    "µm": ("m", 1e-6),
    "N.m": ("N.m", 1.0),
    "N·m": ("N.m", 1.0),
    "Nm": ("N.m", 1.0),
    "kN.m": ("N.m", 1e3),
    "N/m": ("N/m", 1.0),
    "N.s/m": ("N.s/m", 1.0),
    "rad": ("rad", 1.0),
    "deg": ("rad", math.pi / 180),
}
#: display label of a unit on plot axes
UNIT_LABELS = {"um": "µm", "rpm": "r/min", "N.m": "N·m", "Nm": "N·m", "kN.m": "kN·m"}
BRANCHES = ("up", "down")
#: most points of one sweep (a store of that many point files is still practical)
MAX_POINTS = 10_000_000
_FIELDS = {f.name: f for f in dataclasses.fields(Parameters)}


def si_unit(name: str) -> str:
    """The SI unit of parameter ``name`` (KeyError naming the valid ones if unknown)."""
    if name not in _FIELDS:
        raise KeyError(f"unknown sweep axis {name!r}: one of the Parameters fields {', '.join(_FIELDS)}")
    return _FIELDS[name].metadata["unit"]


def axis_values(name: str, values: Iterable[float], unit: str | None = None) -> tuple[float, ...]:
    """``values`` of parameter ``name`` given in ``unit`` (default SI), converted to SI."""
    si = si_unit(name)
    if unit is None or unit == si:
        f = 1.0
    else:
        if unit not in UNIT_FACTORS:
            raise ValueError(f"unknown unit {unit!r}; one of {', '.join(UNIT_FACTORS)}")
        u_si, f = UNIT_FACTORS[unit]
        if u_si != si:
            raise ValueError(f"unit {unit!r} is a unit of {u_si}, but {name} is in {si}")
    e = math.log10(f)
    if e == round(e):  # a decimal prefix (µm, mm, kN·m): the correctly rounded value of 30e-6, not 30 * 1e-6
        return tuple(float(Decimal(repr(float(v))).scaleb(int(round(e)))) for v in values)
    return tuple(float(v) * f for v in values)


# ------------------------------------------------------------------ chunks and their cost
def chunks(values: np.ndarray, n_chunks: int, branch: str, cost=None) -> list[np.ndarray]:
    """The visiting order of a branch, split into ``n_chunks`` contiguous pieces.

    ``cost(value) -> float`` (optional): the pieces then carry about equal total cost instead of
    equal numbers of values (a sweep's wall time is its slowest chunk's).
    """
    v = np.sort(np.asarray(values, float))
    if branch == "down":
        v = v[::-1]
    elif branch != "up":
        raise ValueError(f"branch={branch!r} must be 'up' or 'down'")
    n = max(1, min(int(n_chunks), len(v)))
    if cost is None or n == 1:
        return [c for c in np.array_split(v, n) if len(c)]
    w = np.array([float(cost(x)) for x in v])
    if not (np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() > 0):
        raise ValueError("cost must give finite non-negative numbers, not all 0")
    cum = np.cumsum(w)
    target = cum[-1] * np.arange(1, n) / n
    i = np.searchsorted(cum, target, side="left")  # first prefix reaching the target: i + 1 values
    below = np.where(i > 0, cum[np.maximum(i - 1, 0)], 0.0)  # the prefix of i values
    cuts = np.where(target - below < cum[i] - target, i, i + 1)  # the nearer of the two
    cuts = np.clip(np.maximum.accumulate(np.maximum(cuts, np.arange(1, n))), 1, len(v) - 1)
    cuts = np.minimum(cuts, len(v) - n + np.arange(1, n))  # leave a value for every later piece
    return [c for c in np.split(v, cuts) if len(c)]


#: fixed cost of a point in internal-step equivalents: its ~1000 FMU communication steps (window,
#: Poincaré instants) at ~15 µs each against ~0.35 µs per internal step (benchmarks/bench_sweep.py)
POINT_OVERHEAD_STEPS = 50_000
#: extra work per step from impacts, times (steps per mesh period)⁻¹: up to two located crossings
#: of ±b per mesh period, ~3 steps' work each (measured: +9 % per step at N = 53, +30 % at N = 18)
CROSSING_STEPS = 6.0


def point_cost(base: Parameters, control: str, st: Settings):
    """Cost model of a continued point for :func:`chunks`: its internal integration steps, weighted
    for the impacts' crossings (:data:`CROSSING_STEPS` per mesh period), plus a fixed overhead
    (:data:`POINT_OVERHEAD_STEPS`)."""
    from gearbox_fmu import grid_step

    def cost(value: float) -> float:
        p = point_params(base, control, value)
        h = grid_step(p.Tm, st.step_bound(p))
        steps = periods(p, st.t_transient_cont, st)[1] * p.T / h
        return steps * (1.0 + CROSSING_STEPS * h / p.Tm) + POINT_OVERHEAD_STEPS

    return cost


# ------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class Task:
    """Points run one after the other by one worker (one FMU instance).

    ``indices``: flat store indices in visiting order; ``params``: each point's Parameters as a
    dict; ``continued``: each point after the first starts from its predecessor's end state
    (else every point starts at the equilibrium); ``start``: (end state, Parameters dict) of the
    point before ``indices[0]`` when a chunk resumes in its middle, else None (the first point
    starts at the equilibrium with ``t_transient``); ``position0``: the position of the first
    point in its chunk; ``labels``: (branch, chunk) written with every point.
    """

    indices: tuple[int, ...]
    params: tuple[dict, ...]
    settings: dict
    fmu: str
    continued: bool = False
    start: tuple | None = None
    position0: int = 0
    labels: tuple[str, int] = ("", -1)
    spectra: tuple[str, ...] = ()


def fmu_guid(path: str | Path) -> str:
    """The FMU's ``guid`` (its content's hash, :func:`fmu_src.build.content_guid`: the same for
    every build from the same sources), so that a store written with another FMU is not resumed
    as if it were this one's; "" when the file cannot be read."""
    import zipfile
    from xml.etree import ElementTree as ET

    try:
        with zipfile.ZipFile(path) as z:
            return ET.fromstring(z.read("modelDescription.xml")).get("guid", "")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return ""


@dataclass(frozen=True)
class SweepSpec:
    """A grid of operating points (see the module docstring).

    ``axes``: {parameter name: SI values} in grid order (the first axis varies slowest);
    ``base``: parameters of every point before the axes are applied; ``settings``: the point's
    simulation; ``continuation``: the axis continued along (None: independent points);
    ``branches``/``n_chunks``: of a continuation; ``spectra``: window signals whose amplitude
    spectra are kept; ``display_units``: {axis: unit} used by plots only (not in the hash).
    """

    axes: Mapping[str, tuple[float, ...]]
    base: Parameters = field(default_factory=Parameters)
    settings: Settings = field(default_factory=Settings)
    fmu: str = str(DEFAULT_FMU)
    display_units: Mapping[str, str] = field(default_factory=dict)
    continuation: str | None = None
    branches: tuple[str, ...] = BRANCHES
    n_chunks: int = 2
    spectra: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.axes:
            raise ValueError("a sweep needs at least one axis")
        axes = {}
        for name, vals in self.axes.items():
            si_unit(name)
            v = np.atleast_1d(np.asarray(vals, float))
            if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
                raise ValueError(f"axis {name!r}: values must be a non-empty 1-D list of finite numbers")
            if v.size > MAX_POINTS:
                raise ValueError(f"axis {name!r}: {v.size} values, at most {MAX_POINTS}")
            if len(np.unique(v)) != v.size:
                raise ValueError(f"axis {name!r}: values repeat")
            if _FIELDS[name].type in (int, "int") and not np.all(v == np.round(v)):
                raise ValueError(f"axis {name!r}: an integer parameter needs integer values")
            if self.continuation == name:
                v = np.sort(v)
            axes[name] = tuple(float(x) for x in v)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "branches", tuple(self.branches))
        object.__setattr__(self, "spectra", tuple(self.spectra))
        for k, u in self.display_units.items():
            if k not in axes:
                raise KeyError(f"display unit for {k!r}, which is not an axis")
            axis_values(k, [1.0], u)  # checks the unit fits
        if self.continuation is not None:
            if self.continuation not in axes:
                raise KeyError(f"continuation axis {self.continuation!r} is not an axis ({', '.join(axes)})")
            if not self.branches or len(set(self.branches)) != len(self.branches):
                raise ValueError(f"branches={self.branches!r}: one or both of 'up', 'down'")
            for b in self.branches:
                if b not in BRANCHES:
                    raise ValueError(f"branch {b!r} must be 'up' or 'down'")
            if int(self.n_chunks) < 1:
                raise ValueError(f"n_chunks={self.n_chunks!r} must be >= 1")
        if self.n_points > MAX_POINTS:
            raise ValueError(f"{self.n_points} points (shape {self.shape}): at most {MAX_POINTS} per sweep")
        from .studies import WINDOW_VARS

        for s in self.spectra:
            if s not in WINDOW_VARS:
                raise ValueError(f"spectra: {s!r} is not a window signal ({', '.join(WINDOW_VARS)})")
        p0 = {n: v[0] for n, v in axes.items()}
        p1 = {n: v[-1] for n, v in axes.items()}
        if self.continuation is not None:  # a continuation cannot skip a refused value: check the ends
            for p in (p0, p1):
                self.base.replace(**{k: self._typed(k, v) for k, v in p.items()})

    # ------------------------------------------------------------------ grid
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        return (("branch",) if self.continuation else ()) + self.names

    @property
    def shape(self) -> tuple[int, ...]:
        s = tuple(len(v) for v in self.axes.values())
        return ((len(self.branches),) if self.continuation else ()) + s

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def _typed(self, name: str, v: float):
        return int(round(v)) if _FIELDS[name].type in (int, "int") else float(v)

    def point(self, index: int) -> dict[str, float]:
        """Axis values (SI) of the point with flat C-order ``index`` (without the branch)."""
        ix = np.unravel_index(index, self.shape)
        if self.continuation:
            ix = ix[1:]
        return {n: self.axes[n][i] for n, i in zip(self.names, ix, strict=True)}

    def params(self, index: int) -> dict[str, float]:
        """All parameter values of a point (not validated: a refused value fails the point)."""
        d = self.base.as_dict()
        for n, v in self.point(index).items():
            d[n] = int(round(v)) if isinstance(d[n], int) else v
        return d

    def coords(self) -> dict[str, list]:
        out: dict[str, list] = {"branch": list(self.branches)} if self.continuation else {}
        out.update({n: list(v) for n, v in self.axes.items()})
        return out

    def definition(self) -> dict:
        """What defines the results (the hash covers it), plus the display units."""
        return {
            "axes": [{"name": n, "values": list(v), "unit": si_unit(n)} for n, v in self.axes.items()],
            "base": self.base.as_dict(),
            "settings": self.settings.identity(),
            "fmu": Path(self.fmu).name,
            "fmu_guid": fmu_guid(self.fmu),
            "continuation": self.continuation,
            "branches": list(self.branches) if self.continuation else [],
            "n_chunks": int(self.n_chunks) if self.continuation else 0,
            "spectra": list(self.spectra),
            "dims": list(self.dims),
            "display_units": dict(self.display_units),
        }

    def digest(self) -> str:
        d = self.definition()
        d.pop("display_units")
        d["axes"] = [{**a, "values": [float(x).hex() for x in a["values"]]} for a in d["axes"]]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    # ------------------------------------------------------------------ tasks
    def chunk_indices(self) -> list[tuple[str, int, list[int]]]:
        """(branch, chunk number, flat indices in visiting order) of every continuation chunk."""
        c = self.continuation
        assert c is not None
        ax = self.names.index(c)
        vals = np.asarray(self.axes[c])
        rest = [n for n in self.names if n != c]
        rest_shape = tuple(len(self.axes[n]) for n in rest)
        out = []
        for bi, b in enumerate(self.branches):
            for row in np.ndindex(*rest_shape) if rest_shape else [()]:
                base = self.base.replace(
                    **{n: self._typed(n, self.axes[n][i]) for n, i in zip(rest, row, strict=True)}
                )
                pieces = chunks(vals, self.n_chunks, b, point_cost(base, c, self.settings))
                for k, piece in enumerate(pieces):
                    idx = []
                    for v in piece:
                        j = int(np.searchsorted(vals, v))
                        full = list(row)
                        full.insert(ax, j)
                        idx.append(int(np.ravel_multi_index((bi, *full), self.shape)))
                    out.append((b, k, idx))
        return out

    def tasks(self, done: set[int], end_state=None) -> list[Task]:
        """The tasks that compute every point not in ``done``.

        ``end_state(index) -> np.ndarray``: a stored point's end state, so that a continuation
        chunk whose first points are stored resumes after them from the last one's state (the
        same numbers as an uninterrupted run); a gap in a chunk recomputes the chunk from there.
        """
        st = self.settings.as_dict()
        fmu = str(self.fmu)
        if self.continuation is None:
            return [
                Task((i,), (self.params(i),), st, fmu, spectra=self.spectra)
                for i in range(self.n_points)
                if i not in done
            ]
        out = []
        for b, k, idx in self.chunk_indices():
            first = next((j for j, i in enumerate(idx) if i not in done), None)
            if first is None:
                continue
            start = None
            if first > 0 and end_state is None:
                first = 0
            elif first > 0:  # resume after the stored points (a failed one: from the equilibrium)
                y = end_state(idx[first - 1])
                start = None if y is None else (np.asarray(y, float), self.params(idx[first - 1]))
            rest = idx[first:]
            out.append(
                Task(
                    tuple(rest), tuple(self.params(i) for i in rest), st, fmu, continued=True, start=start,
                    position0=first, labels=(b, k), spectra=self.spectra,
                )
            )
        return out
