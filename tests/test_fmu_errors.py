"""Bad parameters, bad inputs, bad steps, divergence: an FMI status and a logged message.

Never fmi2Fatal (pythonfmu's answer to a Python exception), never a crash or a hang, never
a silent NaN. pythonfmu 0.7.0 cannot return an error from fmi2ExitInitializationMode: a bad
parameter is logged there (status error) and every doStep then returns fmi2Discard.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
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


@pytest.mark.parametrize("params, words", [
    ({"km": -1.0}, ["km", "-1.0", "> 0"]),
    ({"z1": 0}, ["z1", "positive integer"]),
    ({"km": NAN}, ["km", "nan", "finite"]),
    ({"alpha": 2.0}, ["alpha", "pi/2"]),
    ({"m1": math.inf}, ["m1", "finite"]),
    ({"h_max": 0.0}, ["h_max"]),
    ({"init_mode": 7}, ["init_mode"]),
    ({"init_mode": 1, "x0_x1": NAN}, ["initial state"]),
])
def test_bad_parameter_is_reported_and_every_step_refused(fmu_path, params, words):
    host = Host(fmu_path, "badparam").init(**params)  # exitInitializationMode: OK status, error logged
    at_init = host.errors()
    assert at_init and all(w in at_init[-1] for w in words), host.messages
    assert at_init[-1].startswith("bad parameter")
    for _ in range(2):
        _assert_refused(host, host.step(1e-3), *words)
    assert host.fmu.getBooleanStatus(fmi2Terminated)
    host.free()


@pytest.mark.parametrize("inputs", [{"Td": NAN}, {"Tg": NAN}, {"Td": math.inf}, {"Tg": -math.inf}])
def test_non_finite_input_is_refused_and_the_outputs_stay(fmu_path, inputs):
    host = Host(fmu_path, "badinput").init()
    assert host.step(1e-3) == OK
    before = host.get()
    _assert_refused(host, host.step(1e-3, **inputs), "non-finite torque input", "t=0.001")
    assert np.array_equal(host.get(), before)
    host.free()


@pytest.mark.parametrize("h", [0.0, -1e-3, NAN, math.inf])
def test_non_positive_or_non_finite_step_is_refused(fmu_path, h):
    host = Host(fmu_path, "badstep").init()
    _assert_refused(host, host.step(h), "communication step", "> 0")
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
    statuses = [host.step(1e-3, **inputs) for _ in range(steps)]
    assert DISCARD in statuses, statuses
    k = statuses.index(DISCARD)
    assert all(s == OK for s in statuses[:k])
    msg = _assert_refused(host, DISCARD, "diverged")
    assert f"[{host.t!r}," in msg
    assert host.fmu.getBooleanStatus(fmi2Terminated)
    # a further step (not allowed by FMI after a discard, but pythonfmu passes it on) is refused too
    _assert_refused(host, host.step(1e-3, **inputs), "diverged", "restore a saved state")
    host.free()


def test_garbage_state_bytes_are_an_error_not_a_fatal(fmu_path):
    host = Host(fmu_path, "garbage").init()
    assert host.step(1e-3) == OK
    state = host.fmu.deSerializeFMUstate(b"\x80\x04not a state")
    host.fmu.setFMUstate(state)  # returns OK (pythonfmu), logs the error
    host.fmu.freeFMUstate(state)
    assert "cannot restore the FMU state" in host.errors()[-1], host.messages
    _assert_refused(host, host.step(1e-3), "cannot restore the FMU state")
    host.free()


def test_without_logging_the_status_still_tells(fmu_path):
    host = Host(fmu_path, "quiet", logging_on=False).init(km=-1.0)
    assert host.step(1e-3) == DISCARD
    assert host.messages == []
    host.free()


_SCRIPT = textwrap.dedent("""
    import math, sys
    sys.path.insert(0, {tests!r})
    from fmu_host import Host  # (through cosim: loads scipy.linalg first, see cosim/__init__.py)
    statuses = []
    for params, inputs, h in [({{"km": -1.0}}, {{}}, 1e-3), ({{}}, {{"Td": math.nan}}, 1e-3),
                              ({{}}, {{}}, -1.0), ({{}}, {{"Td": 1e9}}, 1e-3)]:
        host = Host({fmu!r}).init(**params)
        statuses.append(host.step(h, **inputs))
        statuses.append(len(host.errors()) > 0)
        host.free()
    print(statuses)
""")


def test_error_cases_in_a_fresh_process_end_cleanly(fmu_path):
    """The same refusals in a process of their own: no crash, no hang, a clean exit."""
    code = _SCRIPT.format(tests=str(Path(__file__).parent), fmu=str(fmu_path))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip().splitlines()[-1] == str([DISCARD, True] * 4)
