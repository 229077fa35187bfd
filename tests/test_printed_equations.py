"""The paper's printed equations as a library variant (gearbox_fmu.model.equations), not the default."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearbox_fmu import Parameters, solve
from gearbox_fmu.model import ETA1, Fm, delta, derivative, equations, pack


def test_default_is_the_spec_and_the_variant_is_selected_by_name():
    p = Parameters()
    assert pack(p)[ETA1] == -1.0 and pack(p, "spec")[ETA1] == -1.0
    assert pack(p, "printed")[ETA1] == 1.0
    with equations("printed"):
        assert pack(p)[ETA1] == 1.0
    assert pack(p)[ETA1] == -1.0
    with pytest.raises(ValueError, match="printed"):
        equations("typo")


def test_printed_rows_of_gear_1_hold():
    """The accelerations satisfy the paper's F_N rows 2-4 of eq. (12) as printed."""
    p = Parameters().replace(rho1=2e-3)  # a large eccentricity: the terms matter
    rng = np.random.default_rng(3)
    y = np.concatenate([rng.normal(0, 1e-5, 8), rng.normal(0, 1e-2, 8)])
    y[3] += 0.7
    t = 0.013
    with equations("printed"):
        dy = derivative(p, t, y)
    a = dy[8:]
    phi1 = p.omega1 * t + y[3]
    dphi1 = p.omega1 + y[11]
    d, dd = delta(p, np.array([t]), y[None, :])
    F = float(Fm(p, d, dd)[0])
    s, c = math.sin(phi1), math.cos(phi1)
    m, r = p.m1, p.rho1
    x_row = m * a[1] + p.cx1 * y[9] + p.kx1 * y[1] - (
        m * r * dphi1**2 * c + m * r * a[3] * s - F * math.sin(p.alpha))
    y_row = m * a[2] + p.cy1 * y[10] + p.ky1 * y[2] - (
        m * r * dphi1**2 * s - m * r * a[3] * c - m * p.g - F * math.cos(p.alpha))
    t_row = (p.J1 + m * r * r) * a[3] + p.ct1 * (y[11] - y[8]) + p.kt1 * (y[3] - y[0]) - (
        m * r * a[1] * s - m * r * a[2] * c - F * p.rb1)
    scale = m * p.g + abs(F)
    assert max(abs(x_row), abs(y_row), abs(t_row)) < 1e-9 * scale
    # the spec's form does not satisfy the printed y row
    dy_s = derivative(p, t, y)
    y_row_s = m * dy_s[10] + p.cy1 * y[10] + p.ky1 * y[2] - (
        m * r * dphi1**2 * s - m * r * dy_s[11] * c - m * p.g - F * math.cos(p.alpha))
    assert abs(y_row_s) > 1e-6 * scale


def test_without_eccentricity_the_variants_agree_exactly():
    p = Parameters().replace(rho1=0.0)
    a = solve(p, 0.2)
    with equations("printed"):
        b = solve(p, 0.2)
    assert np.array_equal(a.y, b.y)
    c = solve(Parameters(), 0.2)
    with equations("printed"):
        e = solve(Parameters(), 0.2)
    assert not np.array_equal(c.y, e.y)
