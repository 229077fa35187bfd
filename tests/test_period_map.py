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
