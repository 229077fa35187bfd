"""The sweep claims' forensics: the screen is a relaxation of each claim's check (it can only let
more variants through), the finalists are the passing then the nearest, the two searches merge,
the sweep engine runs a start state and the printed equations, and the causes quote their own
measurements."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (before any pythonfmu FMU)
import xarray as xr

from cosim import claims as cl
from cosim.causes import from_sweep_scans, screen_text
from cosim.checks import REPRODUCED
from cosim.forensics import merge
from cosim.forensics_sweeps import SCREEN_GRIDS, check, nearest

DATA = Path(__file__).resolve().parent / "data"
CLASSES = np.array(["1T", "2T", "chaotic", "quasi-periodic", "undecided"])


def fake_sweep(values, motion, amp=None) -> xr.Dataset:
    order = np.arange(0, 41) / 2
    A = np.full((2, len(values), order.size), 1e-9)
    A[:, :, 40] = 1.0 if amp is None else amp
    return xr.Dataset(
        {"A_x1": (("branch", "value", "order"), A), "motion": (("branch", "value"), motion)},
        coords={"branch": ["up", "down"], "value": np.asarray(values, float), "order": order},
        attrs={"param.z1": 20})


@pytest.mark.parametrize("cid, fig", [("fig7b", "fig7"), ("fig11b", "fig11"), ("fig15b", "fig15")])
def test_range_screen_is_looser_than_the_claim(cid, fig):
    rng = np.random.default_rng(1)
    values = SCREEN_GRIDS[fig]
    for _ in range(200):
        ds = fake_sweep(values, rng.choice(CLASSES, size=(2, len(values))))
        full, scr = check(cid, ds, "x1", screen=False), check(cid, ds, "x1", screen=True)
        assert scr.margin >= full.margin - 1e-12
        if full.verdict == REPRODUCED:
            assert scr.verdict == REPRODUCED
    # a point that repeats is periodic on the screen too: all 1T fails every chaotic range
    ds = fake_sweep(values, np.full((2, len(values)), "1T"))
    assert check(cid, ds, "x1", screen=True).verdict != REPRODUCED


def test_jump_screen_is_looser_than_the_claim():
    rng = np.random.default_rng(2)
    w = SCREEN_GRIDS["fig7"]
    for _ in range(200):
        amp = rng.uniform(0.5, 2.0, size=(2, len(w)))
        ds = fake_sweep(w, rng.choice(CLASSES, size=(2, len(w))), amp)
        full, scr = check("fig7a-jump", ds, "x1", screen=False), check("fig7a-jump", ds, "x1", screen=True)
        if np.isfinite(full.margin):
            assert scr.margin >= full.margin - 1e-12
        assert full.verdict != REPRODUCED or scr.verdict == REPRODUCED


def test_finalists_pass_first_then_nearest_and_skip_failed_points():
    per = {"Table 1": {"m": 0.9, "v": "differs"},
           "a": {"m": 0.5, "v": "differs"}, "b": {"m": 1.2, "v": REPRODUCED},
           "c": {"m": 0.8, "v": "differs"}, "d": {"m": 5.0, "v": "differs", "failed": 3},
           "e": {"m": None, "v": "diverged"}}
    assert nearest(per, 2) == ["b", "c"]
    assert nearest(per, 9) == ["b", "c", "a"]
    peak = {"x": {"m": 0.2, "v": "differs", "linear_m": 1.5},
            "y": {"m": 0.9, "v": "differs", "linear_m": 0.3}}
    assert nearest(peak, 1) == ["x"]  # the peak: the linear screen passes


def test_the_two_searches_keep_each_others_entries():
    points = {"claims": {"fig3a": {"tried": 318, "flips": []}, "fig7b": {"note": "a sweep claim"}},
              "variants": 318, "wall_s": 10.0}
    sweeps = {"claims": {"fig7b": {"search": "sweeps", "tried": 318, "flips": []}}, "sweep_search": {"x": 1}}
    both = merge(points, sweeps, sweeps=True)
    assert both["claims"]["fig3a"] == points["claims"]["fig3a"]
    assert both["claims"]["fig7b"]["search"] == "sweeps" and both["sweep_search"] == {"x": 1}
    again = merge(both, points, sweeps=False)  # a new point search keeps the sweep search
    assert again["claims"]["fig7b"]["search"] == "sweeps" and again["sweep_search"] == {"x": 1}
    assert again["wall_s"] == 10.0


def test_sweep_scan_causes_quote_each_value():
    t = {"assumption": "transient", "quantity": "share"}
    scans = {"rows": [
        {**t, "value": "0.5 s", "claim": "fig7b", "verdict": "partly", "measured": "3 of 8", "margin": 0.375},
        {**t, "value": "6 s", "claim": "fig7b", "verdict": "partly", "measured": "4 of 8", "margin": 0.5},
        {"assumption": "transient", "value": "6 s", "claim": "fig15b", "verdict": REPRODUCED,
         "measured": "7 of 7", "margin": 1.0, "quantity": "share"}]}
    a, b = from_sweep_scans("fig7b", scans), from_sweep_scans("fig15b", scans)
    assert "0.5 s 0.375" in a and "6 s 0.5" in a and "no scanned" in a
    assert "holds with transient 6 s" in b and "7 of 7" in b
    assert from_sweep_scans("fig11b", scans) == ""
    jump = {"m": 0.8, "x": {"ratio_max": 1.23, "at": 230.0}}
    assert screen_text("fig7a-jump", jump) == "ratio 1.23 at 230 rad/s"


def test_committed_causes_are_each_claims_own():
    """Two non-reproduced claims of the committed quick run share no cause text."""
    for mode in ("quick", "full"):
        ref = json.loads((DATA / f"claims_{mode}.json").read_text(encoding="utf-8"))
        causes = [c["cause"] for c in ref["claims"] if c["verdict"] != REPRODUCED]
        assert all(causes) and len(set(causes)) == len(causes), mode


def test_sweep_engine_runs_a_start_state_and_the_printed_equations(fmu_path):
    import dataclasses

    from cosim.studies import Settings
    from cosim.sweep import sweep

    st = Settings(t_transient=0.05, t_transient_cont=0.02, n_poincare=4, n_window=2, samples_per_T=40,
                  lle_periods=0)
    w = (300.0, 320.0)
    eq = sweep("omega1", w, st=st, n_chunks=1, workers=0, fmu=fmu_path, progress=False, branches=("up",))
    zero = sweep("omega1", w, st=st, n_chunks=1, workers=0, fmu=fmu_path, progress=False, branches=("up",),
                 variant={"init": "zero"})
    y0 = zero.ds.y0.sel(branch="up").values
    assert np.all(y0[0] == 0.0) and not np.all(eq.ds.y0.sel(branch="up").values[0] == 0.0)
    lib = dataclasses.replace(st, backend="library")
    spec = sweep("omega1", w, st=lib, n_chunks=1, workers=0, progress=False, branches=("up",))
    printed = sweep("omega1", w, st=lib, n_chunks=1, workers=0, progress=False, branches=("up",),
                    variant={"equations": "printed"})
    assert not np.allclose(spec.ds.y_end.values, printed.ds.y_end.values, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="library back end"):
        sweep("omega1", w, st=st, n_chunks=1, workers=0, fmu=fmu_path, progress=False, branches=("up",),
              variant={"equations": "printed"})
    with pytest.raises(ValueError, match="temporary store"):
        sweep("omega1", w, st=lib, workers=0, progress=False, store="unused", variant={"init": "zero"})


def test_claims_read_from_sweeps_name_the_transient_and_initial_state():
    for c in cl.CLAIMS:
        if c.study.startswith("sweep:"):
            assert {"transient", "initial_state"} <= set(c.assumptions), c.id


def test_an_earlier_screen_is_reused_only_with_the_same_settings_grids_and_variants():
    import dataclasses

    from cosim.forensics_sweeps import SCREEN_PERIODS, _reusable
    from cosim.reproduce import make_plan

    st = dataclasses.replace(make_plan(True).sweep_settings, backend="library", n_poincare=SCREEN_PERIODS,
                             lle_periods=0)
    choice = {"er_speed": "650.0"}
    entry = {"search": "sweeps", "screen": {"Table 1": {}, "a": {}}, "printed": {"verdict": "partly"}}
    prev = {"choices": choice, "claims": {"fig7b": entry},
            "sweep_search": {"screen_settings": st.as_dict(), "grids": {"fig7": list(SCREEN_GRIDS["fig7"])},
                             "printed_breaks": [], "printed_flips": []}}
    got = _reusable(prev, st, choice, {"Table 1", "a"}, {"fig7": ["fig7b"]})
    assert got["fig7b"] is entry and got["_printed"] == ([], [])
    assert "fig7b" not in _reusable(prev, st, choice, {"Table 1", "a", "b"}, {"fig7": ["fig7b"]})
    assert _reusable(prev, dataclasses.replace(st, n_poincare=30), choice, {"Table 1", "a"},
                     {"fig7": ["fig7b"]}) == {}
    assert _reusable(prev, st, {"er_speed": "500.0"}, {"Table 1", "a"}, {"fig7": ["fig7b"]}) == {}


def test_saved_scans_rebuild_the_causes_of_a_report_only_run():
    """scans.json keeps each claim's margin, so a report rebuilt from saved data quotes the scans."""
    from cosim.causes import from_scans
    from cosim.checks import DIFFERS, Outcome
    from cosim.scans import ScanResult, table

    res = ScanResult()
    for v, m in ((0.5, 0.4), (1.5, 0.7), (3.0, 1.2)):
        row = cl.Row(cl.BY_ID["fig3a"], Outcome(REPRODUCED if m >= 1 else DIFFERS, "", {}, m))
        res.record("transient", v, [row])
    res.choice["transient"], res.how["transient"] = 1.5, "test"
    saved = json.loads(json.dumps({"choices": {"transient": "1.5"}, "how": res.how, "scans": table(res)}))
    back = ScanResult.from_table(saved)
    assert back.choice["transient"] == 1.5 and back.held == res.held
    assert from_scans("fig3a", back) == from_scans("fig3a", res)
    assert "3 s" in from_scans("fig3a", back)[0]
