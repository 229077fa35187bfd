"""The library's public period map (gearbox_fmu.period_map)."""

from __future__ import annotations

import numpy as np
import pytest

from gearbox_fmu import Parameters, period_map, solve
from gearbox_fmu.period import rigid_vectors


def test_n_period_map_is_the_nth_iterate_and_follows_solve():
    p = Parameters()
    m1, m2 = period_map(p), period_map(p, n=2)
    y0 = solve(p, p.T).yP[0]
    # every evaluation starts at t = 0 on the same grid: restarting differs by rounding only
    assert np.max(np.abs((m2(y0) - m1(m1(y0))) / m1.norm_scale)) < 1e-10
    s = solve(p, 2 * p.T)
    assert np.max(np.abs((m2(y0) - s.yP[2]) / m1.norm_scale)) < 1e-9


def test_projection_removes_the_free_rotation_only():
    p = Parameters()
    m = period_map(p)
    r = rigid_vectors(p) / m.norm_scale
    assert np.max(np.abs(m.project(r[0]))) < 1e-12 and np.max(np.abs(m.project(r[1]))) < 1e-12
    s = np.zeros(16)
    s[1] = 1.0  # x1 is not part of the free rotation
    assert np.linalg.norm(m.project(s)) == pytest.approx(1.0)


@pytest.mark.parametrize("n", [0, -1, 1.5])
def test_bad_period_count_is_refused(n):
    with pytest.raises(ValueError, match="periods"):
        period_map(Parameters(), n=n)


@pytest.mark.parametrize("omega, stop", [(300.0, None), (600.0, None), (600.0, 0.01)])
def test_compiled_neighbour_gives_the_python_loops_exponent_bit_for_bit(omega, stop):
    """largest_lyapunov along a recorded trajectory of the library's period map runs its
    neighbour in compiled code (PeriodMap.separations): the same exponent and running estimate,
    bit for bit, as the Python loop over the map (reached by hiding the map behind a function),
    with and without the early stop."""
    from cosim.analysis import largest_lyapunov
    from gearbox_fmu.model import initial_state

    p = Parameters(omega1=omega, Tdr=600.0)
    m = period_map(p, 5e-5)
    ref = [m(initial_state(p))]
    for _ in range(45):
        ref.append(m(ref[-1]))
    ref = np.array(ref)
    kw = dict(d0=1e-6, norm_scale=m.norm_scale, period=m.T, n_align=5, reference=ref, stop_above=stop)
    fast = largest_lyapunov(m, ref[0], 40, project=m.project, **kw)
    slow = largest_lyapunov(lambda y: m(y), ref[0], 40, project=m.project, **kw)
    assert fast.n_periods == slow.n_periods <= 40
    assert fast.lle == slow.lle and np.array_equal(fast.running, slow.running)
    with pytest.raises(ValueError, match="reference must hold"):
        m.separations(ref[:10], ref[0], 1e-6, 5, 40)


def test_compiled_projection_is_the_maps_bit_for_bit():
    """The compiled neighbour's projection equals PeriodMap.project on separations of every scale
    (a contiguous copy of Q.T in it differs in the last bit for most of them)."""
    from gearbox_fmu.period import _project

    m = period_map(Parameters(omega1=357.5, Tdr=600.0), 5e-5)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        s = rng.standard_normal(16) * 10.0 ** rng.uniform(-3, 3, 16)
        assert np.array_equal(_project(m._Q, s), m.project(s))
