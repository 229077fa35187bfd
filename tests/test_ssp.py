"""SSP 1.0: the wind → gearbox → generator system run by our master, fmpy.ssp and libcosim."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.master import Master
from cosim.ssp import (
    SspComponent,
    outputs_in_initialization_mode,
    run_fmpy,
    run_libcosim,
    run_master,
    wind_gearbox_generator_ssp,
    write_ssp,
)

ROOT = Path(__file__).resolve().parent.parent
H = 1e-4  # s (a whole number of nanoseconds, for libcosim)
T_STOP = 0.01  # s: 100 steps
CHECK = [
    "gearbox.omega_g",
    "gearbox.omega_d",
    "gearbox.delta",
    "gearbox.Fm",
    "gearbox.x1",
    "wind.T",
    "generator.Tg",
]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, fmu_path):
    """The source FMUs, built in a subprocess: a process that has run a pythonfmu FMU has the FMU's
    resources copy of pythonfmu in sys.modules, whose builder writes FMUs without binaries."""
    d = tmp_path_factory.mktemp("fmus")
    subprocess.run([sys.executable, "-m", "cosim.build_sources", "--dest", str(d)], check=True, cwd=ROOT)
    shutil.copy(fmu_path, d / "GearRotorBearing.fmu")
    return d


@pytest.fixture(scope="module")
def ssp(fmus):
    return wind_gearbox_generator_ssp(fmus / "system.ssp", fmus)


def rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_ssp_archive_layout(ssp):
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
    assert {
        "SystemStructure.ssd",
        "resources/wind.fmu",
        "resources/gearbox.fmu",
        "resources/generator.fmu",
    } <= names
    from fmpy.ssp.ssd import read_ssd

    system = read_ssd(str(ssp)).system  # fmpy validates it against the SSP 1.0 schema
    assert [e.name for e in system.elements] == ["wind", "gearbox", "generator"]
    assert len(system.connections) == 4


def test_write_ssp_refuses_an_unconnected_input(fmus, tmp_path):
    comps = [
        SspComponent("gearbox", fmus / "GearRotorBearing.fmu"),
        SspComponent("gen", fmus / "GeneratorLoad.fmu"),
    ]
    with pytest.raises(ValueError, match="'gearbox.Td' is not connected"):
        write_ssp(tmp_path / "x.ssp", comps, [("gen.Tg", "gearbox.Tg"), ("gearbox.omega_g", "gen.omega_g")])


def test_master_from_ssp_runs_in_its_default_order(ssp):
    with Master.from_ssp(ssp, step=H) as m:
        assert list(m.components) == ["wind", "gearbox", "generator"]
        assert m.name == "WindGearboxGenerator"  # the SSD's system name
        assert m.parameters("generator")["law"] == 2
        unpacked = m.components["gearbox"].path.parent.parent  # <tmp>/resources/gearbox.fmu
        assert (unpacked / "SystemStructure.ssd").is_file()
        ds = m.run(T_STOP)
    assert not unpacked.exists()  # removed when the master closed
    assert ds.attrs["order"] == "gauss-seidel"
    assert np.all(np.isfinite(ds["gearbox.delta"].values))
    assert abs(ds["gearbox.omega_g"].values[-1] - 500 * np.pi / 30) < 0.5


def test_three_runners_agree(ssp, fmus):
    """Same step and order (Jacobi, zero-order hold): ours vs fmpy.ssp vs libcosim to 1e-9."""
    ours_zero = run_master(ssp, T_STOP, H, order="jacobi", inputs="hold", initial_inputs="zero")
    fm = run_fmpy(ssp, T_STOP, H)
    assert np.allclose(fm["time"], ours_zero["time"][1:], rtol=0, atol=1e-12)
    for v in CHECK:
        assert rel(ours_zero[v][1:], fm[v]) < 1e-9, v

    ours = run_master(ssp, T_STOP, H, order="jacobi", inputs="hold")
    lc = run_libcosim(ssp, T_STOP, H)
    assert np.allclose(lc["time"], ours["time"][1:], rtol=0, atol=1e-12)
    assert rel(ours["wind.T"][1:], lc["wind.T"]) < 1e-9  # the wind has no input in use: always agrees
    during, after = outputs_in_initialization_mode(fmus / "GearRotorBearing.fmu", ["omega_g", "omega_d"])
    agree = {v: rel(ours[v][1:], lc[v]) for v in CHECK}
    if not np.allclose(during, after):
        # libcosim transfers outputs during initialization mode; this FMU reports placeholders there,
        # so the generator's first input is stale and the first step differs (see cosim.ssp).
        assert max(agree.values()) > 1e-6
        pytest.xfail(
            f"gearbox FMU outputs in initialization mode {during} differ from after it {after}: "
            f"libcosim's first step sees stale inputs (max rel. difference {max(agree.values()):.2g})"
        )
    for v, e in agree.items():
        assert e < 1e-9, (v, e)
