"""Energy of the spec's "Energy (for checks)" section: conserved without damping, ρ, er.

E = kinetic energy (inertias on the total speeds φ̇ = ω + θ̇) + lateral, shaft and mesh
elastic energy (½ km δ², δ with −em; ½ km f(δ)² with backlash) + gravity potential
− Td φd + Tg φg (constant torques). With the dampings on, E falls by the dissipated
energy ∫ 2R dt. Everything here is computed from the spec, not from the library.
Run ``pytest -s`` to see the drifts.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import simpson

from gearbox_fmu import model, solve
from gearbox_fmu.parameters import Parameters

UNDAMPED = dict(cm=0.0, ct1=0.0, ct2=0.0, cx1=0.0, cy1=0.0, cx2=0.0, cy2=0.0, rho1=0.0, rho2=0.0, er=0.0)
# a gear pair with rb1/rb2 = z1/z2 (the nominal rotations roll without slip: δ has no explicit t)
PAIR = dict(z1=20, z2=30, rb1=0.1, rb2=0.15)
TD = 400.0
TG = 0.97 * TD * 0.15 / 0.1  # 3 % below balance: the torques accelerate the free rotation


def _delta(p: Parameters, X: np.ndarray) -> np.ndarray:
    """eq. (4) at ρ = 0 and e = em."""
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    return (p.rb1 * X[:, 3] - p.rb2 * X[:, 6] + (X[:, 1] - X[:, 4]) * sa + (X[:, 2] - X[:, 5]) * ca - p.em)


def energy(p: Parameters, t: np.ndarray, Y: np.ndarray, Td: float,
           Tg: float) -> tuple[np.ndarray, np.ndarray]:
    """Total energy E(t) and the elastic energy alone, along samples Y (n × 16)."""
    X, V = Y[:, :8], Y[:, 8:]
    w1, w2 = p.omega1, p.omega2
    kinetic = 0.5 * (p.m1 * (V[:, 1] ** 2 + V[:, 2] ** 2) + p.m2 * (V[:, 4] ** 2 + V[:, 5] ** 2)
                     + p.Jd * (w1 + V[:, 0]) ** 2 + p.J1 * (w1 + V[:, 3]) ** 2
                     + p.J2 * (w2 + V[:, 6]) ** 2 + p.Jg * (w2 + V[:, 7]) ** 2)
    d = _delta(p, X)
    f = np.where(d > p.b, d - p.b, np.where(d < -p.b, d + p.b, 0.0))  # eq. (6)
    elastic = 0.5 * (p.kx1 * X[:, 1] ** 2 + p.ky1 * X[:, 2] ** 2 + p.kx2 * X[:, 4] ** 2 + p.ky2 * X[:, 5] ** 2
                     + p.kt1 * (X[:, 3] - X[:, 0]) ** 2 + p.kt2 * (X[:, 7] - X[:, 6]) ** 2 + p.km * f**2)
    gravity = p.m1 * p.g * X[:, 2] + p.m2 * p.g * X[:, 5]
    torques = -Td * (w1 * t + X[:, 0]) + Tg * (w2 * t + X[:, 7])
    return kinetic + elastic + gravity + torques, elastic


def _start(p: Parameters, kick: dict[int, float]) -> np.ndarray:
    """The static equilibrium (no torque fluctuation) with some coordinates kicked."""
    y0 = model.initial_state(p.replace(Tdr=0.0, Tgr=0.0))
    for i, v in kick.items():
        y0[i] += v
    return y0


def test_energy_conserved_in_contact() -> None:
    """b = 0: the linear conservative system, 1000 mesh periods at 500 r/min."""
    p = Parameters(**PAIR, **UNDAMPED, b=0.0)
    y0 = _start(p, {1: 20e-6, 3: 2e-4, 13: 0.01, 8: 0.5})
    h_max = p.Tm / 1200  # 5.0e-6 s; 1e-5 s gives a drift of ~9e-8, 2e-5 s ~3e-6 (RK4: drift ∝ h^5)
    sol = solve(p, 1000 * p.Tm, y0=y0, dt=p.Tm / 4, h_max=h_max, tq=model.constant_torques(TD, TG))
    assert sol.success
    E, elastic = energy(p, sol.t, sol.y, TD, TG)
    drift = np.abs(E - E[0]).max()
    print(f"\nb = 0: h = {sol.h:.3e} s, {len(sol.t)} samples over {sol.t[-1]:.2f} s; E0 = {E[0]:.6f} J, "
          f"max |E - E0| = {drift:.3e} J = {drift / abs(E[0]):.2e} E0 = {drift / elastic.max():.2e} "
          f"of the largest elastic energy ({elastic.max():.3f} J)")
    assert drift < 1e-8 * abs(E[0])
    assert drift < 1e-4 * elastic.max()  # a bound on the vibration energy, not only on ½ J ω²
    # the torques did work: the free rotation sped up, the energy moved between the terms
    assert abs(sol["theta_d_dot"][-1] - sol["theta_d_dot"][0]) > 1.0
    assert elastic.max() - elastic.min() > 0.5 * elastic.max()


def test_energy_conserved_through_impacts() -> None:
    """b = 40 µm: double-sided impacts (located crossings of δ = ±b); elastic energy ½ km f(δ)²."""
    p = Parameters(**PAIR, **UNDAMPED)
    y0 = _start(p, {3: 1.2e-3, 11: 0.5})
    sol = solve(p, 200 * p.Tm, y0=y0, dt=p.Tm / 4, h_max=p.Tm / 2400, tq=model.constant_torques(TD, TG))
    assert sol.success
    d, _ = sol.mesh()
    assert d.max() > p.b and d.min() < -p.b and sol.n_crossings > 1000
    E, elastic = energy(p, sol.t, sol.y, TD, TG)
    drift = np.abs(E - E[0]).max()
    print(f"\nb = 40 um: h = {sol.h:.3e} s, {sol.n_crossings} crossings; max |E - E0| = {drift:.3e} J = "
          f"{drift / abs(E[0]):.2e} E0 = {drift / elastic.max():.2e} of the largest elastic energy")
    assert drift < 1e-8 * abs(E[0])


def test_damping_dissipates_what_the_dissipation_function_says() -> None:
    """Dampings on (ρ = 0, er = 0): E(t) − E(0) = −∫ 2R dt, R the spec's dissipation function + mesh."""
    p = Parameters(**PAIR, rho1=0.0, rho2=0.0, er=0.0, cx1=2e4, cy2=1.5e4, ct1=800.0, ct2=500.0, cm=3e3)
    y0 = _start(p, {1: 20e-6, 3: 2e-4, 13: 0.01, 8: 0.5})
    sol0 = solve(p, 30 * p.Tm, y0=y0, dt=p.Tm, h_max=p.Tm / 1200, tq=model.constant_torques(TD, TG))
    t = np.arange(round(30 * p.Tm / sol0.h) + 1) * sol0.h  # every grid point
    sol = solve(p, t[-1], y0=y0, t_eval=t, h_max=p.Tm / 1200, tq=model.constant_torques(TD, TG))
    E, _ = energy(p, sol.t, sol.y, TD, TG)
    V = sol.y[:, 8:]
    _, dd = sol.mesh()
    twoR = (p.cx1 * V[:, 1] ** 2 + p.cy1 * V[:, 2] ** 2 + p.cx2 * V[:, 4] ** 2 + p.cy2 * V[:, 5] ** 2
            + p.ct1 * (V[:, 3] - V[:, 0]) ** 2 + p.ct2 * (V[:, 7] - V[:, 6]) ** 2 + p.cm * dd**2)
    dissipated = simpson(twoR, x=sol.t)
    print(f"\ndamped: E(end) - E(0) = {E[-1] - E[0]:.9e} J, -integral of 2R = {-dissipated:.9e} J "
          f"(rel. difference {abs(E[-1] - E[0] + dissipated) / dissipated:.1e})")
    assert dissipated > 0.1  # a real loss, far beyond the conservative case's drift
    assert abs((E[-1] - E[0]) + dissipated) < 1e-5 * dissipated
