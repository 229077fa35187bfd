"""cosim.map_point: one grid point of a sweep, every branch, from the store's fields."""

import json

import numpy as np
import pytest
import xarray as xr

from cosim.map_point import select
from cosim.studies import POINCARE_VARS
from cosim.sweep_result import SweepResult

SPEEDS = np.array([100.0, 110.0, 120.0])
ER = np.array([10e-6, 30e-6])


def grid() -> xr.Dataset:
    """A 2-D continuation sweep's Dataset (branch × omega1 × er) with the store's point fields."""
    shape = (2, len(SPEEDS), len(ER))
    dims = ("branch", "omega1", "er")
    motion = np.full(shape, "1T", dtype=object)
    motion[1, 1, 1] = "chaotic"  # the down branch differs at (110 rad/s, 30 µm)
    P = np.full(shape + (20, len(POINCARE_VARS)), np.nan)
    k = np.arange(12)
    P[..., :12, POINCARE_VARS.index("x1")] = 1e-6 * np.cos(0.5 * k)
    P[..., :12, POINCARE_VARS.index("x1_dot")] = 1e-3 * np.sin(0.5 * k)
    fields = {
        "status": np.full(shape, "ok", dtype=object), "error": np.full(shape, "", dtype=object),
        "motion": motion, "impact": np.full(shape, "III", dtype=object),
        "contact": np.full(shape, "back-side impacts", dtype=object),
        "reason": np.full(shape, "Poincaré points repeat with period 1", dtype=object),
        "T": np.full(shape, 0.01), "lle": np.full(shape, np.nan), "k01": np.full(shape, np.nan),
        "d2": np.full(shape, 0.1), "n_transient": np.full(shape, 48), "n_periods": np.full(shape, 12),
        "settled": np.full(shape, 1), "jumps": np.full(shape, 1), "delta_max": np.full(shape, 60e-6),
        "delta_min": np.full(shape, -50e-6), "wall": np.full(shape, 0.0123),
    }
    fields["status"][0, 2, 0] = "failed"
    fields["error"][0, 2, 0] = "RuntimeError: diverged"
    ds = xr.Dataset({n: (dims, v) for n, v in fields.items()},
                    coords={"branch": ["up", "down"], "omega1": SPEEDS, "er": ER, "var": list(POINCARE_VARS)})
    ds["poincare"] = (dims + ("k", "var"), P)
    ds.attrs.update({"display_units": json.dumps({"er": "um"}), "param.b": 5e-5})
    return ds


def test_the_nearest_grid_point_on_every_branch_is_described():
    pt = SweepResult(grid()).point(omega1=111.0, er=29e-6)
    assert float(pt.ds.omega1) == 110.0 and float(pt.ds.er) == 30e-6
    text = pt.text()
    assert "omega1 = 110 rad/s (nearest to 111)" in text and "er = 30 µm (nearest to 29)" in text
    up, down = text.split("down branch:")
    assert up.split("up branch:")[1].strip().startswith("1T, impact III (double-sided impact")
    assert down.strip().startswith("chaotic, impact III")
    assert "transient 48 periods (0.48 s), settled as 1T after 1 jump; record 12 periods" in text
    assert "b = 50 µm" in text  # the sweep's own b, not Table 1's
    assert "worker time 12.3 ms" in text
    assert text.endswith("the branches differ in the motion class")
    assert str(pt) == text


def test_a_failed_branch_says_why_and_an_axis_of_one_value_may_be_left_out():
    ds = grid()
    text = select(ds, {"omega1": 120.0, "er": 10e-6}).text()
    assert "up branch: failed (RuntimeError: diverged)" in text
    one = ds.isel(er=[1])
    assert "er = 30 µm" in select(one, {"omega1": 100.0}).text()


@pytest.mark.parametrize(
    "at, message",
    [
        ({"omega1": 100.0, "er": 30e-6, "Tdr": 300.0}, "Tdr: not an axis of this sweep"),
        ({"omega1": 100.0}, "missing er"),
        ({"omega1": 130.0, "er": 30e-6}, "omega1 = 130 is off the grid"),
        ({"omega1": 100.0, "er": 45e-6},
         "er = 45 is off the grid: static transmission error fluctuation er [µm] runs from 10 to 30"),
    ],
)
def test_a_point_off_the_sweep_is_refused_by_name(at, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        select(grid(), at)


def test_the_poincare_section_of_each_branch_is_drawn(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    pt = select(grid(), {"omega1": 110.0, "er": 30e-6})
    axes = pt.plot()
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert labels == ["up: 1T, III", "down: chaos, III"]
    x, v = axes[0].lines[0].get_data()
    np.testing.assert_allclose(x, np.cos(0.5 * np.arange(12)))  # µm
    np.testing.assert_allclose(v, np.sin(0.5 * np.arange(12)))  # mm/s
    assert list(axes[1].lines[0].get_data()[0]) == list(range(1, 13))
    assert "[µm]" in axes[0].get_xlabel() and "[mm/s]" in axes[0].get_ylabel()
    path = pt.plot(tmp_path / "point.png")
    assert path.stat().st_size > 10_000


def test_an_axis_from_zero_is_shown_in_its_display_unit():
    ds = grid().assign_coords(er=[0.0, 30e-6])
    assert "er = 0 µm (nearest to 1)" in select(ds, {"omega1": 100.0, "er": 1e-6}).text()
    with pytest.raises(ValueError, match=r"er = 50 is off the grid: .* runs from 0 to 30"):
        select(ds, {"omega1": 100.0, "er": 50e-6})


def test_the_points_parameters_are_the_sweeps_base_with_its_axes():
    ds = grid()
    ds.attrs.update({"param.Tdr": 600.0, "param.z1": 20})
    p = select(ds, {"omega1": 120.0, "er": 10e-6}).parameters()
    assert (p.omega1, p.er, p.b, p.Tdr, p.z1) == (120.0, 10e-6, 5e-5, 600.0, 20)
    assert isinstance(p.z1, int)
