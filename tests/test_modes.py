"""Linearised modes and the mesh's linear frequency response (gearbox_fmu.modes) against the spec."""

from __future__ import annotations

import numpy as np
import pytest

from gearbox_fmu import Parameters
from gearbox_fmu.modes import mesh_modes, mesh_response


def test_spec_modes_and_mesh_shares():
    m = mesh_modes(Parameters())
    # the spec's table of linearised modes (model.md), mesh in contact
    np.testing.assert_allclose(m.omega, [0, 648.2, 1000, 1000, 1000, 4076.6, 6245.0, 6554.5], atol=0.1)
    assert m.mesh_share.sum() == pytest.approx(1.0)
    assert m.mesh_share[0] == 0.0  # the free rotation does not strain the mesh
    # the spec: "the larger mesh resonance is z1 ω1 ≈ 4076.6 rad/s"
    assert m.dominant() == pytest.approx(4076.6, abs=0.1)
    assert m.mesh_share[5] > m.mesh_share[7] > 0.05


def test_undamped_response_is_the_modal_sum():
    p = Parameters()
    m = mesh_modes(p)
    Om = np.array([1500.0, 3000.0, 5000.0, 9000.0])
    d, _ = mesh_response(p, Om, damped=False)
    sa, ca = np.sin(p.alpha), np.cos(p.alpha)
    g = np.array([0.0, sa, ca, p.rb1, -sa, -ca, -p.rb2, 0.0])  # ∂δ/∂X from eq. (4), ρ = 0
    modal = [sum(p.km * (g @ m.shapes[:, r]) ** 2 / (m.omega[r] ** 2 - w**2) for r in range(1, 8)) - 1
             for w in Om]
    np.testing.assert_allclose(d.real, modal, rtol=1e-9)
    assert np.max(np.abs(d.imag)) == 0.0


def test_damped_mesh_peak_where_the_spec_puts_it():
    p = Parameters()
    w1 = np.linspace(100, 400, 3001)  # rad/s input speed; the mesh frequency is z1 ω1
    d, _ = mesh_response(p, p.z1 * w1)
    assert w1[np.argmax(np.abs(d))] == pytest.approx(4076.6 / p.z1, abs=2.0)  # ≈ 204 rad/s (spec)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_bad_frequency_is_refused(bad):
    with pytest.raises(ValueError, match="Omega"):
        mesh_response(Parameters(), bad)
