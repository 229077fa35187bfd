"""``gearbox-cosim run`` end to end in a subprocess: netCDF + PNG."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from cosim.master import load

PNG = b"\x89PNG\r\n\x1a\n"


def run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_top_level_help_is_plain_text(tmp_path):
    r = run_cli("--help", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.startswith("usage: gearbox-cosim")
    for markup in ("``", ":class:", ":mod:", ":func:"):
        assert markup not in r.stdout, markup
    assert "{run," in r.stdout and "Co-simulation harness" in r.stdout


def test_run_writes_netcdf_and_png(tmp_path, fmu_path):
    out = tmp_path / "wind.nc"
    r = run_cli(
        "run",
        "--drive",
        "wind",
        "--wind-class",
        "B",
        "--wind-speed",
        "9",
        "--seed",
        "3",
        "--load",
        "slip",
        "--rpm",
        "500",
        "--t-stop",
        "0.05",
        "--step",
        "1e-4",
        "--fmu",
        str(fmu_path),
        "--out",
        str(out),
        "--no-progress",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert out.exists() and (tmp_path / "wind.png").read_bytes()[:8] == PNG
    ds = load(out)
    assert ds.sizes["time"] == 501
    for v in ("drive.T", "load.Tg", "gearbox.omega_d", "gearbox.omega_g", "gearbox.delta", "gearbox.Fm"):
        assert v in ds and np.all(np.isfinite(ds[v].values)), v
    assert ds["gearbox.delta"].attrs["units"] == "m"
    assert ds.attrs["wind_class"] == "B" and ds.attrs["seed"] == 3 and ds.attrs["load"] == "slip"
    assert ds.attrs["param.drive.V_mean"] == 9.0
    assert abs(ds.attrs["param.gearbox.omega1"] - 500 * np.pi / 30) < 1e-12


def test_run_harmonic_with_omega_and_figure_path(tmp_path, fmu_path):
    fig = tmp_path / "figs" / "h.png"
    r = run_cli(
        "run",
        "--omega",
        "60",
        "--t-stop",
        "0.02",
        "--fmu",
        str(fmu_path),
        "--out",
        str(tmp_path / "h.nc"),
        "--figure",
        str(fig),
        "--order",
        "jacobi",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert fig.read_bytes()[:8] == PNG
    ds = load(tmp_path / "h.nc")
    assert ds.attrs["order"] == "jacobi" and ds.attrs["load"] == "harmonic"
    t = ds["time"].values
    assert np.allclose(ds["drive.T"].values, 400 + 300 * np.sin(60 * t), atol=1e-9)


def test_bad_arguments_fail_clearly(tmp_path):
    r = run_cli("run", "--rpm", "-5", cwd=tmp_path)
    assert r.returncode == 2 and "must be > 0" in r.stderr
    r = run_cli("run", "--rpm", "500", "--omega", "50", cwd=tmp_path)
    assert r.returncode == 2 and "not allowed with" in r.stderr
    r = run_cli("run", "--fmu", str(tmp_path / "missing.fmu"), cwd=tmp_path)
    assert r.returncode == 2 and "missing.fmu" in r.stderr
