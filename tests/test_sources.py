"""Source models in-process (cosim.sources, cosim.wind) against their formulas and the standards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from cosim import wind
from cosim.figures_sources import wind_spectrum_figure
from cosim.sources import SOURCES, GeneratorLoad, HarmonicTorque, WindTorque
from gearbox_fmu import RPM, Parameters

T = np.linspace(0.0, 0.37, 41)


# ------------------------------------------------------------------------------ protocol
@pytest.mark.parametrize("cls", list(SOURCES.values()))
def test_protocol_declarations(cls):
    m = cls().setup()
    assert SOURCES[cls.name] is cls
    for n in cls.outputs:
        assert isinstance(m.get(n), float)
        assert n in cls.units and n in cls.descriptions
    for n in (*cls.parameters, *cls.inputs):
        assert n in cls.descriptions
    assert set(cls.tunable) <= set(cls.parameters)
    assert set(cls.input_start) == set(cls.inputs)


def test_defaults_match_the_gearbox():
    p = Parameters()
    h, g = HarmonicTorque(), GeneratorLoad()
    assert (h.get("Tm"), h.get("Tr"), h.get("omega")) == (p.Tdm, p.Tdr, p.omega1)
    assert (g.get("Tgm"), g.get("Tgr"), g.get("omega2")) == (p.Tgm, p.Tgr, p.omega2)
    w = WindTorque()
    assert (w.get("omega1"), w.get("Tdm")) == (p.omega1, p.Tdm)


def test_do_step_moves_the_clock_and_get_answers_the_inputs():
    g = GeneratorLoad(law=2, Tgm=400.0, k=300.0, omega_sync=50.0).setup(t0=1.0)
    assert g.time == 1.0
    assert g.do_step(1.0, 0.25) is True and g.time == 1.25
    g.set("omega_g", 51.0)
    assert g.get("Tg") == pytest.approx(400.0 + 300.0 * 1.0)  # same instant, new input
    h = HarmonicTorque(Tm=10.0, Tr=2.0, omega=3.0).setup()
    h.do_step(0.0, 0.5)
    assert h.get("T") == pytest.approx(10.0 + 2.0 * math.sin(1.5))


def test_bad_input_is_refused_with_its_name():
    with pytest.raises(ValueError, match="no parameter or input 'Tx'"):
        HarmonicTorque(Tx=1.0)
    with pytest.raises(ValueError, match="omega=-1"):
        HarmonicTorque(omega=-1.0).setup()
    with pytest.raises(ValueError, match="law=5"):
        GeneratorLoad(law=5).setup()
    with pytest.raises(ValueError, match="law=1.5"):
        GeneratorLoad(law=1.5)
    with pytest.raises(ValueError, match="turbulence_class='D'"):
        WindTorque(turbulence_class="D").setup()
    with pytest.raises(ValueError, match="cp_set='betz'"):
        WindTorque(cp_set="betz").setup()
    with pytest.raises(ValueError, match="V_mean=0"):
        WindTorque(V_mean=0.0).setup()
    w = WindTorque().setup()
    with pytest.raises(ValueError, match="seed of WindTorque is fixed"):
        w.set("seed", 3)
    with pytest.raises(RuntimeError, match="setup"):
        HarmonicTorque().evaluate(0.0)
    h = HarmonicTorque().setup()
    with pytest.raises(ValueError, match="omega=-2"):
        h.set("omega", -2.0)  # tunable, still validated
    assert h.get("omega") == Parameters().omega1  # and the old value kept


@pytest.mark.parametrize("cls", [HarmonicTorque, WindTorque, GeneratorLoad])
def test_every_real_parameter_has_physical_limits(cls):
    """Beyond its upper limit every real parameter is refused, naming value, unit and bound."""
    reals = [n for n, v in cls.parameters.items() if isinstance(v, float)]
    for name in reals:
        assert name in cls.limits, name
        lo, hi = cls.limits[name]
        assert lo <= cls.parameters[name] <= hi
        with pytest.raises(ValueError, match=f"{name}=") as exc:
            cls(**{name: hi * 10 + 1}).setup()
        assert "must be" in str(exc.value)


def test_wind_series_length_is_bounded():
    with pytest.raises(ValueError, match="would not fit in memory"):
        WindTorque(duration=1e7, dt_wind=1e-3).setup()


# ------------------------------------------------------------------------------ harmonic, generator
def test_harmonic_torque_eq7():
    h = HarmonicTorque(Tm=400.0, Tr=300.0, omega=500 * RPM, phi=0.3).setup()
    np.testing.assert_allclose(h.evaluate(T)["T"], 400.0 + 300.0 * np.sin(500 * RPM * T + 0.3), rtol=0,
                               atol=1e-12)
    h.set("Tr", 0.0)  # tunable
    assert h.evaluate(0.1)["T"] == 400.0


def test_generator_laws():
    w2 = 500 * RPM
    g = GeneratorLoad(law=0, Tgm=400.0, Tgr=300.0, omega2=w2, phig=-0.2).setup()
    np.testing.assert_allclose(g.evaluate(T, omega_g=0.0)["Tg"], 400.0 + 300.0 * np.sin(w2 * T - 0.2),
                               atol=1e-12)
    w = np.linspace(-10.0, 80.0, 19)
    g = GeneratorLoad(law=1, K=0.2).setup()
    np.testing.assert_allclose(g.evaluate(0.3, omega_g=w)["Tg"], 0.2 * w * np.abs(w), atol=1e-12)
    g = GeneratorLoad(law=2, Tgm=400.0, k=380.0, omega_sync=w2).setup()
    np.testing.assert_allclose(g.evaluate(0.3, omega_g=w)["Tg"], 400.0 + 380.0 * (w - w2), atol=1e-9)
    # defaults: the load is Tgm at the nominal output speed for every law with feedback
    for law in (1, 2):
        assert GeneratorLoad(law=law).setup().evaluate(0.0, omega_g=w2)["Tg"] == pytest.approx(400.0)


# ------------------------------------------------------------------------------ IEC turbulence, Kaimal
def test_iec_turbulence_parameters():
    # sigma1 = I_ref (0.75 V + 5.6), L1 = 8.1 * 0.7 min(z, 60 m), by hand
    assert wind.turbulence(10.0, 30.0, "A") == pytest.approx((0.16 * 13.1, 8.1 * 21.0))
    assert wind.turbulence(12.0, 80.0, "b") == pytest.approx((0.14 * 14.6, 8.1 * 42.0))
    assert wind.turbulence(8.0, 60.0, "C")[0] == pytest.approx(0.12 * 11.6)
    f, V, s, L = 0.05, 10.0, 2.0, 170.0
    n = f * L / V
    assert f * wind.kaimal_psd(f, V, s, L) / s**2 == pytest.approx(4 * n / (1 + 6 * n) ** (5 / 3))


def test_series_spectrum_matches_kaimal():
    w = WindTorque(V_mean=10.0, z_hub=30.0, turbulence_class="A", duration=3600.0, dt_wind=0.05,
                   seed=7).setup()
    t, v = w.series()
    sigma1, L1 = w.get("sigma1"), w.get("L1")
    assert v.mean() == pytest.approx(10.0, abs=1e-9)
    # periodic synthesis: the one-period periodogram is the target at every resolved frequency
    n = v.size
    per = 2.0 * np.abs(np.fft.rfft(v - v.mean())) ** 2 / (n**2 * (1.0 / (n * 0.05)))
    fk = np.arange(per.size) / (n * 0.05)
    np.testing.assert_allclose(per[1:-1], wind.kaimal_psd(fk[1:-1], 10.0, sigma1, L1), rtol=1e-9)
    # a standard PSD estimate: band-averaged within 10 % of the target over three decades
    f, S = welch(v - v.mean(), fs=20.0, nperseg=2**14)
    target = wind.kaimal_psd(f, 10.0, sigma1, L1)
    for lo, hi in ((0.01, 0.1), (0.1, 1.0), (1.0, 9.0)):
        m = (f >= lo) & (f < hi)
        assert np.mean(S[m]) / np.mean(target[m]) == pytest.approx(1.0, abs=0.10), (lo, hi)
    # variance: the spectrum's integral over [1/duration, Nyquist], a little under sigma1^2
    assert v.std() == pytest.approx(sigma1, rel=0.03) and v.std() < sigma1


def test_seed_reproducibility():
    a = WindTorque(seed=3, duration=200.0).setup().series()[1]
    b = WindTorque(seed=3, duration=200.0).setup().series()[1]
    c = WindTorque(seed=4, duration=200.0).setup().series()[1]
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1.0  # m/s
    assert WindTorque(I_ref=0.0, duration=200.0).setup().series()[1] == pytest.approx(10.0)


def test_wind_is_periodic_and_interpolated():
    w = WindTorque(duration=100.0, dt_wind=0.5).setup()
    t, v = w.series()
    np.testing.assert_allclose(w.wind_speed(t), v, atol=1e-12)
    np.testing.assert_allclose(w.wind_speed(t + 100.0), v, atol=1e-9)
    np.testing.assert_allclose(w.wind_speed(0.25), 0.5 * (v[0] + v[1]))
    np.testing.assert_allclose(w.wind_speed(99.75), 0.5 * (v[-1] + v[0]))


# ------------------------------------------------------------------------------ Cp and the rotor
def test_cp_heier_published_optimum():
    # Simscape "Wind Turbine" block (after Heier 1998): Cp_max = 0.48 at lambda = 8.1, beta = 0
    lam, cmax = wind.cp_optimum("heier")
    assert lam == pytest.approx(8.1, abs=0.05) and cmax == pytest.approx(0.48, abs=0.002)
    grid = np.linspace(2.0, 14.0, 241)
    betas = np.array([0.0, 1.0, 2.0, 5.0, 10.0, 20.0])
    best = [np.max(wind.cp(grid, b, "heier")) for b in betas]
    assert np.all(np.diff(best) < 0)  # pitching away from 0 deg only loses power
    for name in wind.CP_SETS:
        assert 0.3 < wind.cp_optimum(name)[1] < wind.BETZ


def test_cp_slootweg_formula_by_hand():
    lam, beta = 7.0, 2.0
    inv = 1.0 / (lam - 0.02 * beta) + 0.003 / (beta**3 + 1)
    by_hand = 0.73 * (151 * inv - 0.58 * beta - 0.002 * beta**2.14 - 13.2) * math.exp(-18.4 * inv)
    assert float(wind.cp(lam, beta, "slootweg2003")) == pytest.approx(by_hand, rel=1e-12)


@pytest.mark.parametrize("V_mean, omega1, Tdm, cp_set", [(10.0, 500 * RPM, 400.0, "heier"),
                                                         (7.0, 330.0, 250.0, "slootweg2003")])
def test_mean_torque_at_mean_wind_is_Tdm(V_mean, omega1, Tdm, cp_set):
    w = WindTorque(V_mean=V_mean, omega1=omega1, Tdm=Tdm, cp_set=cp_set).setup()
    assert w.torque(V_mean) == pytest.approx(Tdm, rel=1e-9)
    # the sizing is a power balance through a lossless gear: P(V_mean) = Tdm omega1
    R = w.get("R_rotor")
    lam_opt, cp_max = wind.cp_optimum(cp_set)
    assert 0.5 * 1.225 * math.pi * R**2 * V_mean**3 * cp_max == pytest.approx(Tdm * omega1, rel=1e-9)
    assert w.get("omega_rotor") * R / V_mean == pytest.approx(lam_opt)
    assert w.get("gear_ratio") == pytest.approx(omega1 / w.get("omega_rotor"))
    # steady wind: the torque output is Tdm at all times
    s = WindTorque(V_mean=V_mean, omega1=omega1, Tdm=Tdm, cp_set=cp_set, I_ref=0.0).setup()
    np.testing.assert_allclose(s.evaluate(T)["T"], Tdm, rtol=1e-9)


def test_default_turbine_is_a_small_one():
    w = WindTorque().setup()
    R, rpm = w.get("R_rotor"), w.get("omega_rotor") / RPM
    assert 3.0 < R < 8.0 and 80.0 < rpm < 250.0  # ~20 kW class
    assert 2.0 < w.get("gear_ratio") < 6.0


def test_turbulent_torque_follows_the_wind():
    w = WindTorque(duration=600.0).setup()
    t = np.arange(0.0, 600.0, 0.05)
    out = w.evaluate(t)
    np.testing.assert_allclose(out["T"], w.torque(out["V"]))
    assert np.corrcoef(out["T"], out["V"])[0, 1] > 0.9
    assert np.mean(out["T"]) > 400.0 * 0.95  # V^3 is convex, Cp(lambda) concave: near Tdm
    assert np.all(out["T"] >= 0.0)


def test_speed_feedback():
    w0 = WindTorque(speed_feedback=0).setup()
    w1 = WindTorque(speed_feedback=1).setup()
    omega1 = w1.get("omega1")
    assert w1.evaluate(3.0, omega_d=omega1)["T"] == pytest.approx(w0.evaluate(3.0)["T"])
    assert w0.evaluate(3.0, omega_d=1.2 * omega1)["T"] == w0.evaluate(3.0)["T"]  # input ignored
    # steady wind at V_mean: above the optimum lambda the torque falls with speed
    s = WindTorque(speed_feedback=1, I_ref=0.0).setup()
    n, R = s.get("gear_ratio"), s.get("R_rotor")
    for k in (0.8, 1.2):
        om = k * omega1
        lam = om / n * R / 10.0
        by_hand = 0.5 * 1.225 * math.pi * R**2 * 1e3 * float(wind.cp(lam, 0.0, "heier")) / (om / n) / n
        assert s.evaluate(0.0, omega_d=om)["T"] == pytest.approx(by_hand, rel=1e-9)


def test_wind_spectrum_figure(tmp_path):
    fig = wind_spectrum_figure(WindTorque(duration=1200.0))
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert "[Hz]" in ax.get_xlabel() and "/Hz]" in ax.get_ylabel()
    path = tmp_path / "wind_spectrum.png"
    fig.savefig(path, dpi=80)
    assert path.stat().st_size > 10_000


@pytest.mark.parametrize("params", [
    {}, {"cp_set": "slootweg2003", "beta": math.radians(3.0), "speed_feedback": 1},
    {"V_mean": 4.0, "I_ref": 0.5, "speed_feedback": 1}])
def test_wind_scalar_path_equals_array_path(params):
    """The per-instant float path (used per FMU step) and the vectorised path agree."""
    w = WindTorque(duration=300.0, **params).setup()
    rng = np.random.default_rng(1)
    t = rng.uniform(0.0, 900.0, 300)
    om = w.get("omega1") * rng.uniform(0.0, 2.0, 300)
    arr = w.evaluate(t, omega_d=om)
    one = [w.evaluate(float(a), omega_d=float(b)) for a, b in zip(t, om, strict=True)]
    np.testing.assert_allclose([o["V"] for o in one], arr["V"], rtol=1e-13)
    np.testing.assert_allclose([o["T"] for o in one], arr["T"], rtol=1e-11, atol=1e-9)
    if "I_ref" in params:
        assert np.any(arr["V"] < WindTorque.V_MIN) and np.any(arr["T"] == 0.0)  # floors exercised
