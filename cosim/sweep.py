"""Sweeps at scale: 1-D or 2-D grids of independent operating points, local or on Dask, resumable.

A :class:`SweepSpec` names one or more axes (any :class:`~gearbox_fmu.parameters.Parameters`
field: FMU parameters such as ``er``, ``b``, ``cm`` and the harmonic sources' settings
``Tdr``, ``Tgr``, ``Tdm``, ... with ``omega1`` for both), SI values, the base parameters and the
:class:`~cosim.studies.Settings` of a point (transient, Poincaré periods, steps). Units other
than SI (r/min, µm, kN·m, ...) are converted at the edge by :func:`axis_values`.

Points are **independent**: every point starts at the spec's equilibrium initial state
(FMU ``init_mode`` 0: static equilibrium and drift-free rigid-body speed) and runs
``Settings.t_transient`` before its Poincaré periods (:func:`cosim.studies.run_case`). No
continuation from a neighbour, so coexisting branches are not followed: that is the 1-D up/down
engine :mod:`cosim.sweep_runner`. Each point runs the gearbox FMU with harmonic torque sources
through :class:`cosim.master.Master` (:class:`cosim.studies.FMURunner`); a worker process keeps
one FMU instance and resets it for every point (``Master.reset``).

Where points run (:func:`run_sweep`): a local process pool ('spawn' context, ``workers``
processes, default 2); or a Dask distributed cluster when ``scheduler`` is given (an address
such as ``tcp://host:8786`` or a ``distributed.Client``; the workers need this project
installed and the FMU at the same path). ``workers=0`` runs the points in this process.

Results go to a :class:`cosim.store.Store` as each point completes, written only by the
calling process; a killed sweep restarted with the same spec and store computes only the
missing points. A point that fails (e.g. a :class:`cosim.master.CosimError` of a diverging
FMU, or parameters the model refuses) is stored with ``status = "failed"`` and its message,
and the sweep goes on. A tqdm bar counts done / failed / remaining points.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import dataclasses
import hashlib
import json
import math
import os
import socket
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gearbox_fmu.parameters import RPM, Parameters

from .store import Store
from .studies import DEFAULT_FMU, Settings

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
    return tuple(float(v) * f for v in values)


@dataclass(frozen=True)
class SweepSpec:
    """A grid of independent operating points.

    ``axes``: {parameter name: SI values} in grid order (the first axis varies slowest);
    ``base``: parameters of every point before the axes are applied; ``settings``: the point's
    simulation (``t_transient`` from equilibrium, ``n_poincare`` periods, steps, ``h_max``);
    ``display_units``: {axis: unit} used by plots only (not part of the definition's hash).
    """

    axes: Mapping[str, tuple[float, ...]]
    base: Parameters = field(default_factory=Parameters)
    settings: Settings = field(default_factory=Settings)
    fmu: str = str(DEFAULT_FMU)
    display_units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.axes:
            raise ValueError("a sweep needs at least one axis")
        axes = {}
        for name, vals in self.axes.items():
            si_unit(name)
            v = np.atleast_1d(np.asarray(vals, float))
            if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
                raise ValueError(f"axis {name!r}: values must be a non-empty 1-D list of finite numbers")
            if len(np.unique(v)) != v.size:
                raise ValueError(f"axis {name!r}: values repeat")
            if _FIELDS[name].type in (int, "int") and not np.all(v == np.round(v)):
                raise ValueError(f"axis {name!r}: an integer parameter needs integer values")
            axes[name] = tuple(float(x) for x in v)
        object.__setattr__(self, "axes", axes)
        for k, u in self.display_units.items():
            if k not in axes:
                raise KeyError(f"display unit for {k!r}, which is not an axis")
            axis_values(k, [1.0], u)  # checks the unit fits
        if self.settings.backend not in ("fmu", "library"):
            raise ValueError(f"backend {self.settings.backend!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def point(self, index: int) -> dict[str, float]:
        """Axis values (SI) of the point with flat C-order ``index``."""
        ix = np.unravel_index(index, self.shape)
        return {n: self.axes[n][i] for n, i in zip(self.names, ix, strict=True)}

    def params(self, index: int) -> dict[str, float]:
        """All parameter values of a point (not validated: a refused value fails the point)."""
        d = self.base.as_dict()
        for n, v in self.point(index).items():
            d[n] = int(round(v)) if isinstance(d[n], int) else v
        return d

    def definition(self) -> dict:
        """What defines the results (the hash covers it): axes, base parameters, settings, FMU name."""
        return {
            "axes": [{"name": n, "values": list(v), "unit": si_unit(n)} for n, v in self.axes.items()],
            "base": self.base.as_dict(),
            "settings": self.settings.as_dict(),
            "fmu": Path(self.fmu).name,
            "display_units": dict(self.display_units),
        }

    def digest(self) -> str:
        d = self.definition()
        d.pop("display_units")
        d["axes"] = [{**a, "values": [float(x).hex() for x in a["values"]]} for a in d["axes"]]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------ one point (in a worker)
_RUNNER: Any = None
_RUNNER_KEY: tuple | None = None


def _close_runner() -> None:
    global _RUNNER, _RUNNER_KEY
    if _RUNNER is not None:
        _RUNNER.close()
    _RUNNER = _RUNNER_KEY = None


def _runner(backend: str, fmu: str):
    """This process's runner (one FMU instance), made once and reused for every point."""
    global _RUNNER, _RUNNER_KEY
    import scipy.linalg  # noqa: F401  (pythonfmu heap issue: before any FMU is loaded)

    from .studies import Settings as _S
    from .studies import make_runner

    if _RUNNER is None or _RUNNER_KEY != (backend, fmu):
        _close_runner()
        _RUNNER = make_runner(_S(backend=backend), fmu)
        _RUNNER_KEY = (backend, fmu)
        atexit.register(_close_runner)
    return _RUNNER


def compute_point(task: tuple[int, dict, dict, str]) -> dict:
    """Run and classify one point; never raises for a failing point (status 'failed' + message).

    ``task`` = (flat index, parameter values, Settings as a dict, FMU path).
    """
    index, params, settings, fmu = task
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "index": index,
        "params": params,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "t_start": time.time(),
    }
    try:
        import gearbox_fmu

        from .studies import classify, run_case

        rec["library"] = os.path.dirname(gearbox_fmu.__file__)
        st = Settings(**settings)
        p = Parameters(**params)
        r = run_case(_runner(st.backend, fmu), p, st)
        if not np.all(np.isfinite(r.P)):
            raise RuntimeError("non-finite Poincaré samples")
        c = classify(r, st)
        rec.update(c)
        rec.update(status="ok", error="", poincare=r.P, y_end=r.y_end)
    except Exception as exc:  # the point failed: record why, keep going
        rec.update(
            status="failed", error=f"{type(exc).__name__}: {exc}", motion="failed", impact="", contact=""
        )
    rec["wall"] = time.perf_counter() - t0
    return rec


def _init_worker() -> None:
    import faulthandler

    import scipy.linalg  # noqa: F401

    faulthandler.enable()


# ------------------------------------------------------------------ the sweep
@dataclass
class SweepReport:
    """What a :func:`run_sweep` call did."""

    store: Store
    n_points: int
    skipped: int  # already in the store
    computed: int  # computed by this call (ok + failed)
    failed: int  # failed among the computed
    wall: float  # [s]
    workers: int
    where: str  # "local", "in-process" or the scheduler address

    @property
    def points_per_s(self) -> float:
        return self.computed / self.wall if self.wall > 0 else float("nan")

    def dataset(self):
        return self.store.load()

    def __str__(self) -> str:
        return (
            f"{self.n_points} points: {self.skipped} already stored, {self.computed} computed "
            f"({self.failed} failed) in {self.wall:.1f} s on {self.workers} worker(s) ({self.where}); "
            f"store {self.store.path}"
        )


def open_store(spec: SweepSpec, store: str | Path | Store) -> Store:
    """The store of ``spec`` (created, or reopened when it holds the same definition)."""
    path = store.path if isinstance(store, Store) else Path(store)
    return Store.open(path, spec.definition(), spec.digest(), spec.shape)


def _is_fmu_resources(path: str) -> bool:
    """Whether a sys.path entry is an unzipped FMU's resources folder (pythonfmu puts it there)."""
    return os.path.basename(os.path.normpath(path)) == "resources" and os.path.isfile(
        os.path.join(path, os.pardir, "modelDescription.xml")
    )


@contextlib.contextmanager
def _host_sys_path():
    """sys.path without FMU resources folders while worker processes are spawned.

    A spawned process inherits its parent's sys.path; once a pythonfmu FMU is loaded in the
    parent, that path starts with the FMU's temporary resources folder, whose bundled copy of
    gearbox_fmu the worker would import instead of the installed one (no numba cache there:
    a full JIT compile, ~80 s per worker, and a folder that vanishes when the parent closes its FMU).
    """
    saved = list(sys.path)
    sys.path[:] = [p for p in saved if not _is_fmu_resources(p)]
    try:
        yield
    finally:
        sys.path[:] = saved


def _iter_local(tasks: list, workers: int):
    if workers <= 0:
        for t in tasks:
            yield compute_point(t)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
    try:
        with _host_sys_path():  # the workers are spawned by the submissions
            futs = [ex.submit(compute_point, t) for t in tasks]
        for f in as_completed(futs):
            try:
                yield f.result()
            except BrokenProcessPool as exc:
                raise RuntimeError(
                    "a worker process died (crash in the FMU?); the stored points are kept: re-run the same "
                    "sweep to resume"
                ) from exc
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _iter_dask(tasks: list, scheduler: Any, prefix: str = "sweep-point", info: dict | None = None):
    from distributed import Client, as_completed

    def drop_fmu_paths() -> bool:  # nested: pickled by value, so running it imports nothing of ours
        import os
        import sys

        def fmu(p: str) -> bool:
            return os.path.basename(os.path.normpath(p)) == "resources" and os.path.isfile(
                os.path.join(p, os.pardir, "modelDescription.xml")
            )

        sys.path[:] = [p for p in sys.path if not fmu(p)]
        return "gearbox_fmu" in sys.modules

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        # workers spawned by a process that had loaded an FMU inherit its resources folder in
        # sys.path (see _host_sys_path): drop it before the first task imports gearbox_fmu
        client.run(drop_fmu_paths)
        if info is not None:
            info["workers"] = len(client.scheduler_info()["workers"])
        futs = client.map(compute_point, tasks, pure=False, key=[f"{prefix}-{t[0]}" for t in tasks])
        owner = {f.key: t for f, t in zip(futs, tasks, strict=True)}
        for f in as_completed(futs):
            try:
                rec = f.result()
            except Exception as exc:  # a worker died on it repeatedly (KilledWorker) or similar
                t = owner[f.key]
                rec = {
                    "index": t[0],
                    "params": t[1],
                    "status": "failed",
                    "motion": "failed",
                    "error": f"{type(exc).__name__}: {exc}",
                    "worker": "dask",
                }
            f.release()
            yield rec
    finally:
        if client is not scheduler:
            client.close()


def run_sweep(
    spec: SweepSpec,
    store: str | Path | Store,
    scheduler: Any = None,
    workers: int = 2,
    progress: bool = True,
) -> SweepReport:
    """Compute every point of ``spec`` not yet in ``store``, writing each as it completes.

    ``scheduler``: None for a local 'spawn' process pool of ``workers`` processes (0: this
    process), else a Dask scheduler address or ``distributed.Client``. Returns a
    :class:`SweepReport`; the results: ``report.dataset()`` or ``Store.read(path).load()``.
    """
    from tqdm.auto import tqdm

    if not Path(spec.fmu).exists() and spec.settings.backend == "fmu":
        raise FileNotFoundError(f"{spec.fmu}: build it with `python -m fmu_src build`")
    st = open_store(spec, store)
    t0 = time.perf_counter()
    with st.lock():
        have = st.done()
        todo = [i for i in range(spec.n_points) if i not in have]
        settings = spec.settings.as_dict()
        tasks = [(i, spec.params(i), settings, str(spec.fmu)) for i in todo]
        where = (
            "in-process"
            if (scheduler is None and workers <= 0)
            else ("local" if scheduler is None else str(getattr(scheduler, "scheduler", scheduler)))
        )
        n_workers = max(workers, 1) if scheduler is None else -1  # Dask: counted when connected
        if scheduler is None:
            n_workers = min(n_workers, max(len(tasks), 1))
        bar = tqdm(
            total=spec.n_points,
            initial=len(have),
            desc="sweep",
            unit="pt",
            disable=not progress,
            smoothing=0.1,
        )
        done = failed = 0
        info: dict = {}
        bar.set_postfix(done=len(have), failed=0, remaining=len(todo))
        try:
            it = (
                _iter_local(tasks, n_workers if workers > 0 else 0)
                if scheduler is None
                else _iter_dask(tasks, scheduler, f"sweep-{st.digest[:12]}", info)
            )
            for rec in it:
                st.write_point(rec)
                done += 1
                failed += rec["status"] != "ok"
                bar.set_postfix(
                    done=len(have) + done, failed=failed, remaining=len(todo) - done, refresh=False
                )
                bar.update(1)
        finally:
            bar.close()
    n_workers = info.get("workers", n_workers)
    return SweepReport(st, spec.n_points, len(have), done, failed, time.perf_counter() - t0, n_workers, where)


# ------------------------------------------------------------------ command line
def parse_axis(text: str) -> tuple[str, tuple[float, ...], str | None]:
    """``NAME=START:STOP:N[@UNIT]`` (N points, ends included) or ``NAME=V1,V2,...[@UNIT]``."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(
            f"axis {text!r}: expected NAME=START:STOP:N[@UNIT] or NAME=V1,V2[@UNIT]"
        )
    name, rest = text.split("=", 1)
    unit = None
    if "@" in rest:
        rest, unit = rest.rsplit("@", 1)
    try:
        if ":" in rest:
            a, b, n = rest.split(":")
            if int(n) < 1:
                raise ValueError("N must be >= 1")
            vals = tuple(np.linspace(float(a), float(b), int(n)))
        else:
            vals = tuple(float(v) for v in rest.split(",") if v.strip())
        return name.strip(), axis_values(name.strip(), vals, unit), unit
    except (ValueError, KeyError) as exc:
        raise argparse.ArgumentTypeError(f"axis {text!r}: {exc}") from None


def _kv(text: str) -> tuple[str, float]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE (SI)")
    k, v = text.split("=", 1)
    try:
        si_unit(k)
        return k, float(v)
    except (KeyError, ValueError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``gearbox-cosim sweep`` subcommand."""
    from .maps import PRESETS

    p = subparsers.add_parser(
        "sweep",
        help="1-D/2-D grid of independent operating points (local pool or Dask), resumable store, class maps",
        description=__doc__.split("\n\n")[0]
        + " Every point starts at the equilibrium initial state (no continuation).",
    )
    p.add_argument(
        "--axis",
        action="append",
        type=parse_axis,
        default=[],
        metavar="NAME=START:STOP:N[@UNIT]",
        help="a grid axis (repeat for 2-D), e.g. omega1=50:900:24 er=10:500:12@um Tdr=0,300,900; units "
        + ", ".join(UNIT_FACTORS),
    )
    p.add_argument("--preset", choices=sorted(PRESETS), help="a 2-D map of cosim.maps (axes and settings)")
    p.add_argument("--quick", action="store_true", help="with --preset: the quick resolution (24 x 12)")
    p.add_argument(
        "--set", action="append", type=_kv, default=[], metavar="NAME=VALUE", help="base parameter (SI)"
    )
    p.add_argument(
        "--t-transient", type=float, default=None, help="transient from equilibrium [s] (default 3)"
    )
    p.add_argument(
        "--periods", type=int, default=None, help="Poincaré periods T after the transient (default 100)"
    )
    p.add_argument("--window", type=int, default=None, help="finely sampled last periods (default 10)")
    p.add_argument(
        "--steps-per-T", type=int, default=None,
        help="communication steps per period outside the window (default 1)",
    )
    p.add_argument("--samples-per-T", type=int, default=None, help="window samples per period (default 320)")
    p.add_argument("--h-max", type=float, default=None, help="FMU integrator step bound [s]")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (0: this process)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--store", type=Path, required=True, help="store folder (created; resumed if it exists)")
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU, help="gearbox FMU")
    p.add_argument("--figure", type=Path, default=None, help="map PNG (2-D sweeps; default STORE/maps.png)")
    p.add_argument("--plot-only", action="store_true", help="only draw the maps of an existing store")
    p.add_argument("--no-progress", action="store_true")
    return p


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    from .maps import PRESETS

    if args.preset:
        if args.axis:
            raise ValueError("give --preset or --axis, not both")
        spec = PRESETS[args.preset](quick=args.quick, fmu=str(args.fmu))
        axes, units, base, stt = dict(spec.axes), dict(spec.display_units), spec.base, spec.settings
    else:
        if not args.axis:
            raise ValueError("give at least one --axis (or a --preset)")
        axes = {n: v for n, v, _ in args.axis}
        if len(axes) != len(args.axis):
            raise ValueError("an axis is given twice")
        units = {n: u for n, _, u in args.axis if u}
        base, stt = Parameters(), Settings()
    if args.set:
        base = base.replace(**dict(args.set))
    changes = {
        k: v
        for k, v in {
            "t_transient": args.t_transient,
            "n_poincare": args.periods,
            "n_window": args.window,
            "steps_per_T": args.steps_per_T,
            "samples_per_T": args.samples_per_T,
            "h_max": args.h_max,
        }.items()
        if v is not None
    }
    if changes:
        stt = dataclasses.replace(stt, **changes)
    return SweepSpec(axes, base, stt, fmu=str(args.fmu), display_units=units)


def main(args: argparse.Namespace) -> int:
    """Run (or resume) the sweep, then draw the class maps of a 2-D sweep."""
    from .maps import plot_maps
    from .store import StoreBusyError, StoreMismatchError

    try:
        if args.plot_only:
            ds = Store.read(args.store).load()
        else:
            spec = spec_from_args(args)
            rep = run_sweep(
                spec,
                args.store,
                scheduler=args.scheduler,
                workers=args.workers,
                progress=not args.no_progress,
            )
            print(rep, flush=True)
            ds = rep.dataset()
    except (ValueError, KeyError, FileNotFoundError, StoreMismatchError, StoreBusyError) as exc:
        print(f"gearbox-cosim sweep: error: {exc}", file=sys.stderr)
        return 2
    ok = int((ds["status"] == "ok").sum())
    print(
        f"{ok} ok, {int((ds['status'] == 'failed').sum())} failed, "
        f"{int((ds['status'] == 'missing').sum())} missing of {ds['status'].size}"
    )
    if len([d for d in ds["status"].dims]) == 2:
        fig = plot_maps(ds, args.figure or Path(args.store) / "maps.png")
        print(f"wrote {fig}")
    return 0
