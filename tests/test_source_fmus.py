"""The source FMUs (built by cosim.build_sources) through fmpy give the values of the classes."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from cosim.build_sources import NAMES, build_sources
from cosim.fmu_host import FMUHost
from cosim.sources import SOURCES


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    paths = build_sources(tmp_path_factory.mktemp("source_fmus"))
    return {p.stem: p for p in paths}


class Slave:
    """A started source FMU (the harness's FMU host), start values set in initialization mode."""

    def __init__(self, path: Path, start: dict, t0: float = 0.0):
        self.host = FMUHost(path, "src")
        self.fmu = self.host.fmu  # fmpy's FMU2Slave: doStep and FMU state as fmpy calls them
        h = self.host
        h.check(h.setup(t0), "fmi2SetupExperiment", t0)
        h.check(h.enter_initialization(), "fmi2EnterInitializationMode", t0)
        h.set(t0, **start)
        h.check(h.exit_initialization(), "fmi2ExitInitializationMode", t0)

    def set(self, name, value):
        self.host.set(**{name: value})

    def get(self, name):
        return self.host.get([name])[0]

    def close(self):
        self.host.close()


def test_build_and_validate(fmus):
    assert set(fmus) == set(NAMES)
    for name, path in fmus.items():
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(path)
        cls = SOURCES[name]
        by_name = {v.name: v for v in md.modelVariables}
        assert {v.name for v in md.modelVariables if v.causality == "output"} == set(cls.outputs)
        assert {v.name for v in md.modelVariables if v.causality == "input"} == set(cls.inputs)
        for n, u in cls.units.items():
            if by_name[n].type == "Real" and u != "1":
                assert by_name[n].unit == u, (name, n)
        for n in cls.parameters:
            want = "tunable" if n in cls.tunable else "fixed"
            assert by_name[n].variability == want, (name, n)


CASES = {
    "HarmonicTorque": ({"Tm": 120.0, "Tr": 45.0, "omega": 31.0, "phi": 0.7}, {}),
    "GeneratorLoad": ({"law": 2, "Tgm": 390.0, "k": 250.0, "omega_sync": 50.0}, {"omega_g": 50.0}),
    "WindTorque": ({"turbulence_class": "B", "seed": 11, "V_mean": 9.0, "duration": 120.0,
                    "speed_feedback": 1}, {"omega_d": 52.0}),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fmu_equals_class(fmus, name):
    params, inputs = CASES[name]
    cls = SOURCES[name]
    t0, h, n = 0.5, 0.013, 60
    model = cls(**params).setup(t0)
    s = Slave(fmus[name], params, t0=t0)
    try:
        for n_ in cls.calculated:
            assert s.get(n_) == pytest.approx(model.get(n_), rel=1e-12), n_
        t = t0
        rng = np.random.default_rng(0)
        for _ in range(n):
            u = {k: v * (1.0 + 0.05 * rng.standard_normal()) for k, v in inputs.items()}
            for k, v in u.items():
                s.set(k, v)
            want = model.evaluate(t, **u)
            for out in cls.outputs:
                assert s.get(out) == pytest.approx(want[out], rel=1e-12, abs=1e-12), (out, t)
            s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
    finally:
        s.close()


def test_generator_law_switch_and_region2(fmus):
    s = Slave(fmus["GeneratorLoad"], {"law": 1, "K": 0.15})
    try:
        s.set("omega_g", 40.0)
        assert s.get("Tg") == pytest.approx(0.15 * 40.0**2)
        s.set("K", 0.3)  # tunable during the run
        assert s.get("Tg") == pytest.approx(0.3 * 40.0**2)
    finally:
        s.close()


def test_fmu_state_round_trip(fmus):
    s = Slave(fmus["WindTorque"], {"seed": 2, "duration": 60.0})
    try:
        for k in range(5):
            s.fmu.doStep(k * 0.1, 0.1)
        state = s.fmu.getFMUstate()
        before = s.get("T")
        for k in range(5, 9):
            s.fmu.doStep(k * 0.1, 0.1)
        assert s.get("T") != before
        s.fmu.setFMUstate(state)
        assert s.get("T") == before
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


def test_bad_parameter_is_an_error_with_the_message(fmus, capfd):
    """fmi2ExitInitializationMode returns fmi2Error (fmpy raises); the reason is logged even with
    logging off (fmpy's default logger prints it)."""
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode failed with status 3"):
        simulate_fmu(str(fmus["GeneratorLoad"]), stop_time=0.1, step_size=0.01, start_values={"law": 7})
    out = capfd.readouterr().out
    assert "law=7 must be one of [0, 1, 2]" in out, out


class _Crafted:
    """Unpickling this runs code: it writes a file (the proof that pickle.loads was called)."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (Path.write_text, (self.path, "pwned"))


@pytest.mark.parametrize("name", NAMES)
def test_a_crafted_pickle_state_is_refused_and_runs_nothing(fmus, name, tmp_path):
    import pickle

    proof = tmp_path / "pwned.txt"
    payload = pickle.dumps({"values": _Crafted(proof), "start": 0.0, "time": 0.0})
    start = {"WindTorque": {"seed": 2, "duration": 60.0}}.get(name, {})
    s = Slave(fmus[name], start)
    try:
        s.fmu.doStep(0.0, 0.1)
        good = s.fmu.getFMUstate()
        header = s.fmu.serializeFMUstate(good)[:5]  # the front end's header: the payload reaches Python
        for data in (payload, header + payload):
            with pytest.raises(FMICallException) as exc:
                state = s.fmu.deSerializeFMUstate(data)
                try:
                    s.fmu.setFMUstate(state)
                finally:
                    s.fmu.freeFMUstate(state)
            assert exc.value.status == 3
            assert not proof.exists()
        s.fmu.setFMUstate(good)  # a real state still restores, and the run goes on
        s.fmu.doStep(0.1, 0.1)
        s.fmu.freeFMUstate(good)
    finally:
        s.close()
    assert not proof.exists()


def test_fmu_runs_without_the_project(fmus, tmp_path):
    """In a fresh process where importing cosim or gearbox_fmu fails, the FMU still runs."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("cosim", "gearbox_fmu"):
                    raise ImportError("blocked: " + name)
        sys.meta_path.insert(0, Block())
        import scipy.linalg
        from fmpy import simulate_fmu
        r = simulate_fmu({str(fmus["WindTorque"])!r}, stop_time=0.2, step_size=0.05, output_interval=0.05,
                         start_values={{"seed": 4, "duration": 60.0}})
        print(repr([(float(t), float(x)) for t, x in zip(r["time"], r["T"])]))
        try:
            import cosim
        except ImportError as exc:
            print("blocked", exc)
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[-1].startswith("blocked")
    t, got = np.array(eval(lines[-2])).T
    assert t.size == 5
    m = SOURCES["WindTorque"](seed=4, duration=60.0).setup()
    np.testing.assert_allclose(got, m.evaluate(t)["T"], rtol=1e-12)


def test_each_fmu_runs_its_own_bundled_code(fmus, tmp_path):
    """In a fresh process, two source FMUs import the bundled package from their own unzip folders
    under folder-unique names (pythonfmu imports each script once per process)."""
    script = tmp_path / "own.py"
    script.write_text(textwrap.dedent(f"""
        import json, sys
        import scipy.linalg
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        dirs = []
        for p in ({str(fmus["GeneratorLoad"])!r}, {str(fmus["HarmonicTorque"])!r}):
            md = read_model_description(p)
            d = extract(p)
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="x")
            f.instantiate()
            dirs.append(str(d))
        mods = {{n: m.__file__ for n, m in sys.modules.items()
                if n.startswith("sgrbs_sources_") and n.endswith(".sources")}}
        print(json.dumps({{"dirs": dirs, "mods": mods}}))
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    import json

    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(res["mods"]) == 2
    for d in res["dirs"]:
        assert sum(f.startswith(d) for f in res["mods"].values()) == 1, res
