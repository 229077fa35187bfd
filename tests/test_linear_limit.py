"""Linear limit (b = 0, ρ = 0): static equilibrium, natural frequencies, forced response to e(t).

The matrices are assembled here from the spec's equations of motion, not taken from the
library (the library's ``linear_matrices`` is only cross-checked against them):
M Ẍ + C Ẋ + K X = F0 − Fm g_LOA with Fm = km (g_LOA·X − e) + cm (g_LOA·Ẋ − ė), the line-of-
action vector g_LOA = (0, sin α, cos α, rb1, −sin α, −cos α, −rb2, 0) (eq. 4 at ρ = 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from gearbox_fmu import model, solve
from gearbox_fmu.parameters import RPM, Parameters

TD, X1, Y1, T1, X2, Y2, T2, TG = range(8)


def line_of_action(p: Parameters) -> np.ndarray:
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    return np.array([0.0, sa, ca, p.rb1, -sa, -ca, -p.rb2, 0.0])


def matrices(p: Parameters, in_contact: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the spec's equations at ρ = 0, written out term by term."""
    M = np.diag([p.Jd, p.m1, p.m1, p.J1, p.m2, p.m2, p.J2, p.Jg])
    K = np.zeros((8, 8))
    C = np.zeros((8, 8))
    # shafts: kt1 (θd − θ1), kt2 (θg − θ2)
    K[TD, TD] = K[T1, T1] = p.kt1
    K[TD, T1] = K[T1, TD] = -p.kt1
    K[TG, TG] = K[T2, T2] = p.kt2
    K[TG, T2] = K[T2, TG] = -p.kt2
    C[TD, TD] = C[T1, T1] = p.ct1
    C[TD, T1] = C[T1, TD] = -p.ct1
    C[TG, TG] = C[T2, T2] = p.ct2
    C[TG, T2] = C[T2, TG] = -p.ct2
    # bearings
    for i, k, c in ((X1, p.kx1, p.cx1), (Y1, p.ky1, p.cy1), (X2, p.kx2, p.cx2), (Y2, p.ky2, p.cy2)):
        K[i, i] = k
        C[i, i] = c
    if in_contact:
        g = line_of_action(p)
        K = K + p.km * np.outer(g, g)
        C = C + p.cm * np.outer(g, g)
    return M, C, K


def static_load(p: Parameters, Td: float, Tg: float) -> np.ndarray:
    """Constant generalised forces: torques, gravity and the mesh force's km·em part."""
    F = np.zeros(8)
    F[TD], F[TG], F[Y1], F[Y2] = Td, -Tg, -p.m1 * p.g, -p.m2 * p.g
    return F + p.km * p.em * line_of_action(p)


def rigid_mode(p: Parameters) -> np.ndarray:
    n = p.rb1 / p.rb2
    return np.array([1.0, 0, 0, 1.0, 0, 0, n, n])


# ---------------------------------------------------------------- natural frequencies
SPEC_CONTACT = [0.0, 648.2, 1000.0, 1000.0, 1000.0, 4076.6, 6245.0, 6554.5]
SPEC_SEPARATED = [0.0, 0.0, 1000.0, 1000.0, 1000.0, 1000.0, 6245.0, 6245.0]


@pytest.mark.parametrize(("in_contact", "spec"), [(True, SPEC_CONTACT), (False, SPEC_SEPARATED)])
def test_natural_frequencies_match_spec_table(in_contact: bool, spec: list[float]) -> None:
    p = Parameters(rho1=0.0, rho2=0.0)
    w = model.natural_frequencies(p, in_contact=in_contact)
    np.testing.assert_allclose(w, spec, atol=0.1)
    M, _, K = matrices(p, in_contact)
    mine = np.sqrt(np.clip(scipy.linalg.eigh(K, M, eigvals_only=True), 0, None))
    np.testing.assert_allclose(mine, spec, atol=0.1)
    # with the Table 1 eccentricity (15 µm) the modes move by far less than 0.1 rad/s
    np.testing.assert_allclose(model.natural_frequencies(Parameters(), in_contact=in_contact), spec, atol=0.1)


def test_library_matrices_agree_with_spec_assembly() -> None:
    p = Parameters(rho1=0.0, rho2=0.0, rb2=0.13, kx2=7e7, cy1=650.0, ct2=333.0, alpha=0.4, Jg=0.45)
    for in_contact in (True, False):
        for mine, lib in zip(matrices(p, in_contact), model.linear_matrices(p, in_contact), strict=True):
            np.testing.assert_allclose(lib, mine, rtol=1e-14, atol=0)


# ------------------------------------------------------------------- static equilibrium
def _delta_eq4(p: Parameters, X: np.ndarray) -> float:
    """eq. (4) at ρ = 0, e = em (er = 0)."""
    return float(line_of_action(p) @ X - p.em)


@pytest.mark.parametrize("case", ["table1", "unequal gears", "back side"])
def test_static_equilibrium_stays_put(case: str) -> None:
    base = Parameters(rho1=0.0, rho2=0.0, er=0.0, Tdr=0.0, Tgr=0.0)
    p = {"table1": base,
         "unequal gears": base.replace(z2=31, rb2=0.155, Tdm=650.0, Tgm=650.0 * 0.155 / 0.1, kx1=8e7,
                                       ky2=1.3e8, m2=140.0, alpha=math.radians(22.0), em=-5e-6, b=25e-6),
         "back side": base.replace(Tdm=-250.0, Tgm=-250.0)}[case]
    y0 = model.initial_state(p)
    X, V = y0[:8], y0[8:]
    F = p.Tdm / p.rb1  # mean mesh force
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    # the spec: δ = ±b + Fmean/km, lateral deflections by gravity and mesh force, shaft twists
    assert _delta_eq4(p, X) == pytest.approx(math.copysign(p.b, F) + F / p.km, rel=1e-12)
    assert X[X1] == pytest.approx(-F * sa / p.kx1, rel=1e-12)
    assert X[Y1] == pytest.approx((-p.m1 * p.g - F * ca) / p.ky1, rel=1e-12)
    assert X[X2] == pytest.approx(F * sa / p.kx2, rel=1e-12)
    assert X[Y2] == pytest.approx((-p.m2 * p.g + F * ca) / p.ky2, rel=1e-12)
    assert X[TD] - X[T1] == pytest.approx(p.Tdm / p.kt1, rel=1e-9)
    assert X[TG] - X[T2] == pytest.approx(-p.Tgm / p.kt2, rel=1e-9)
    assert np.all(V == 0.0)  # no torque fluctuation: no drift-compensating speed
    assert model.delta(p, 0.0, y0)[0][0] == pytest.approx(_delta_eq4(p, X), rel=1e-12)

    # the state is an equilibrium: every acceleration vanishes to round-off, at any time
    M, _, K = matrices(p)
    scale = (np.abs(K) @ np.abs(X) + np.abs(static_load(p, p.Tdm, p.Tgm))) / np.diag(M)
    for t in (0.0, 0.0123, 0.377):
        dy = model.derivative(p, t, y0)
        np.testing.assert_array_equal(dy[:8], 0.0)
        assert np.all(np.abs(dy[8:]) <= 1e-13 * scale), dy[8:] / scale
    # and it stays put under the integrator: elastic coordinates to round-off; the free rotation
    # (no stiffness) integrates the round-off of the accelerations twice
    sol = solve(p, 0.5, dt=0.01)
    assert sol.success
    d, dd = sol.mesh()
    assert np.abs(d - d[0]).max() <= 1e-12 * p.b
    for i in (X1, Y1, X2, Y2):
        assert np.abs(sol.y[:, i] - X[i]).max() <= 1e-12 * abs(X[i])
    for i, j, twist in ((TD, T1, p.Tdm / p.kt1), (TG, T2, -p.Tgm / p.kt2)):
        assert np.abs(sol.y[:, i] - sol.y[:, j] - twist).max() <= 1e-9 * abs(twist)
    assert np.abs(sol.y[:, :8] - X).max() <= 1e-9 * np.abs(X).max()


# --------------------------------------------------------------- frequency response to e(t)
def _harmonic_amplitude(t: np.ndarray, x: np.ndarray, w: float) -> complex:
    """Complex amplitude A of x(t) − mean = Im(A e^{iωt}) over whole periods (uniform samples)."""
    return 1j * 2.0 * np.mean((x - x.mean()) * np.exp(-1j * w * t))


# ωm = z1 ω1: below the first mesh mode, near 4076.6 rad/s, near 6554.5 rad/s
SPEEDS = {"500 r/min": 500 * RPM, "wm near 4076.6": 4040.0 / 20, "wm near 6554.5": 6530.0 / 20}


@pytest.mark.parametrize("speed", list(SPEEDS))
def test_forced_response_to_transmission_error(speed: str) -> None:
    p = Parameters(b=0.0, rho1=0.0, rho2=0.0, er=30e-6, phim=0.4, omega1=SPEEDS[speed])
    w = p.omegam
    Td, Tg = p.Tdm, p.Tdm * p.rb2 / p.rb1  # balanced constant torques: no rigid-body acceleration
    M, C, K = matrices(p)
    g = line_of_action(p)
    # static part: K Xs = F0 (K is singular along the free rotation; F0 has no component on it)
    F0 = static_load(p, Td, Tg)
    assert abs(rigid_mode(p) @ F0) < 1e-9 * np.abs(F0).max()
    Xs = np.linalg.lstsq(K, F0, rcond=None)[0]
    np.testing.assert_allclose(K @ Xs, F0, atol=1e-9 * np.abs(F0).max())
    # harmonic part: Fm contains −km e − cm ė, so the load is +g (km + iω cm) er e^{iφm}
    Fhat = g * (p.km + 1j * w * p.cm) * p.er * np.exp(1j * p.phim)
    Xhat = np.linalg.solve(K - w**2 * M + 1j * w * C, Fhat)
    delta_hat = g @ Xhat - p.er * np.exp(1j * p.phim)  # δ includes −e(t)
    # start on the analytic steady state
    y0 = np.concatenate([Xs + Xhat.imag, w * Xhat.real])

    n_per, n_samp = 12, 64
    t = np.arange(n_per * n_samp + 1)[:-1] * (p.Tm / n_samp)
    sol = solve(p, n_per * p.Tm, y0=y0, t_eval=t, tq=model.constant_torques(Td, Tg))
    assert sol.success
    d, _ = sol.mesh()
    for name, x, ref in (("x1", sol["x1"], Xhat[X1]), ("y2", sol["y2"], Xhat[Y2]),
                         ("theta_1", sol["theta_1"], Xhat[T1]), ("delta", d, delta_hat)):
        A = _harmonic_amplitude(t, x, w)
        print(f"{speed}: |{name}| = {abs(A):.6e} (analytic {abs(ref):.6e}), "
              f"rel. error {abs(A - ref) / abs(ref):.2e}")
        assert abs(A - ref) <= 1e-4 * abs(ref), name
        # nothing but the static offset and the mesh harmonic in the signal
        resid = x - x.mean() - (A * np.exp(1j * w * t)).imag
        assert np.abs(resid).max() <= 1e-4 * abs(ref), name
    assert np.mean(sol["x1"]) == pytest.approx(Xs[X1], rel=1e-4)
    assert np.mean(d) == pytest.approx(g @ Xs - p.em, rel=1e-4)

