"""End to end: `python -m cosim.reproduce` (tiny plan) through the FMU writes the report, PNGs and netCDF."""

from __future__ import annotations

import base64
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parent.parent


def test_tiny_reproduction_writes_a_self_contained_report(fmu_path, tmp_path):
    out = tmp_path / "results"
    cmd = [sys.executable, "-m", "cosim.reproduce", "--tiny", "--out", str(out), "--fmu", str(fmu_path),
           "--workers", "2"]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    html = (out / "report.html").read_text(encoding="utf-8")
    # figures embedded as base64 PNG, and saved as files
    imgs = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", html)
    assert len(imgs) >= 10
    assert all(base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n" for b in imgs)
    assert {"fig3.png", "fig4.png", "fig5.png", "fig7.png", "fig11.png", "fig15.png"} <= {
        p.name for p in (out / "figures").iterdir()}
    assert "src=\"http" not in html and "src='http" not in html  # self-contained
    # every claim row carries a verdict; the range tables list the paper's ranges
    verdicts = re.findall(r"<tr class=\"(reproduced|differs|partly|undecided)\">", html)
    assert len(verdicts) >= 25
    for rng in ("100-165", "330-450", "735-900", "10-30", "395-405", "835-900"):
        assert f"<td>{rng}</td>" in html
    # the data: sweeps with both branches, classes, the operating points
    with xr.open_dataset(out / "data" / "sweep_fig7_omega1.nc") as ds:
        assert list(ds.branch.values) == ["up", "down"]
        np.testing.assert_allclose(ds.omega1.values, [300.0, 400.0, 500.0, 600.0])
        assert np.all(np.isfinite(ds.poincare.values))
        assert ds.omega1.attrs["units"] == "rad/s"
        assert set(ds.impact.values.ravel()) <= {"I", "II", "III"}
    with xr.open_dataset(out / "data" / "case_500rpm.nc") as c:
        assert abs(c.attrs["param.omega1"] - 500 * 2 * np.pi / 60) < 1e-9
        assert c.delta.attrs["units"] == "m"
        assert c.attrs["class.impact"] in ("I", "II", "III")
