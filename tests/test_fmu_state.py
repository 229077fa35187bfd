"""FMU state (get/set, serialise) restores the whole integrator; instances are independent.

Real FMI calls through fmpy's FMU2Slave on build/GearRotorBearing.fmu.
"""

from __future__ import annotations

import gc
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description
from fmu_host import DISCARD, OK, Host

PARAMS = {"km": 4.2e8, "b": 30e-6, "rho1": 25e-6, "omega1": 400.0, "dpsi0": 0.05}


def _schedule(n: int, seed: int) -> list[tuple[float, float, float]]:
    """Irregular steps with torques changing at every step (anchors off the grid)."""
    rng = np.random.default_rng(seed)
    return [(float(h), float(Td), float(Tg)) for h, Td, Tg in zip(
        rng.uniform(1e-4, 2e-3, n), 400.0 + 200.0 * rng.standard_normal(n),
        400.0 + 200.0 * rng.standard_normal(n), strict=True)]


def _replay(host: Host, schedule) -> np.ndarray:
    rows = []
    for h, Td, Tg in schedule:
        assert host.step(h, Td=Td, Tg=Tg) == OK, host.messages
        rows.append(np.concatenate([[host.t], host.get(), [host.get_int("contact")]]))
    return np.array(rows)


@pytest.fixture(scope="module")
def saved(fmu_path):
    """An instance run 25 irregular steps, its state there, and the reference continuation."""
    host = Host(fmu_path, "original").init(**PARAMS)
    _replay(host, _schedule(25, seed=1))
    state = host.fmu.getFMUstate()
    data = host.fmu.serializeFMUstate(state)
    t_saved = host.t
    continuation = _schedule(30, seed=2)
    reference = _replay(host, continuation)
    yield host, state, data, t_saved, continuation, reference
    host.fmu.freeFMUstate(state)
    host.free()


def test_set_state_in_memory_replays_bit_for_bit(saved):
    host, state, _, t_saved, continuation, reference = saved
    host.fmu.setFMUstate(state)
    host.t = t_saved
    assert np.array_equal(_replay(host, continuation), reference)
    host.fmu.setFMUstate(state)  # and again: the state is not consumed
    host.t = t_saved
    assert np.array_equal(_replay(host, continuation), reference)


def test_deserialised_state_replays_bit_for_bit_in_the_same_instance(saved):
    host, _, data, t_saved, continuation, reference = saved
    state = host.fmu.deSerializeFMUstate(data)
    host.fmu.setFMUstate(state)
    host.fmu.freeFMUstate(state)
    host.t = t_saved
    assert np.array_equal(_replay(host, continuation), reference)


@pytest.mark.parametrize("order", ["after_init", "no_init", "before_init"])
def test_deserialised_state_replays_bit_for_bit_in_a_fresh_instance(fmu_path, saved, order):
    """A second instance (default parameters) takes the whole state: parameters and integrator.

    after_init: initialised, then set; no_init: set right after instantiation and stepped
    (as fmpy's simulate_fmu(fmu_state=...) does); before_init: set, then initialised.
    """
    _, _, data, t_saved, continuation, reference = saved
    fresh = Host(fmu_path, f"fresh_{order}")
    if order == "after_init":
        fresh.init()
    state = fresh.fmu.deSerializeFMUstate(data)
    fresh.fmu.setFMUstate(state)
    fresh.fmu.freeFMUstate(state)
    if order == "before_init":
        fresh.init(start_time=t_saved)
    fresh.t = t_saved
    assert fresh.get(["km", "b", "omega1"]).tolist() == [PARAMS["km"], PARAMS["b"], PARAMS["omega1"]]
    assert np.array_equal(_replay(fresh, continuation), reference)
    assert not fresh.errors()
    fresh.free()


def test_serialised_state_is_the_whole_state(fmu_path, saved):
    """Replaying from a state to a later point reproduces that point's serialised state exactly."""
    host, state, data, t_saved, continuation, _ = saved
    host.fmu.setFMUstate(state)
    host.t = t_saved
    _replay(host, continuation[:10])
    later = host.fmu.getFMUstate()
    later_bytes = host.fmu.serializeFMUstate(later)
    host.fmu.freeFMUstate(later)
    fresh = Host(fmu_path, "whole").init()
    s = fresh.fmu.deSerializeFMUstate(data)
    fresh.fmu.setFMUstate(s)
    fresh.fmu.freeFMUstate(s)
    fresh.t = t_saved
    _replay(fresh, continuation[:10])
    again = fresh.fmu.getFMUstate()
    assert fresh.fmu.serializeFMUstate(again) == later_bytes
    assert later_bytes != data
    fresh.fmu.freeFMUstate(again)
    fresh.free()


def test_restore_after_a_diverged_step_goes_on_as_if_it_had_not_happened(saved):
    host, state, _, t_saved, continuation, reference = saved
    host.fmu.setFMUstate(state)
    host.t = t_saved
    assert host.step(1e-3, Td=1e9, Tg=0.0) == DISCARD
    assert "diverged" in host.errors()[-1], host.messages
    host.fmu.setFMUstate(state)
    host.t = t_saved
    assert np.array_equal(_replay(host, continuation), reference)


def test_reset_returns_to_the_initial_state(fmu_path):
    host = Host(fmu_path, "reset").init(**PARAMS)
    first = _replay(host, _schedule(10, seed=5))
    host.fmu.reset()
    host.init(**PARAMS)
    assert np.array_equal(_replay(host, _schedule(10, seed=5)), first)
    host.free()


# -------------------------------------------------------------------------- instances
def test_two_instances_in_one_process_are_independent(fmu_path):
    """Different parameters, interleaved steps: each equals its own solo run."""
    other = {"km": 6e8, "Tdm": 300.0, "Tgm": 300.0, "cm": 2e3}
    sched_a, sched_b = _schedule(20, seed=11), _schedule(20, seed=12)
    solo_a = Host(fmu_path, "solo_a").init(**PARAMS)
    ref_a = _replay(solo_a, sched_a)
    solo_a.free()
    solo_b = Host(fmu_path, "solo_b").init(**other)
    ref_b = _replay(solo_b, sched_b)
    solo_b.free()
    a = Host(fmu_path, "a").init(**PARAMS)
    b = Host(fmu_path, "b").init(**other)
    rows_a, rows_b = [], []
    for step_a, step_b in zip(sched_a, sched_b, strict=True):
        rows_a.append(_replay(a, [step_a])[0])
        rows_b.append(_replay(b, [step_b])[0])
    assert np.array_equal(np.array(rows_a), ref_a)
    assert np.array_equal(np.array(rows_b), ref_b)
    assert not np.array_equal(ref_a[:, 1:], ref_b[:, 1:])
    a.free()
    b.free()


def test_instances_read_back_their_own_parameters_and_a_reset_their_defaults(fmu_path):
    """The instances share one set of variables (made once per process): every value read back
    is the instance's own, through fmi2GetReal and fmi2GetInteger, before and after fmi2Reset."""
    a = Host(fmu_path, "own_a").init(km=4.2e8, z1=25, Td=150.0)
    b = Host(fmu_path, "own_b").init(km=6e8, z1=30, Td=-80.0)
    assert a.get(["km", "Td"]).tolist() == [4.2e8, 150.0]
    assert b.get(["km", "Td"]).tolist() == [6e8, -80.0]
    assert (a.get_int("z1"), b.get_int("z1")) == (25, 30)
    b.reset()
    b.init()
    starts = {v.name: v.start for v in read_model_description(str(fmu_path)).modelVariables}
    assert b.get(["km", "Td"]).tolist() == [float(starts["km"]), float(starts["Td"])] != [6e8, -80.0]
    assert b.get_int("z1") == int(starts["z1"]) != 30
    assert a.get(["km", "Td"]).tolist() == [4.2e8, 150.0] and a.get_int("z1") == 25
    a.free()
    b.free()


def _rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def _cycle(fmu_path, k: int) -> None:
    host = Host(fmu_path, f"cycle{k}").init(km=4e8 + k)
    for _ in range(5):
        assert host.step(1e-3) == OK
    s = host.fmu.getFMUstate()
    host.fmu.serializeFMUstate(s)
    host.fmu.freeFMUstate(s)
    host.free()


def _live_slaves() -> int:
    return sum(type(o).__name__ == "GearRotorBearing" for o in gc.get_objects())


def test_instantiate_free_cycles_do_not_leak(fmu_path):
    for k in range(10):  # warm-up: imports, caches, allocator pools
        _cycle(fmu_path, k)
    gc.collect()
    before, slaves = _rss_mib(), _live_slaves()
    n = 50
    for k in range(n):
        _cycle(fmu_path, k)
    gc.collect()
    after = _rss_mib()
    print(f"RSS over {n} instantiate/step/free cycles: {before:.1f} -> {after:.1f} MiB "
          f"({(after - before) / n * 1024:.0f} KiB per cycle)")
    assert _live_slaves() == slaves  # every freed instance's Python object is gone
    assert after - before < 5.0


_NO_PRELOAD = """
import shutil, sys
from fmpy import extract, read_model_description  # fmpy only (not the harness, which loads scipy)
from fmpy.fmi2 import FMU2Slave
assert "scipy.linalg" not in sys.modules  # scipy is first loaded by the FMU
md, d = read_model_description({fmu!r}), extract({fmu!r})
for k in range(3):
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"g{{k}}")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    for j in range(5):
        f.doStep(j * 1e-3, 1e-3)
    f.terminate()
    f.freeInstance()
shutil.rmtree(d)
print("done")
"""


def test_a_host_that_did_not_load_scipy_exits_cleanly(fmu_path):
    """The pythonfmu exit-time double release (see the glue): the host must exit cleanly.

    Without the glue's atexit release such a process aborted ("corrupted double-linked
    list") in 1 of 8 to 12 of 16 runs here, depending on load: a smoke check, the
    deterministic evidence was valgrind's.
    """
    code = _NO_PRELOAD.format(fmu=str(fmu_path))
    for _ in range(2):
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
        assert run.returncode == 0 and run.stdout.strip() == "done", (run.returncode, run.stderr[-2000:])
