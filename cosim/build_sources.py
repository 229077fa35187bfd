"""Build the source FMUs (HarmonicTorque, WindTorque, GeneratorLoad) into ``build/``.

``python -m cosim.build_sources [--dest build]``, or :func:`build_sources`. Each FMU ships
``cosim/sources.py`` and ``cosim/wind.py`` in its resources as the package ``sgrbs_sources`` (with an
empty ``__init__``: not ``cosim/__init__``, which imports scipy), so it runs where the project is not
installed; the host needs Python with numpy.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import fmu_src
from fmu_src.build import build_fmu

FMU_SRC = Path(fmu_src.__file__).resolve().parent
HERE = Path(__file__).resolve().parent
NAMES = ("HarmonicTorque", "WindTorque", "GeneratorLoad")
BUNDLE = "sgrbs_sources"
MODULES = ("sources.py", "wind.py")


def _bundle(tmp: Path) -> Path:
    pkg = tmp / BUNDLE
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""Torque source models bundled from cosim (sources, wind)."""\n')
    for m in MODULES:
        shutil.copy2(HERE / m, pkg / m)
    return pkg


def build_sources(dest: str | Path = fmu_src.BUILD, names: tuple[str, ...] = NAMES) -> list[Path]:
    """Build the source FMUs into the folder ``dest``; returns their paths."""
    unknown = set(names) - set(NAMES)
    if unknown:
        raise ValueError(f"unknown source FMU(s) {sorted(unknown)}; known: {list(NAMES)}")
    dest = Path(dest)
    with tempfile.TemporaryDirectory(prefix="sgrbs_sources_") as tmp:
        pkg = _bundle(Path(tmp))
        glue = FMU_SRC / "source_glue.py"  # the FMI glue the three scripts share
        paths = [build_fmu(FMU_SRC / f"{n}.py", dest / f"{n}.fmu", project_files=[pkg, glue]) for n in names]
    return paths


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m cosim.build_sources", description=__doc__)
    ap.add_argument("--dest", default=str(fmu_src.BUILD), help="output folder (default: build/)")
    args = ap.parse_args(argv)
    for path in build_sources(args.dest):
        print(path)


if __name__ == "__main__":
    main()
