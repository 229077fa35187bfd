"""Harmonic-part torque inputs, δ extremes outputs and the master's step schedule (real FMU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.master import Master
from cosim.sources import HarmonicTorque
from cosim.torques import connect_torque
from gearbox_fmu import solve
from gearbox_fmu.integrate import grid_step
from gearbox_fmu.parameters import RPM, Parameters

N_PER = 12  # forcing periods per run


def whole_signal_master(fmu_path, p: Parameters, step: float) -> Master:
    m = Master(step=step)
    m.add_fmu("gearbox", fmu_path, params={"omega1": p.omega1, "er": p.er})
    m.add_source("drive", HarmonicTorque(Tm=p.Tdm, Tr=p.Tdr, omega=p.omega1, phi=p.phid))
    m.add_source("load", HarmonicTorque(Tm=p.Tgm, Tr=p.Tgr, omega=p.omega2, phi=p.phig))
    connect_torque(m, "drive.T", "gearbox.Td")
    connect_torque(m, "load.T", "gearbox.Tg")
    m.record("gearbox", ["x1", "theta_1_dot", "delta", "delta_max", "delta_min"])
    return m


@pytest.mark.parametrize("rpm, er", [(500, 0.0), (500, 80e-6), (5000, 0.0)])
def test_whole_signal_is_exact_at_any_communication_step(fmu_path, rpm, er):
    """With the sources' harmonic parts connected, the FMU follows eq. (7) within every step:
    at steps T, T/7 and a three-step schedule it matches the library (eq. 7 torques) to 1e-9."""
    p = Parameters(omega1=rpm * RPM, er=er)
    T = p.T
    ref = solve(p, N_PER * T, t_eval=np.arange(N_PER + 1) * T)
    scale = np.max(np.abs(ref.y), axis=0)
    runs = {"T": (T, None), "T/7": (T / 7, None),
            "schedule": (T, [(4 * T, 4 * T), (8 * T, T), (N_PER * T, T / 64)])}
    for label, (step, schedule) in runs.items():
        with whole_signal_master(fmu_path, p, step) as m:
            ds = m.run(N_PER * T, schedule=schedule)
        k = ds.time.values / T
        on_T = np.abs(k - np.round(k)) < 1e-9
        got = np.column_stack([ds["gearbox.x1"].values[on_T], ds["gearbox.theta_1_dot"].values[on_T]])
        want = ref.y[np.round(k[on_T]).astype(int)][:, [1, 11]]
        err = np.max(np.abs(got - want) / scale[[1, 11]])
        assert err < 1e-9, (label, err)


def test_sampled_signal_is_not_exact(fmu_path):
    """Control: the same sources through ``T`` only (whole=False) at step T/7 miss by far more."""
    p = Parameters()
    T = p.T
    ref = solve(p, N_PER * T, t_eval=np.arange(N_PER + 1) * T)
    with Master(step=T / 7) as m:
        m.add_fmu("gearbox", fmu_path)
        m.add_source("drive", HarmonicTorque(Tm=p.Tdm, Tr=p.Tdr, omega=p.omega1))
        m.add_source("load", HarmonicTorque(Tm=p.Tgm, Tr=p.Tgr, omega=p.omega2))
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        connect_torque(m, "load.T", "gearbox.Tg", whole=False)
        m.record("gearbox", ["x1"])
        ds = m.run(N_PER * T)
    err = abs(ds["gearbox.x1"].values[-1] - ref.y[-1, 1]) / np.max(np.abs(ref.y[:, 1]))
    assert err > 1e-3


def test_delta_extremes_cover_the_step_between_samples(fmu_path):
    """delta_max/delta_min over each communication step equal the extremes of δ sampled 40 times
    per internal step (library, same trajectory), to 1e-6 of the δ range; the step's end values
    alone miss them (the extremes lie between communication points)."""
    p = Parameters(er=80e-6)  # δ crosses b: located crossings inside the steps
    T = p.T
    H = T / 16
    n = 48
    with whole_signal_master(fmu_path, p, H) as m:
        ds = m.run(n * H)
    h = grid_step(p.Tm)
    t = np.arange(int(round(n * H / (h / 40))) + 1) * (h / 40)
    sol = solve(p, n * H, t_eval=t[t <= n * H * (1 + 1e-12)])
    d, _ = sol.mesh()
    rng = np.ptp(d)
    u = sol.t / H
    inside = [(u >= j - 1e-9) & (u <= j + 1 + 1e-9) for j in range(n)]  # both ends included
    dmax = np.array([d[m].max() for m in inside])
    dmin = np.array([d[m].min() for m in inside])
    fmax, fmin = ds["gearbox.delta_max"].values[1:], ds["gearbox.delta_min"].values[1:]
    # the cubic Hermite extremes (error O(h⁴)) against the dense samples
    err = max(np.max(np.abs(fmax - dmax)), np.max(np.abs(fmin - dmin))) / rng
    assert err < 1e-6, err
    ends = ds["gearbox.delta"].values
    assert np.max(fmax - np.maximum(ends[:-1], ends[1:])) > 0.05 * rng
    assert fmin.min() < p.b < fmax.max()  # separations and contact: crossings inside the steps
    # the library's own extremes over [t_transient, t_end] agree
    assert sol.delta_max == pytest.approx(fmax.max(), rel=1e-12)
    assert sol.delta_min == pytest.approx(fmin.min(), rel=1e-12)


def test_schedule_times_and_errors(fmu_path):
    p = Parameters()
    T = p.T
    with whole_signal_master(fmu_path, p, T) as m:
        ds = m.run(3 * T, schedule=[(T, T), (2 * T, T / 4), (3 * T, T / 2)])
        assert np.allclose(np.diff(ds.time.values) / T, [1] + [0.25] * 4 + [0.5] * 2, rtol=1e-12)
        assert ds.time.values[-1] == 3 * T
        with pytest.raises(ValueError, match="whole number of steps"):
            m.run(2 * T, schedule=[(T, T / 2.5), (2 * T, T)])
        with pytest.raises(ValueError, match="not at the stop time"):
            m.run(3 * T, schedule=[(T, T)])
        with pytest.raises(ValueError, match="after"):
            m.run(2 * T, schedule=[(T, T), (T, T)])
        with pytest.raises(ValueError, match="empty"):
            m.run(T, schedule=[])
        with pytest.raises(ValueError, match="communication step"):
            m.run(T, schedule=[(T, -1.0)])
    assert math.isfinite(float(ds["gearbox.delta_max"].values[-1]))


def test_fmpy_simulate_fmu_with_harmonic_start_values(fmu_path):
    """No source at all: eq. (7) through the inputs' start values in fmpy.simulate_fmu, sampled once
    per period, equals the library."""
    from fmpy import simulate_fmu

    p = Parameters()
    w = p.omega1
    r = simulate_fmu(str(fmu_path), stop_time=N_PER * p.T, output_interval=p.T,
                     start_values={"Td_amp": p.Tdr, "Td_omega": w, "Tg_amp": p.Tgr, "Tg_omega": p.omega2},
                     output=["x1", "theta_1_dot"])
    ref = solve(p, N_PER * p.T, t_eval=np.arange(N_PER + 1) * p.T)
    assert len(r) == N_PER + 1
    for name in ("x1", "theta_1_dot"):
        assert np.max(np.abs(r[name] - ref[name])) <= 1e-12 * np.max(np.abs(ref[name])), name
