"""The built gearbox FMU: model description, checkers, interface, agreement with the library.

Every test loads build/GearRotorBearing.fmu through a real FMI host (fmpy).
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from fmu_host import REAL_OUTPUTS, STATES, Host

from gearbox_fmu import H_MAX, solve
from gearbox_fmu.model import constant_torques, delta, initial_state
from gearbox_fmu.parameters import Parameters

ROOT = Path(__file__).resolve().parent.parent

# the interface the spec fixes (model.md, common brief): name -> unit
OUTPUT_UNITS = {"theta_d": "rad", "x1": "m", "y1": "m", "theta_1": "rad", "x2": "m", "y2": "m",
                "theta_2": "rad", "theta_g": "rad", "theta_d_dot": "rad/s", "x1_dot": "m/s", "y1_dot": "m/s",
                "theta_1_dot": "rad/s", "x2_dot": "m/s", "y2_dot": "m/s", "theta_2_dot": "rad/s",
                "theta_g_dot": "rad/s", "delta": "m", "delta_dot": "m/s", "Fm": "N", "omega_d": "rad/s",
                "omega_g": "rad/s", "delta_max": "m", "delta_min": "m"}


@pytest.fixture(scope="module")
def md(fmu_path):
    return read_model_description(str(fmu_path))


# ------------------------------------------------------------------ the model description
def test_fmpy_validate_fmu_finds_no_problem(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_fmutool_check_reports_no_error(fmu_path):
    fmutool = Path(sys.executable).parent / "fmutool"
    run = subprocess.run([str(fmutool), "-input", str(fmu_path), "-check"], capture_output=True, text=True,
                         timeout=120)
    log = run.stdout + run.stderr
    assert run.returncode == 0, log  # 7 = the check found the FMU non-compliant
    assert "compliant with FMI-2.0" in log, log
    assert "No semantic error" in log, log
    assert "ERROR" not in log.upper().replace("NO SEMANTIC ERROR", ""), log


def test_model_description_is_complete(md):
    assert md.fmiVersion == "2.0"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    ex = md.defaultExperiment
    assert ex is not None and float(ex.startTime) == 0.0 and float(ex.stopTime) > 0 and float(ex.stepSize) > 0
    units = {u.name: u for u in md.unitDefinitions}
    assert {"m", "rad", "N", "N.m", "rad/s", "m/s", "kg", "kg.m2", "N/m", "s"} <= set(units)
    n = units["N.m"].baseUnit
    assert (n.kg, n.m, n.s) == (1, 2, -2)
    dimensionless = {"init_mode", "z1", "z2", "contact"}
    for v in md.modelVariables:
        assert v.description, f"{v.name} has no description"
        if v.type == "Real":
            assert v.unit in units, f"{v.name}: unit {v.unit!r} not defined"
        else:
            assert v.name in dimensionless
    # every output is an initial unknown (calculated at initialisation)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}


def test_interface_names_units_and_start_values(md):
    by_name = {v.name: v for v in md.modelVariables}
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    assert [(v.name, v.type, v.unit, float(v.start)) for v in inputs] == [
        (f"T{s}{part}", "Real", unit, start) for s in "dg"
        for part, unit, start in (("", "N.m", 400.0), ("_amp", "N.m", 0.0), ("_omega", "rad/s", 0.0),
                                  ("_phase", "rad", 0.0))]
    outputs = {v.name: v for v in md.modelVariables if v.causality == "output"}
    assert set(outputs) == set(OUTPUT_UNITS) | {"contact"}
    for name, unit in OUTPUT_UNITS.items():
        assert (outputs[name].type, outputs[name].unit) == ("Real", unit), name
    assert outputs["contact"].type == "Integer"
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    defaults = Parameters()
    for f in fields(Parameters):
        v = params[f.name]
        assert float(v.start) == float(getattr(defaults, f.name)), f.name
        if f.metadata["unit"] != "1":
            assert v.unit == f.metadata["unit"], f.name
    integrator = {"h_max", "init_mode", "dpsi0"} | {"x0_" + n for n in STATES}
    assert set(params) == {f.name for f in fields(Parameters)} | integrator
    assert float(params["h_max"].start) == H_MAX and params["h_max"].unit == "s"
    assert int(params["init_mode"].start) == 0 and params["dpsi0"].unit == "rad/s"
    assert params["x0_x1"].unit == "m" and params["x0_theta_g_dot"].unit == "rad/s"
    assert by_name["z1"].type == "Integer"


# ---------------------------------------------------------------- agreement with the library
@pytest.mark.parametrize("params, Td, Tg", [
    ({}, 400.0, 400.0),
    ({"km": 4e8, "b": 20e-6, "rho1": 0.0, "er": 10e-6, "omega1": 300.0}, 430.0, 410.0),
])
def test_outputs_equal_library_solve_bit_for_bit(fmu_path, params, Td, Tg):
    """Constant torques: the FMU's outputs are integrate.solve's samples at the same times."""
    host = Host(fmu_path).init(Tdr=0.0, Tgr=0.0, **params)
    times, out = host.run([1e-3] * 60, Td=Td, Tg=Tg)
    contact = host.get_int("contact")
    host.free()
    p = Parameters(Tdr=0.0, Tgr=0.0, **params)
    sol = solve(p, times[-1], t_eval=times, y0=initial_state(p), tq=constant_torques(Td, Tg))
    assert sol.success
    assert np.array_equal(out[:, :16], sol.y)  # bit-identical states
    d, dd = delta(p, times, sol.y)
    col = REAL_OUTPUTS.index
    np.testing.assert_allclose(out[:, col("delta")], d, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(out[:, col("delta_dot")], dd, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out[:, col("Fm")], sol.Fm(), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(out[:, col("omega_d")], p.omega1 + sol["theta_d_dot"], rtol=1e-15)
    np.testing.assert_allclose(out[:, col("omega_g")], p.omega2 + sol["theta_g_dot"], rtol=1e-15)
    assert contact == (1 if d[-1] > p.b else -1 if d[-1] < -p.b else 0)


def _irregular(total_steps: int, rng: np.random.Generator) -> list[float]:
    """Steps that cut each 1 ms interval into 1-4 random pieces (so every 1 ms is hit)."""
    steps = []
    for _ in range(total_steps):
        cuts = np.sort(rng.uniform(0.0, 1e-3, rng.integers(0, 4)))
        parts = np.diff(np.concatenate([[0.0], cuts, [1e-3]]))
        steps += [float(s) for s in parts if s > 1e-9]
    return steps


def test_outputs_do_not_depend_on_the_communication_step(fmu_path):
    n = 60
    ref_t, ref = Host(fmu_path, "h1").init().run([1e-3] * n)
    fine_t, fine = Host(fmu_path, "h2").init().run([2.5e-4] * (4 * n))
    irr_steps = _irregular(n, np.random.default_rng(7))
    irr_t, irr = Host(fmu_path, "h3").init().run(irr_steps)
    scale = np.max(np.abs(ref), axis=0)
    np.testing.assert_allclose(fine_t[3::4], ref_t, rtol=0, atol=1e-15)
    assert np.max(np.abs(fine[3::4] - ref) / scale) < 1e-12
    idx = [int(np.argmin(np.abs(irr_t - t))) for t in ref_t]
    np.testing.assert_allclose(irr_t[idx], ref_t, rtol=0, atol=1e-15)
    assert np.max(np.abs(irr[idx] - ref) / scale) < 1e-12
    # the irregular run also agrees with the library at its own sample times
    p = Parameters()
    sol = solve(p, irr_t[-1], t_eval=irr_t, tq=constant_torques(p.Tdm, p.Tgm))
    assert np.max(np.abs(irr[:, :16] - sol.y) / scale[:16]) < 1e-12


def test_held_inputs_switching_at_the_same_instants_give_the_same_run(fmu_path):
    """Inputs held over 5 ms pieces: the trajectory does not depend on how a piece is cut."""
    rng = np.random.default_rng(3)
    torques = 400.0 + 150.0 * rng.standard_normal((12, 2))
    runs = []
    for k, cut in enumerate((1, 4, 7)):
        host = Host(fmu_path, f"zoh{k}").init()
        rows = []
        for Td, Tg in torques:
            for _ in range(cut):
                assert host.step(5e-3 / cut, Td=Td, Tg=Tg) == 0, host.messages
            rows.append(host.get())
        host.free()
        runs.append(np.array(rows))
    scale = np.max(np.abs(runs[0]), axis=0)
    for other in runs[1:]:
        assert np.max(np.abs(other - runs[0]) / scale) < 1e-11
    assert np.ptp(runs[0][:, REAL_OUTPUTS.index("theta_d_dot")]) > 0  # the inputs did act


# ------------------------------------------------------------------------------ hosts
def test_simulate_fmu_matches_fmu2slave(fmu_path):
    """fmpy's simulate_fmu and a hand-driven FMU2Slave agree; a drive-torque step at 50.5 ms.

    simulate_fmu ends a step at the input event (the FMU handles variable steps) and samples it.
    """
    signal = np.array([(0.0, 400.0, 400.0), (0.0505, 400.0, 400.0), (0.0505, 500.0, 400.0),
                       (0.1, 500.0, 400.0)], dtype=[("time", float), ("Td", float), ("Tg", float)])
    # no logger= here: fmpy keeps it in a process-wide slot that outlives this call
    res = simulate_fmu(str(fmu_path), start_time=0.0, stop_time=0.1, step_size=1e-3, output_interval=1e-3,
                       start_values={"km": 4.5e8}, input=signal, output=REAL_OUTPUTS)
    host = Host(fmu_path, "slave").init(km=4.5e8)
    rows, times = [host.get()], [0.0]
    for h in [1e-3] * 50 + [5e-4] * 2 + [1e-3] * 49:
        assert host.step(h, Td=500.0 if host.t > 0.0505 - 1e-9 else 400.0, Tg=400.0) == 0, host.messages
        rows.append(host.get())
        times.append(host.t)
    host.free()
    rows = np.array(rows)
    got = np.column_stack([res[n] for n in REAL_OUTPUTS])
    assert got.shape == rows.shape
    np.testing.assert_allclose(res["time"], times, rtol=0, atol=1e-12)
    scale = np.max(np.abs(rows), axis=0)
    assert np.max(np.abs(got - rows) / scale) < 1e-9
    k = REAL_OUTPUTS.index("theta_d_dot")
    assert abs(rows[-1, k] - rows[50, k]) > 1e-3  # the step did act
