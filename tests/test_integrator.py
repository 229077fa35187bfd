"""The RK4 integrator: fourth order through impacts, an independent reference, sampling.

Run ``pytest -s`` to see the observed orders.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gearbox_fmu import H_MAX, model, solve
from gearbox_fmu.integrate import grid_step
from gearbox_fmu.parameters import RPM, Parameters
from gearbox_fmu.stepper import Stepper

CASES = {
    # label: (parameters, horizon in forcing periods T, impacts expected)
    "500 r/min": (Parameters(omega1=500 * RPM), 1, False),
    "500 r/min, er = 80 um": (Parameters(omega1=500 * RPM, er=80e-6), 1, True),
    "5000 r/min": (Parameters(omega1=5000 * RPM), 5, True),
}


def _scale(p: Parameters, t_end: float) -> np.ndarray:
    """Size of each state component along the trajectory (to weigh the errors)."""
    return np.abs(solve(p, t_end, dt=p.Tm / 8).y).max(axis=0)


@pytest.mark.parametrize("case", list(CASES))
def test_fourth_order_through_impacts(case: str) -> None:
    p, n_periods, impacts = CASES[case]
    t_end = n_periods * p.T
    n0 = math.ceil(p.Tm / H_MAX)  # the default step, then halved three times
    runs = [solve(p, t_end, h_max=p.Tm / (n0 * 2**k), t_eval=np.array([t_end])) for k in range(4)]
    hs = [r.h for r in runs]
    assert all(r.success for r in runs)
    assert hs[0] <= H_MAX and np.allclose(np.array(hs[:-1]) / np.array(hs[1:]), 2.0, rtol=1e-12)
    # the Poincaré point at t = n T (also the final state)
    Y = np.array([r.yP[-1] for r in runs])
    assert runs[0].tP[-1] == pytest.approx(t_end, rel=1e-12)
    np.testing.assert_array_equal(Y[-1], runs[-1].y[-1])
    scale = _scale(p, t_end)
    errs = np.array([np.max(np.abs(Y[k] - Y[k + 1]) / scale) for k in range(3)])
    orders = np.log2(errs[:-1] / errs[1:])
    crossings = [r.n_crossings for r in runs]
    print(f"\n{case}: h = {', '.join(f'{h:.3e}' for h in hs)} s; crossings {crossings}; "
          f"differences {', '.join(f'{e:.2e}' for e in errs)}; observed order "
          f"{', '.join(f'{o:.2f}' for o in orders)}")
    assert np.all(orders > 3.0), orders
    assert errs[0] < 1e-4  # the default step is already accurate
    assert len(set(crossings)) == 1  # the same impacts at every step size
    if impacts:
        assert crossings[0] > 0
        d, _ = solve(p, t_end, dt=p.Tm / 32).mesh()
        assert d.max() > p.b and d.min() < p.b  # the motion leaves the contact and returns
    else:
        assert crossings[0] == 0


def test_agrees_with_an_independent_adaptive_solver() -> None:
    """DOP853 at tight tolerance on the library's right-hand side, through impacts at 5000 r/min."""
    p = Parameters(omega1=5000 * RPM)
    t_end = p.T
    y0 = model.initial_state(p)
    tq = model.harmonic_torques(p)
    ref = solve_ivp(lambda t, y: model.derivative(p, t, y, tq), (0.0, t_end), y0, method="DOP853",
                    rtol=1e-12, atol=1e-15 * np.maximum(np.abs(y0), 1e-3))
    assert ref.success
    sol = solve(p, t_end, h_max=p.Tm / 240, t_eval=np.array([t_end]))
    assert sol.n_crossings > 0
    scale = _scale(p, t_end)
    err = np.max(np.abs(sol.y[-1] - ref.y[:, -1]) / scale)
    print(f"\nRK4 (h = {sol.h:.3e} s) vs DOP853: max relative difference {err:.2e}")
    assert err < 1e-8


def test_sampling_does_not_change_the_trajectory() -> None:
    p = Parameters(omega1=5000 * RPM)
    t_end = 2 * p.T
    a = solve(p, t_end, t_eval=np.array([t_end]))
    rng = np.random.default_rng(3)
    b = solve(p, t_end, t_eval=np.sort(np.append(rng.uniform(0, t_end, 357), t_end)))
    np.testing.assert_array_equal(a.y[-1], b.y[-1])
    np.testing.assert_array_equal(a.yP, b.yP)
    # a sample between grid points is a sub-step from the preceding grid point: 4th-order accurate
    c = solve(p, t_end, t_eval=b.t, h_max=a.h / 8)
    assert np.max(np.abs(b.y - c.y) / _scale(p, t_end)) < 1e-4


def test_runs_of_grid_steps_equal_steps_taken_one_by_one() -> None:
    """The compiled runs keep state and stages in registers between steps: bit for bit the
    steps one at a time (through the crossings of δ = ±b too), as the FMU and solve take them."""
    from gearbox_fmu import integrate as K
    from gearbox_fmu.forcing import forcing_table

    p = Parameters(omega1=650.0, Tdr=900.0)
    pk, tq = model.pack(p), model.harmonic_torques(p)
    h = grid_step(p.Tm, 1e-4)
    n = int(round(0.06 / h))
    y0 = model.initial_state(p)
    w, tab = K.work(), forcing_table(pk, tq, h)
    sa, ca = K._prepare(pk, tq, w)
    y, out, crossings = y0.copy(), np.empty(16), 0
    for k in range(n):
        crossings += K._step(k * h, y, h, (k + 1) * h, pk, tq, sa, ca, out, w, True, k, k + 1, tab)
        y[:] = out
    sol = solve(p, n * h, t_eval=np.array([n * h]), h_max=1e-4)
    assert crossings > 100  # impacts: the runs are cut at many crossings
    assert sol.n_crossings == crossings
    np.testing.assert_array_equal(sol.y[-1], y)


def test_poincare_samples_every_period() -> None:
    p = Parameters(z1=20, z2=30, omega1=3000 * RPM)
    sol = solve(p, 4.5 * p.T, t_transient=1.2 * p.T, dt=p.T / 5)
    np.testing.assert_allclose(sol.tP, [2 * p.T, 3 * p.T, 4 * p.T], rtol=1e-12)
    assert sol.t[0] == pytest.approx(1.2 * p.T)
    # the grid holds a whole number of steps per mesh period, so per forcing period too
    assert p.Tm / sol.h == pytest.approx(round(p.Tm / sol.h), abs=1e-9)
    k = np.argmin(np.abs(sol.t - 3 * p.T))
    assert sol.t[k] == pytest.approx(3 * p.T, rel=1e-12)
    np.testing.assert_allclose(sol.y[k], sol.yP[1], rtol=1e-12, atol=0)


def test_stepper_cut_into_chunks_equals_one_solve() -> None:
    """Constant inputs: the trajectory does not depend on how time is cut into steps."""
    p = Parameters(omega1=5000 * RPM)
    Td, Tg = 500.0, 420.0
    tq = model.constant_torques(Td, Tg)
    y0 = model.initial_state(p)
    h = grid_step(p.Tm)
    rng = np.random.default_rng(11)
    times = np.cumsum(rng.uniform(0.1, 3.0, 60) * p.Tm / 7)
    st = Stepper(model.pack(p), h, 0.0, y0)
    Y = []
    for t in times:
        assert st.advance(t, tq) == 0
        Y.append(st.y.copy())
    ref = solve(p, times[-1], y0=y0, t_eval=times, tq=tq)
    np.testing.assert_allclose(np.array(Y), ref.y, rtol=1e-12, atol=1e-18)
    assert ref.n_crossings > 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"t_end": 0.0}, "t_end"), ({"t_end": math.inf}, "t_end"), ({"t_end": 0.1, "h_max": -1e-5}, "h_max"),
    ({"t_end": 0.1, "y0": np.zeros(15)}, "y0"), ({"t_end": 0.1, "y0": np.full(16, np.nan)}, "y0"),
    ({"t_end": 0.1, "t_transient": 0.2}, "t_transient"),
    ({"t_end": 0.1, "t_eval": np.array([0.2])}, "t_eval"),
])
def test_bad_requests_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        solve(Parameters(), **kwargs)


def test_divergence_is_reported() -> None:
    """A state far beyond the physical range ends the run with a failed status, not garbage."""
    p = Parameters()
    y0 = model.initial_state(p)
    y0[9] = 5e3  # 5 km/s lateral speed
    assert not solve(p, 0.01, y0=y0).success


def test_forcing_table_equals_the_time_terms_on_the_grid() -> None:
    """The grid table holds sin of both torque phases, e and ė at j h and (j + ½) h, periodic
    in P steps: at grid points k h far from 0 it matches eq. (7)'s terms computed there."""
    from gearbox_fmu.forcing import forcing_table
    from gearbox_fmu.model import _forcing

    p = Parameters(omega1=300.0, er=30e-6, phim=0.3, phid=0.2, phig=-0.4)
    pk, tq = model.pack(p), model.harmonic_torques(p)
    h = grid_step(p.Tm)
    tab = forcing_table(pk, tq, h)
    P = tab.shape[1]
    assert P == round(p.T / h)  # one forcing period (z1 = z2)
    for k in (0, 1, 7, P - 1, P, 12345, 987654):
        for kind in (0, 1):
            t = (k + 0.5 * kind) * h
            Td, Tg, e, de = _forcing(t, pk, tq)
            row = tab[kind, k % P]
            assert abs(tq[0] + tq[1] * row[0] - Td) <= 1e-9 * abs(tq[1])
            assert abs(tq[4] + tq[5] * row[1] - Tg) <= 1e-9 * abs(tq[5])
            assert abs(row[2] - e) <= 1e-9 * p.er and abs(row[3] - de) <= 1e-9 * p.er * p.z1 * p.omega1
    odd = tq.copy()
    odd[2] = p.omega1 * math.sqrt(2)  # a drive frequency with no common period on the grid
    assert forcing_table(pk, odd, h).shape[1] == 0
    assert forcing_table(pk, tq, h * 1.0001).shape[1] == 0  # a step that does not divide Tm
    # with or without the table: the same trajectory to rounding (30 periods, 500 r/min regime)
    from gearbox_fmu.integrate import work
    from gearbox_fmu.runs import sample

    n = 30 * P
    ends = []
    for table in (tab, np.zeros((2, 0, 4))):
        y = model.initial_state(p)
        _, status = sample(0.0, y, h, n, np.empty(0), pk, tq, np.empty((0, 16)), work(), table)
        assert status == 0
        ends.append(y)
    scale = np.abs(ends[1]) + 1e-9
    assert np.max(np.abs(ends[0] - ends[1]) / scale) < 1e-8


def test_stepper_stops_rebuilding_tables_for_a_driver_that_keeps_changing_frequency() -> None:
    """A torque frequency that changes at every step: after 8 tables the stepper computes the
    terms (no table per step); the trajectory stays the one of the computed terms to rounding."""
    p = Parameters()
    h = grid_step(p.Tm)
    st = Stepper(model.pack(p), h, 0.0, model.initial_state(p))
    for k in range(12):  # harmonics m ω1 of the drive speed: each has a table on the grid
        tq = [400.0, 300.0, p.omega1 * (k + 1), 0.0, 400.0, 0.0, 0.0, 0.0]
        assert st.advance((k + 1) * 10 * h, tq) == 0
        assert (st._tab.shape[1] > 0) == (k < 8), k
    state = st.get_state()
    st2 = Stepper(model.pack(p), h, 0.0, model.initial_state(p))
    st2.set_state(state)
    assert st2.advance(st.t + 10 * h, tq) == 0 and st2._tab.shape[1] == 0  # restored: still none
