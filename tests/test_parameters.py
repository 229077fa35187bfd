"""Parameters: Table 1 defaults in SI, refusal of bad values, TOML round trip."""

from __future__ import annotations

import dataclasses
import math

import pytest

from gearbox_fmu.parameters import RPM, Parameters, info, names

# Table 1 of the paper as printed (value, unit as printed), converted to SI here.
MEGA, KILO, MICRO = 1e6, 1e3, 1e-6
TABLE_1_SI = {
    "z1": 20, "z2": 20,                                   # Number of teeth
    "rb1": 0.1, "rb2": 0.1,                               # Radius /m
    "m1": 100.0, "m2": 100.0,                             # Mass /kg
    "J1": 1.0, "J2": 1.0,                                 # Moment of inertia /(kg m^2)
    "Jd": 0.3, "Jg": 0.3,                                 # Moment of inertia /(kg m^2)
    "alpha": 20.0 * math.pi / 180.0,                      # Pressure angle /deg
    "km": 500 * MEGA,                                     # Mesh stiffness /(MN/m)
    "cm": 1.2 * KILO,                                     # Mesh damping /(kN s/m)
    "rho1": 15 * MICRO, "rho2": 15 * MICRO,               # Eccentricity /um
    "kt1": 9.0 * MEGA, "kt2": 9.0 * MEGA,                 # Torsional stiffness /(MN m/rad)
    "ct1": 400.0, "ct2": 400.0,                           # Torsional damping /(N m s/rad)
    "kx1": 100 * MEGA, "ky1": 100 * MEGA, "kx2": 100 * MEGA, "ky2": 100 * MEGA,  # /(MN/m)
    "cx1": 500.0, "cy1": 500.0, "cx2": 500.0, "cy2": 500.0,                      # /(N s/m)
    "em": 20 * MICRO,                                     # Error mean /um
    "er": 30 * MICRO,                                     # Error fluctuation /um
    "Tdm": 400.0, "Tgm": 400.0,                           # Torque mean /(N m)
    "Tdr": 300.0, "Tgr": 300.0,                           # Torque fluctuation /(N m)
    "b": 40 * MICRO,                                      # Backlash /um (half backlash, spec)
}


def test_table_1_defaults_in_si() -> None:
    p = Parameters()
    for name, value in TABLE_1_SI.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-12), name
    assert isinstance(p.z1, int) and isinstance(p.z2, int)
    # operating point and phases not in Table 1: Fig. 3's 500 r/min, zero phases, standard gravity
    assert p.omega1 == pytest.approx(500 * 2 * math.pi / 60, rel=1e-12)
    assert RPM == pytest.approx(2 * math.pi / 60, rel=1e-15)
    assert (p.phim, p.phid, p.phig) == (0.0, 0.0, 0.0)
    assert p.g == pytest.approx(9.81)


def test_every_field_has_unit_description_bound() -> None:
    for n in names():
        i = info(n)
        assert i["unit"] and i["description"] and i["bound"], n
    assert info("km")["unit"] == "N/m"
    with pytest.raises(KeyError):
        info("no_such_parameter")


def test_derived_speeds_and_periods() -> None:
    p = Parameters(z1=20, z2=30, omega1=300.0)
    assert p.omega2 == pytest.approx(300.0 * 20 / 30)
    assert p.omegam == pytest.approx(20 * 300.0)
    assert p.Tm == pytest.approx(2 * math.pi / 6000.0)
    # T is the smallest common period of omega1 t, omega2 t and omegam t: 3 input turns, 2 output turns
    assert p.T == pytest.approx(3 * 2 * math.pi / 300.0)
    for w in (p.omega1, p.omega2, p.omegam):
        turns = w * p.T / (2 * math.pi)
        assert turns == pytest.approx(round(turns), abs=1e-9)
    # the paper's T_r = 2 pi / omega1 = 0.12 s at 500 r/min, T_m = 6.0e-3 s
    q = Parameters()
    assert q.T == pytest.approx(0.12, rel=1e-12)
    assert q.Tm == pytest.approx(6.0e-3, rel=1e-12)


POSITIVE = ["m1", "m2", "J1", "J2", "Jd", "Jg", "km", "kt1", "kt2", "kx1", "ky1", "kx2", "ky2",
            "rb1", "rb2", "omega1"]
NON_NEGATIVE = ["cm", "ct1", "ct2", "cx1", "cy1", "cx2", "cy2", "b", "rho1", "rho2", "er", "g"]


def _refused(name: str, value: object, bound_words: tuple[str, ...]) -> str:
    with pytest.raises(ValueError) as exc:
        Parameters(**{name: value})
    msg = str(exc.value)
    assert name in msg, msg
    assert repr(value) in msg, msg
    for w in bound_words:
        assert w in msg, msg
    return msg


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_refused(name: str, value: float) -> None:
    _refused(name, value, ("> 0",))


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_negative_refused(name: str) -> None:
    _refused(name, -1e-6, (">= 0",))


@pytest.mark.parametrize("name", ["z1", "z2"])
@pytest.mark.parametrize("value", [0, -20, 20.5, 20.0, True, "20"])
def test_bad_tooth_counts_refused(name: str, value: object) -> None:
    _refused(name, value, ("positive integer",))


@pytest.mark.parametrize("name", ["m1", "km", "cm", "b", "em", "Tdm", "phim", "omega1"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_refused(name: str, value: float) -> None:
    _refused(name, value, ("finite",))


@pytest.mark.parametrize("value", [0.0, -0.1, math.pi / 2, 2.0])
def test_pressure_angle_bound(value: float) -> None:
    _refused("alpha", value, ("pi/2",))


@pytest.mark.parametrize("value", ["1", None, [1.0]])
def test_non_numbers_refused(value: object) -> None:
    _refused("m1", value, ("real number",))


def test_replace_validates_and_knows_names() -> None:
    p = Parameters()
    assert p.replace(km=1e8).km == 1e8
    assert p.km == 500e6  # frozen original unchanged
    with pytest.raises(ValueError, match="kx2"):
        p.replace(kx2=-5.0)
    with pytest.raises(KeyError, match="kmm"):
        p.replace(kmm=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.km = 1.0  # type: ignore[misc]


def test_zero_backlash_and_eccentricity_are_valid() -> None:
    p = Parameters(b=0.0, rho1=0.0, rho2=0.0, er=0.0, Tdr=0.0, Tgr=0.0)
    assert (p.b, p.rho1, p.rho2) == (0.0, 0.0, 0.0)
    # signed quantities may be negative: torques (back-side drive), mean error, phases
    Parameters(Tdm=-400.0, Tgm=-400.0, em=-2e-5, phim=-1.0, phid=4.0)


def test_toml_round_trip(tmp_path) -> None:
    p = Parameters(z1=17, z2=23, rb1=0.085, rb2=0.115, km=3.3e8, rho1=0.0, b=0.0, omega1=5000 * RPM,
                   alpha=math.radians(22.5), phim=0.3, Tdm=-123.4)
    path = tmp_path / "p.toml"
    p.to_toml(path)
    text = path.read_text()
    assert "[parameters]" in text and "[units]" in text
    q = Parameters.from_toml(path)
    assert q == p
    assert isinstance(q.z1, int)
    for n in names():  # exact floats, not rounded text
        assert getattr(q, n) == getattr(p, n), n


def test_toml_partial_unknown_and_bad(tmp_path) -> None:
    partial = tmp_path / "partial.toml"
    partial.write_text("[parameters]\nkm = 2.5e8\nz1 = 25\n")
    q = Parameters.from_toml(partial)
    assert q == Parameters(km=2.5e8, z1=25)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[parameters]\nk_mesh = 2.5e8\n")
    with pytest.raises(KeyError, match="k_mesh"):
        Parameters.from_toml(unknown)
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nm2 = -3.0\n")
    with pytest.raises(ValueError, match=r"m2=-3\.0.*> 0"):
        Parameters.from_toml(bad)


def test_a_session_validates_any_values_but_the_last_ones_again():
    """A session reuses the last validated Parameters only for values equal type for type: a
    changed value, or z1 as a float (20.0 == 20), is validated anew."""
    from gearbox_fmu.session import Session

    v = Parameters().as_dict()
    assert Session(dict(v)).params == Parameters()
    with pytest.raises(ValueError, match="z1=20.0"):
        Session({**v, "z1": float(v["z1"])})
    with pytest.raises(ValueError, match="km=-1.0"):
        Session({**v, "km": -1.0})
    s = Session({**v, "km": 2 * v["km"]})
    assert s.params.km == 2 * v["km"] and Session(dict(v)).params == Parameters()
