"""The FMUs in a C host: a real process (tests/fmi_host.c, compiled with cc) that dlopens the binary.

No LD_PRELOAD, no PYTHONPATH, no virtual environment on PATH: the FMU's front end loads libpython
and the recorded environment itself. Each caller mistake the issue lists gives fmi2Error with a
logged message (logging off), however many times; bad parameters give fmi2Error at
fmi2ExitInitializationMode; a step the model cannot compute gives fmi2Discard; then the same
process simulates normally, bit for bit as fmpy does, and instantiate/free cycles do not grow it.
"""

from __future__ import annotations

import math
import os
import pickle
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmu_host import REAL_OUTPUTS, Host

from cosim.build_sources import NAMES as SOURCE_NAMES

HERE = Path(__file__).resolve().parent
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
REPEAT = 8  # pythonfmu used to segfault the process at the fifth fmi2Fatal


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("c_host") / "fmi_host"
    subprocess.run([cc, "-O1", "-Wall", "-o", str(exe), str(HERE / "fmi_host.c"), "-ldl"], check=True)
    return exe


class Run:
    """One fmi_host process over an unzipped FMU: results per command, with the messages logged."""

    def __init__(self, exe: Path, fmu: Path, folder: Path, script: list[str], timeout: float = 300) -> None:
        md = read_model_description(str(fmu))
        if not folder.exists():
            zipfile.ZipFile(fmu).extractall(folder)
        env = {k: v for k, v in os.environ.items()
               if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "LD_LIBRARY_PATH")}
        env["PATH"] = "/usr/bin:/bin"
        proc = subprocess.run([str(exe), str(folder), md.coSimulation.modelIdentifier, md.guid],
                              input="\n".join(script) + "\n", capture_output=True, text=True, timeout=timeout,
                              cwd=str(folder.parent), env=env)
        self.returncode, self.stderr = proc.returncode, proc.stderr
        self.results: list[tuple[str, int, list[str], list[tuple[int, str]]]] = []
        logs: list[tuple[int, str]] = []
        for line in proc.stdout.splitlines():
            if line.startswith("LOG "):
                _, _name, status, _category, message = line.split(" ", 4)
                logs.append((int(status), message))
            elif line.startswith("= "):
                parts = line.split()
                self.results.append((parts[1], int(parts[2]), parts[3:], logs))
                logs = []
        self.ended = proc.stdout.rstrip().endswith("END")


def _vr(fmu: Path) -> dict[str, int]:
    return {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}


def test_every_caller_mistake_is_an_error_then_the_run_is_normal(c_host, fmu_path, tmp_path):
    vr = _vr(fmu_path)
    outs = " ".join(str(vr[n]) for n in REAL_OUTPUTS)
    init = ["setup 0", "enter", "exit"]
    cases: list[tuple[str, int, str]] = []  # (command, expected status, words of the message)

    def case(cmd: str, status: int, words: str = "", times: int = 1) -> None:
        cases.extend([(cmd, status, words)] * times)

    case("inst 0 mistakes 0", OK)  # logging off: errors must still be reported
    case("step 0 0.001", ERROR, "fmi2DoStep is not allowed in state Instantiated")  # was Discard
    for c in init:
        case(c, OK)
    case("getr 99999", ERROR, "unknown value reference 99999", REPEAT)  # was fmi2Fatal
    case(f"getr {vr['contact']}", ERROR, "contact of type Integer, not Real", REPEAT)  # was fmi2Fatal
    case(f"setr {vr['delta']} 1.0", ERROR, "delta (value reference", REPEAT)  # setting an output: was Fatal
    case(f"setr {vr['km']} 4e8", ERROR, "km (value reference 11) is a fixed parameter", REPEAT)  # was OK
    case(f"getr {vr['km']}", OK)  # the model's value: unchanged
    case("step nan 0.001", ERROR, "currentCommunicationPoint = nan s must be finite", REPEAT)  # was OK, NaN
    case("step 0 0", ERROR, "communication step size 0 s must be > 0")
    case("step 0 0.001", OK)
    case(f"getr {outs}", OK)
    case("gets 0", OK)
    case("frees 0", OK)
    case("sets 0", ERROR, "not a live FMU state of this instance", REPEAT)  # a freed state: was an abort
    case("frees 0", ERROR, "not a live FMU state of this instance")
    case("sets_foreign", ERROR, "not a live FMU state of this instance", REPEAT)
    case("deserhex 1 80046e6f74", ERROR, "not a serialized FMU state")
    case("step 0.001 0.001", OK)
    case("terminate", OK)
    case("step 0.002 0.001", ERROR, "fmi2DoStep is not allowed in state Terminated", REPEAT)  # was OK
    case("free", OK)
    for k, (name, value, words) in enumerate([
            ("km", -5e8, "km=-500000000.0 N/m must be > 0 and <= 1e+14 N/m"),
            ("h_max", 1e-11, "h_max=1e-11 s must be within [1e-09, 0.006] s"),  # used to hang
            ("omega1", 1e300, "omega1=1e+300 rad/s must be > 0 and <= 100000 rad/s"),  # was "float division"
            ("rho1", 1e300, "rho1=1e+300 m must be >= 0 and <= 0.1 m")]):  # was "(34, 'Numerical ...')"
        case(f"inst {k + 1} bad{k} 0", OK)
        case(f"setr {vr[name]} {value!r}", OK)
        case("setup 0", OK)
        case("enter", OK)
        case("exit", ERROR, words)
        case("step 0 0.001", ERROR, "not allowed in state Error", REPEAT)
        case("free", OK)
    case("inst 6 alias 0", OK)
    for c in init:
        case(c, OK)
    case(f"setr {vr['Td_omega']} 1e9", OK)
    case("step 0 0.001", DISCARD, "input Td_omega=1000000000.0 rad/s must be within")  # was silently aliased
    case("status", OK)
    case("free", OK)
    # then a normal run in the same process
    steps = 60
    case("inst 7 normal 0", OK)
    for c in init:
        case(c, OK)
    t = 0.0
    for _ in range(steps):  # the same communication points as fmu_host.Host (t += h)
        case(f"step {t!r} 0.001", OK)
        case(f"getr {outs}", OK)
        t += 1e-3
    case(f"geti {vr['contact']}", OK)
    case("free", OK)

    run = Run(c_host, fmu_path, tmp_path / "gearbox", [c for c, _, _ in cases])
    assert run.returncode == 0 and run.ended, run.stderr[-3000:]
    assert len(run.results) == len(cases)
    for (cmd, want, words), (got_cmd, status, _values, logs) in zip(cases, run.results, strict=True):
        assert cmd.split()[0] == got_cmd
        assert status == want, (cmd, status, logs)
        if want >= DISCARD:
            assert logs and words in logs[-1][1], (cmd, logs)
            assert logs[-1][0] >= ERROR
        else:
            assert all(s < ERROR for s, _ in logs), (cmd, logs)
    values = {i: v for i, (_c, _s, v, _l) in enumerate(run.results)}
    km = next(i for i, (c, _, _) in enumerate(cases) if c == f"getr {vr['km']}")
    assert float(values[km][0]) == 5e8
    status_index = next(i for i, (c, _, _) in enumerate(cases) if c == "status")
    assert values[status_index] == ["1"]  # the model asks to terminate after the discarded step
    rows = np.array([[float(x) for x in values[i]] for i, (c, _, _) in enumerate(cases)
                     if c == f"getr {outs}"])
    assert np.all(np.isfinite(rows))

    # bit for bit as fmpy in this (Python) process
    host = Host(fmu_path, "reference").init()
    _, reference = host.run([1e-3] * steps)
    host.free()
    assert np.array_equal(rows[-steps:], reference)


def test_instantiate_free_cycles_do_not_grow_the_process(c_host, fmu_path, tmp_path):
    run = Run(c_host, fmu_path, tmp_path / "gearbox", ["cycles 2000 cycle"])
    assert run.returncode == 0 and run.ended, run.stderr[-3000:]
    (_cmd, status, (growth_kb,), _logs), = run.results
    assert status == OK
    assert int(growth_kb) < 1024, f"{growth_kb} kB over 1000 instantiate/free cycles"


@pytest.mark.parametrize("name", SOURCE_NAMES)
def test_source_fmus_run_in_the_c_host_and_refuse_a_pickle_state(c_host, tmp_path, name):
    from cosim.build_sources import build_sources

    (fmu,) = build_sources(tmp_path / "fmus", names=(name,))
    vr = _vr(fmu)
    outs = " ".join(str(v.valueReference) for v in read_model_description(str(fmu)).modelVariables
                    if v.causality == "output")
    crafted = pickle.dumps({"values": {}, "start": 0.0, "time": math.pi}).hex()
    script = ["inst 0 src 0", *([f"setr {vr['duration']} 60"] if "duration" in vr else []),
              "setup 0", "enter", "exit", "step 0 0.1", "step 0.1 0.1", f"getr {outs}", "gets 0", "ser 0",
              f"deserhex 1 {crafted}", f"deserhex 1 {'46453253' + '04' + crafted}", "sets 1", "step 0.2 0.1",
              f"getr {outs}", "free"]
    run = Run(c_host, fmu, tmp_path / name, script)
    assert run.returncode == 0 and run.ended, run.stderr[-3000:]
    statuses = {i: s for i, (_c, s, _v, _l) in enumerate(run.results)}
    expected = [OK] * 10 + [ERROR, OK, ERROR, ERROR, OK, OK]
    if "duration" not in vr:
        expected = expected[1:]
    assert [statuses[i] for i in range(len(expected))] == expected, run.results
    # the crafted payload behind a valid header: refused by the model (JSON only), then the state
    # machine is in Error until a good state is set
    sets = run.results[-4]
    assert "cannot restore the FMU state" in sets[3][-1][1], sets


def test_a_wrong_libpython_is_reported_by_name(c_host, fmu_path, tmp_path):
    """GEARBOX_FMU_LIBPYTHON overrides the recorded libpython; a wrong one is an error, not a crash."""
    md = read_model_description(str(fmu_path))
    folder = tmp_path / "gearbox"
    zipfile.ZipFile(fmu_path).extractall(folder)
    env = {"PATH": "/usr/bin:/bin", "GEARBOX_FMU_LIBPYTHON": str(tmp_path / "libpython-missing.so")}
    proc = subprocess.run([str(c_host), str(folder), md.coSimulation.modelIdentifier, md.guid],
                          input="inst 0 x 0\n", capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "= inst 3" in proc.stdout
    assert "libpython-missing.so" in proc.stdout and "GEARBOX_FMU_LIBPYTHON" in proc.stdout, proc.stdout


_CYCLES = """
import sys
import scipy.linalg  # noqa: F401
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
folder = extract(sys.argv[1])
def rss_kb():
    return int(open("/proc/self/statm").read().split()[1]) * 4
def cycles(n):
    for _ in range(n):
        f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="cycle")
        f.instantiate()
        f.freeInstance()
cycles(1000)  # warm-up: the interpreter's caches and its garbage collector's high-water mark
before = rss_kb()
cycles(1000)
print(rss_kb() - before)
"""


def test_instantiate_free_cycles_through_fmpy_do_not_grow_the_process(fmu_path):
    import sys

    run = subprocess.run([sys.executable, "-c", _CYCLES, str(fmu_path)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    growth = int(run.stdout.split()[-1])
    assert growth < 1024, f"{growth} kB over 1000 instantiate/free cycles"
