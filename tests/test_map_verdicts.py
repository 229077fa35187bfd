"""cosim.map_verdicts: differing classes checked by the Floquet multipliers of the nT orbits,
shot through the real FMU."""

import dataclasses
import math

import numpy as np
import pytest
import xarray as xr

from cosim.map_verdicts import OrbitCheck, orbit_checks, period_of, point_verdicts, verdict_counts
from cosim.orbit_fmu import PeriodMapFMU
from cosim.shooting import ShootingMap, transient_guess
from gearbox_fmu.parameters import Parameters

W = 300.0  # Table 1 at 300 rad/s: a stable 1T orbit with impacts (tests/test_orbits.py)


def rows(motion_a, motion_b, y_a, y_b) -> tuple[xr.Dataset, xr.Dataset]:
    """Two one-speed continuation rows (branch × omega1) with classes and end states."""
    def one(motion, y):
        return xr.Dataset(
            {"motion": (("branch", "omega1"), np.array([[motion], [motion]], dtype=object)),
             "y_end": (("branch", "omega1", "state"), np.array([[y], [y]]))},
            coords={"branch": ["up", "down"], "omega1": [W]},
        )
    return one(motion_a, y_a), one(motion_b, y_b)


@pytest.fixture(scope="module")
def states(fmu_path):
    """A state near the 1T orbit (1 s of transient) and one early in the transient (0.05 s)."""
    p = Parameters(omega1=W)
    with PeriodMapFMU(fmu_path) as fmu:
        pm = ShootingMap(fmu)
        return transient_guess(pm, p, 1.0), transient_guess(pm, p, 0.05)


def test_a_stable_orbit_supports_the_sweep_that_found_it(fmu_path, states):
    near, early = states
    a, b = rows("1T", "quasi-periodic", near, early)
    where = np.ones((2, 1), bool)
    where[1] = False  # the up branch only
    checks = orbit_checks(fmu_path, Parameters(), a, b, where)
    assert len(checks) == 1
    c = checks[0]
    assert (c.branch, c.shot, c.n, c.found, c.closes_after) == ("up", 0, 1, True, None)
    assert 0.0 < c.radius < 1.0 and c.verdict == "first"
    assert c.from_other == pytest.approx(c.radius, abs=1e-6)  # the same orbit from the other state
    assert "-> A" in c.text(("A", "B")) and "stable" in c.text(("A", "B"))
    assert verdict_counts(checks) == {"first": 1}


def test_a_2T_class_on_a_1T_orbit_is_found_to_close_after_one_period(fmu_path, states):
    near, _ = states
    a, b = rows("2T", "1T", near, near)
    where = np.array([[True], [False]])
    checks = orbit_checks(fmu_path, Parameters(), a, b, where)
    assert [(c.shot, c.n) for c in checks] == [(0, 2), (1, 1)]  # both nT classes shot
    two, one = checks
    assert two.found and two.closes_after == 1 and two.verdict == "second"
    assert one.found and one.closes_after is None and one.verdict == "second"
    assert "closes after 1 period(s): the 1T orbit" in two.text(("A", "B"))
    assert point_verdicts(checks) == {(W, "up"): "second"}


def test_only_differing_points_where_asked_are_checked(fmu_path, states):
    near, early = states
    a, b = rows("1T", "1T", near, early)
    assert orbit_checks(fmu_path, Parameters(), a, b, np.ones((2, 1), bool)) == []
    a, b = rows("chaotic", "quasi-periodic", near, early)  # no nT class: nothing to shoot
    assert orbit_checks(fmu_path, Parameters(), a, b, np.ones((2, 1), bool)) == []


@pytest.mark.parametrize(
    "classes, shot, found, radius, closes, verdict",
    [
        (("1T", "chaotic"), 0, False, math.nan, None, "second"),  # no orbit: the other class stands
        (("1T", "chaotic"), 0, True, 1.02, None, "second"),  # unstable: likewise
        (("2T", "1T"), 0, True, 0.99, 1, "second"),  # the 2T is the other's 1T orbit
        (("4T", "1T"), 0, True, 0.99, 2, "neither"),  # it closes after 2: neither class
        (("2T", "4T"), 0, False, math.nan, None, "neither"),
        (("QP", "3T"), 1, True, 0.5, None, "second"),
    ],
)
def test_verdicts_follow_the_orbit_found(classes, shot, found, radius, closes, verdict):
    c = OrbitCheck(300.0, "up", classes, shot, period_of(classes[shot]), found, radius, closes)
    assert c.verdict == verdict


def test_a_point_whose_two_classes_are_both_stable_orbits_has_both():
    def check(shot, classes, radius, closes=None):
        return OrbitCheck(400.0, "down", classes, shot, period_of(classes[shot]), True, radius, closes)

    both = [check(0, ("4T", "1T"), 0.95), check(1, ("4T", "1T"), 0.987)]
    first = [check(0, ("4T", "1T"), 0.95), check(1, ("4T", "1T"), 1.01)]
    none = [check(0, ("4T", "1T"), 0.95, closes=2)]
    assert point_verdicts(both) == {(400.0, "down"): "both"}
    assert point_verdicts(first) == {(400.0, "down"): "first"}
    assert point_verdicts(none) == {(400.0, "down"): "neither"}
    two_branches = both + [dataclasses.replace(c, branch="up") for c in first]
    assert verdict_counts(two_branches) == {"both": 1, "first": 1}


def test_period_of_reads_nT_classes_only():
    got = [period_of(m) for m in ("1T", "12T", "quasi-periodic", "chaotic", "≥8T", "T")]
    assert got == [1, 12, None, None, None, None]
