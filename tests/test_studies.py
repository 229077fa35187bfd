"""Studies and the sweep engine on the real FMU: continuation passes state, parallel = serial."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.free_rotation import continue_state
from cosim.studies import FMURunner, LibraryRunner, Settings, point_params
from cosim.sweep import sweep
from cosim.sweep_spec import chunks
from gearbox_fmu.parameters import Parameters

TINY = Settings(
    t_transient=0.1,
    t_transient_cont=0.03,
    n_poincare=6,
    n_window=2,
    samples_per_T=160,
    steps_per_T=32,
    lle_periods=0,
)


def test_chunks_cover_the_range_in_visiting_order():
    v = np.arange(10.0)
    up, down = chunks(v, 3, "up"), chunks(v, 3, "down")
    assert np.array_equal(np.concatenate(up), v)
    assert np.array_equal(np.concatenate(down), v[::-1])
    assert len(up) == 3 and all(np.all(np.diff(c) > 0) for c in up)
    with pytest.raises(ValueError):
        chunks(v, 2, "sideways")


def test_chunks_balance_a_cost():
    """With a cost, contiguous pieces carry about equal cost (cost ∝ 1/v: the low end is dear)."""
    v = np.linspace(50.0, 900.0, 851)
    for branch in ("up", "down"):
        for n in (2, 3, 8):
            parts = chunks(v, n, branch, cost=lambda x: 1.0 / x)
            assert np.array_equal(np.concatenate(parts), v if branch == "up" else v[::-1])
            loads = np.array([np.sum(1.0 / c) for c in parts])
            assert len(parts) == n and loads.max() / loads.mean() < 1.02, loads
    even = chunks(v, 2, "up")
    assert np.sum(1.0 / even[0]) > 2 * np.sum(1.0 / even[1])  # equal counts: unbalanced
    assert [len(c) for c in chunks(np.arange(3.0), 3, "up", cost=lambda x: 10.0**x)] == [1, 1, 1]
    with pytest.raises(ValueError, match="cost"):
        chunks(v, 2, "up", cost=lambda x: -1.0)


def test_bad_input_is_refused(fmu_path):
    with pytest.raises(KeyError, match="control"):
        sweep("speed", [1.0, 2.0], st=TINY, workers=1, fmu=fmu_path, progress=False)
    with pytest.raises(ValueError, match="omega1"):
        sweep("omega1", [-5.0, 100.0], st=TINY, workers=1, fmu=fmu_path, progress=False)
    with pytest.raises(ValueError):
        Settings(n_poincare=4, n_window=5)
    with pytest.raises(ValueError):
        Settings(samples_per_T=100, steps_per_T=32)


def _elastic(p: Parameters, y: np.ndarray) -> np.ndarray:
    """Coordinates free of the free rotation: bearings (and rates), shaft twists (and rates), δ-part."""
    n = p.rb1 / p.rb2
    pos, vel = y[:8], y[8:]
    out = []
    for q in (pos, vel):
        out += [
            q[1],
            q[2],
            q[4],
            q[5],
            q[0] - q[3],
            q[6] - q[7],
            p.rb1 * q[3] - p.rb2 * q[6],
            q[3] * n - q[6],
        ]
    return np.array(out)


def test_continuation_passes_state_through_the_fmu(fmu_path):
    """Each continued point starts (as read back from the FMU at t = 0) from the previous end state:
    the elastic coordinates exactly, the free rotation reset to the drift-free speed."""
    vals = [300.0, 320.0, 340.0]
    ds = sweep("omega1", vals, st=TINY, n_chunks=1, workers=1, fmu=fmu_path, progress=False).ds
    J = 0.3 + 1.0 + 100 * 15e-6**2 + 1.0 + 100 * 15e-6**2 + 0.3  # Table 1, rb1 = rb2
    for br in ("up", "down"):
        b = ds.sel(branch=br)
        order = np.argsort(b.position.values)
        y0, y_end, w = b.y0.values[order], b.y_end.values[order], b.omega1.values[order]
        for i in (1, 2):
            p = Parameters(omega1=w[i])
            np.testing.assert_allclose(_elastic(p, y0[i]), _elastic(p, y_end[i - 1]), rtol=1e-12, atol=1e-18)
            # drift-free speed with Tdr = Tgr, z1 = z2: zero rigid-body speed
            psi_dot = (0.3 * y0[i][8] + (1 + 100 * 15e-6**2) * (y0[i][11] + y0[i][14]) + 0.3 * y0[i][15]) / J
            assert abs(psi_dot) < 1e-12
        # the first point starts at the equilibrium, not at a previous state
        assert np.abs(y0[0] - y_end[1]).max() > 1e-9
        # the end state is the last Poincaré sample
        np.testing.assert_array_equal(b.poincare.values[order][:, -1, :16], y_end)


def test_tdr_continuation_sets_the_new_drift_free_speed_and_wraps_the_angle():
    """Spec 'The free rotation': ψ̇0 = −(Tdr/ω1 − Tgr/ω2)/J for Tdr = 500, Tgr = 300 N·m."""
    p0 = Parameters()
    p1 = point_params(p0, "Tdr", 500.0)
    J = p0.Jd + p0.J1 + p0.m1 * p0.rho1**2 + p0.J2 + p0.m2 * p0.rho2**2 + p0.Jg  # rb1 = rb2
    y = np.linspace(-1e-5, 1e-5, 16)
    y[[0, 3, 6, 7]] += 7 * 2 * np.pi + 0.1  # seven turns of the free rotation plus a bit
    y[[8, 11, 14, 15]] += 3.0  # a rigid-body speed picked up on the way
    y1 = continue_state(y, p1)
    psi_dot = (
        p0.Jd * y1[8]
        + (p0.J1 + p0.m1 * p0.rho1**2) * y1[11]
        + (p0.J2 + p0.m2 * p0.rho2**2) * y1[14]
        + p0.Jg * y1[15]
    ) / J
    assert abs(psi_dot - (-(500.0 - 300.0) / (p0.omega1 * J))) < 1e-12
    np.testing.assert_allclose(_elastic(p1, y1), _elastic(p1, y), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(y1[[0, 3, 6, 7]] - y[[0, 3, 6, 7]], -7 * 2 * np.pi, rtol=1e-12)


def test_rigid_coordinates_of_rows_are_each_states_bit_for_bit():
    """The rows' ψ and ψ̇ (the studies' clock fits them) are the single-state function's numbers,
    also for the strided slices of the Poincaré records (a row of a column-major copy sums its
    dot product in another order)."""
    from cosim.free_rotation import rigid_coordinate, rigid_coordinates

    p = Parameters(omega1=321.0, rb2=Parameters().rb2 * 1.3)
    rng = np.random.default_rng(0)
    Y = (rng.normal(size=(300, 20)) * 10 ** rng.uniform(-4, 2, (300, 20)))[:, :16]  # as r.P[:, :16]
    for rates in (False, True):
        one = np.array([rigid_coordinate(p, y, rates=rates) for y in Y])
        assert np.array_equal(rigid_coordinates(p, Y, rates=rates), one)
        # and the formula itself, independent of the code under test
        n = p.rb1 / p.rb2
        w = np.array([p.Jd, p.J1 + p.m1 * p.rho1**2, (p.J2 + p.m2 * p.rho2**2) * n, p.Jg * n])
        q = Y[:, [8, 11, 14, 15] if rates else [0, 3, 6, 7]]
        np.testing.assert_allclose(one, q @ w / (w[0] + w[1] + n * (w[2] + w[3])), rtol=1e-12, atol=1e-18)


def test_fmu_point_from_a_given_state_follows_the_library(fmu_path):
    """A point started from a state (init_mode 1) through the master (whole harmonic signals, one
    run with the transient as one step) follows the monolithic library to 1e-9: sections, window
    and the δ extremes."""
    p = Parameters(omega1=300.0)
    st = Settings(t_transient=0.0, n_poincare=6, n_window=2, samples_per_T=320, steps_per_T=1)
    lib = LibraryRunner().run_point(p, None, 0.2, st)
    r = FMURunner(fmu_path)
    try:
        f = r.run_point(p, lib.y_end, 0.0, st)
    finally:
        r.close()
    np.testing.assert_allclose(f.y0, lib.y_end, rtol=1e-12, atol=1e-15)
    ref = LibraryRunner().run_point(p, lib.y_end, 0.0, st)
    scale = np.abs(ref.P[:, 1]).max()
    assert np.abs(f.P[:, 1] - ref.P[:, 1]).max() < 1e-9 * scale  # x1 at the sections
    assert np.abs(f.w["delta"] - ref.w["delta"]).max() < 1e-9 * np.ptp(ref.w["delta"])
    assert math.isclose(f.delta_max, ref.delta_max, rel_tol=1e-9)
    assert math.isclose(f.delta_min, ref.delta_min, rel_tol=1e-9, abs_tol=1e-15)
    assert np.allclose(f.tP, ref.tP) and math.isclose(f.t[0], ref.t[0])
    with_transient = FMURunner(fmu_path)
    try:  # a transient (one communication step) before the sections: still the library's
        g = with_transient.run_point(p, lib.y_end, 0.1, st)
    finally:
        with_transient.close()
    ref2 = LibraryRunner().run_point(p, lib.y_end, 0.1, st)
    assert np.abs(g.P[:, 1] - ref2.P[:, 1]).max() < 1e-9 * scale


def test_parallel_engine_equals_serial(fmu_path):
    """Same chunking, 'spawn' workers with their own FMU instances: the same numbers."""
    v = [280.0, 300.0, 320.0, 340.0]
    a = sweep("omega1", v, st=TINY, n_chunks=2, workers=1, fmu=fmu_path, progress=False).ds
    b = sweep("omega1", v, st=TINY, n_chunks=2, workers=2, fmu=fmu_path, progress=False).ds
    np.testing.assert_array_equal(a.poincare.values, b.poincare.values)
    np.testing.assert_array_equal(a.A_x1.values, b.A_x1.values)
    assert (a.motion.values == b.motion.values).all()
    assert set(np.unique(a.position.values)) == {0, 1}  # two chunks of two per branch
