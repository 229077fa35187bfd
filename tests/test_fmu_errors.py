"""Bad parameters, bad inputs, bad steps, divergence: an FMI status and a logged message.

Never fmi2Fatal (pythonfmu's answer to a Python exception), never a crash or a hang, never
a silent NaN. FMI 2.0 statuses (through the FMU's C front end): a bad parameter makes
fmi2ExitInitializationMode return fmi2Error; a caller's mistake (a bad step size, a call in
the wrong state, a state that is not one) is fmi2Error and changes nothing; a step the model
cannot compute is fmi2Discard. Every error is logged, whatever loggingOn says.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Terminated
from fmu_host import DISCARD, ERROR, OK, Host

NAN = float("nan")


def _assert_refused(host: Host, status: int, *words: str) -> str:
    assert status in (DISCARD, ERROR), status
    errors = host.errors()
    assert errors, host.messages
    message = errors[-1]
    for w in words:
        assert w in message, message
    out = host.get()
    assert np.all(np.isfinite(out)), out  # no NaN leaks to the outputs
    return message


def _init_refused(host: Host, **params: float) -> str:
    """Set parameters, initialise: fmi2ExitInitializationMode must return fmi2Error with a message."""
    host.set(**params)
    host.fmu.setupExperiment(startTime=0.0)
    host.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as exc:
        host.fmu.exitInitializationMode()
    assert exc.value.status == ERROR
    errors = host.errors()
    assert errors, host.messages
    return errors[-1]


@pytest.mark.parametrize("params, words", [
    ({"km": -1.0}, ["km=-1.0 N/m", "> 0"]),
    ({"km": -5e8}, ["km=-500000000.0 N/m", "> 0 and <= 1e+14 N/m"]),
    ({"z1": 0}, ["z1=0", "positive integer"]),
    ({"km": NAN}, ["km=nan N/m", "finite"]),
    ({"alpha": 2.0}, ["alpha=2.0 rad", "pi/2"]),
    ({"m1": math.inf}, ["m1=inf kg", "finite"]),
    ({"omega1": 1e300}, ["omega1=1e+300 rad/s", "<= 100000 rad/s"]),
    ({"rho1": 1e300}, ["rho1=1e+300 m", "<= 0.1 m"]),
    ({"h_max": 0.0}, ["h_max=0.0 s", "[1e-09, 0.006] s"]),
    ({"h_max": 1e-11}, ["h_max=1e-11 s", "[1e-09, 0.006] s"]),  # used to hang
    ({"h_max": 1.0}, ["h_max=1.0 s", "mesh period"]),
    ({"init_mode": 7}, ["init_mode"]),
    ({"init_mode": 1, "x0_x1": NAN}, ["initial state"]),
    ({"init_mode": 1, "x0_x1": 5.0}, ["x0_x1=5.0 m", "[-1, 1] m"]),
])
def test_bad_parameter_is_an_error_at_exit_initialization(fmu_path, params, words):
    host = Host(fmu_path, "badparam")
    message = _init_refused(host, **params)
    assert message.startswith("cannot initialise the model"), message
    for w in words:
        assert w in message, message
    for _ in range(5):  # the instance is in state Error: every step is refused, nothing crashes
        assert host.step(1e-3) == ERROR
        assert "not allowed in state Error" in host.errors()[-1]
    host.free()


def test_simulate_fmu_with_a_bad_parameter_raises_with_the_message(fmu_path, capfd):
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode failed with status 3"):
        simulate_fmu(str(fmu_path), stop_time=0.01, start_values={"km": -5e8})
    out = capfd.readouterr().out  # fmpy's default logger prints every message (logging off)
    assert "km=-500000000.0 N/m must be > 0" in out, out


@pytest.mark.parametrize("inputs", [{"Td": NAN}, {"Tg": NAN}, {"Td": math.inf}, {"Tg": -math.inf}])
def test_non_finite_input_is_refused_and_the_outputs_stay(fmu_path, inputs):
    host = Host(fmu_path, "badinput").init()
    assert host.step(1e-3) == OK
    before = host.get()
    _assert_refused(host, host.step(1e-3, **inputs), "non-finite torque input", "t=0.001")
    assert np.array_equal(host.get(), before)
    host.free()


@pytest.mark.parametrize("h", [0.0, -1e-3, NAN, math.inf])
def test_non_positive_or_non_finite_step_is_an_error_that_changes_nothing(fmu_path, h):
    host = Host(fmu_path, "badstep").init()
    status = host.step(h)
    assert status == ERROR
    _assert_refused(host, status, "communication step size", "s must be > 0")
    assert host.step(1e-3) == OK  # the instance goes on
    host.free()


@pytest.mark.parametrize("inputs, words", [
    ({"Td_omega": 1e9}, ["Td_omega=1000000000.0 rad/s", "8 internal steps of h="]),  # was aliased
    ({"Tg_amp": 1e12}, ["Tg_amp=1000000000000.0 N.m", "[-1e+10, 1e+10] N.m"]),
    ({"Td_phase": 1e300}, ["Td_phase=1e+300 rad", "[-1e+06, 1e+06] rad"]),
])
def test_input_out_of_its_bound_is_discarded_with_a_message(fmu_path, inputs, words):
    host = Host(fmu_path, "badbound").init()
    _assert_refused(host, host.step(1e-3, **inputs), *words)
    host.free()


def test_step_from_the_wrong_time_is_refused(fmu_path):
    host = Host(fmu_path, "jump").init()
    assert host.step(1e-3) == OK
    host.t = 0.5  # the host skips ahead without restoring a state
    _assert_refused(host, host.step(1e-3), "t=0.5", "model is at t=0.001")
    host.free()


@pytest.mark.parametrize("params, inputs, steps", [
    ({}, {"Td": 1e9}, 1),  # a huge drive torque: speeds beyond any physical range at once
    ({"h_max": 1e-3}, {}, 50),  # a grid step far beyond RK4's stability limit (6554.5 rad/s mode)
    ({"km": 5e12}, {}, 50),  # a mesh stiffness that makes the default grid unstable
])
def test_diverging_integration_is_discarded_with_a_message(fmu_path, params, inputs, steps):
    host = Host(fmu_path, "diverge").init(**params)
    statuses = []
    for _ in range(steps):
        statuses.append(host.step(1e-3, **inputs))
        if statuses[-1] != OK:
            break
    assert statuses[-1] == DISCARD and all(s == OK for s in statuses[:-1]), statuses
    msg = _assert_refused(host, DISCARD, "diverged")
    assert f"[{host.t!r}," in msg
    assert host.fmu.getBooleanStatus(fmi2Terminated)
    # a further step is not allowed after a discard (FMI 2.0 state StepFailed): an error
    assert host.step(1e-3) == ERROR
    assert "fmi2DoStep is not allowed in state StepFailed" in host.errors()[-1]
    host.free()


def test_bytes_that_are_no_state_are_an_error_that_changes_nothing(fmu_path):
    host = Host(fmu_path, "garbage").init()
    assert host.step(1e-3) == OK
    with pytest.raises(FMICallException) as exc:
        host.fmu.deSerializeFMUstate(b"\x80\x04not a state")
    assert exc.value.status == ERROR
    assert "not a serialized FMU state" in host.errors()[-1], host.messages
    assert host.step(1e-3) == OK
    host.free()


def test_a_state_the_model_cannot_take_is_an_error_and_a_good_state_recovers(fmu_path):
    host = Host(fmu_path, "badstate").init()
    assert host.step(1e-3) == OK
    good = host.fmu.getFMUstate()
    data = host.fmu.serializeFMUstate(good)
    bad = host.fmu.deSerializeFMUstate(data[:5] + b"{not json")  # the front end's header, bad payload
    with pytest.raises(FMICallException) as exc:
        host.fmu.setFMUstate(bad)
    assert exc.value.status == ERROR
    assert "cannot restore the FMU state" in host.errors()[-1], host.messages
    assert host.step(1e-3) == ERROR  # state Error until a good state is set
    host.fmu.setFMUstate(good)
    assert host.step(1e-3) == OK
    for s in (good, bad):
        host.fmu.freeFMUstate(s)
    host.free()


def test_without_logging_errors_are_still_reported(fmu_path):
    host = Host(fmu_path, "quiet", logging_on=False)
    message = _init_refused(host, km=-1.0)
    assert "km=-1.0 N/m" in message
    assert all(s >= ERROR for s, _, _ in host.messages), host.messages  # only errors, no chatter
    host.free()


_SCRIPT = textwrap.dedent("""
    import math, sys
    sys.path.insert(0, {tests!r})
    from fmpy.fmi1 import FMICallException
    from fmu_host import Host  # (through cosim: loads scipy.linalg first, see cosim/__init__.py)
    from cosim.fmu_host import CosimError
    statuses = []
    for params, inputs, h in [({{"km": -1.0}}, {{}}, 1e-3), ({{}}, {{"Td": math.nan}}, 1e-3),
                              ({{}}, {{}}, -1.0), ({{}}, {{"Td": 1e9}}, 1e-3)] * 3:
        host = Host({fmu!r})
        try:
            host.init(**params)
            statuses.append(host.step(h, **inputs))
        except (FMICallException, CosimError) as exc:
            statuses.append(exc.status)
        statuses.append(len(host.errors()) > 0)
        host.free()
    print(statuses)
""")


def test_error_cases_in_a_fresh_process_end_cleanly(fmu_path):
    """The same refusals in a process of their own: no crash, no hang, a clean exit."""
    code = _SCRIPT.format(tests=str(Path(__file__).parent), fmu=str(fmu_path))
    # generous: a fresh process may compile the numba kernels (cold cache) on a loaded machine
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    expected = [ERROR, True, DISCARD, True, ERROR, True, DISCARD, True] * 3
    assert run.stdout.strip().splitlines()[-1] == str(expected)
