"""The FMU's first start: shipped compiled kernels, the lasting copy, concurrent starts, the notice.

Every case runs the real built FMU through fmpy in fresh processes (tests/fresh_fmu.py) with
their own empty cache folder (``GEARBOX_FMU_CACHE``; ``NUMBA_CACHE_DIR`` unset unless given). A numba cache
miss in those processes is a compile; ``NUMBA_CPU_NAME=generic`` gives numba another CPU
name, as on a machine the shipped kernels were not built for.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_host import REAL_OUTPUTS

from gearbox_fmu import solve
from gearbox_fmu.cache import MANIFEST
from gearbox_fmu.interface import PARAMETERS, TORQUE_INPUTS
from gearbox_fmu.interface import start as library_session
from gearbox_fmu.model import harmonic_torques
from gearbox_fmu.parameters import RPM, Parameters

TESTS = Path(__file__).resolve().parent
P = Parameters(omega1=500 * RPM, er=80e-6)  # 500 r/min, er = 80 µm: separations and impacts
NAMES = REAL_OUTPUTS + ["delta_max", "delta_min"]
H = P.Tm / 8
N_STEPS = int(round(P.T / H))  # one forcing period
RUN = {"params": {"omega1": P.omega1, "er": P.er}, "names": NAMES, "step": H, "n_steps": N_STEPS,
       "inputs": dict(zip(TORQUE_INPUTS, harmonic_torques(P).tolist(), strict=True))}


def start(spec: dict, cache: Path, cwd: Path, **env: str) -> subprocess.Popen:
    """A fresh process running tests/fresh_fmu.py with ``spec``; ``cache`` its cache folder."""
    environ = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    environ.update(GEARBOX_FMU_CACHE=str(cache), **env)
    return subprocess.Popen([sys.executable, str(TESTS / "fresh_fmu.py"), json.dumps(spec)], env=environ,
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def result(proc: subprocess.Popen, timeout: float = 600) -> dict:
    out, err = proc.communicate(timeout=timeout)
    lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, f"{out[-2000:]}\n{err[-4000:]}"
    return json.loads(lines[-1][len("RESULT "):])


def fresh(fmu_path: Path, cache: Path, cwd: Path, **env: str) -> dict:
    return result(start({"fmu": str(fmu_path), **RUN}, cache, cwd, **env))


def library_run(**env: str) -> np.ndarray:
    """The library's own kernel over RUN (a session, as the FMU's glue drives it): outputs per
    step. With ``env`` it runs in a fresh process (e.g. NUMBA_DISABLE_JIT=1: the source itself)."""
    if env:
        code = (f"import json, sys; sys.path.insert(0, {str(TESTS)!r}); import test_cold_start as t; "
                "print('RESULT ' + json.dumps(t.library_run().tolist()))")
        environ = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        out = subprocess.run([sys.executable, "-c", code], env={**environ, **env}, capture_output=True,
                             text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
        return np.array(json.loads(out.stdout.splitlines()[-1][len("RESULT "):]))
    values = {name: v[0] for name, v in PARAMETERS.items()} | RUN["params"]
    session = library_session(values, 0.0)
    tq = [RUN["inputs"][n] for n in TORQUE_INPUTS]
    rows, t = [], 0.0
    for _ in range(N_STEPS):
        session.step(t, H, tq)
        t += H  # as the host counts
        rows.append(session.outputs.copy())
    names = REAL_OUTPUTS + ["contact", "delta_max", "delta_min"]
    from gearbox_fmu.model import OUTPUT_NAMES

    return np.array(rows)[:, [OUTPUT_NAMES.index(n) for n in names]]


def crossings(t: np.ndarray, d: np.ndarray, b: float) -> np.ndarray:
    """Times where δ crosses ±b, linearly interpolated between samples."""
    found = []
    for g in (d - b, d + b):
        k = np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]
        found.append(t[k] - g[k] * (t[k + 1] - t[k]) / (g[k + 1] - g[k]))
    return np.sort(np.concatenate(found))


def test_fmu_in_its_package_ships_compiled_kernels(fmu_path):
    with zipfile.ZipFile(fmu_path) as z:
        names = z.namelist()
        built = json.loads(z.read(f"resources/gearbox_fmu/__pycache__/{MANIFEST}"))
    kernels = [n for n in names if n.startswith("resources/gearbox_fmu/__pycache__/")]
    for entry in ("runs.advance_outputs", "model.output_vector", "runs.sample"):
        assert any(Path(n).name.startswith(entry + "-") and n.endswith(".nbi") for n in kernels), entry
    import numba
    assert built["numba"] == numba.__version__ and built["compile_seconds"] > 0
    assert not any(n.endswith(".pyc") for n in names)


def test_first_start_runs_the_shipped_kernels_equal_to_the_library(fmu_path, tmp_path):
    """An empty cache: the FMU compiles nothing (numba loads the shipped kernels), and its
    trajectory over impacts equals the library's kernel and the source run by Python alone
    (NUMBA_DISABLE_JIT) to 1e-12, the crossing locations and the per-step δ extremes included.
    A second process reuses the lasting copy."""
    first = fresh(fmu_path, tmp_path / "cache", tmp_path)
    assert first["misses"] == 0 and first["hits"] > 0, first  # loaded, not compiled
    assert Path(first["lib"]).is_relative_to(tmp_path / "cache"), first["lib"]
    assert not [m for m in first["messages"] if m[1] == "info"]  # nothing to announce
    fmu = np.column_stack([np.array(first["rows"])[:, :len(REAL_OUTPUTS)], first["contact"],
                           np.array(first["rows"])[:, len(REAL_OUTPUTS):]])
    times = H * np.arange(1, N_STEPS + 1)
    sol = solve(P, P.T, t_eval=times, tq=harmonic_torques(P))
    assert sol.success and sol.n_crossings > 0  # the run has impacts
    d = fmu[:, REAL_OUTPUTS.index("delta")]
    assert np.any(np.diff(fmu[:, len(REAL_OUTPUTS)]) != 0)  # the contact changes within the run
    for label, ref in (("library", library_run()), ("source", library_run(NUMBA_DISABLE_JIT="1"))):
        scale = np.max(np.abs(ref), axis=0)
        scale[scale == 0] = 1.0
        err = np.max(np.abs(fmu - ref) / scale)
        assert err <= 1e-12, (label, err)
        ref_cross = crossings(times, ref[:, REAL_OUTPUTS.index("delta")], P.b)
        got_cross = crossings(times, d, P.b)
        assert len(got_cross) == len(ref_cross) >= 2, label
        assert np.max(np.abs(got_cross - ref_cross)) <= 1e-12 * P.T, label
    scale = np.max(np.abs(sol.y), axis=0)
    assert np.max(np.abs(fmu[:, :16] - sol.y) / scale) <= 1e-12  # solve's sampling kernel too
    second = fresh(fmu_path, tmp_path / "cache", tmp_path)
    assert second["misses"] == 0 and second["lib"] == first["lib"]
    assert second["rows"] == first["rows"]
    print(f"\nfirst instantiate -> end of a {N_STEPS}-step run: first process {first['seconds']:.2f} s, "
          f"second {second['seconds']:.2f} s")


def test_two_processes_starting_at_once_on_an_empty_cache(fmu_path, tmp_path):
    """Both succeed with the same numbers, neither compiles nor sees a half-made copy: the
    cache then holds one whole lasting copy and no leftovers."""
    cache = tmp_path / "cache"
    spec = {"fmu": str(fmu_path), **RUN, "barrier": str(tmp_path / "barrier"), "parties": 2}
    runs = [result(p) for p in [start(spec, cache, tmp_path) for _ in range(2)]]
    for r in runs:
        assert r["misses"] == 0 and r["hits"] > 0, r
        assert not [m for m in r["messages"] if m[0] > 0], r["messages"]
    assert runs[0]["rows"] == runs[1]["rows"] and runs[0]["lib"] == runs[1]["lib"]
    assert [p.name for p in cache.iterdir()] == [Path(runs[0]["lib"]).parent.name]


def test_a_compile_is_announced_once_through_the_logger(fmu_path, tmp_path):
    """On another CPU (numba's CPU name changed) the first instance logs, at its next FMI call and
    before any kernel runs, what it compiles and about how long it takes: once, category info.
    Where the shipped kernels fit, it says nothing."""
    spec = {"fmu": str(fmu_path), "announce_only": True, "instances": 2}
    other = result(start(spec, tmp_path / "c1", tmp_path, NUMBA_CPU_NAME="generic"))
    info = [m for m in other["messages"] if m[1] == "info"]
    assert len(info) == 1, other["messages"]
    status, _, text = info[0]
    assert status == 0  # fmi2OK: information, not a warning
    assert "compiling the numba kernels" in text and "CPU generic" in text, text
    assert "runs.advance_outputs" in text and " s (CPU time on the build machine)" in text, text
    assert str(tmp_path / "c1") in text  # where numba keeps them
    same = result(start(spec, tmp_path / "c2", tmp_path))
    assert not [m for m in same["messages"] if m[1] == "info"], same["messages"]


def test_without_a_private_cache_folder_it_runs_from_the_unzip_folder(fmu_path, tmp_path):
    """A cache folder others can write is not used: the FMU says why (a warning), runs its
    shipped kernels from the unzip folder and writes nothing into that folder."""
    unsafe = tmp_path / "shared"
    unsafe.mkdir()
    unsafe.chmod(0o777)
    r = fresh(fmu_path, unsafe, tmp_path)
    warnings = [m for m in r["messages"] if m[0] == 1]
    assert len(warnings) == 1 and str(unsafe) in warnings[0][2], r["messages"]
    assert "writable by others" in warnings[0][2] and "unzip folder" in warnings[0][2]
    assert list(unsafe.iterdir()) == []
    assert not Path(r["lib"]).is_relative_to(unsafe) and r["misses"] == 0


def test_with_numba_cache_dir_set_the_shipped_kernels_are_found_there(fmu_path, tmp_path):
    """NUMBA_CACHE_DIR moves numba's cache away from the sources: the FMU puts its shipped
    kernels there first, so it still compiles nothing."""
    numba_dir = tmp_path / "numba"
    r = fresh(fmu_path, tmp_path / "cache", tmp_path, NUMBA_CACHE_DIR=str(numba_dir))
    assert r["misses"] == 0 and r["hits"] > 0, r
    assert list(numba_dir.rglob("runs.advance_outputs-*.nbi"))
    assert not [m for m in r["messages"] if m[1] == "info"]


@pytest.mark.slow
def test_on_another_cpu_numba_compiles_once_and_the_numbers_stay(fmu_path, tmp_path):
    """The fallback itself (a minute or more of compiling; the quick case above checks the
    notice): two processes compile at once into an empty cache, both equal the library, and a
    third process loads what they wrote."""
    cache = tmp_path / "cache"
    spec = {"fmu": str(fmu_path), **RUN, "barrier": str(tmp_path / "barrier"), "parties": 2}
    runs = [result(p, timeout=1800) for p in
            [start(spec, cache, tmp_path, NUMBA_CPU_NAME="generic") for _ in range(2)]]
    ref = library_run()
    for r in runs:
        assert r["misses"] > 0, r  # compiled
        assert len([m for m in r["messages"] if m[1] == "info"]) == 1
        got = np.array(r["rows"])
        scale = np.max(np.abs(ref[:, :len(REAL_OUTPUTS)]), axis=0)
        assert np.max(np.abs(got[:, :len(REAL_OUTPUTS)] - ref[:, :len(REAL_OUTPUTS)]) / scale) <= 1e-12
    later = fresh(fmu_path, cache, tmp_path, NUMBA_CPU_NAME="generic")
    assert later["misses"] == 0 and later["hits"] > 0
    assert not [m for m in later["messages"] if m[1] == "info"]
