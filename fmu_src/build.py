"""Build FMI 2.0 co-simulation FMUs with pythonfmu and complete their model descriptions.

pythonfmu 0.7.0 writes neither units nor ``ModelStructure/InitialUnknowns``; this module adds
``UnitDefinitions`` (SI base-unit exponents), a ``unit`` on every dimensional Real and the
initial unknowns, so that fmpy's ``validate_fmu`` and other checkers accept the FMU. On Linux
x86-64 the C front end (:mod:`fmu_src.frontend`) becomes the FMU's binary, in front of
pythonfmu's.

The GUID is the FMU's content (:func:`content_guid`), not pythonfmu's time-based uuid1: two
builds from the same sources are the same FMU to a host (and to a sweep store, which is keyed
by it), and any change to a source, the interface or pythonfmu's binaries gives a new one.

``python -m fmu_src build [--dest build]`` writes ``build/GearRotorBearing.fmu``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import shutil
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterable
from pathlib import Path
from xml.etree import ElementTree as ET

from . import BUILD, ROOT, frontend

FMU_SRC = Path(__file__).resolve().parent
LIBRARY = ROOT / "gearbox_fmu"

# unit -> SI base-unit exponents
BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "s": {"s": 1}, "Hz": {"s": -1},
    "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "W": {"kg": 1, "m": 2, "s": -3}, "kg/m3": {"kg": 1, "m": -3},
    "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2}, "N.m.s/rad2": {"kg": 1, "m": 2, "s": -1, "rad": -2},
}


def _load_class(script: Path):
    """The Fmi2Slave subclass defined in ``script`` (imported under a private name)."""
    from pythonfmu.builder import get_model_class  # noqa: F401  (same discovery rule)

    sys.path.insert(0, str(script.parent))
    try:
        spec = importlib.util.spec_from_file_location(f"_gearbox_build_{script.stem}", script)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(script.parent))
    return getattr(mod, script.stem)


def complete_model_description(xml: bytes, units: dict[str, str],
                               no_direct_feedthrough: bool = False) -> bytes:
    """Add UnitDefinitions, units and InitialUnknowns to a pythonfmu model description.

    ``no_direct_feedthrough``: the outputs depend on no input within a step, declared as
    ``dependencies=""`` on the Outputs (so masters see no algebraic loop through this FMU).
    """
    root = ET.fromstring(xml)
    used = sorted({u for u in units.values() if u and u != "1"})
    unknown = [u for u in used if u not in BASE_UNITS]
    if unknown:
        raise ValueError(f"no SI definition for unit(s) {unknown}")
    if used:
        defs = ET.Element("UnitDefinitions")
        for u in used:
            unit = ET.SubElement(defs, "Unit", name=u)
            ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in BASE_UNITS[u].items()})
        # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
        pos = [i for i, el in enumerate(root) if el.tag in ("ModelExchange", "CoSimulation")][-1] + 1
        root.insert(pos, defs)
    variables = root.find("ModelVariables")
    outputs, initial_unknowns = [], []
    for index, sv in enumerate(variables, start=1):
        name = sv.get("name")
        real = sv.find("Real")
        if real is not None and name in units and units[name] not in ("", "1"):
            real.set("unit", units[name])
        causality = sv.get("causality")
        if causality == "output":
            outputs.append(index)
        # FMI 2.0: outputs and calculated parameters with initial calculated/approx are initial unknowns
        if causality in ("output", "calculatedParameter") and sv.get("initial", "calculated") in (
                "calculated", "approx"):
            initial_unknowns.append(index)
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    if outputs:
        node = ET.SubElement(structure, "Outputs")
        for i in outputs:
            attrs = {"index": str(i)}
            if no_direct_feedthrough:
                attrs["dependencies"] = ""
            ET.SubElement(node, "Unknown", attrs)
    if initial_unknowns:
        node = ET.SubElement(structure, "InitialUnknowns")
        for i in initial_unknowns:
            ET.SubElement(node, "Unknown", index=str(i))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def content_guid(xml: bytes, files: dict[str, bytes]) -> str:
    """A GUID (RFC 4122 layout, version 5 bits) from the SHA-256 of what defines the FMU: its
    model description without ``guid`` and ``generationDateAndTime``, and every other file by
    name and content except compiled caches (``__pycache__``: numba's kernels for this machine,
    which compute the same numbers, are shipped into an FMU after its build)."""
    root = ET.fromstring(xml)
    for attr in ("guid", "generationDateAndTime"):
        root.attrib.pop(attr, None)
    h = hashlib.sha256(ET.tostring(root, encoding="UTF-8"))
    for name in sorted(files):
        if name == "modelDescription.xml" or "__pycache__/" in name:
            continue
        data = files[name]
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return str(uuid.UUID(bytes=h.digest()[:16], version=5))


def set_guid(xml: bytes, guid: str) -> bytes:
    """The model description ``xml`` with its ``guid`` attribute set to ``guid``."""
    root = ET.fromstring(xml)
    root.set("guid", guid)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_fmu(script: str | Path, dest: str | Path, project_files: Iterable[str | Path] = (),
              state: bool = True) -> Path:
    """Build one FMU from a pythonfmu script; ``dest`` is the .fmu path to write."""
    from pythonfmu.builder import FmuBuilder

    if not FmuBuilder.has_binary():
        # this process imported `pythonfmu` from a loaded FMU's resources (no binaries there):
        # build in a fresh interpreter instead
        import subprocess

        code = ("import sys; from fmu_src.build import build_fmu; "
                "build_fmu(sys.argv[1], sys.argv[2], sys.argv[4:], sys.argv[3] == '1')")
        subprocess.run([sys.executable, "-c", code, str(script), str(dest), "1" if state else "0",
                        *map(str, project_files)], check=True, cwd=str(ROOT))
        return Path(dest).resolve()
    script = Path(script).resolve()
    dest = Path(dest).resolve()
    dest.parent.mkdir(parents=True, exist_ok=True)
    slave = _load_class(script)
    units = dict(getattr(slave, "units", {}))
    feedthrough_free = bool(getattr(slave, "no_direct_feedthrough", False))
    options = {"canGetAndSetFMUstate": state, "canSerializeFMUstate": state}
    with tempfile.TemporaryDirectory(prefix="gearbox_build_") as tmp:
        raw = FmuBuilder.build_FMU(script, dest=Path(tmp) / dest.name,
                                   project_files=[Path(f).resolve() for f in project_files], **options)
        sys.modules.pop(script.stem, None)
        with zipfile.ZipFile(raw) as zin:
            files = {item.filename: zin.read(item.filename) for item in zin.infolist()}
    xml = complete_model_description(files["modelDescription.xml"], units, feedthrough_free)
    xml = files["modelDescription.xml"] = set_guid(xml, content_guid(xml, files))
    if frontend.supported():  # the C front end in front of pythonfmu's linux64 binary
        files = frontend.install(files, xml)
    with zipfile.ZipFile(dest.with_suffix(".tmp"), "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in files.items():
            zout.writestr(name, data)
    shutil.move(dest.with_suffix(".tmp"), dest)
    return dest


def build_gearbox(dest_dir: str | Path = BUILD) -> Path:
    """Build ``GearRotorBearing.fmu`` (the library and its compiled kernels ship in its resources)."""
    fmu = build_fmu(FMU_SRC / "GearRotorBearing.py", Path(dest_dir) / "GearRotorBearing.fmu",
                    project_files=[LIBRARY])
    return add_compiled_kernels(fmu)


def add_compiled_kernels(fmu: Path) -> Path:
    """Ship numba's kernels compiled on this machine in ``fmu`` (staged once per library version
    in ``.jit-cache`` beside it) and seed the source tree's numba cache with them
    (:mod:`gearbox_fmu.precompile`)."""
    from gearbox_fmu.precompile import seed, ship, stage

    staged = stage(fmu.parent / ".jit-cache")
    ship(fmu, staged)
    seed(staged, LIBRARY)
    return fmu


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m fmu_src build", description=__doc__)
    ap.add_argument("--dest", default=str(BUILD), help="output folder (default: build/)")
    args = ap.parse_args(argv)
    print(build_gearbox(args.dest))


if __name__ == "__main__":
    main()
