"""Analysis library on cases with known answers: maps and flows with known periods and Lyapunov
exponents, a quasi-periodic signal, synthetic δ signals, sums of sines; one gearbox point."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import plots
from cosim.analysis import (
    Bifurcation,
    amplitude_spectrum,
    classify_motion,
    impact_class,
    label_frequency,
    largest_lyapunov,
    poincare_period,
    poincare_section,
    waterfall_spectra,
    zero_one_test,
)

# ------------------------------------------------------------------ maps and flows with known answers


def logistic(r):
    return lambda x: r * x * (1 - x)


def henon(y, a=1.4, b=0.3):
    return np.array([1 - a * y[0] ** 2 + y[1], b * y[0]])


def orbit(f, y0, n, n_transient=1000):
    y = np.atleast_1d(np.array(y0, float))
    for _ in range(n_transient):
        y = np.atleast_1d(f(y))
    out = np.empty((n, y.size))
    for i in range(n):
        y = np.atleast_1d(f(y))
        out[i] = y
    return out


def oscillator_map(zeta, wn, F, w, T):
    """Period-T map of the driven damped oscillator x'' + 2ζωn x' + ωn² x = F cos(w t) (DOP853)."""

    def rhs(t, y):
        return [y[1], F * math.cos(w * t) - 2 * zeta * wn * y[1] - wn**2 * y[0]]

    def step(y):
        return solve_ivp(rhs, (0.0, T), y, method="DOP853", rtol=1e-11, atol=1e-13).y[:, -1]

    return rhs, step


@pytest.mark.parametrize("r,n", [(2.8, 1), (3.2, 2), (3.5, 4)])
def test_logistic_periodic_windows(r, n):
    f = logistic(r)
    P = orbit(f, [0.3], 400)
    ly = largest_lyapunov(f, [0.3], 1000, n_transient=1000)
    m = classify_motion(P, lle=ly.lle, lle_per_period=ly.lle_per_period)
    assert m.cls == f"{n}T" and m.n == n and m.n_clusters == n
    assert ly.lle < -0.05
    assert abs(m.k01) < 0.2


def test_logistic_r4_chaotic_with_ln2():
    f = logistic(4.0)
    ly = largest_lyapunov(f, [0.3], 3000, n_transient=100)
    assert ly.lle == pytest.approx(math.log(2), abs=0.02)
    P = orbit(f, [0.3], 1000, 100)
    m = classify_motion(P, lle=ly.lle, lle_per_period=ly.lle_per_period)
    assert m.cls == "chaotic" and m.n is None
    assert m.k01 > 0.9


def test_the_lyapunov_estimate_stops_early_only_when_clearly_positive():
    """``stop_above``: a chaotic map (ln 2 per iteration) stops after n_min counted periods with the
    same estimate; periodic windows (negative exponents) run every period."""
    chaotic = largest_lyapunov(logistic(4.0), [0.3], 3000, n_transient=100, stop_above=0.3, n_min=50)
    assert chaotic.n_periods == 50 == len(chaotic.running)
    assert chaotic.lle_per_period > 0.3 and chaotic.lle == pytest.approx(math.log(2), abs=0.25)
    for r in (2.8, 3.2, 3.5):
        full = largest_lyapunov(logistic(r), [0.3], 400, n_transient=1000)
        cut = largest_lyapunov(logistic(r), [0.3], 400, n_transient=1000, stop_above=0.3, n_min=50)
        assert cut.n_periods == 400 and cut.lle == full.lle < 0


def test_henon_chaotic():
    ly = largest_lyapunov(henon, [0.1, 0.1], 4000, n_transient=500)
    assert ly.lle == pytest.approx(0.419, abs=0.02)  # known value ≈ 0.42 per iteration
    P = orbit(henon, [0.1, 0.1], 1000, 500)
    m = classify_motion(P, lle=ly.lle, lle_per_period=ly.lle_per_period)
    assert m.cls == "chaotic"
    assert m.k01 > 0.9
    assert 1.0 < m.d2 < 1.5  # fractal dimension ≈ 1.2


def test_damped_linear_oscillator_is_1T_with_lle_minus_zeta_wn():
    zeta, wn, w = 0.05, 2.0, 1.3
    T = 2 * math.pi / w
    rhs, step = oscillator_map(zeta, wn, 1.0, w, T)
    sol = solve_ivp(rhs, (0.0, 120 * T), [0.5, 0.0], method="DOP853", rtol=1e-11, atol=1e-13,
                    dense_output=True)
    t = np.linspace(60 * T, 120 * T, 60 * 200 + 1)
    Y = sol.sol(t).T
    tP, P = poincare_section(t, Y, T, t_transient=60 * T)
    assert len(P) == 61
    ly = largest_lyapunov(step, Y[0], 40, period=T)
    assert ly.lle == pytest.approx(-zeta * wn, rel=2e-2)  # per second: real part of the eigenvalues
    from cosim.analysis import attractor_size

    m = classify_motion(P, size=attractor_size(Y), lle=ly.lle, lle_per_period=ly.lle_per_period,
                        observable=np.r_[P[:, 0], P[:, 0]])  # ≥ 100 samples for K
    assert m.cls == "1T"


def test_two_incommensurate_frequencies_quasi_periodic():
    """x = sin t + sin √2 t from two undamped oscillators, section every 2π: a rotation by 2π√2."""
    w2 = math.sqrt(2.0)

    def rhs(t, y):
        return [y[1], -y[0], y[3], -(w2**2) * y[2]]

    def step(y):
        return solve_ivp(rhs, (0.0, 2 * math.pi), y, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]

    k = np.arange(1, 601)
    x = np.sin(2 * math.pi * k) + np.sin(w2 * 2 * math.pi * k)
    v = np.cos(2 * math.pi * k) + w2 * np.cos(w2 * 2 * math.pi * k)
    P = np.column_stack([x, v])
    ly = largest_lyapunov(step, [0.0, 1.0, 0.0, w2], 150, period=2 * math.pi)
    assert abs(ly.lle_per_period) < 0.01
    m = classify_motion(P, lle=ly.lle, lle_per_period=ly.lle_per_period)
    assert m.cls == "quasi-periodic" and m.n is None
    assert abs(m.k01) < 0.1
    assert 0.8 < m.d2 < 1.2  # the points fill a closed curve


def test_measured_indicators_give_the_same_class_as_measuring_again():
    """classify_motion with ``measured`` (the studies' second call, with the LLE) decides on the
    same indicators it would measure itself: periodic, quasi-periodic and chaotic series."""
    from cosim.analysis import measure_motion

    rng = np.random.default_rng(3)
    th = math.sqrt(2) * 2 * math.pi * np.arange(1, 301)
    x = [0.0]
    for _ in range(299):
        x.append(1 - 1.4 * x[-1] ** 2 + 0.3 * (x[-2] if len(x) > 1 else 0.0))  # Hénon
    series = {
        "1T": np.column_stack([np.full(300, 0.3), np.full(300, -0.2)]) + 1e-9 * rng.normal(size=(300, 2)),
        "qp": np.column_stack([np.sin(th), np.cos(th)]),
        "chaos": np.column_stack([x, np.roll(x, 1)]),
    }
    for name, P in series.items():
        for lle in (None, -0.5, 0.004, 0.03, 0.9):
            kw = {} if lle is None else {"lle": lle / 0.1, "lle_per_period": lle}
            a = classify_motion(P, size=1.0, **kw)
            b = classify_motion(P, size=1.0, measured=measure_motion(P, size=1.0), **kw)
            assert (a.cls, a.n, a.n_clusters, a.k01, a.d2, a.reason, a.drift) == (
                b.cls, b.n, b.n_clusters, b.k01, b.d2, b.reason, b.drift), (name, lle)
    # and it decides on what it is given: the chaotic series with the periodic one's indicators
    given = measure_motion(series["1T"], size=1.0)
    assert classify_motion(series["chaos"], size=1.0, measured=given).cls == "1T"


def test_zero_one_test_periodic_and_random():
    j = np.arange(2000)
    assert abs(zero_one_test(np.sin(0.7 * j) + 0.3 * np.cos(2.1 * j)).K) < 0.1
    assert zero_one_test(np.random.default_rng(1).standard_normal(2000)).K > 0.9
    with pytest.raises(ValueError):
        zero_one_test(np.ones(50))


def test_poincare_period_tolerance_and_errors():
    P = np.tile([0.0, 1.0, 2.0], 20) + 1e-4 * np.random.default_rng(0).standard_normal(60)
    assert poincare_period(P, tol=1e-2).n == 3
    assert poincare_period(P, tol=1e-6).n is None  # scatter larger than the tolerance
    drift = np.linspace(0.0, 0.1, 100)  # consecutive points within tol, but the orbit has not settled
    r = poincare_period(drift, tol=1e-2, size=1.0)
    assert r.n is None and r.n_clusters == 5  # greedy clusters of radius 0.01
    assert r.drift > 1.0
    with pytest.raises(ValueError):
        poincare_period(np.zeros(3))
    with pytest.raises(ValueError):
        poincare_period(np.array([np.nan] * 10))


def test_poincare_section_exact_and_interpolated():
    T = 0.5
    t = np.linspace(0, 10, 2001)  # holds every multiple of T
    x = np.sin(2 * math.pi * t / T + 0.3)
    tP, xP = poincare_section(t, x, T, t_transient=2.0)
    assert tP[0] == pytest.approx(2.0) and len(tP) == 17
    assert np.allclose(xP, math.sin(0.3), atol=1e-12)
    t2 = np.sort(np.random.default_rng(0).uniform(0, 10, 3000))
    _, xP2 = poincare_section(t2, np.sin(2 * math.pi * t2 / T + 0.3), T, t_transient=2.0)
    assert np.allclose(xP2, math.sin(0.3), atol=1e-4)


# ------------------------------------------------------------------------------------- impact classes


@pytest.mark.parametrize("offset,amp,paper,contact", [
    (60e-6, 10e-6, "II", "permanent contact"),      # δ in [50, 70] µm, always > b
    (45e-6, 10e-6, "II", "drive-side impacts"),     # dips into the band, never below −b
    (0.0, 60e-6, "III", "back-side impacts"),       # both flanks
    (0.0, 20e-6, "I", "no contact"),                # inside the band
    (-60e-6, 10e-6, "II", "back-side impacts"),     # reversed torque: back flank only
])
def test_impact_classes_on_synthetic_delta(offset, amp, paper, contact):
    t = np.linspace(0, 1, 5001)
    r = impact_class(offset + amp * np.sin(2 * math.pi * 7 * t), 40e-6)
    assert (r.paper, r.contact) == (paper, contact)
    assert r.delta_max == pytest.approx(offset + amp, rel=1e-6)
    with pytest.raises(ValueError):
        impact_class([], 40e-6)


# -------------------------------------------------------------------------------------------- spectra


def test_spectrum_amplitudes_and_labels():
    fr, z1, dt = 8.333, 20, 1e-3
    fm = z1 * fr
    t = np.arange(0, 10, dt)
    comps = {"f_r": (fr, 2.0), "f_m": (fm, 0.5), "f_m+f_r": (fm + fr, 0.2), "0.5f_m": (0.5 * fm, 0.1),
             "2f_r": (2 * fr, 0.05), "1.5f_m-f_r": (1.5 * fm - fr, 0.03)}
    x = 3.0 + sum(a * np.sin(2 * math.pi * f * t + i) for i, (f, a) in enumerate(comps.values()))
    s = amplitude_spectrum(x, dt, f_r=fr, z1=z1, unit="m")
    got = {pk.label: pk for pk in s.peaks(n=len(comps))}
    assert set(got) == set(comps)
    for lab, (f, a) in comps.items():
        assert got[lab].f == pytest.approx(f, abs=0.01)
        assert got[lab].amplitude == pytest.approx(a, rel=2e-3)
    assert s.f_over_fm[np.argmin(abs(s.f - fm))] == pytest.approx(1.0, abs=1e-3)


def test_spectrum_on_bin_centre_without_interpolation():
    dt, n = 1e-3, 4000
    t = np.arange(n) * dt
    x = 1.5 * np.sin(2 * math.pi * 50.0 * t)  # 50 Hz = bin 200 exactly
    s = amplitude_spectrum(x, dt)
    assert s.amplitude.max() == pytest.approx(1.5, rel=1e-9)
    with pytest.raises(ValueError):
        amplitude_spectrum(x, 0.0)


@pytest.mark.parametrize("k,label", [(1, "f_r"), (2, "2f_r"), (7, "7f_r"), (14, "14f_r"), (10, "0.5f_m"),
                                     (20, "f_m"), (21, "f_m+f_r"), (19, "f_m-f_r"), (31, "1.5f_m+f_r"),
                                     (40, "2f_m"), (0.5, "0.5f_r")])
def test_label_frequency(k, label):
    fr = 83.333
    assert label_frequency(k * fr + 0.5, fr, 20 * fr) == label
    assert label_frequency(3.3 * fr, fr, 20 * fr) is None


# ------------------------------------------------------------------------------------------- figures


def test_figures_have_units(tmp_path):
    import matplotlib.pyplot as plt

    dt, fr = 1e-3, 8.0
    t = np.arange(0, 4, dt)
    specs = [amplitude_spectrum((1 + 0.1 * i) * 1e-5 * np.sin(2 * math.pi * fr * t), dt, f_r=fr, z1=20,
                                unit="m", name="x1") for i in range(5)]
    wf = waterfall_spectra(np.arange(5) * 100.0, specs, "speed", "r/min")
    axes = [specs[0].plot(), wf.plot(kind="image", f_max=50), wf.plot(kind="3d", f_max=50),
            Bifurcation(np.arange(5.0), [np.random.default_rng(i).normal(1e-5, 1e-6, 20) for i in range(5)],
                        "speed", "r/min", "x1", "m", classes=["1T", "1T", "2T", "chaotic", "chaotic"]).plot(),
            plots.phase_portrait(t, np.sin(t), np.cos(t), T=2 * math.pi),
            plots.delta_band(t, 5e-5 * np.sin(20 * t), 4e-5),
            plots.mesh_force(t, 2e3 * np.sin(20 * t))]
    assert "[µm]" in axes[0].get_ylabel() and "[Hz]" in axes[0].get_xlabel()
    assert "[r/min]" in axes[1].get_xlabel() and "[µm]" in axes[1].figure.axes[-1].get_ylabel()
    assert "[µm]" in axes[2].get_zlabel()
    assert "[µm]" in axes[3].get_ylabel() and "[r/min]" in axes[3].get_xlabel()
    legend = [x.get_text() for x in axes[3].get_legend().get_texts()]  # points coloured by class family
    assert legend == ["1T-periodic (2)", "nT-periodic, n ≥ 2 (1)", "chaotic (2)"]
    assert "[µm]" in axes[4].get_xlabel() and "[mm/s]" in axes[4].get_ylabel()
    assert "[µm]" in axes[5].get_ylabel() and "[s]" in axes[5].get_xlabel()
    assert "[kN]" in axes[6].get_ylabel()
    for i, ax in enumerate(axes):
        ax.figure.savefig(tmp_path / f"f{i}.png")
        assert (tmp_path / f"f{i}.png").stat().st_size > 1000
    plt.close("all")
    with pytest.raises(ValueError):
        wf.plot(kind="bars")


# ------------------------------------------------------------------------------------- the gearbox


def test_gearbox_period_map_matches_solve():
    from cosim.analysis.gearbox import gearbox_period_map
    from gearbox_fmu import solve
    from gearbox_fmu.parameters import RPM, Parameters

    p = Parameters(omega1=5000 * RPM)
    m = gearbox_period_map(p)
    s = solve(p, 4 * p.T)
    y = s.yP[0]
    for _ in range(4):
        y = m(y)
    assert np.max(np.abs((y - s.yP[4]) / m.norm_scale)) < 1e-9  # restarting at t = 0 each period is exact


def test_gearbox_500rpm_through_the_library(capsys):
    """The expected answer from the library's trajectory by the definitions, not by the analysis:
    period 1 when every Poincaré point repeats the previous one (bearing displacements and speeds,
    to 1e-4 of their range), permanent contact (class II) when δ > b throughout (eq. 4)."""
    from cosim.analysis.gearbox import analyse_gearbox
    from gearbox_fmu import solve
    from gearbox_fmu.model import STATE_NAMES, delta
    from gearbox_fmu.parameters import RPM, Parameters

    p = Parameters(omega1=500 * RPM)
    ref = solve(p, 3.0 + 100 * p.T, t_transient=3.0)
    cols = [STATE_NAMES.index(n) for n in ("x1", "y1", "x2", "y2", "x1_dot", "y1_dot", "x2_dot", "y2_dot")]
    P, size = ref.yP[:, cols], np.ptp(ref.y[:, cols], axis=0)
    assert np.max(np.abs(P[-50:] - P[-51:-1]) / size) < 1e-4  # period 1
    d, _ = delta(p, ref.t, ref.y)
    assert d.min() > p.b  # permanent contact on the drive flank

    g = analyse_gearbox(p, t_transient=3.0, n_periods=100, lle_periods=20)
    m = g.motion
    with capsys.disabled():
        print("\n" + g.summary())
    assert (m.cls, m.n, m.n_clusters) == ("1T", 1, 1)
    assert m.lle < 0 and m.lle_per_period == pytest.approx(m.lle * p.T, rel=1e-12)  # a stable orbit
    assert (g.impact.paper, g.impact.contact) == ("II", "permanent contact")
    assert g.impact.delta_min == pytest.approx(d.min(), rel=1e-3)  # extremes between samples too
    assert g.impact.delta_max == pytest.approx(d.max(), rel=1e-3)


def test_lle_on_a_recorded_reference_equals_the_two_trajectory_estimate():
    """Benettin along a given reference trajectory integrates only the neighbour and gives the
    same exponent as integrating both (Hénon, ≈ 0.42 per iteration)."""
    y, ref = np.array([0.1, 0.1]), []
    for _ in range(500):
        y = henon(y)
    for _ in range(4021):
        ref.append(y)
        y = henon(y)
    both = largest_lyapunov(henon, ref[0], 4000, n_align=20)
    calls = []

    def counted(v):
        calls.append(1)
        return henon(v)

    one = largest_lyapunov(counted, ref[0], 4000, n_align=20, reference=np.array(ref))
    assert one.lle == pytest.approx(both.lle, rel=1e-12) and one.lle == pytest.approx(0.419, abs=0.02)
    assert len(calls) == 4020  # the neighbour only
    with pytest.raises(ValueError, match="reference must hold"):
        largest_lyapunov(henon, ref[0], 4000, n_align=20, reference=np.array(ref[:100]))


def test_extrapolation_finds_the_fixed_point_of_a_slow_linear_map_and_its_multipliers():
    """x ↦ A x + c with multipliers 0.99 e^{±0.3i}, 0.97 and fast ones: a few iterates give the
    fixed point to round-off where the iterates themselves are still far from it."""
    from cosim.analysis.extrapolate import extrapolate, fit

    rng = np.random.default_rng(1)
    Q = np.linalg.qr(rng.standard_normal((6, 6)))[0]
    r, a = 0.99, 0.3
    D = np.zeros((6, 6))
    D[:2, :2] = r * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    D[2, 2], D[3, 3], D[4, 4], D[5, 5] = 0.97, 0.2, -0.1, 0.05
    A = Q @ D @ Q.T
    c = rng.standard_normal(6)
    x_star = np.linalg.solve(np.eye(6) - A, c)
    X = [np.zeros(6)]
    for _ in range(12):
        X.append(A @ X[-1] + c)
    X = np.array(X)
    assert np.linalg.norm(X[-1] - x_star) > 0.3 * np.linalg.norm(x_star)  # far from converged
    e = extrapolate(X, rcond=1e-12)
    assert np.linalg.norm(e.x - x_star) < 1e-8 * np.linalg.norm(x_star)
    assert e.contracting()
    assert np.sort(np.abs(e.multipliers))[-3:] == pytest.approx([0.97, 0.99, 0.99], abs=1e-6)
    grow = np.array([X[0]])  # an unstable map: the fit says so
    for _ in range(12):
        grow = np.vstack([grow, 1.05 * grow[-1] + 1.0 + 0.1 * np.arange(6)])
    assert not extrapolate(grow).contracting()
    f = fit(X, rcond=1e-12)  # the fit alone, its fixed point on demand: the same numbers
    assert np.array_equal(f.multipliers, e.multipliers) and f.residual == e.residual
    assert np.array_equal(f.fixed_point().x, e.x)
    assert not fit(grow).contracting()
    still = np.tile(x_star, (6, 1))  # already at the fixed point
    assert np.array_equal(fit(still).fixed_point().x, x_star) and fit(still).contracting()
    with pytest.raises(ValueError, match="at least 4"):
        extrapolate(X[:3])
