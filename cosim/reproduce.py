"""Reproduce the paper's section 3 through the gearbox FMU and write the HTML report.

Usage: ``gearbox-cosim reproduce [--quick] [--out DIR]`` (or ``python -m cosim.reproduce``).

Runs the single operating points of Figs 3-6, 8-10, 12-14 and the up/down continuation sweeps
of Figs 7, 11, 15 (gearbox FMU + harmonic torque sources through :class:`cosim.master.Master`),
writes the data as netCDF, the figures as PNG and a self-contained HTML report
(:mod:`cosim.report`) whose verdicts come from the computed indicators.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import xarray as xr

from gearbox_fmu.parameters import RPM, Parameters

from .points import case_dataset
from .studies import DEFAULT_FMU, Settings, classify, run_case
from .sweep_result import SweepResult


@dataclass(frozen=True)
class StudySweep:
    """One of the paper's continuation sweeps: its figure, control parameter and values."""

    name: str  # "fig7", "fig11", "fig15"
    control: str
    values: tuple[float, ...]  # SI
    base: dict = field(default_factory=dict)  # Parameters changes


@dataclass(frozen=True)
class Plan:
    """What a reproduction runs."""

    mode: str
    cases: dict[str, dict]  # case name -> Parameters changes
    sweeps: tuple[StudySweep, ...]
    case_settings: Settings
    sweep_settings: Settings
    n_chunks: int = 2
    workers: int = 2


CASES = {
    "500rpm": {"omega1": 500 * RPM},  # Figs 3, 4, 6
    "5000rpm": {"omega1": 5000 * RPM},  # Figs 5, 6
    "er20": {"er": 20e-6},  # Figs 8, 10 (500 r/min)
    "er80": {"er": 80e-6},  # Figs 9, 10
    "Tdr100": {"Tdr": 100.0},  # Figs 12, 14 (Tgr stays 300)
    "Tdr500": {"Tdr": 500.0},  # Figs 13, 14
}


def _grid(lo: float, hi: float, step: float) -> tuple[float, ...]:
    """lo, lo + step, ... up to hi (hi included)."""
    n = int(math.floor((hi - lo) / step + 1e-9))
    v = [lo + k * step for k in range(n + 1)]
    if hi - v[-1] > 1e-9 * step:
        v.append(hi)
    return tuple(float(round(x, 12)) for x in v)


def make_plan(quick: bool, backend: str = "fmu", workers: int = 2) -> Plan:
    """The quick plan (coarse sweeps, short transients) or the full one (the paper's resolution)."""
    if quick:
        cs = Settings(
            t_transient=1.5,
            n_poincare=100,
            n_window=20,
            samples_per_T=320,
            lle_periods=50,
            backend=backend,
        )
        ss = Settings(
            t_transient=1.0,
            t_transient_cont=0.3,
            n_poincare=100,
            n_window=6,
            samples_per_T=160,
            lle_periods=30,
            backend=backend,
        )
        sweeps = (
            StudySweep("fig7", "omega1", _grid(50, 900, 10)),
            StudySweep("fig11", "er", _grid(10e-6, 500e-6, 20e-6)),
            StudySweep("fig15", "Tdr", _grid(0, 900, 50)),
        )
    else:
        cs = Settings(
            t_transient=3.0,
            n_poincare=200,
            n_window=20,
            samples_per_T=320,
            lle_periods=100,
            backend=backend,
        )
        ss = Settings(
            t_transient=4.0,
            t_transient_cont=3.0,
            n_poincare=100,
            n_window=6,  # spectra: f_r/6 bins (f_r/2, f_r/3 resolved) up to 4 f_m
            samples_per_T=160,
            lle_periods=100,
            backend=backend,
        )
        sweeps = (
            StudySweep("fig7", "omega1", _grid(50, 900, 1)),
            StudySweep("fig11", "er", _grid(10e-6, 500e-6, 1e-6)),
            StudySweep("fig15", "Tdr", _grid(0, 900, 5)),
        )
    return Plan("quick" if quick else "full", CASES, sweeps, cs, ss, workers=workers)


def tiny_plan(backend: str = "fmu", workers: int = 2) -> Plan:
    """A few points with short transients (the end-to-end test)."""
    cs = Settings(
        t_transient=0.2,
        n_poincare=12,
        n_window=4,
        samples_per_T=160,
        lle_periods=0,
        backend=backend,
    )
    ss = Settings(
        t_transient=0.2,
        t_transient_cont=0.05,
        n_poincare=8,
        n_window=2,
        samples_per_T=160,
        lle_periods=0,
        backend=backend,
    )
    sweeps = (
        StudySweep("fig7", "omega1", (300.0, 400.0, 500.0, 600.0)),
        StudySweep("fig11", "er", (20e-6, 80e-6)),
        StudySweep("fig15", "Tdr", (100.0, 500.0)),
    )
    cases = {k: CASES[k] for k in ("500rpm", "5000rpm", "er20", "er80", "Tdr100", "Tdr500")}
    return Plan("tiny", cases, sweeps, cs, ss, workers=workers)


def run_case_task(task: tuple, emit) -> None:
    """One operating point in a worker (its runner reused): emits (name, Dataset)."""
    from .sweep_tasks import runner

    name, changes, settings, fmu = task
    st = Settings(**settings)
    p = Parameters().replace(**changes)
    r = run_case(runner(st, fmu), p, st)
    emit((name, case_dataset(name, r, classify(r, st), st)))


def run_plan(plan: Plan, out: Path, fmu: Path = DEFAULT_FMU, progress: bool = True) -> dict:
    """Run everything in ``plan`` on one executor, save data under ``out/data``.

    The sweeps' points go to resumable stores under ``out/data/stores`` (a killed reproduction
    run again with the same plan and the same FMU build computes only the missing points; a store
    of another plan or build is replaced); each sweep is also written as one netCDF file,
    ``out/data/sweep_<figure>_<control>.nc``.
    """
    from tqdm.auto import tqdm

    from .executor import Executor
    from .store import StoreMismatchError, write_netcdf
    from .sweep import sweep
    from .sweep_tasks import close_runner

    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    sweeps: dict[str, SweepResult] = {}
    cases: dict[str, xr.Dataset] = {}
    with Executor(plan.workers if plan.workers > 1 else 0) as ex:
        tasks = [(n, ch, plan.case_settings.as_dict(), str(fmu)) for n, ch in plan.cases.items()]
        bar = tqdm(total=len(tasks), desc="operating points", unit="case", disable=not progress)

        def got_case(_: int, item: tuple) -> None:
            cases[item[0]] = item[1]
            bar.update(1)

        ex.run(run_case_task, tasks, got_case, key="case")
        bar.close()
        cases = {n: cases[n] for n in plan.cases}
        for name, ds in cases.items():
            write_netcdf(ds, data / f"case_{name}.nc")
        timings["operating points"] = time.perf_counter() - t0
        for sp in plan.sweeps:
            ta = time.perf_counter()
            kw = dict(n_chunks=plan.n_chunks, workers=ex, fmu=fmu, progress=progress,
                      desc=f"{sp.name}: {sp.control} up/down", store=data / "stores" / sp.name)
            args = (sp.control, sp.values, Parameters().replace(**sp.base), plan.sweep_settings)
            try:
                res = sweep(*args, **kw)
            except StoreMismatchError as exc:  # this run's own store, of another plan or FMU build
                print(f"{sp.name}: starting afresh ({exc})")
                shutil.rmtree(data / "stores" / sp.name)
                res = sweep(*args, **kw)
            res.ds.attrs["figure"] = sp.name
            sweeps[sp.name] = res
            res.save(data / f"sweep_{sp.name}_{sp.control}.nc")
            timings[f"sweep {sp.name}"] = time.perf_counter() - ta
    close_runner()
    timings["total"] = time.perf_counter() - t0
    return {"cases": cases, "sweeps": sweeps, "timings": timings}


def load_forensics(out: Path) -> dict | None:
    """``out/forensics.json`` of ``gearbox-cosim forensics --run out``, if there is one."""
    from .causes import forensics_summary

    path = Path(out) / "forensics.json"
    if not path.exists():
        return None
    f = json.loads(path.read_text(encoding="utf-8"))
    f["summary"] = forensics_summary(f)
    return f


def report_only(out: Path) -> int:
    """Rebuild ``out/report.html`` from ``out/data/*.nc`` and ``out/run.json``."""
    from .report import write_report

    data = out / "data"
    if not data.is_dir():
        raise SystemExit(f"{data}: no data of an earlier run")
    cases = {p.stem[5:]: xr.load_dataset(p) for p in sorted(data.glob("case_*.nc"))}
    sweeps, extra = {}, {}
    for p in sorted(data.glob("sweep_*.nc")):
        ds = SweepResult.load(p).along()
        (extra if ds.attrs["figure"].endswith("-prior") else sweeps)[ds.attrs["figure"]] = ds
    beside = {f"Fig. {k[3:-6]} at {ds.attrs.get('param.omega1', 0.0) / RPM:g} r/min (the prior)":
              {**sweeps, k[: -len("-prior")]: ds} for k, ds in extra.items()}
    meta = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    path = write_report(cases, sweeps, meta, out, extra_sweeps=beside, forensics=load_forensics(out))
    print(f"report: {path}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce`` on a CLI's subparsers."""
    ap = subparsers.add_parser(
        "reproduce",
        help="run the paper's parametric studies and write the HTML report",
        description=__doc__.split("\n\n")[0],
    )
    _add_args(ap)
    ap.set_defaults(func=main)
    return ap


def _add_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--quick", action="store_true", help="coarse sweeps and short transients (< 10 min on 2 cores)"
    )
    ap.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")
    ap.add_argument("--fmu", type=Path, default=DEFAULT_FMU, help="the gearbox FMU (default: build/...)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for the sweeps (default 2)")
    ap.add_argument(
        "--backend",
        choices=("fmu", "library"),
        default="fmu",
        help="fmu (the FMU through the master, default) or library (monolithic reference)",
    )
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="rebuild the report from the data of an earlier run in --out (no simulation)",
    )
    ap.add_argument(
        "--no-scans",
        action="store_true",
        help="skip the assumption scans (the studies at the priors; causes without scans)",
    )
    ap.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # the end-to-end test


def scanned_plan(plan: Plan, rpm: float, prior: float) -> tuple[Plan, dict[str, str]]:
    """The plan's sweeps with the e_r study (Fig. 11) at ``rpm``, its operating points left to the
    scans; plus the Fig. 11 sweep at the ``prior`` speed beside it, on the quick plan's grid
    (name -> label)."""
    sweeps, extra = [], {}
    quick = {sp.name: sp.values for sp in make_plan(True).sweeps}
    for sp in plan.sweeps:
        if sp.name == "fig11":
            sweeps.append(replace(sp, base={**sp.base, "omega1": rpm * RPM}))
            if rpm != prior:
                sweeps.append(replace(sp, name="fig11-prior", base={**sp.base, "omega1": prior * RPM},
                                      values=quick["fig11"]))
                extra["fig11-prior"] = f"Fig. 11 at {prior:g} r/min (the prior)"
        else:
            sweeps.append(sp)
    return replace(plan, cases={}, sweeps=tuple(sweeps)), extra


def main(args: argparse.Namespace) -> int:
    from .report import write_report

    if getattr(args, "report_only", False):
        return report_only(Path(args.out))
    if args.workers < 1:
        raise SystemExit("--workers must be >= 1")
    if args.backend == "fmu" and not Path(args.fmu).exists():
        raise SystemExit(f"{args.fmu} not found: build it with `python -m fmu_src build` (or `make fmu`)")
    plan = (
        tiny_plan(args.backend, args.workers)
        if args.tiny
        else make_plan(args.quick, args.backend, args.workers)
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scan, extra = None, {}
    if not (args.tiny or getattr(args, "no_scans", False)):
        from . import scans
        from .assumptions import BY_NAME
        from .executor import Executor
        from .store import write_netcdf
        from .sweep_tasks import close_runner

        with Executor(plan.workers if plan.workers > 1 else 0) as pool:
            scan, cases = scans.scan_cases(plan, pool, Path(args.fmu),
                                           scan_settings=make_plan(True, args.backend).case_settings)
        close_runner()
        for name, ds in cases.items():
            write_netcdf(ds, out / "data" / f"case_{name}.nc")
        plan, extra = scanned_plan(plan, scan.choice["er_speed"], BY_NAME["er_speed"].prior)
    res = run_plan(plan, out, Path(args.fmu))
    if scan is not None:
        res["timings"] = {"assumption scans": sum(set(scan.wall.values())), **res["timings"]}
        res["cases"] = cases
    along = {k: v.along() for k, v in res["sweeps"].items()}  # the report reads (branch, value)
    sweeps = {k: v for k, v in along.items() if k not in extra}
    beside = {label: {**sweeps, "fig11": along[k]} for k, label in extra.items()}
    if scan is not None:
        scans.scan_signals(scan, res["cases"], sweeps)
    meta = {
        "mode": plan.mode,
        "backend": args.backend,
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "case_settings": plan.case_settings.as_dict(),
        "sweep_settings": plan.sweep_settings.as_dict(),
        "n_chunks": plan.n_chunks,
        "timings": res["timings"],
        "choices": {} if scan is None else {k: str(v) for k, v in scan.choice.items()},
    }
    path = write_report(res["cases"], sweeps, meta, out, scan=scan, extra_sweeps=beside,
                        forensics=load_forensics(out))
    meta["timings"]["report"] = time.perf_counter() - t0 - sum(
        v for k, v in res["timings"].items() if k in ("total", "assumption scans"))
    meta["wall_time_s"] = time.perf_counter() - t0
    (out / "run.json").write_text(json.dumps(meta, indent=2))
    print(f"report: {path}  ({meta['wall_time_s']:.0f} s, {plan.mode} mode, {args.backend})")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m cosim.reproduce", description=__doc__.split("\n\n")[0])
    _add_args(parser)
    raise SystemExit(main(parser.parse_args()))
