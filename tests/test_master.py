"""The co-simulation master on the real gearbox FMU (fmpy) with in-process sources."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.master import CosimError, Master, load, save
from cosim.sources import GeneratorLoad, HarmonicTorque, WindTorque
from cosim.torques import connect_torque, harmonic_inputs

W1 = 500.0 * 2 * math.pi / 60  # rad/s
T_FORCING = 2 * math.pi / W1  # s (z1 = z2)


def harmonic_master(fmu_path, step=1e-4, order="gauss-seidel", inputs="midpoint", **gb) -> Master:
    m = Master(step=step, order=order, inputs=inputs)
    m.add_fmu("gearbox", fmu_path, params={"omega1": W1, **gb})
    m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=300.0, omega=W1))
    m.add_source("load", HarmonicTorque(Tm=400.0, Tr=300.0, omega=W1))
    connect_torque(m, "drive.T", "gearbox.Td", whole=False)
    connect_torque(m, "load.T", "gearbox.Tg", whole=False)
    return m


def generator_master(fmu_path, step, order, inputs="hold", Tdm=450.0, k=300.0) -> Master:
    m = Master(step=step, order=order, inputs=inputs)
    m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdm": Tdm, "Tdr": 0.0, "Tgr": 0.0})
    m.add_source("drive", HarmonicTorque(Tm=Tdm, Tr=0.0, omega=W1))
    m.add_source("gen", GeneratorLoad(law=2, Tgm=400.0, k=k, omega_sync=W1, omega2=W1))
    connect_torque(m, "drive.T", "gearbox.Td", whole=False)
    connect_torque(m, "gen.Tg", "gearbox.Tg", whole=False)
    m.connect("gearbox.omega_g", "gen.omega_g")
    return m


# ------------------------------------------------------------------------ errors
def test_errors_before_the_run(fmu_path):
    with pytest.raises(ValueError, match="step"):
        Master(step=0.0)
    with pytest.raises(ValueError, match="step"):
        Master(step=-1e-4)
    with pytest.raises(ValueError, match="order"):
        Master(order="newton")
    with harmonic_master(fmu_path) as m:
        with pytest.raises(KeyError, match="nope"):
            connect_torque(m, "nope.T", "gearbox.Td", whole=False)
        with pytest.raises(KeyError, match="nope"):
            m.connect("nope.T", "gearbox.Td")
        with pytest.raises(KeyError, match="Tq"):
            m.connect("drive.Tq", "gearbox.Td")
        with pytest.raises(ValueError, match="gearbox.Td.*already"):
            m.connect("load.T", "gearbox.Td")  # an input connected twice
        with pytest.raises(ValueError, match="not an input"):
            m.connect("drive.T", "gearbox.delta")  # output to output
        with pytest.raises(ValueError, match="not an output"):
            m.connect("gearbox.Td", "drive.T")
        with pytest.raises(ValueError, match="after the start"):
            m.run(0.0)
        with pytest.raises(ValueError, match="after the start"):
            m.run(-1.0)
        with pytest.raises(KeyError, match="no parameter 'omega9'"):
            m.reset(params={"gearbox": {"omega9": 1.0}})
        with pytest.raises(KeyError, match="unknown component 'gear'"):
            m.record("gear", ["delta"])
    with pytest.raises(KeyError, match="no parameter 'bogus'"):
        Master().add_fmu("gearbox", fmu_path, params={"bogus": 1.0})


def test_unconnected_input_is_an_error_unless_declared(fmu_path):
    with Master(step=1e-4) as m:
        m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdr": 0.0, "Tgr": 0.0})
        m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=0.0, omega=W1))
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        with pytest.raises(ValueError, match="'gearbox.Tg' is not connected"):
            m.run(0.01)
        m.set_input("gearbox.Tg", 400.0)
        with pytest.raises(ValueError, match="already"):
            m.leave_unconnected("gearbox.Tg")
        with pytest.raises(ValueError, match="'gearbox.Tg_amp' is not connected"):
            m.run(0.01)
        for ref in harmonic_inputs("gearbox.Tg"):
            m.leave_unconnected(ref)
        ds = m.run(0.01)
        assert np.all(ds["gearbox.Fm"].values > 0)
    with Master(step=1e-4) as m:  # declared free: keeps its start value
        m.add_fmu("gearbox", fmu_path, params={"omega1": W1})
        m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=0.0, omega=W1))
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        for ref in ["gearbox.Tg", *harmonic_inputs("gearbox.Tg")]:
            m.leave_unconnected(ref)
        assert m.run(0.005).sizes["time"] == 51


def test_fmu_failure_names_component_time_and_message(fmu_path):
    with Master(step=1e-4) as m:
        m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdr": 0.0, "Tgr": 0.0})
        m.add_source("drive", HarmonicTorque(Tm=4e9, Tr=0.0, omega=W1))  # absurd torque: diverges
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        m.set_input("gearbox.Tg", 400.0)
        for ref in harmonic_inputs("gearbox.Tg"):
            m.leave_unconnected(ref)
        with pytest.raises(CosimError) as err:
            m.run(0.05)
    e = err.value
    assert e.component == "gearbox"
    assert 0.0 <= e.t < 0.05
    assert "fmi2DoStep" in str(e) and "Discard" in str(e)
    assert "diverged" in e.message  # the FMU's own logged message


def whole_master(fmu_path, Tm=400.0, step=1e-4) -> Master:
    """The gearbox with constant inputs: the torque sources hand it their whole signals."""
    m = Master(step=step)
    m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdr": 300.0})
    m.add_source("drive", HarmonicTorque(Tm=Tm, Tr=300.0, omega=W1))
    m.add_source("load", HarmonicTorque(Tm=400.0, Tr=0.0, omega=W1))
    connect_torque(m, "drive.T", "gearbox.Td")
    connect_torque(m, "load.T", "gearbox.Tg")
    m.record("gearbox", ["delta", "Fm", "x1", "theta_1", "delta_max", "contact"])
    return m


def test_compiled_steps_record_what_the_python_loop_records(fmu_path):
    """With constant inputs and only the recorder watching, steps 1.. run in compiled code
    (cosim.fast_steps); a second observer (the progress bar's check) keeps them in Python."""
    schedule = [(0.01, 1e-3), (0.03, 1e-4)]
    with whole_master(fmu_path) as m:
        fast = m.run(0.03, progress=False, schedule=schedule)
        assert m.last_loop_stats["compiled_steps"] == m.last_loop_stats["steps"] - 1 == 209
        slow = m.run(0.03, progress=None, schedule=schedule)
        assert m.last_loop_stats["compiled_steps"] == 0
    assert set(fast.data_vars) == set(slow.data_vars)
    for v in fast.data_vars:
        assert fast[v].dtype == slow[v].dtype
        assert np.array_equal(fast[v].values, slow[v].values), v
    assert np.ptp(fast["gearbox.delta"].values) > 0 and fast["gearbox.contact"].values.any()
    with harmonic_master(fmu_path) as m:  # tabled inputs that move: the Python loop
        m.record("gearbox", ["delta"])
        m.run(0.002, progress=False)
        assert m.last_loop_stats["compiled_steps"] == 0


def test_compiled_steps_fail_as_the_python_loop_fails(fmu_path):
    errors = []
    for progress in (False, None):
        with whole_master(fmu_path, Tm=1e6) as m:  # absurd torque: diverges after a few steps
            with pytest.raises(CosimError) as err:
                m.run(0.05, progress=progress)
        errors.append(err.value)
    fast, slow = errors
    assert "fmi2DoStep" in str(fast) and "Discard" in str(fast) and "diverged" in fast.message
    assert 0.0 < fast.t < 0.05  # a step after the first: in compiled code
    assert (str(fast), fast.t, fast.component) == (str(slow), slow.t, slow.component)


# ------------------------------------------------------------------------ results
def test_dataset_names_units_attrs_and_netcdf_roundtrip(fmu_path, tmp_path):
    with harmonic_master(fmu_path) as m:
        m.record("gearbox", ["delta", "Fm", "contact"])
        m.record("drive")
        ds = m.run(0.01)
    assert set(ds.data_vars) == {"gearbox.delta", "gearbox.Fm", "gearbox.contact"} | {
        f"drive.{n}" for n in ("T", "T_mean", "T_amp", "T_omega", "T_phase")}
    assert ds.sizes["time"] == 101 and ds["time"].values[-1] == pytest.approx(0.01)
    assert ds["gearbox.delta"].attrs["units"] == "m"
    assert ds["gearbox.Fm"].attrs["units"] == "N" and "mesh force" in ds["gearbox.Fm"].attrs["description"]
    assert ds["gearbox.contact"].dtype == np.int32
    assert ds.attrs["order"] == "gauss-seidel" and ds.attrs["step"] == 1e-4
    assert ds.attrs["param.gearbox.omega1"] == pytest.approx(W1)
    assert ds.attrs["param.drive.Tr"] == 300.0
    with open(Path(__file__).resolve().parent.parent / "pyproject.toml", "rb") as f:
        assert ds.attrs["version"] == tomllib.load(f)["project"]["version"]  # the installed project's
    # the drive source's recorded values are the law at the communication points
    assert np.allclose(ds["drive.T"].values, 400 + 300 * np.sin(W1 * ds["time"].values), rtol=0, atol=1e-9)
    path = save(ds, tmp_path / "r.nc")
    back = load(path)
    assert np.array_equal(back["gearbox.delta"].values, ds["gearbox.delta"].values)
    assert back["gearbox.Fm"].attrs["units"] == "N" and back.attrs["order"] == "gauss-seidel"


def test_rerun_and_reset(fmu_path):
    with harmonic_master(fmu_path) as m:
        m.record("gearbox", ["delta"])
        a = m.run(0.02)["gearbox.delta"].values
        b = m.run(0.02)["gearbox.delta"].values  # fmi2Reset between runs: same result
        assert np.array_equal(a, b)
        m.reset(params={"gearbox": {"omega1": 60.0}, "drive": {"omega": 60.0}, "load": {"omega": 60.0}})
        c = m.run(0.02)["gearbox.delta"].values
    with Master(step=1e-4) as f:  # a fresh master with the same parameters gives the same
        f.add_fmu("gearbox", fmu_path, params={"omega1": 60.0})
        f.add_source("drive", HarmonicTorque(Tm=400.0, Tr=300.0, omega=60.0))
        f.add_source("load", HarmonicTorque(Tm=400.0, Tr=300.0, omega=60.0))
        connect_torque(f, "drive.T", "gearbox.Td", whole=False)
        connect_torque(f, "load.T", "gearbox.Tg", whole=False)
        f.record("gearbox", ["delta"])
        d = f.run(0.02)["gearbox.delta"].values
    assert not np.allclose(a, c)
    assert np.array_equal(c, d)


def test_reruns_share_one_resolved_loop_and_match_a_fresh_master(fmu_path):
    """A master resolves its step loop once for runs of the same wiring (a map's many short
    runs): its extrapolation weights, rescaled within a run at a step change, start each run as
    resolved, so every rerun equals a fresh master's run; a changed wiring resolves anew, and a
    constant input's new value is taken."""
    sched = [(0.01, 1e-4), (0.0102, 2e-4)]  # the last step doubles: the run ends rescaled

    def run(m, name="gearbox.delta"):
        return m.run(sched[-1][0], schedule=sched, as_dataset=False)[name].copy()

    with generator_master(fmu_path, 1e-4, "gauss-seidel", inputs="midpoint") as m, \
            generator_master(fmu_path, 1e-4, "gauss-seidel", inputs="midpoint") as fresh:
        m.record("gearbox", ["delta"])
        fresh.record("gearbox", ["delta"])
        a = run(m)
        loop = m._loop[1]
        assert any(s.extrapolate for s in loop.slots.values())
        assert np.array_equal(run(m), a) and m._loop[1] is loop
        assert np.array_equal(run(fresh), a)
        m.record("gearbox", ["x1"])  # another recorded variable: a new layout
        assert np.array_equal(run(m), a) and m._loop[1] is not loop

    def held(tg):  # the load torque a constant input
        m = Master(step=1e-4)
        m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdr": 0.0, "Tgr": 0.0})
        m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=0.0, omega=W1))
        connect_torque(m, "drive.T", "gearbox.Td")
        m.set_input("gearbox.Tg", tg)
        for ref in harmonic_inputs("gearbox.Tg"):
            m.leave_unconnected(ref)
        m.record("gearbox", ["delta", "Tg"])  # (a constant input is recorded as its value)
        return m

    with held(350.0) as m, held(420.0) as fresh:
        first = run(m)
        loop = m._loop[1]
        m.set_input("gearbox.Tg", 420.0)
        again = run(m)
        assert m._loop[1] is loop and not np.allclose(again, first)
        assert np.array_equal(again, run(fresh))
        assert np.all(run(m, "gearbox.Tg") == 420.0)


# ------------------------------------------------------------------------ orders
def test_jacobi_and_gauss_seidel_converge_to_each_other(fmu_path):
    """With a feedback loop (generator on omega_g) the two orders differ by O(H)."""
    diffs = []
    for step in (4e-4, 2e-4, 1e-4):
        runs = {}
        for order in ("jacobi", "gauss-seidel"):
            with generator_master(fmu_path, step, order) as m:
                m.record("gearbox", ["omega_g", "delta"])
                ds = m.run(0.04)
            runs[order] = ds.sel(time=np.arange(1, 9) * 0.005, method="nearest")
        d = max(
            float(np.max(np.abs(runs["jacobi"][v].values - runs["gauss-seidel"][v].values)))
            / float(np.max(np.abs(runs["gauss-seidel"][v].values)))
            for v in ("gearbox.omega_g", "gearbox.delta")
        )
        diffs.append(d)
    assert diffs[0] > 0
    assert diffs[1] < 0.7 * diffs[0] and diffs[2] < 0.7 * diffs[1], diffs


SCHEDULE = [(0.002, 1e-4), (0.004, 2e-4), (0.005, 5e-5), (0.006, 5e-5)]  # s: steps that change


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("inputs", ["hold", "midpoint"])
def test_held_inputs_follow_the_estimation_rules(fmu_path, order, inputs):
    """Every recorded input against the rule of cosim.algorithm, from the recorded outputs.

    With r_k = H_k / H_{k-1}: an FMU input fed by a source that steps after it holds y_k
    ("hold") or y_k + r_k (y_k - y_{k-1}) / 2 ("midpoint": the estimate at t_k + H_k/2); a source
    input fed by an FMU that stepped before it (Gauss-Seidel) takes y_{k+1}, else y_k ("hold") or
    y_k + r_k (y_k - y_{k-1}) (its estimate at t_{k+1}); a tabled source reaches the FMU at the
    step's midpoint ("midpoint"), at t_{k+1} (Gauss-Seidel hold) or t_k (Jacobi hold)."""
    with generator_master(fmu_path, 1e-4, order, inputs=inputs) as m:
        m.record("gearbox", ["Td", "Tg", "omega_g"])
        m.record("gen", ["Tg", "omega_g"])
        m.reset(params={"drive": {"Tr": 60.0}})
        r = m.run(SCHEDULE[-1][0], schedule=SCHEDULE, as_dataset=False)
    t = r["time"]
    H = np.diff(t)
    assert H[19] == pytest.approx(1e-4) and H[20] == pytest.approx(2e-4) and H[30] == pytest.approx(5e-5)
    k = np.arange(len(H))
    ratio = np.r_[1.0, H[1:] / H[:-1]]

    def extrapolated(y, c):  # y_k + c r_k (y_k - y_{k-1}), y_{-1} = y_0
        prev = np.r_[y[0], y[:-2]]
        return y[:-1] + c * ratio * (y[:-1] - prev)

    gen_Tg, og = r["gen.Tg"], r["gearbox.omega_g"]
    mid = inputs == "midpoint"
    want_Tg = extrapolated(gen_Tg, 0.5) if mid else gen_Tg[:-1]
    if order == "gauss-seidel":
        want_og = og[1:]
    else:
        want_og = extrapolated(og, 1.0) if mid else og[:-1]
    law = (lambda s: 450.0 + 60.0 * np.sin(W1 * s))
    tk = t[:-1] + 0.5 * H if mid else (t[1:] if order == "gauss-seidel" else t[:-1])
    np.testing.assert_allclose(r["gearbox.Tg"][k + 1], want_Tg, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(r["gen.omega_g"][k + 1], want_og, rtol=1e-13)
    np.testing.assert_allclose(r["gearbox.Td"][k + 1], law(tk), rtol=0, atol=1e-9)
    # at t_0 every recorded input is its source's initial value
    assert (r["gearbox.Tg"][0], r["gen.omega_g"][0]) == (gen_Tg[0], og[0])
    assert np.ptp(gen_Tg) > 1.0  # the generator torque does change (the rules are tested)


def test_gauss_seidel_order_is_topological_with_loops_broken_in_declared_order(fmu_path):
    with generator_master(fmu_path, 1e-4, "gauss-seidel") as m:
        assert m.topological_order() == ["drive", "gearbox", "gen"]


def test_same_seed_same_run_other_seed_other_run(fmu_path):
    def run(seed):
        with Master(step=2e-4) as m:
            m.add_fmu("gearbox", fmu_path, params={"omega1": W1, "Tdr": 0.0, "Tgr": 0.0})
            m.add_source("wind", WindTorque(seed=seed, omega1=W1, duration=20.0))
            m.add_source("gen", GeneratorLoad(law=2, omega2=W1, omega_sync=W1))
            connect_torque(m, "wind.T", "gearbox.Td", whole=False)
            m.leave_unconnected("wind.omega_d")
            connect_torque(m, "gen.Tg", "gearbox.Tg", whole=False)
            m.connect("gearbox.omega_g", "gen.omega_g")
            m.record("gearbox", ["omega_g"])
            m.record("wind", ["T"])
            return m.run(0.4)

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a["gearbox.omega_g"].values, b["gearbox.omega_g"].values)
    assert np.array_equal(a["wind.T"].values, b["wind.T"].values)
    assert not np.allclose(a["wind.T"].values, c["wind.T"].values, rtol=1e-3)


def test_generator_slip_law_sets_the_mean_speed(fmu_path):
    """Mean-torque balance: Tdm rb2/rb1 = Tgm + k (omega - omega_sync) at the steady output speed."""
    Tdm, Tgm, k = 450.0, 400.0, 300.0
    with generator_master(fmu_path, 1e-4, "gauss-seidel", inputs="midpoint", Tdm=Tdm, k=k) as m:
        m.record("gearbox", ["omega_g"])
        ds = m.run(0.3)
        rb1, rb2 = m.parameters("gearbox")["rb1"], m.parameters("gearbox")["rb2"]
    expected = W1 + (Tdm * rb2 / rb1 - Tgm) / k
    settled = ds["gearbox.omega_g"].sel(time=slice(0.15, 0.3)).values
    # a periodic steady state satisfies it exactly; the window still holds some of the transient
    assert abs(settled.mean() - expected) < 0.01 * abs(expected - W1), (settled.mean(), expected)


# ------------------------------------------------------------------------ accuracy
def test_accuracy_order_hold_first_midpoint_second(fmu_path):
    """Poincaré-point error against the continuous library solution (cosim.accuracy)."""
    from cosim.accuracy import Case, accuracy_table

    case = {500: Case(500.0, 0.48, 0.24)}  # a shorter window than the benchmark's: 2T..4T
    rows = accuracy_table(
        rpms=(500,), n_per_T=(600, 1200), modes=("hold", "midpoint"), fmu=fmu_path, cases=case
    )
    by = {(r.inputs, r.n_per_T): r for r in rows}
    assert 0.7 < by["hold", 1200].observed_order < 1.4
    assert 1.7 < by["midpoint", 1200].observed_order < 2.3
    assert by["midpoint", 1200].error < 1e-3  # the default step H = 1e-4 s = T/1200 at 500 r/min
    assert by["midpoint", 1200].error < 0.3 * by["hold", 1200].error


@pytest.mark.parametrize("bad", [{"delta": 1.0}, {"contact": 1}])  # an output, Real or Integer
def test_batched_set_names_the_refused_variable(fmu_path, bad):
    """FMUHost.set batches the Reals and the Integers; a batch the FMU refuses is set again one
    by one, so the error names the variable, and the others keep their values."""
    from cosim.fmu_host import FMUHost

    host = FMUHost(fmu_path, "gearbox")
    try:
        host.setup(0.0)
        with pytest.raises(CosimError, match=f"setting {next(iter(bad))}="):
            host.set(0.0, omega1=300.0, Tdr=250.0, z1=21, init_mode=0, **bad)
        host.check(host.enter_initialization(), "fmi2EnterInitializationMode", 0.0)
        assert host.get(["omega1", "Tdr"]) == [300.0, 250.0]
        assert host.get_int("z1") == 21
    finally:
        host.close()
