"""SSP 1.0 packages of FMU systems: write, load into our master, run with fmpy.ssp and libcosim.

An .ssp is a zip with ``SystemStructure.ssd`` (components, connectors, connections, inline
parameter values) and the FMUs under ``resources/``. Every declared input gets a connection:
fmpy's SSP reader resolves connections per connector and misplaces an input left unconnected.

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
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class SspComponent:
    name: str
    fmu: Path
    params: dict[str, Any] = field(default_factory=dict)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _type_of(value: Any) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return "Integer", str(int(value))
    if isinstance(value, (float, np.floating)):
        return "Real", repr(float(value))
    return "String", str(value)


def _fmu_connectors(fmu: Path) -> list[tuple[str, str, str]]:
    """(name, kind, type) of the FMU's inputs and outputs, in model-description order."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    return [(v.name, v.causality, v.type) for v in md.modelVariables if v.causality in ("input", "output")]


def write_ssp(
    path: str | Path,
    components: Sequence[SspComponent],
    connections: Sequence[tuple[str, str]],
    name: str = "System",
    step: float | None = None,
    stop: float | None = None,
    free: Sequence[str] = (),
) -> Path:
    """Write an SSP 1.0 archive; ``connections`` as ("comp.output", "comp.input") pairs.

    ``free``: inputs ("comp.input") deliberately left unconnected at their start values; they
    get no SSD connector, so that no runner sets them (fmpy.ssp sets every input connector).
    Raises ValueError if any other input is left unconnected, an input is connected twice, or a
    connection names an unknown component or connector.
    """
    path = Path(path)
    conns = {c.name: _fmu_connectors(Path(c.fmu)) for c in components}
    if len(conns) != len(components):
        raise ValueError("component names must be unique")
    seen: dict[tuple[str, str], str] = {}
    for src, dst in connections:
        (sc, sv), (dc, dv) = src.split(".", 1), dst.split(".", 1)
        for comp, var, kind, ref in ((sc, sv, "output", src), (dc, dv, "input", dst)):
            if comp not in conns:
                raise ValueError(f"unknown component in {ref!r}")
            if (var, kind) not in {(n, k) for n, k, _ in conns[comp]}:
                raise ValueError(f"{ref!r} is not an {kind} of {comp!r}")
        if (dc, dv) in seen:
            raise ValueError(f"input {dst!r} connected twice")
        seen[(dc, dv)] = src
    free_set = set()
    for ref in free:
        fc, fv = ref.split(".", 1)
        if fc not in conns or (fv, "input") not in {(n, k) for n, k, _ in conns[fc]}:
            raise ValueError(f"free input {ref!r} is not an input of a component")
        if (fc, fv) in seen:
            raise ValueError(f"input {ref!r} is both connected and declared free")
        free_set.add((fc, fv))
    for c in components:
        for n, k, _t in conns[c.name]:
            if k == "input" and (c.name, n) not in seen and (c.name, n) not in free_set:
                raise ValueError(
                    f"input '{c.name}.{n}' is not connected (fmpy.ssp would wire it wrongly); "
                    "connect it or declare it free"
                )
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for c in components:
        comp = ET.SubElement(
            elements,
            _q("ssd", "Component"),
            {"name": c.name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{c.name}.fmu"},
        )
        cons = ET.SubElement(comp, _q("ssd", "Connectors"))
        for n, k, t in conns[c.name]:
            if (c.name, n) in free_set:
                continue
            con = ET.SubElement(cons, _q("ssd", "Connector"), {"name": n, "kind": k})
            ET.SubElement(
                con, _q("ssc", {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}.get(t, "Real"))
            )
        if c.params:
            pbs = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            pb = ET.SubElement(pbs, _q("ssd", "ParameterBinding"))
            pv = ET.SubElement(pb, _q("ssd", "ParameterValues"))
            ps = ET.SubElement(
                pv, _q("ssv", "ParameterSet"), {"version": "1.0", "name": f"{c.name}_parameters"}
            )
            params = ET.SubElement(ps, _q("ssv", "Parameters"))
            for k, v in c.params.items():
                t, s = _type_of(v)
                par = ET.SubElement(params, _q("ssv", "Parameter"), {"name": k})
                ET.SubElement(par, _q("ssv", t), {"value": s})
    cx = ET.SubElement(system, _q("ssd", "Connections"))
    for src, dst in connections:
        (sc, sv), (dc, dv) = src.split(".", 1), dst.split(".", 1)
        ET.SubElement(
            cx,
            _q("ssd", "Connection"),
            {"startElement": sc, "startConnector": sv, "endElement": dc, "endConnector": dv},
        )
    if step is not None or stop is not None:
        attrs = {"startTime": "0.0"}
        if stop is not None:
            attrs["stopTime"] = repr(float(stop))
        ET.SubElement(root, _q("ssd", "DefaultExperiment"), attrs)
    ET.indent(root)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", xml)
        for c in components:
            z.write(c.fmu, f"resources/{c.name}.fmu")
    return path


@dataclass
class SspSystem:
    name: str
    components: list[SspComponent]
    connections: list[tuple[str, str]]


def _value(el: ET.Element) -> Any:
    for t in ("Real", "Integer", "Boolean", "String"):
        x = el.find(f"ssv:{t}", NS)
        if x is not None:
            v = x.get("value")
            return (
                float(v)
                if t == "Real"
                else int(v)
                if t == "Integer"
                else (v.lower() in ("true", "1") if t == "Boolean" else v)
            )
    raise ValueError(f"parameter {el.get('name')!r}: unsupported type")


def read_ssp(path: str | Path, unzip_to: str | Path) -> SspSystem:
    """Parse an .ssp (inline parameter values only); FMUs extracted under ``unzip_to``."""
    path, unzip_to = Path(path), Path(unzip_to)
    with zipfile.ZipFile(path) as z:
        z.extractall(unzip_to)
    root = ET.parse(unzip_to / "SystemStructure.ssd").getroot()
    system = root.find("ssd:System", NS)
    if system is None:
        raise ValueError(f"{path}: no ssd:System")
    comps = []
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        params = {}
        for p in c.findall(
            "ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet/"
            "ssv:Parameters/ssv:Parameter",
            NS,
        ):
            params[p.get("name")] = _value(p)
        comps.append(SspComponent(c.get("name"), unzip_to / c.get("source"), params))
    conns = [
        (
            f"{x.get('startElement')}.{x.get('startConnector')}",
            f"{x.get('endElement')}.{x.get('endConnector')}",
        )
        for x in system.findall("ssd:Connections/ssd:Connection", NS)
    ]
    return SspSystem(system.get("name") or root.get("name") or path.stem, comps, conns)


def master_from_ssp(
    path: str | Path, step: float | None = None, order: str = "gauss-seidel", inputs: str = "midpoint"
):
    """A :class:`cosim.master.Master` for the system in an .ssp (components in declared order)."""
    from .master import Master

    tmp = Path(tempfile.mkdtemp(prefix="cosim_ssp_"))
    try:
        system = read_ssp(path, tmp)
        m = Master(step=step or 1e-4, order=order, inputs=inputs)
        for c in system.components:
            m.add_fmu(c.name, c.fmu, params=c.params)
        for src, dst in system.connections:
            m.connect(src, dst)
        for c in system.components:  # inputs the SSD leaves unconnected keep their start values
            for n in m.components[c.name].inputs:
                if (c.name, n) not in m.connections:
                    m.leave_unconnected(f"{c.name}.{n}")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    m._cleanup.append(lambda: shutil.rmtree(tmp, ignore_errors=True))
    m.ssp_name = system.name
    return m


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
                t, s = _type_of(v)
                if t == "String":
                    continue
                pset.parameters.append(Parameter(name=f"{c.name}.{k}", type=t, value=s))
        kinds = {f"{c.name}.{n_}": k for c in system.components for n_, k, _t in _fmu_connectors(c.fmu)}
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
    build_dir: str | Path = ROOT / "build",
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
    from .torques import harmonic_inputs

    free = harmonic_inputs("gearbox.Td") + harmonic_inputs("gearbox.Tg")  # held torques
    return write_ssp(path, comps, conns, name="WindGearboxGenerator", free=free)


__all__ = [
    "SspComponent",
    "SspSystem",
    "master_from_ssp",
    "read_ssp",
    "run_fmpy",
    "run_libcosim",
    "run_master",
    "wind_gearbox_generator_ssp",
    "write_ssp",
]


def outputs_in_initialization_mode(
    fmu: str | Path, names: Sequence[str], params: Mapping[str, float] | None = None
) -> tuple[list[float], list[float]]:
    """Real outputs of an FMU read in initialization mode and right after it (fmpy).

    libcosim transfers values during initialization mode: an FMU whose outputs are placeholders
    there (differing from the values after fmi2ExitInitializationMode) feeds stale first inputs.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu), validate=False)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(fmu))
    f = FMU2Slave(
        guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe"
    )
    try:
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        for k, v in (params or {}).items():
            f.setReal([vr[k]], [float(v)])
        f.enterInitializationMode()
        during = f.getReal([vr[n] for n in names])
        f.exitInitializationMode()
        after = f.getReal([vr[n] for n in names])
        f.terminate()
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return during, after
