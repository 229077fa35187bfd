"""Scans of the open conditions (:mod:`cosim.assumptions`) through the gearbox FMU.

Operating points run on the studies' worker pool (:class:`cosim.executor.Executor`, one FMU
per worker, both cores) like the reproduction's own points; the signal assumptions re-read the
recorded signals of the primary run. One assumption varies at a time, the others at their
prior (the transient and initial state are chosen first, the e_r study's speed is scanned
with them). ``gearbox-cosim reproduce`` runs them (``DIR/scans.json``, the report's scan section).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from gearbox_fmu.parameters import RPM, Parameters

from . import claims as cl
from .assumptions import ASSUMPTIONS, BY_NAME, choose, holding, speed_changes
from .checks import Data
from .studies import DEFAULT_FMU, Settings, classify, start_state


@dataclass(frozen=True)
class CaseTask:
    """One operating point: its case name, Parameters changes, settings, initial-state kind."""

    name: str
    changes: tuple  # sorted (key, value) pairs
    settings: tuple  # sorted Settings items
    init: str = "equilibrium"

    @classmethod
    def make(cls, name: str, changes: dict, st: Settings, init: str = "equilibrium") -> CaseTask:
        return cls(name, tuple(sorted(changes.items())), tuple(sorted(st.as_dict().items())), init)


def case_point(task: tuple) -> tuple[CaseTask, xr.Dataset]:
    """One operating point in a worker (its FMU reused): (task, Dataset of the point)."""
    from .points import case_dataset
    from .sweep_tasks import runner

    ct, fmu = task
    st = Settings(**dict(ct.settings))
    p = Parameters().replace(**dict(ct.changes))
    r = runner(st, fmu).run_point(p, start_state(p, ct.init), st.t_transient, st)
    ds = case_dataset(ct.name, r, classify(r, st), st)
    ds.attrs["initial_state"] = ct.init
    return ct, ds


def run_case_task(task: tuple, emit) -> None:
    """The executor's task: :func:`case_point`, emitted."""
    emit(case_point(task))


def run_on(executor, fn, tasks: list, desc: str, progress: bool) -> dict:
    """``fn(task, emit)`` for every task on ``executor`` with one progress bar: {key: value} of the
    emitted (key, value) pairs."""
    from tqdm.auto import tqdm

    out: dict = {}
    bar = tqdm(total=len(tasks), desc=desc, unit="case", disable=not progress)

    def got(_: int, item: tuple) -> None:
        out[item[0]] = item[1]
        bar.update(1)

    try:
        executor.run(fn, tasks, got, key="case")
    finally:
        bar.close()
    return out


def run_cases(tasks: list[CaseTask], pool, fmu: Path, progress: bool, desc: str) -> dict:
    """Run the distinct tasks on ``pool`` (an :class:`~cosim.executor.Executor`): {task: Dataset}."""
    todo = list(dict.fromkeys(tasks))
    return run_on(pool, run_case_task, [(t, str(fmu)) for t in todo], desc, progress)


@dataclass
class ScanResult:
    """Per assumption: value -> claims holding (and the rows), the choice and how it was made."""

    held: dict = field(default_factory=dict)  # name -> {value: n holding}
    rows: dict = field(default_factory=dict)  # name -> {value: [Row]}
    choice: dict = field(default_factory=dict)  # name -> value
    how: dict = field(default_factory=dict)  # name -> text
    wall: dict = field(default_factory=dict)  # name -> s
    points: dict = field(default_factory=dict)  # name -> operating points run

    def record(self, name: str, value, rows: list) -> None:
        mine = [r for r in rows if name in r.claim.assumptions]
        self.rows.setdefault(name, {})[value] = mine
        self.held.setdefault(name, {})[value] = holding(mine)

    def decide(self, name: str) -> None:
        self.choice[name], self.how[name] = choose(BY_NAME[name], self.held.get(name, {}))

    @classmethod
    def from_table(cls, saved: dict) -> ScanResult:
        """The scans of an earlier run from its scans.json (:func:`table`, ``choices``, ``how``):
        the rows carry each claim's verdict and margin (a report rebuilt from saved data)."""
        from .checks import Outcome

        res = cls(how=dict(saved.get("how", {})))
        for e in saved.get("scans", []):
            if "raw" not in e:  # written before the margins were kept
                continue
            name, v = e["assumption"], e["raw"]
            rows = [cl.Row(cl.BY_ID[k], Outcome(verdict, "", {}, float(e["margins"].get(k, float("nan")))))
                    for k, verdict in e["verdicts"].items() if k in cl.BY_ID]
            res.rows.setdefault(name, {})[v] = rows
            res.held.setdefault(name, {})[v] = holding(rows)
        for name, c in saved.get("choices", {}).items():
            match = [v for v in res.rows.get(name, {}) if str(v) == str(c)]  # choices are saved as str(v)
            res.choice[name] = match[0] if match else c
        return res


def case_task(plan, name: str, st: Settings, t_tr: float, init: str = "equilibrium",
              rpm: float | None = None) -> CaseTask:
    """The plan's operating point ``name`` with transient ``t_tr`` [s], initial state ``init`` and,
    for the e_r study's points, the input speed ``rpm`` (default: the prior)."""
    spd = BY_NAME["er_speed"]
    ch = dict(plan.cases[name])
    if name in spd.cases:
        ch = speed_changes(ch, spd.prior if rpm is None else rpm)
    return CaseTask.make(name, ch, dataclasses.replace(st, t_transient=t_tr), init)


def primary_tasks(plan, choice: dict, prior_transient: float) -> dict[str, CaseTask]:
    """The primary operating points: the plan's settings at the chosen values (``choice``:
    transient [s], initial_state, er_speed [r/min]); the plan's own transient when the chosen
    transient is the scan's prior."""
    t_c = float(choice["transient"])
    t_p = plan.case_settings.t_transient if t_c == prior_transient else t_c
    return {n: case_task(plan, n, plan.case_settings, t_p, choice["initial_state"], float(choice["er_speed"]))
            for n in plan.cases}


def _case_claim_rows(cases: dict, d: Data) -> list:
    return cl.evaluate(dataclasses.replace(d, cases=cases, sweeps={}))


def scan_cases(plan, pool, fmu: Path = DEFAULT_FMU, progress: bool = True,
               scan_settings: Settings | None = None) -> tuple[ScanResult, dict]:
    """Scan transient, initial state and the e_r speed on the operating points; return the scans
    and the primary operating points (plan's settings, at the chosen values)."""
    st0 = scan_settings or plan.case_settings
    res = ScanResult()
    tr, ini, spd = BY_NAME["transient"], BY_NAME["initial_state"], BY_NAME["er_speed"]
    prior_tr = st0.t_transient

    er = [n for n in spd.cases if n in plan.cases]

    def task(name, t_tr=prior_tr, init="equilibrium", rpm=None, st=st0):
        return case_task(plan, name, st, t_tr, init, rpm)

    names = [n for n in plan.cases]
    t0 = time.perf_counter()
    tasks = [task(n, t_tr=v) for v in sorted(set(tr.values) | {prior_tr}) for n in names]
    tasks += [task(n, init=k) for k in ini.values for n in names]
    done = run_cases(tasks, pool, fmu, progress, "scan: transient, initial state")
    d = Data({}, {})
    for v in sorted(set(tr.values) | {prior_tr}):
        res.record("transient", v, _case_claim_rows({n: done[task(n, t_tr=v)] for n in names}, d))
    for k in ini.values:
        res.record("initial_state", k, _case_claim_rows({n: done[task(n, init=k)] for n in names}, d))
    res.wall["transient"] = res.wall["initial_state"] = time.perf_counter() - t0
    res.points["transient"] = res.points["initial_state"] = len(set(tasks))
    tr_prior = dataclasses.replace(tr, prior=prior_tr, values=tuple(sorted(set(tr.values) | {prior_tr})))
    res.choice["transient"], res.how["transient"] = choose(tr_prior, res.held["transient"])
    res.decide("initial_state")
    t_c, i_c = res.choice["transient"], res.choice["initial_state"]
    # the e_r study's speed, at the chosen transient and initial state
    t0 = time.perf_counter()
    tasks = [task(n, t_tr=t_c, init=i_c, rpm=v) for v in spd.values for n in er]
    done.update(run_cases(tasks, pool, fmu, progress, "scan: e_r study speed"))
    base = {n: done.get(task(n, t_tr=t_c, init=i_c)) for n in names}
    for v in spd.values:
        cases = {**base, **{n: done[task(n, t_tr=t_c, init=i_c, rpm=v)] for n in er}}
        res.record("er_speed", v, _case_claim_rows({k: x for k, x in cases.items() if x is not None}, d))
    res.wall["er_speed"] = time.perf_counter() - t0
    res.points["er_speed"] = len(set(tasks))
    res.decide("er_speed")
    # primary operating points: the plan's settings at the chosen values
    prim = primary_tasks(plan, res.choice, prior_tr)
    missing = [t for t in prim.values() if t not in done]
    if missing:
        done.update(run_cases(missing, pool, fmu, progress, "primary operating points"))
    return res, {n: done[t] for n, t in prim.items()}


def study_sweeps(plan, choice: dict) -> dict:
    """The plan's sweeps at a run's conditions ``choice`` (Fig. 11 at its chosen speed): {name: sweep}."""
    rpm = float(choice.get("er_speed", BY_NAME["er_speed"].prior))
    return {sp.name: (dataclasses.replace(sp, base={**sp.base, "omega1": rpm * RPM}) if sp.name == "fig11"
                      else sp) for sp in plan.sweeps}


def run_sweeps(pool, jobs: list, progress: bool, desc: str, fmu: Path = DEFAULT_FMU) -> dict:
    """Each job (key, StudySweep, values, Parameters changes, Settings, n_chunks, variant: the
    start state and equations of :func:`cosim.sweep.run_sweep`, or None) through the sweep engine
    on ``pool``, one after the other: {key: the (branch, value) Dataset (attrs ``failed_points``,
    ``first_error``), None when every point failed}."""
    from tqdm.auto import tqdm

    from .sweep import sweep

    out = {}
    for key, sp, values, ch, st, n_chunks, variant in tqdm(jobs, desc=desc, unit="sweep",
                                                          disable=not progress):
        try:
            base = Parameters().replace(**{**sp.base, **ch})
        except ValueError:
            out[key] = None
            continue
        res = sweep(sp.control, values, base, st, n_chunks=n_chunks, workers=pool, fmu=fmu, progress=False,
                    variant=variant)
        ds = res.along()
        bad = ds.status.values != "ok"
        ds.attrs["failed_points"] = int(bad.sum())
        if bad.any() and "error" in ds:
            ds.attrs["first_error"] = str(ds.error.values[bad][0])
        out[key] = None if bad.all() else ds
    return out


def scan_sweeps(plan, ref: dict, fmu: Path = DEFAULT_FMU, workers: int = 2, progress: bool = True) -> dict:
    """The transient and the initial state on the ``plan``'s sweeps (Figs 7, 11, 15 at the run's
    conditions ``ref["choices"]``), through the FMU on the sweep engine: for each scanned value the
    sweep claims' verdicts, measured values and margins.

    A scanned transient ``v`` is every point's transient (a chunk's first point from the start
    state and each continued point); a scanned initial state starts each chunk's first point (the
    continued points start from their predecessor's end state).
    """
    from .executor import Executor
    from .sweep_tasks import close_runner

    t0 = time.perf_counter()
    choice = ref.get("choices") or {}
    d0 = Data({}, {}, spectrum_signal=choice.get("spectrum_signal", "x1"),
              waterfall_signal=choice.get("waterfall_signal", "x1"))
    sps = study_sweeps(plan, choice)
    ss = plan.sweep_settings
    tr, ini = BY_NAME["transient"], BY_NAME["initial_state"]
    runs = [("transient", v, dataclasses.replace(ss, t_transient=v, t_transient_cont=v), "equilibrium")
            for v in tr.values]
    runs += [("initial_state", k, ss, k) for k in ini.values if k != ini.prior]
    jobs = [((name, v, f), sp, sp.values, {}, st, plan.n_chunks, None if k == ini.prior else {"init": k})
            for name, v, st, k in runs for f, sp in sps.items()]
    with Executor(workers) as pool:
        done = run_sweeps(pool, jobs, progress, "scan: transient, initial state on the sweeps", fmu)
    close_runner()
    out = []
    for name, v, _, _ in runs:
        sw = {f: done[(name, v, f)] for f in sps if done[(name, v, f)] is not None}
        for r in cl.evaluate(dataclasses.replace(d0, sweeps=sw)):
            if r.claim.study.startswith("sweep:"):
                out.append({"assumption": name, "value": BY_NAME[name].label(v), "claim": r.claim.id,
                            "verdict": r.verdict, "measured": r.outcome.measured,
                            "margin": float(r.outcome.margin), "quantity": r.outcome.quantity})
    return {"plan": plan.mode, "prior": {"transient": f"{ss.t_transient:g} s first point, "
                                                    f"{ss.t_transient_cont:g} s continued",
                                       "initial_state": ini.prior},
            "rows": out, "sweeps": len(jobs), "wall_s": time.perf_counter() - t0}


def scan_signals(res: ScanResult, cases: dict, sweeps: dict) -> None:
    """The signal assumptions on the primary run (no new simulation: other recorded signals)."""
    for name, attr in (("spectrum_signal", "spectrum_signal"), ("waterfall_signal", "waterfall_signal")):
        a = BY_NAME[name]
        for v in a.values:
            d = Data(cases, sweeps, **{attr: v})
            res.record(name, v, cl.evaluate(d))
        res.decide(name)


def scan_figure(res: ScanResult, path: Path) -> Path:
    """One panel per assumption: affected claims holding against the scanned value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [a.name for a in ASSUMPTIONS if a.name in res.held]
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.6 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        a = BY_NAME[name]
        vals = list(res.held[name])
        n_aff = len(next(iter(res.rows[name].values())))
        y = [res.held[name][v] for v in vals]
        x = np.arange(len(vals)) if not isinstance(vals[0], float) else np.array(vals)
        ax.plot(x, y, "o-")
        ax.axhline(n_aff, color="0.6", lw=0.8, ls="--")
        c = res.choice.get(name)
        if c in vals:
            ax.plot([x[vals.index(c)]], [res.held[name][c]], "r*", ms=14, label=f"chosen: {a.label(c)}")
            ax.legend(loc="lower right", fontsize=8)
        if not isinstance(vals[0], float):
            ax.set_xticks(x, [str(v) for v in vals])
        ax.set_xlabel(f"{a.question} [{a.unit}]" if a.unit else a.question, fontsize=9)
        ax.set_ylabel(f"claims holding [of {n_aff}]", fontsize=9)
        ax.set_ylim(-0.5, n_aff + 0.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def table(res: ScanResult) -> list[dict]:
    """Per assumption and value: the affected claims' verdicts (report, reference data)."""
    out = []
    for a in ASSUMPTIONS:
        if a.name not in res.rows:
            continue
        for v, rows in res.rows[a.name].items():
            out.append({"assumption": a.name, "value": a.label(v), "raw": v,
                        "chosen": v == res.choice.get(a.name), "holding": res.held[a.name][v],
                        "of": len(rows),
                        "verdicts": {r.claim.id: r.verdict for r in rows},
                        "margins": {r.claim.id: float(r.outcome.margin) for r in rows}})
    return out
