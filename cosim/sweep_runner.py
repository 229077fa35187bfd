"""Parallel up/down continuation sweeps (paper Figs 7, 11, 15).

A branch ("up" or "down") visits the control values in increasing or decreasing order,
each point starting from the previous point's end state (a multiple of T, the rigid-body
speed moved to the new drift-free value, :func:`cosim.studies.continue_state`), so that
jumps and coexisting branches show. Continuation is sequential, so the parallel unit is a
*chunk*: each branch's range is split into ``n_chunks`` contiguous pieces, and each chunk
starts its first point from the spec's equilibrium with the longer transient
``Settings.t_transient``; its later points use ``Settings.t_transient_cont``.

Chunks run in worker processes started with the 'spawn' method (no fork after an FMU is
loaded); each worker keeps one runner (one FMU instance, reset for every point). With
``workers <= 1`` the chunks run in this process, in the same order: the same chunking gives
the same numbers either way. A tqdm bar counts points.

Each point is reduced in its worker to: the Poincaré samples, the amplitude spectra of the
window on the order grid k / n_window (f / f_r), δmax and δmin over the window, the start and
end states; :func:`sweep` returns them as one xarray Dataset.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from gearbox_fmu.model import STATE_NAMES
from gearbox_fmu.parameters import Parameters

from .studies import (
    CONTROLS,
    DEFAULT_FMU,
    POINCARE_VARS,
    PointResult,
    PointRunner,
    Settings,
    classify,
    continue_state,
    make_runner,
    periods,
    point_params,
)

#: signals whose window spectra are kept
SPECTRUM_VARS = ("x1", "theta_1", "delta")
BRANCHES = ("up", "down")
SI_UNITS = {"omega1": "rad/s", "er": "m", "Tdr": "N.m"}


@dataclass(frozen=True)
class Task:
    """One chunk: consecutive control values of one branch, continued in the given order."""

    control: str
    values: tuple[float, ...]  # in visiting order
    branch: str
    chunk: int
    base: dict  # Parameters as a dict
    settings: dict  # Settings as a dict
    fmu: str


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
    """Cost model of a sweep point for :func:`chunks`: its internal integration steps, weighted
    for the impacts' crossings (:data:`CROSSING_STEPS` per mesh period), plus a fixed overhead
    (:data:`POINT_OVERHEAD_STEPS`)."""
    from gearbox_fmu.integrate import grid_step

    def cost(value: float) -> float:
        p = point_params(base, control, value)
        h = grid_step(p.Tm, st.h_max)
        steps = periods(p, st.t_transient_cont, st)[1] * p.T / h
        return steps * (1.0 + CROSSING_STEPS * h / p.Tm) + POINT_OVERHEAD_STEPS

    return cost


def reduce_point(r: PointResult, st: Settings) -> dict:
    """What a sweep keeps of one point (small enough to pass between processes)."""
    out = {"P": r.P.astype(np.float64), "y0": r.y0, "y_end": r.y_end, "wall": r.wall}
    out.update(classify(r, st))
    n = len(r.t)
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)  # periodic Hann, amplitude-corrected
    k_max = 4 * r.params.z1 * st.n_window  # up to 4 f_m
    for name in SPECTRUM_VARS:
        x = r.w[name] - np.mean(r.w[name])
        A = 2.0 * np.abs(np.fft.rfft(x * win)) / win.sum()
        out["A_" + name] = A[: k_max + 1]
    return out


_RUNNER: PointRunner | None = None
_RUNNER_KEY: tuple | None = None


def _runner(st: Settings, fmu: str) -> PointRunner:
    """This process's runner (one FMU instance), made once and reused."""
    global _RUNNER, _RUNNER_KEY
    key = (st.backend, fmu)
    if _RUNNER is None or _RUNNER_KEY != key:
        if _RUNNER is not None:
            _RUNNER.close()
        _RUNNER = make_runner(st, fmu)
        _RUNNER_KEY = key
    return _RUNNER


def close_runner() -> None:
    global _RUNNER, _RUNNER_KEY
    if _RUNNER is not None:
        _RUNNER.close()
    _RUNNER = _RUNNER_KEY = None


def run_chunk(task: Task, progress=None) -> list[dict]:
    """Continue through one chunk; ``progress`` (a queue or None) gets one item per point."""
    st = Settings(**task.settings)
    base = Parameters(**task.base)
    runner = _runner(st, task.fmu)
    out = []
    y0 = None
    p_prev = None
    for i, v in enumerate(task.values):
        p = point_params(base, task.control, v)
        if i == 0:
            r = runner.run_point(p, None, st.t_transient, st)
        else:
            r = runner.run_point(p, continue_state(y0, p_prev, p), st.t_transient_cont, st)
        red = reduce_point(r, st)
        red.update(value=float(v), branch=task.branch, chunk=task.chunk, index=i, T=p.T)
        out.append(red)
        y0, p_prev = r.y_end, p
        if progress is not None:
            progress.put(1)
    return out


def _init_worker() -> None:
    import faulthandler

    import scipy.linalg  # noqa: F401  (before any pythonfmu FMU, see the project notes)

    faulthandler.enable()  # a worker that dies says where


class Workers:
    """A pool of worker processes ('spawn') and a progress queue, reusable across sweeps.

    Each worker keeps its runner (one FMU instance) between tasks. ``n <= 1``: no processes,
    tasks run in the calling process.
    """

    def __init__(self, n: int = 2) -> None:
        self.n = int(n)
        self._manager = self._ex = self.queue = None
        if self.n > 1:
            ctx = mp.get_context("spawn")
            self._manager = ctx.Manager()
            self.queue = self._manager.Queue()
            self._ex = ProcessPoolExecutor(max_workers=self.n, mp_context=ctx, initializer=_init_worker)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)
            self._manager.shutdown()
            self._ex = self._manager = self.queue = None

    def map_tasks(self, fn, tasks: list, sizes: list[int], bar) -> list:
        """Run ``fn(task, queue)`` for every task; ``bar`` advances by one per queue item."""
        if self._ex is None:
            out = []
            for t, n in zip(tasks, sizes, strict=True):
                out.append(fn(t, None))
                bar.update(n)
            return out
        futs = [self._ex.submit(fn, t, self.queue) for t in tasks]
        total, done = sum(sizes), 0
        while done < total:
            try:
                self.queue.get(timeout=0.5)
                done += 1
                bar.update(1)
            except queue.Empty:
                for f in futs:
                    if f.done() and f.exception() is not None:
                        for g in futs:
                            g.cancel()
                        raise f.exception() from None
        return [f.result() for f in futs]


def sweep(
    control: str,
    values,
    base: Parameters | None = None,
    st: Settings | None = None,
    *,
    branches=BRANCHES,
    n_chunks: int = 2,
    workers: int | Workers = 2,
    fmu: str | Path = DEFAULT_FMU,
    progress: bool = True,
    desc: str | None = None,
) -> xr.Dataset:
    """Up/down continuation sweep of ``control`` ('omega1', 'er' or 'Tdr', SI values).

    Every branch is split into ``n_chunks`` contiguous chunks of about equal cost (integration
    steps, :func:`point_cost`); chunks run on ``workers`` processes
    ('spawn', or an existing :class:`Workers` pool), or here when ``workers <= 1``.
    """
    if control not in CONTROLS:
        raise KeyError(f"unknown control parameter {control!r}; one of {', '.join(CONTROLS)}")
    base = Parameters() if base is None else base
    st = Settings() if st is None else st
    values = np.unique(np.asarray(values, float))
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise ValueError("values must be a non-empty set of finite numbers")
    for v in values[[0, -1]]:
        point_params(base, control, v)  # validates the range (clear error before any run)
    tasks = [
        Task(control, tuple(float(x) for x in c), b, k, base.as_dict(), st.as_dict(), str(fmu))
        for b in branches
        for k, c in enumerate(chunks(values, n_chunks, b, point_cost(base, control, st)))
    ]
    sizes = [len(t.values) for t in tasks]
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    bar = tqdm(total=sum(sizes), desc=desc or f"sweep {control}", unit="pt", disable=not progress)
    pool = workers if isinstance(workers, Workers) else Workers(min(int(workers), len(tasks)))
    try:
        results = [r for res in pool.map_tasks(run_chunk, tasks, sizes, bar) for r in res]
    finally:
        if pool is not workers:
            pool.close()
        bar.close()
    wall = time.perf_counter() - t0
    return to_dataset(results, control, values, base, st, branches, n_chunks, pool.n, wall)


def to_dataset(
    results: list[dict],
    control: str,
    values: np.ndarray,
    base: Parameters,
    st: Settings,
    branches,
    n_chunks: int,
    workers: int,
    wall: float,
) -> xr.Dataset:
    """Stack the reduced points into a Dataset (branch × value × ...)."""
    nb, nv = len(branches), len(values)
    nP = st.n_poincare
    nA = len(results[0]["A_" + SPECTRUM_VARS[0]])
    P = np.full((nb, nv, nP, len(POINCARE_VARS)), np.nan)
    A = {n: np.full((nb, nv, nA), np.nan) for n in SPECTRUM_VARS}
    y0 = np.full((nb, nv, 16), np.nan)
    y_end = np.full((nb, nv, 16), np.nan)
    scal = {
        k: np.full((nb, nv), np.nan)
        for k in (
            "delta_max",
            "delta_min",
            "wall",
            "chunk",
            "index",
            "T",
            "n",
            "n_clusters",
            "k01",
            "d2",
            "lle",
        )
    }
    strs = {k: np.full((nb, nv), "", dtype=object) for k in ("motion", "impact", "contact", "reason")}
    idx = {v: i for i, v in enumerate(values)}
    for r in results:
        b, i = branches.index(r["branch"]), idx[r["value"]]
        P[b, i] = r["P"]
        y0[b, i], y_end[b, i] = r["y0"], r["y_end"]
        for n in SPECTRUM_VARS:
            A[n][b, i] = r["A_" + n]
        for k in scal:
            scal[k][b, i] = r[k]
        for k in strs:
            strs[k][b, i] = r[k]
    field_, unit, factor = CONTROLS[control]
    from .studies import UNITS

    dv = {
        "poincare": (
            ("branch", "value", "k", "var"),
            P,
            {"description": "state and delta at t = kT after the transient"},
        ),
        "y0": (("branch", "value", "state"), y0, {"description": "initial state of the point"}),
        "y_end": (
            ("branch", "value", "state"),
            y_end,
            {"description": "state at the point's last multiple of T"},
        ),
        "delta_max": (
            ("branch", "value"),
            scal["delta_max"],
            {"units": "m", "description": "max delta, window"},
        ),
        "delta_min": (
            ("branch", "value"),
            scal["delta_min"],
            {"units": "m", "description": "min delta, window"},
        ),
        "wall": (("branch", "value"), scal["wall"], {"units": "s", "description": "wall time of the point"}),
        "chunk_id": (("branch", "value"), scal["chunk"].astype(int), {"description": "chunk of the branch"}),
        "position": (
            ("branch", "value"),
            scal["index"].astype(int),
            {"description": "position in its chunk (0: started from equilibrium)"},
        ),
        "T": (("branch", "value"), scal["T"], {"units": "s", "description": "forcing period"}),
        "n": (
            ("branch", "value"),
            scal["n"].astype(int),
            {"description": "Poincaré period (-1: none <= 32)"},
        ),
        "n_clusters": (
            ("branch", "value"),
            scal["n_clusters"].astype(int),
            {"description": "distinct Poincaré points (capped at 33)"},
        ),
        "k01": (("branch", "value"), scal["k01"], {"description": "0-1 test K on delta at the sections"}),
        "d2": (("branch", "value"), scal["d2"], {"description": "correlation dimension of the section"}),
        "lle": (
            ("branch", "value"),
            scal["lle"],
            {
                "units": "1/s",
                "description": "largest Lyapunov exponent (library period map; NaN: not computed)",
            },
        ),
        "motion": (("branch", "value"), strs["motion"].astype(str), {"description": "motion class"}),
        "impact": (("branch", "value"), strs["impact"].astype(str), {"description": "paper's impact class"}),
        "contact": (("branch", "value"), strs["contact"].astype(str), {"description": "contact reading"}),
        "reason": (("branch", "value"), strs["reason"].astype(str), {"description": "why that motion class"}),
    }
    for n in SPECTRUM_VARS:
        dv["A_" + n] = (
            ("branch", "value", "order"),
            A[n],
            {
                "units": UNITS.get(n, "1"),
                "description": f"amplitude spectrum of {n} over the window "
                "(Hann, amplitude-corrected), frequency = order x f_r",
            },
        )
    coords = {
        "branch": list(branches),
        "value": ("value", values, {"units": SI_UNITS[control], "long_name": control}),
        "var": list(POINCARE_VARS),
        "state": list(STATE_NAMES),
        "k": np.arange(nP),
        "order": ("order", np.arange(nA) / st.n_window, {"description": "f / f_r"}),
    }
    attrs = {
        "control": control,
        "control_unit_display": unit,
        "control_factor_display": factor,
        "n_chunks": n_chunks,
        "workers": workers,
        "wall_time_s": wall,
        "cpu_count": os.cpu_count() or 1,
        "method": "up/down continuation; each chunk's first point starts at the spec's equilibrium",
        **{f"settings.{k}": (int(v) if isinstance(v, bool) else v) for k, v in asdict(st).items()},
        **{f"param.{k}": v for k, v in base.as_dict().items() if k != field_},
    }
    return xr.Dataset(dv, coords=coords, attrs=attrs)


def save(ds: xr.Dataset, path: str | Path) -> Path:
    """Write a Dataset as netCDF-4 (h5netcdf when h5py is installed, else netCDF4)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import h5py  # noqa: F401

        engine = "h5netcdf"
    except ImportError:
        engine = "netcdf4"
    ds.to_netcdf(path, engine=engine)
    return path
