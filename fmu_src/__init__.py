"""The FMI layer: the pythonfmu glue scripts of the four FMUs, the C front end and the build.

``python -m fmu_src build [--dest DIR]`` builds the gearbox FMU (``make fmu`` builds all four).
:func:`fmu_path` is the one place that says where the built FMUs are.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: where ``make fmu`` writes the FMUs; ``$GEARBOX_FMU_DIR`` points elsewhere
BUILD = Path(os.environ.get("GEARBOX_FMU_DIR") or ROOT / "build")


def fmu_path(name: str = "GearRotorBearing") -> Path:
    """The built FMU ``name`` (``GearRotorBearing``, ``HarmonicTorque``, ``WindTorque``,
    ``GeneratorLoad``): ``BUILD/<name>.fmu`` (it may not exist yet: ``make fmu``)."""
    return BUILD / f"{name}.fmu"
