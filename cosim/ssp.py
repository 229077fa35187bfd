"""SSP 1.0 systems run three ways: our master, fmpy.ssp and libcosim; the wind-gearbox system.

The archive format (write, read) is :mod:`cosim.ssd`; its names are re-exported here.

The three runners and their conventions (measured in ``tests/test_ssp.py``):

- :func:`run_master`: ours (:meth:`cosim.master.Master.from_ssp`), any order, records every
  communication point ``t_0 .. t_N``.
- :func:`run_fmpy`: ``fmpy.ssp.simulation.simulate_ssp`` (fmpy 0.3.32). Fixed step only, Jacobi
  order (every FMU steps with the connector values, then all connections are applied), zero-order
  hold; every connector starts at 0.0, so the first step sees 0 on every connected input, not the
  initial outputs; the SSD's parameter bindings are not applied (only its ``parameter_set``
  argument is, for Real/Integer/Boolean; String parameters raise), a row stamped ``t_k`` holds the
  outputs after the step to ``t_{k+1}``, and time advances by repeated addition. :func:`run_fmpy`
  passes the SSD's parameters, restamps rows to ``t_{k+1}`` and prepends nothing (``t_0`` absent).
  Our master matches it with ``order="jacobi", inputs="hold"`` and ``initial_inputs="zero"``.
- :func:`run_libcosim`: libcosimpy's ``CosimExecution.from_ssp_file`` with a fixed step (an
  integer number of nanoseconds): libcosim's fixed-step algorithm steps every slave, then
  transfers outputs to inputs (Jacobi). Its initialisation (libcosim ``fixed_step_algorithm::
  initialize``) transfers outputs to inputs N times *in initialization mode*, then once more after
  fmi2ExitInitializationMode, all in an unordered (hash-map) order of the slaves: so an FMU that
  reports its true outputs already in initialization mode gets the initial outputs as first inputs
  (our master's default ``initial_inputs="outputs"``), but one that reports placeholders until it
  exits initialization (as pythonfmu glue that builds its state in ``exit_initialization_mode``
  does) can pass a stale value along (e.g. a generator computed from ``omega_g = 0``).
  Our master matches it with ``order="jacobi", inputs="hold"``.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fmu_src import BUILD

from .fmu_host import FMUHost
from .master import Master
from .ssd import SspComponent, SspSystem, fmu_connectors, read_ssp, type_of, write_ssp
from .torques import harmonic_inputs


def master_from_ssp(
    path: str | Path, step: float | None = None, order: str = "gauss-seidel", inputs: str = "midpoint"
) -> Master:
    """A :class:`cosim.master.Master` for the system in an .ssp (see :meth:`Master.from_ssp`)."""
    return Master.from_ssp(path, step=step, order=order, inputs=inputs)


# ----------------------------------------------------------------------- runners
def run_master(
    path: str | Path,
    t_stop: float,
    step: float,
    order: str = "jacobi",
    inputs: str = "hold",
    initial_inputs: str = "outputs",
    variables: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Our master on the .ssp; {"time": t_0..t_N, "comp.var": values} (all outputs by default)."""
    m = master_from_ssp(path, step=step, order=order, inputs=inputs)
    try:
        m.initial_inputs = initial_inputs
        ds = m.run(t_stop, progress=False)
    finally:
        m.close()
    names = variables or [n for n in ds.data_vars]
    return {"time": ds["time"].values, **{n: ds[n].values for n in names}}


def run_fmpy(path: str | Path, t_stop: float, step: float) -> dict[str, np.ndarray]:
    """fmpy.ssp.simulate_ssp on the .ssp; rows restamped to the end of their step (t_1..t_N).

    Outputs only; the SSD's parameter values are passed as fmpy's ``parameter_set`` (String
    parameters are left out: fmpy's set_value supports Real/Integer/Boolean only).
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    tmp = Path(tempfile.mkdtemp(prefix="cosim_ssp_fmpy_"))
    try:
        system = read_ssp(path, tmp)
        pset = ParameterSet(name="parameters")
        for c in system.components:
            for k, v in c.params.items():
                t, s = type_of(v)
                if t == "String":
                    continue
                pset.parameters.append(Parameter(name=f"{c.name}.{k}", type=t, value=s))
        kinds = {f"{c.name}.{n_}": k for c in system.components for n_, k, _t in fmu_connectors(c.fmu)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # stop a hair short of t_stop: fmpy's "while time < stop_time" with accumulated time may add a step
    n = int(math.floor(t_stop / step + 1e-9))
    res = simulate_ssp(
        str(path), start_time=0.0, stop_time=(n - 0.5) * step, step_size=step, parameter_set=pset
    )
    out = {"time": step * np.arange(1, len(res) + 1)}
    for name in res.dtype.names[1:]:
        if kinds.get(name) == "output":
            out[name] = np.asarray(res[name], float)
    return out


def run_libcosim(path: str | Path, t_stop: float, step: float) -> dict[str, np.ndarray]:
    """libcosim (libcosimpy) on the .ssp with a fixed step; outputs at t_0..t_N (all Real outputs)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    ns = round(step * 1e9)
    if abs(ns - step * 1e9) > 1e-6 * step * 1e9:
        raise ValueError(f"libcosim needs a step of whole nanoseconds, got {step!r} s")
    n = int(math.floor(t_stop / step + 1e-9))
    ex = CosimExecution.from_ssp_file(str(Path(path).resolve()), step_size=ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    slaves = {s.name.decode() if isinstance(s.name, bytes) else s.name: s.index for s in ex.slave_infos()}
    cols: dict[str, tuple[int, int]] = {}
    for sname, idx in slaves.items():
        for v in ex.slave_variables(idx):
            if v.causality == CosimVariableCausality.OUTPUT.value and v.type == CosimVariableType.REAL.value:
                vname = v.name.decode() if isinstance(v.name, bytes) else v.name
                cols[f"{sname}.{vname}"] = (idx, v.reference)
    data = {k: np.empty(n + 1) for k in cols}
    by_slave: dict[int, list[tuple[str, int]]] = {}
    for k, (idx, ref) in cols.items():
        by_slave.setdefault(idx, []).append((k, ref))

    def sample(j: int) -> None:
        for idx, items in by_slave.items():
            vals = obs.last_real_values(idx, [r for _, r in items])
            for (k, _), v in zip(items, vals, strict=True):
                data[k][j] = v

    # the first step() call initialises (N transfer iterations in initialization mode, exit, one
    # more transfer), then steps from t_0: samples after step j are the outputs at t_j
    for j in range(1, n + 1):
        if not ex.step(1):
            raise RuntimeError(f"libcosim: step {j} failed (t={j * step:.9g} s)")
        sample(j)
    out = {"time": step * np.arange(1, n + 1)}
    out.update({k: v[1:] for k, v in data.items()})
    return out


# ------------------------------------------------------------------- the system
def wind_gearbox_generator_ssp(
    path: str | Path,
    build_dir: str | Path = BUILD,
    *,
    rpm: float = 500.0,
    V_mean: float = 10.0,
    seed: int = 1,
    generator: Mapping[str, Any] | None = None,
    gearbox: Mapping[str, Any] | None = None,
) -> Path:
    """WindTorque → gearbox → GeneratorLoad (slip law), omega_g fed back, Tg from the generator.

    The wind's ``omega_d`` input is connected to the gearbox's ``omega_d`` (used only with
    speed_feedback = 1) so that every input is connected.
    """
    from gearbox_fmu.parameters import RPM

    build_dir = Path(build_dir)
    omega1 = rpm * RPM
    gen = {
        "law": 2,
        "omega2": omega1,
        "omega_sync": omega1,
        "k": 400.0 / (0.02 * omega1),
        **(generator or {}),
    }
    gb = {"omega1": omega1, "Tdr": 0.0, "Tgr": 0.0, **(gearbox or {})}
    comps = [
        SspComponent(
            "wind",
            build_dir / "WindTorque.fmu",
            {"V_mean": float(V_mean), "seed": int(seed), "omega1": omega1, "duration": 60.0},
        ),
        SspComponent("gearbox", build_dir / "GearRotorBearing.fmu", gb),
        SspComponent("generator", build_dir / "GeneratorLoad.fmu", gen),
    ]
    conns = [
        ("wind.T", "gearbox.Td"),
        ("generator.Tg", "gearbox.Tg"),
        ("gearbox.omega_g", "generator.omega_g"),
        ("gearbox.omega_d", "wind.omega_d"),
    ]
    free = harmonic_inputs("gearbox.Td") + harmonic_inputs("gearbox.Tg")  # held torques
    return write_ssp(path, comps, conns, name="WindGearboxGenerator", free=free)


def outputs_in_initialization_mode(
    fmu: str | Path, names: Sequence[str], params: Mapping[str, float] | None = None
) -> tuple[list[float], list[float]]:
    """Real outputs of an FMU read in initialization mode and right after it.

    libcosim transfers values during initialization mode: an FMU whose outputs are placeholders
    there (differing from the values after fmi2ExitInitializationMode) feeds stale first inputs.
    """
    host = FMUHost(fmu, "probe")
    try:
        host.check(host.setup(0.0), "fmi2SetupExperiment", 0.0)
        host.set(0.0, **{k: float(v) for k, v in (params or {}).items()})
        host.check(host.enter_initialization(), "fmi2EnterInitializationMode", 0.0)
        during = host.get(names)
        host.check(host.exit_initialization(), "fmi2ExitInitializationMode", 0.0)
        after = host.get(names)
    finally:
        host.close()
    return during, after


__all__ = [
    "SspComponent",
    "SspSystem",
    "master_from_ssp",
    "outputs_in_initialization_mode",
    "read_ssp",
    "run_fmpy",
    "run_libcosim",
    "run_master",
    "wind_gearbox_generator_ssp",
    "write_ssp",
]
