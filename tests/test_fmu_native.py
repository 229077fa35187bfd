"""Native stepping (fmu_src/fmi2_frontend.c): while a host only steps and reads outputs, the
gearbox FMU's fmi2DoStep and fmi2Get of outputs run in C on the library's compiled step
(gearbox_fmu.native), without a Python call. The numbers must be the Python path's bit for bit,
through input changes, equal inputs set again, FMU states and a divergence.

Two instances of the real FMU in one process, each from its own unzip folder: one with native
stepping, one with ``GEARBOX_FMU_NATIVE=0`` (read when an instance of a folder first binds).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract
from fmu_host import DISCARD, OK, REAL_OUTPUTS, Host

from gearbox_fmu.interface import TORQUE_INPUTS
from gearbox_fmu.model import harmonic_torques
from gearbox_fmu.parameters import RPM, Parameters

NOTE = "native stepping"
P = Parameters(omega1=500 * RPM, er=80e-6)  # separations and impacts: crossings in the steps


def pair(fmu_path, tmp_path, monkeypatch, **params):
    """(native, Python-only) hosts, initialised with ``params``, one step taken by each (the
    first step binds; the environment is read then)."""
    hosts = []
    for tag, native in (("native", True), ("python", False)):
        h = Host(fmu_path, tag, folder=extract(str(fmu_path), str(tmp_path / tag)))
        h.init(**params)
        with monkeypatch.context() as m:
            if not native:
                m.setenv("GEARBOX_FMU_NATIVE", "0")
            assert h.step(1e-4) == OK
        hosts.append(h)
    return hosts


def told(h: Host) -> bool:
    return any(NOTE in msg for _, _, msg in h.messages)


def test_native_steps_are_the_python_steps_bit_for_bit(fmu_path, tmp_path, monkeypatch):
    law = dict(zip(TORQUE_INPUTS, harmonic_torques(P).tolist(), strict=True))
    a, b = pair(fmu_path, tmp_path, monkeypatch, omega1=P.omega1, er=P.er, **law)
    H = P.T / 160
    rows = {0: [], 1: []}

    def steps(n: int, **inputs: float) -> None:
        for _ in range(n):
            for i, h in enumerate((a, b)):
                assert h.step(H, **inputs) == OK  # (the inputs set at every step, mostly unchanged)
                rows[i].append([*h.get(REAL_OUTPUTS), h.get_int("contact"), h.fmu.getRealStatus(2)])

    steps(100, **law)
    steps(50, **{**law, "Td": law["Td"] + 150.0})  # a new held drive torque: through Python, then C again
    states = [(h.fmu.getFMUState(), h.t) for h in (a, b)]
    steps(20)
    for h, (s, t) in zip((a, b), states, strict=True):
        h.fmu.setFMUState(s)  # back 20 steps: new arrays in the model, bound again at its next step
        h.t = t
    steps(30)
    A, B = np.array(rows[0]), np.array(rows[1])
    assert A.shape == (200, len(REAL_OUTPUTS) + 2)
    np.testing.assert_array_equal(A, B)
    assert np.ptp(A[:, -2]) > 0  # contact changes: the steps cross δ = ±b
    np.testing.assert_array_equal(A[150:170, :-1], A[170:190, :-1])  # the state's replay, step for step
    assert told(a) and not told(b)


@pytest.mark.parametrize("td", [2e5])
def test_a_native_step_that_diverges_is_reported_as_the_python_one(fmu_path, tmp_path, monkeypatch, td):
    """A runaway drive torque: the state leaves its physical range in a native step; the front end
    puts the anchor back and the model's own step reports it (fmi2Discard, the same message)."""
    a, b = pair(fmu_path, tmp_path, monkeypatch, Td=td)
    status = {0: [], 1: []}
    for _ in range(400):
        for i, h in enumerate((a, b)):
            status[i].append(h.step(1e-3))
        if status[0][-1] != OK or status[1][-1] != OK:
            break
    assert status[0] == status[1] and status[0][-1] == DISCARD and len(status[0]) > 2
    assert a.errors() == b.errors() and "diverged" in a.errors()[-1]
    assert told(a)
    # and the same state after it (the front end put the anchor back before the model's step)
    assert [bytes(h.fmu.serializeFMUState(h.fmu.getFMUState())) for h in (a, b)] == [
        bytes(b.fmu.serializeFMUState(b.fmu.getFMUState()))] * 2
