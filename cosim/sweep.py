"""The sweep engine: compute a :class:`~cosim.sweep_spec.SweepSpec` into a resumable store.

A sweep is a list of tasks (:meth:`SweepSpec.tasks`: one independent point, or one continuation
chunk run up or down), run by one :class:`cosim.executor.Executor` (a local 'spawn' process
pool of ``workers`` processes by default, this process with ``workers=0``, a Dask cluster when
``scheduler`` is given) into one :class:`cosim.store.Store`: every point is written, with its
checksum, as soon as the calling process has it (a worker hands its points on within
``cosim.executor.BATCH_S`` = 0.25 s), by the calling process only. A killed sweep restarted
with the same spec and store verifies the stored points (a bad file is named, moved aside and
recomputed) and computes only what is missing; a continuation chunk resumes after its last
stored point, from that point's end state (the same numbers as an uninterrupted run). A point
that fails (e.g. a :class:`cosim.master.CosimError` of a diverging FMU, or parameters the model
refuses) is stored with ``status = "failed"`` and its message, and the sweep goes on. One tqdm
bar counts the points of the whole sweep (points/s, time left, failed).

Each point runs the gearbox FMU with harmonic torque sources through :class:`cosim.master.Master`
(:class:`cosim.studies.FMURunner`); a worker keeps one FMU instance and resets it for every point.
The result: :class:`cosim.sweep_result.SweepResult` (``run_sweep(...).result()``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gearbox_fmu.parameters import Parameters

from .executor import Executor
from .store import Store
from .studies import CONTROLS, DEFAULT_FMU, Settings
from .sweep_spec import BRANCHES, MAX_POINTS, UNIT_FACTORS, SweepSpec, axis_values, si_unit
from .sweep_tasks import run_task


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
    bad: list[tuple[str, str]] = dataclasses.field(default_factory=list)  # point files found bad, recomputed

    @property
    def points_per_s(self) -> float:
        return self.computed / self.wall if self.wall > 0 else float("nan")

    def dataset(self):
        return self.store.load()

    def result(self):
        """The sweep's :class:`~cosim.sweep_result.SweepResult`."""
        from .sweep_result import SweepResult

        return SweepResult(self.store.load())

    def __str__(self) -> str:
        bad = f"; {len(self.bad)} bad point file(s) recomputed" if self.bad else ""
        return (
            f"{self.n_points} points: {self.skipped} already stored, {self.computed} computed "
            f"({self.failed} failed) in {self.wall:.1f} s on {self.workers} worker(s) ({self.where}){bad}; "
            f"store {self.store.path}"
        )


def open_store(spec: SweepSpec, store: str | Path | Store) -> Store:
    """The store of ``spec`` (created, or reopened when it holds the same definition)."""
    path = store.path if isinstance(store, Store) else Path(store)
    return Store.open(path, spec.definition(), spec.digest(), spec.shape)


def run_sweep(
    spec: SweepSpec,
    store: str | Path | Store,
    scheduler: Any = None,
    workers: int = 2,
    progress: bool = True,
    executor: Executor | None = None,
    desc: str = "sweep",
    variant: dict | None = None,
) -> SweepReport:
    """Compute every point of ``spec`` not yet (or not intact) in ``store``, writing each as it completes.

    ``scheduler``: None for a local 'spawn' process pool of ``workers`` processes (0: this
    process), else a Dask scheduler address or ``distributed.Client``; or an open ``executor``
    (reused across sweeps). ``variant``: keyword options of :func:`cosim.sweep_tasks.run_task`
    (``init``: the start state of a chunk's first point; ``equations``: the library's equation
    variant), which the store's definition does not record: give them with a fresh store only.
    Returns a :class:`SweepReport` (``.result()``: the SweepResult).
    """
    from tqdm.auto import tqdm

    if not Path(spec.fmu).exists() and spec.settings.backend == "fmu":
        raise FileNotFoundError(f"{spec.fmu}: build it with `python -m fmu_src build`")
    st = open_store(spec, store)
    t0 = time.perf_counter()
    with st.lock():
        bad = st.verify()
        for name, why in bad:
            print(f"{desc}: {st.path / 'points' / name}: {why}: recomputed", file=sys.stderr, flush=True)
        have = st.done()
        tasks = spec.tasks(have, st.end_state)
        n_todo = sum(len(t.indices) for t in tasks)
        skipped = spec.n_points - n_todo
        ex = executor
        if ex is None:
            ex = Executor(min(workers, max(len(tasks), 1)) if scheduler is None else 0, scheduler)
        bar = tqdm(
            total=spec.n_points, initial=skipped, desc=desc, unit="pt", disable=not progress, smoothing=0.05
        )
        count = {"done": 0, "failed": 0}
        bar.set_postfix(failed=0, remaining=n_todo)

        def on_result(_: int, rec: dict) -> None:
            st.write_point(rec)
            count["done"] += 1
            count["failed"] += rec["status"] != "ok"
            bar.set_postfix(failed=count["failed"], remaining=n_todo - count["done"], refresh=False)
            bar.update(1)

        try:
            fn = functools.partial(run_task, **variant) if variant else run_task
            ex.run(fn, tasks, on_result, key=f"sweep-{st.digest[:12]}")
        finally:
            bar.close()
            st.sync()
            if ex is not executor:
                ex.close()
    return SweepReport(
        st, spec.n_points, skipped, count["done"], count["failed"], time.perf_counter() - t0,
        max(ex.workers, 1), ex.where, bad,
    )


def sweep(
    control: str,
    values,
    base: Parameters | None = None,
    st: Settings | None = None,
    *,
    branches=BRANCHES,
    n_chunks: int = 2,
    workers: int | Executor = 2,
    fmu: str | Path = DEFAULT_FMU,
    progress: bool = True,
    desc: str | None = None,
    store: str | Path | None = None,
    spectra: tuple[str, ...] = ("x1", "theta_1", "delta"),
    variant: dict | None = None,
):
    """Up/down continuation sweep of ``control`` ('omega1', 'er' or 'Tdr', SI values): the studies' sweep.

    ``workers``: a number of local processes (0 or 1: this process) or an open :class:`Executor`;
    ``store``: where the points go (resumable; default a temporary folder); ``variant``: the
    start state and equations of :func:`run_sweep` (only with the default temporary store). Returns the
    :class:`~cosim.sweep_result.SweepResult`.
    """
    if control not in CONTROLS:
        raise KeyError(f"unknown control parameter {control!r}; one of {', '.join(CONTROLS)}")
    spec = SweepSpec(
        {control: tuple(np.unique(np.asarray(values, float)))}, Parameters() if base is None else base,
        Settings() if st is None else st, fmu=str(fmu), continuation=control, branches=tuple(branches),
        n_chunks=n_chunks, spectra=spectra,
    )
    if variant and store is not None:
        raise ValueError("a sweep variant (start state, equations) runs into a temporary store only")
    ex = workers if isinstance(workers, Executor) else None
    n = 0 if ex is not None or workers <= 1 else int(workers)
    with tempfile.TemporaryDirectory(prefix="sweep-") if store is None else contextlib.nullcontext() as tmp:
        rep = run_sweep(
            spec, Path(tmp) / "store" if store is None else store, workers=n, progress=progress, executor=ex,
            desc=desc or f"sweep {control}", variant=variant,
        )
        return rep.result()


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
            if not 1 <= int(n) <= MAX_POINTS:
                raise ValueError(f"N = {n} points: must be in [1, {MAX_POINTS}]")
            vals = tuple(np.linspace(float(a), float(b), int(n)))
        else:
            vals = tuple(float(v) for v in rest.split(",") if v.strip())
        return name.strip(), axis_values(name.strip(), vals, unit), unit
    except (ValueError, KeyError) as exc:
        raise argparse.ArgumentTypeError(f"axis {text!r}: {exc}") from None


def parse_point(text: str) -> tuple[str, float]:
    """``NAME=VALUE[@UNIT]``: one axis value of a grid point, in SI."""
    name, vals, _ = parse_axis(text)
    if len(vals) != 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected one value, NAME=VALUE[@UNIT]")
    return name, vals[0]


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
        help="1-D/2-D grid of operating points (local pool or Dask), resumable store, class maps",
        description="Compute a 1-D or 2-D grid of operating points into a resumable store (local process "
        "pool or Dask) and draw the class maps of a 2-D grid. Every point starts at the equilibrium "
        "unless --continuation names an axis continued up and down.",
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
    p.add_argument(
        "--continuation", default=None, metavar="AXIS",
        help="continue along this axis, up and down (each point from its neighbour's state)",
    )
    p.add_argument("--branches", choices=("up", "down", "both"), default="both", help="with --continuation")
    p.add_argument("--chunks", type=int, default=2, help="with --continuation: chunks per row and branch")
    p.add_argument("--preset", choices=sorted(PRESETS),
                   help="a 2-D map of cosim.maps (axes and settings); "
                   "an --axis of the preset's replaces that axis (a zoom)")
    p.add_argument("--quick", action="store_true", help="with --preset: the quick resolution (24 x 12)")
    p.add_argument(
        "--set", action="append", type=_kv, default=[], metavar="NAME=VALUE", help="base parameter (SI)"
    )
    p.add_argument(
        "--t-transient", type=float, default=None, help="transient from equilibrium [s] (default 3)"
    )
    p.add_argument(
        "--t-transient-cont", type=float, default=None,
        help="transient of a continued point [s] (default 3)",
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
    p.add_argument("--mesh-steps", type=int, default=None,
                   help="at least this many integrator steps per mesh period (0: h-max alone)")
    p.add_argument("--reset-angle", action="store_true",
                   help="continued points start with the free rotation's angle at 0 (default: carried on)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (0: this process)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--store", type=Path, required=True, help="store folder (created; resumed if it exists)")
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU, help="gearbox FMU")
    p.add_argument("--figure", type=Path, default=None,
                   help="map PNG (2-D sweeps; default STORE/maps.png); with --at the point's PNG")
    p.add_argument("--plot-only", action="store_true", help="only draw the maps of an existing store")
    p.add_argument(
        "--at", action="append", type=parse_point, default=[], metavar="NAME=VALUE[@UNIT]",
        help="only print the grid point of an existing store nearest to these axis values (repeat per "
        "axis), every branch: classes, reasons, indicators, transient, cost; with --figure also draw "
        "its Poincaré section",
    )
    p.add_argument("--orbit", action="store_true",
                   help="with --at: also shoot each branch's nT orbit through the FMU (--fmu) and print its "
                   "Floquet multipliers (is the class an attractor of the point?)")
    p.add_argument("--no-progress", action="store_true")
    return p


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    from .maps import PRESETS

    if len({n for n, _, _ in args.axis}) != len(args.axis):
        raise ValueError("an axis is given twice")
    if args.preset:
        spec = PRESETS[args.preset](quick=args.quick, fmu=str(args.fmu))
        axes, units, base, stt = dict(spec.axes), dict(spec.display_units), spec.base, spec.settings
        cont = dict(continuation=spec.continuation, branches=spec.branches, n_chunks=spec.n_chunks)
        for name, vals, unit in args.axis:  # a zoom: one of the preset's axes over other values (SI)
            if name not in axes:
                raise ValueError(f"--axis {name}: --preset {args.preset} has the axes {', '.join(axes)}; "
                                 "--axis with a preset replaces one of them")
            axes[name] = vals
            if unit:
                units[name] = unit
    else:
        if not args.axis:
            raise ValueError("give at least one --axis (or a --preset)")
        axes = {n: v for n, v, _ in args.axis}
        units = {n: u for n, _, u in args.axis if u}
        base, stt = Parameters(), Settings()
        cont = {}
    if args.continuation:
        br = BRANCHES if args.branches == "both" else (args.branches,)
        cont = dict(continuation=args.continuation, branches=br, n_chunks=args.chunks)
    if args.set:
        base = base.replace(**dict(args.set))
    changes = {
        k: v
        for k, v in {
            "t_transient": args.t_transient,
            "t_transient_cont": args.t_transient_cont,
            "n_poincare": args.periods,
            "n_window": args.window,
            "steps_per_T": args.steps_per_T,
            "samples_per_T": args.samples_per_T,
            "h_max": args.h_max,
            "mesh_steps": args.mesh_steps,
            "reset_angle": True if args.reset_angle else None,
        }.items()
        if v is not None
    }
    try:
        stt = dataclasses.replace(stt, **changes)
    except ValueError as exc:  # name the option too
        name = str(exc).split(" ", 1)[0].removeprefix("settings.")
        flag = {"n_poincare": "periods", "n_window": "window"}.get(name, name).replace("_", "-")
        raise ValueError(f"--{flag}: {exc}") from None
    return SweepSpec(axes, base, stt, fmu=str(args.fmu), display_units=units, **cont)


def main(args: argparse.Namespace) -> int:
    """Run (or resume) the sweep, then draw the class maps of a 2-D sweep."""
    from .executor import WorkerError
    from .maps import plot_maps
    from .store import StoreBusyError, StoreMismatchError

    try:
        if args.at:
            return _show_point(args)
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
    except (ValueError, KeyError, FileNotFoundError, StoreMismatchError, StoreBusyError, WorkerError) as exc:
        print(f"gearbox-cosim sweep: error: {exc}", file=sys.stderr)
        return 2
    ok = int((ds["status"] == "ok").sum())
    print(
        f"{ok} ok, {int((ds['status'] == 'failed').sum())} failed, "
        f"{int((ds['status'] == 'missing').sum())} missing of {ds['status'].size}"
    )
    if len([d for d in ds["status"].dims if d != "branch"]) == 2:
        fig = plot_maps(ds, args.figure or Path(args.store) / "maps.png")
        print(f"wrote {fig}")
    return 0


def _show_point(args: argparse.Namespace) -> int:
    """``--at``: the nearest grid point of the store, printed (and drawn with ``--figure``)."""
    from .map_point import select

    names = [n for n, _ in args.at]
    if len(set(names)) != len(names):
        raise ValueError("--at: an axis is given twice")
    pt = select(Store.read(args.store).load(), dict(args.at))
    print(pt.text())
    if args.orbit:
        print(pt.orbits(args.fmu))
    if args.figure:
        print(f"wrote {pt.plot(args.figure)}")
    return 0
