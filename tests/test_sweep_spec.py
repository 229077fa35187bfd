"""A sweep's definition covers the FMU it ran with (its guid, the FMU's content): another FMU's
store is not resumed, a rebuild from the same sources's is."""

from __future__ import annotations

import shutil
import zipfile

from cosim.sweep_spec import SweepSpec, fmu_guid


def _copy_with_guid(src, dst, guid: str) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                old = fmu_guid(src)
                assert old and old.encode() in data
                data = data.replace(old.encode(), guid.encode())
            zout.writestr(item, data)


def test_digest_follows_the_fmu_build(fmu_path, tmp_path):
    a, b = tmp_path / "a" / "GearRotorBearing.fmu", tmp_path / "b" / "GearRotorBearing.fmu"
    guids = ("{00000000-0000-0000-0000-00000000000a}", "{00000000-0000-0000-0000-00000000000b}")
    for path, guid in zip((a, b), guids, strict=True):
        path.parent.mkdir()
        _copy_with_guid(fmu_path, path, guid)
    axes = {"omega1": (100.0, 200.0)}
    assert fmu_guid(a) != fmu_guid(b)
    assert SweepSpec(axes, fmu=str(a)).digest() != SweepSpec(axes, fmu=str(b)).digest()
    assert SweepSpec(axes, fmu=str(a)).digest() == SweepSpec(axes, fmu=str(a)).digest()
    assert fmu_guid(tmp_path / "missing.fmu") == ""


def test_the_guid_is_the_content_of_the_build(tmp_path):
    """Two builds from the same sources (new files, new times) give the same guid; one changed
    byte in a shipped source gives another. (The source FMU: the same build path as the gearbox's.)"""
    import fmu_src
    from fmu_src.build import build_fmu

    src = tmp_path / "src"
    src.mkdir()
    for name in ("HarmonicTorque.py", "source_glue.py"):
        shutil.copy2(fmu_src.ROOT / "fmu_src" / name, src / name)
    pkg = src / "sgrbs_sources"
    pkg.mkdir()
    for name in ("sources.py", "wind.py"):
        shutil.copy2(fmu_src.ROOT / "cosim" / name, pkg / name)
    (pkg / "__init__.py").write_text("")

    def build(tag: str) -> str:
        path = build_fmu(src / "HarmonicTorque.py", tmp_path / tag / "HarmonicTorque.fmu",
                         project_files=[pkg, src / "source_glue.py"])
        return fmu_guid(path)

    first = build("a")
    (pkg / "wind.py").touch()  # a new time, the same content
    assert build("b") == first
    assert len(first) == 36 and first[14] == "5"  # an RFC 4122 layout, version 5
    with open(pkg / "wind.py", "a") as f:
        f.write("\n")
    assert build("c") != first


def test_along_names_the_continued_axis_value_once():
    import numpy as np
    import xarray as xr

    from cosim.sweep_result import SweepResult

    ds = xr.Dataset({"status": (("branch", "omega1"), np.full((2, 3), "ok"))},
                    coords={"branch": ["up", "down"], "omega1": [1.0, 2.0, 3.0]},
                    attrs={"continuation": "omega1"})
    a = SweepResult(ds).along()
    assert a["status"].dims == ("branch", "value") and list(a["value"].values) == [1.0, 2.0, 3.0]
    assert SweepResult(a).along() is a  # already along its axis
