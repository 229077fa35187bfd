"""cosim.map_agreement: class agreement of a map's row with a 1-D sweep, split by coexistence."""

import numpy as np
import pytest
import xarray as xr

from cosim.map_agreement import GROUPS, agreement, agreement_by_coexistence, coexistence_summary, marked


def row(motion_up, motion_down, impact_up=None, impact_down=None, order=("branch", "omega1")):
    """A continuation row Dataset (branch × speed) with the given class labels."""
    n = len(motion_up)
    imp_u = impact_up if impact_up is not None else ["III"] * n
    imp_d = impact_down if impact_down is not None else ["III"] * n
    ds = xr.Dataset(
        {"motion": (("branch", "omega1"), np.array([motion_up, motion_down], dtype=object)),
         "impact": (("branch", "omega1"), np.array([imp_u, imp_d], dtype=object))},
        coords={"branch": ["up", "down"], "omega1": np.arange(n, dtype=float)},
    )
    return ds.transpose(*order)


def test_agreement_counts_each_class_and_both():
    down = ["1T", "QP", "chaos", "2T"]
    a = row(["1T", "1T", "chaos", "2T"], down, ["III"] * 4, ["III", "III", "II", "II"])
    b = row(["1T", "2T", "chaos", "2T"], down, ["III"] * 4, ["III", "III", "III", "II"])
    ag = agreement(a, b)
    assert ag.n == 8
    assert ag.motion == pytest.approx(7 / 8)
    assert ag.impact == pytest.approx(7 / 8)
    assert ag.both == pytest.approx(6 / 8)
    assert "87.5%" in str(ag)
    where = np.zeros((2, 4), dtype=bool)
    where[0, :2] = True
    assert agreement(a, b, where).motion == pytest.approx(0.5)
    assert agreement(a, b, np.zeros((2, 4), bool)).n == 0


def test_agreement_follows_dims_not_storage_order():
    a = row(["1T", "2T"], ["QP", "chaos"])
    assert agreement(a, a.transpose("omega1", "branch")).motion == 1.0


def test_agreement_refuses_other_points():
    with pytest.raises(ValueError, match="must be the same"):
        agreement(row(["1T"] * 3, ["1T"] * 3), row(["1T"] * 4, ["1T"] * 4))
    with pytest.raises(ValueError, match="where has shape"):
        agreement(row(["1T"] * 3, ["1T"] * 3), row(["1T"] * 3, ["1T"] * 3), np.ones(3, bool))


def test_marked_needs_both_branches():
    assert marked(row(["1T", "2T"], ["1T", "QP"])).tolist() == [False, True]
    with pytest.raises(ValueError, match="up and down"):
        marked(row(["1T", "2T"], ["1T", "QP"]).sel(branch="up"))


def test_speeds_are_split_by_which_sweep_marks_them():
    # speeds: 0 neither marks (agree), 1 neither marks (differ), 2 both mark (swapped),
    # 3 only the map marks, 4 only the studies mark
    m = row(["1T", "1T", "2T", "1T", "QP"], ["1T", "1T", "QP", "2T", "QP"])
    s = row(["1T", "3T", "QP", "1T", "QP"], ["1T", "3T", "2T", "1T", "1T"])
    g = agreement_by_coexistence(m, s)
    assert set(g) == {"all", *GROUPS}
    assert (g["neither"].n, g["neither"].motion) == (4, 0.5)
    assert (g["both"].n, g["both"].motion) == (2, 0.0)
    assert (g["first only"].n, g["first only"].motion) == (2, 0.5)
    assert (g["second only"].n, g["second only"].motion) == (2, 0.5)
    assert g["all"].n == sum(g[k].n for k in GROUPS) == 10
    text = coexistence_summary(m, s)
    assert text.count("\n") == len(GROUPS) - 1 and "neither row's branches differ" in text
    assert "only the studies' branches" in text
    assert "only the 3 s sweep's branches" in coexistence_summary(m, s, ("the 6 s sweep", "the 3 s sweep"))


def test_row_figure_is_written_and_needs_a_reference(tmp_path):
    from cosim.map_agreement import plot_row_agreement

    m = row(["1T", "1T", "2T", "1T", "QP"], ["1T", "1T", "QP", "2T", "QP"])
    s = row(["1T", "3T", "QP", "1T", "QP"], ["1T", "3T", "2T", "1T", "1T"])
    rows = {"the map": m, "the studies' sweep": s, "another sweep": s}
    png = plot_row_agreement(rows, tmp_path / "a" / "r.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="at least one reference"):
        plot_row_agreement({"the map": m}, tmp_path / "x.png")


def test_pooled_agreement_weights_each_set_by_its_points():
    from cosim.map_agreement import Agreement, pooled

    a = Agreement(1.0, 0.5, 0.5, 2)
    b = Agreement(0.5, 1.0, 0.5, 6)
    p = pooled([a, b, Agreement(float("nan"), float("nan"), float("nan"), 0)])
    assert (p.n, p.motion, p.impact, p.both) == (8, pytest.approx(5 / 8), pytest.approx(7 / 8), 0.5)
    assert pooled([]).n == 0
    m = row(["1T", "2T", "QP"], ["1T", "2T", "1T"])
    s = row(["1T", "3T", "QP"], ["1T", "3T", "QP"])
    g = agreement_by_coexistence(m, s)
    whole, parts = g["all"], pooled([g[k] for k in GROUPS])
    assert parts.n == whole.n == 6
    assert (parts.motion, parts.impact, parts.both) == pytest.approx((whole.motion, whole.impact, whole.both))
