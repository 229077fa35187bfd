"""Shared fixtures: the real built FMU, loaded through fmpy."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import cosim  # noqa: F401  (loads scipy.linalg before any FMU: the pythonfmu heap issue, see cosim/__init__.py)

ROOT = Path(__file__).resolve().parent.parent
FMU = ROOT / "build" / "GearRotorBearing.fmu"


@pytest.fixture(scope="session")
def fmu_path() -> Path:
    """build/GearRotorBearing.fmu, built if missing (``make test`` builds it first)."""
    if not FMU.exists():
        subprocess.run([sys.executable, "-m", "gearbox_fmu", "build", "--dest", str(FMU.parent)], check=True)
    return FMU
