"""SSP 1.0 archives: write and read ``SystemStructure.ssd`` with the FMUs under ``resources/``.

An .ssp is a zip with ``SystemStructure.ssd`` (components, connectors, connections, inline
parameter values) and the FMUs under ``resources/``. Every declared input gets a connection:
fmpy's SSP reader resolves connections per connector and misplaces an input left unconnected.
Running an .ssp: :meth:`cosim.master.Master.from_ssp` and the runners in :mod:`cosim.ssp`.
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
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


@dataclass
class SspComponent:
    name: str
    fmu: Path
    params: dict[str, Any] = field(default_factory=dict)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def type_of(value: Any) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return "Integer", str(int(value))
    if isinstance(value, (float, np.floating)):
        return "Real", repr(float(value))
    return "String", str(value)


def fmu_connectors(fmu: Path) -> list[tuple[str, str, str]]:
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
    conns = {c.name: fmu_connectors(Path(c.fmu)) for c in components}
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
                t, s = type_of(v)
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


__all__ = ["NS", "SspComponent", "SspSystem", "read_ssp", "type_of", "write_ssp"]
