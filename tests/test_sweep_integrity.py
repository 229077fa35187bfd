"""The sweep engine's guarantees with real processes and real files: a damaged point file is found,
named and recomputed; a continuation resumes to the same numbers; a SIGKILLed sweep leaves no
worker; bad definitions are refused before any work; Dask and the local pool agree."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from cosim import point_file
from cosim.store import CHECKSUMS, Store
from cosim.studies import Settings
from cosim.sweep import run_sweep
from cosim.sweep_result import SweepResult
from cosim.sweep_spec import SweepSpec

ROOT = Path(__file__).resolve().parent.parent
ST = Settings(t_transient=0.2, t_transient_cont=0.05, n_poincare=10, n_window=2, samples_per_T=64,
              steps_per_T=32)


def _same(a, b) -> None:
    for k in ("poincare", "y0", "y_end", "delta_max", "k01", "A_x1"):
        np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)
    for k in ("motion", "impact", "status", "position", "chunk_id"):
        assert (a[k].values == b[k].values).all(), k


@pytest.fixture(scope="module")
def continued(tmp_path_factory, fmu_path):
    """A continuation sweep (up and down, 2 chunks each) computed in this process: the reference."""
    spec = SweepSpec({"omega1": (280.0, 300.0, 320.0, 340.0, 360.0, 380.0)}, settings=ST, fmu=str(fmu_path),
                     continuation="omega1", n_chunks=2, spectra=("x1",))
    path = tmp_path_factory.mktemp("cont") / "store"
    rep = run_sweep(spec, path, workers=0, progress=False)
    assert (rep.computed, rep.failed) == (12, 0)
    return spec, path, rep.result()


def test_continuation_result_has_both_branches_and_chunks(continued):
    spec, path, res = continued
    ds = res.ds
    assert ds["status"].dims == ("branch", "omega1") and list(ds.branch.values) == ["up", "down"]
    # each branch in two chunks; each chunk's first point from the equilibrium (position 0)
    for br in ("up", "down"):
        b = ds.sel(branch=br)
        assert sorted(set(b.chunk_id.values)) == [0, 1]
        assert sorted(b.position.values) == [0, 0, 1, 1, 2, 2]
    # up visits increasing ω: the chunk starting at the lowest ω is chunk 0
    assert int(ds.chunk_id.sel(branch="up", omega1=280.0)) == 0
    assert int(ds.chunk_id.sel(branch="down", omega1=380.0)) == 0
    # the result object's views
    bif = res.bifurcation("down", "x1")
    assert len(bif.values) == 6
    assert np.array_equal(bif.values[2], ds.poincare.sel(branch="down", var="x1").values[2])
    wf = res.waterfall("up", "x1")
    assert wf.amplitude.shape == (6, ds.sizes["order"]) and np.all(np.isfinite(wf.amplitude))
    assert ds["order"].values[1] == pytest.approx(1 / ST.n_window)


def test_save_and_load_round_trip(continued, tmp_path):
    _, path, res = continued
    f = res.save(tmp_path / "sweep.nc")
    again = SweepResult.load(f)
    _same(res.ds, again.ds)
    assert again.control == "omega1"
    _same(res.ds, SweepResult.load(path).ds)  # a store folder loads too


def test_point_file_is_the_npz_numpy_writes():
    """point_file.encode writes its zip itself: the same entries, dtypes, shapes and values as
    np.savez (a non-ASCII record, a 0-d string, empty and 2-D arrays, a non-contiguous one), and an
    archive zipfile checks clean."""
    import io
    import zipfile

    text = json.dumps({"reason": "Poincaré points repeat ≤ 32", "n": 1}, ensure_ascii=False)
    arrays = {"poincare": np.arange(1700.0).reshape(100, 17), "y0": np.linspace(-1, 1, 16),
              "empty": np.zeros(0), "strided": np.arange(40.0).reshape(8, 5)[:, ::2]}
    data = point_file.encode(text, arrays)
    ref = io.BytesIO()
    np.savez(ref, record=np.array(text), **arrays)
    assert zipfile.ZipFile(io.BytesIO(data)).testzip() is None
    with np.load(io.BytesIO(data), allow_pickle=False) as z, np.load(io.BytesIO(ref.getvalue())) as zr:
        assert z.files == zr.files == ["record", *arrays]
        for k in z.files:
            assert z[k].dtype == zr[k].dtype and z[k].shape == zr[k].shape
            np.testing.assert_array_equal(z[k], zr[k])
    assert str(np.load(io.BytesIO(data))["record"]) == text


def test_damaged_point_files_are_named_and_recomputed(continued, tmp_path, capsys):
    """Truncated, zeroed, corrupted and altered (one float) point files: found at resume, named on
    stderr, moved aside, recomputed to the same numbers."""
    spec, path, res = continued
    store = tmp_path / "damaged"
    shutil.copytree(path, store)
    st = Store.read(store)
    names = {i: st.point_path(i) for i in (1, 4, 7, 10)}
    with open(names[1], "r+b") as f:  # truncated
        f.truncate(os.path.getsize(names[1]) // 2)
    n = os.path.getsize(names[4])
    names[4].write_bytes(b"\0" * n)  # zeroed
    data = bytearray(names[7].read_bytes())  # one byte flipped in the middle
    data[len(data) // 2] ^= 0xFF
    names[7].write_bytes(bytes(data))
    rec, arrays = point_file.decode(names[10])  # a valid file with one float changed
    arrays["poincare"][3, 1] *= 1 + 1e-12
    names[10].write_bytes(point_file.encode(json.dumps(rec), arrays))
    rep = run_sweep(spec, store, workers=0, progress=False)
    err = capsys.readouterr().err
    assert sorted(b for b, _ in rep.bad) == sorted(p.name for p in names.values())
    for p in names.values():
        assert p.name in err and "recomputed" in err
        assert (p.parent / (p.name + ".bad")).exists()  # kept for inspection
    assert "checksum mismatch" in err
    # the continuation chunks of the damaged points ran again from the last good point before them
    assert rep.computed >= 4 and rep.failed == 0
    _same(res.ds, rep.result().ds)
    assert Store.read(store).verify() == []


def test_a_store_of_hdf5_point_files_still_loads_and_resumes(continued, tmp_path):
    """A store written before the .npz point files (HDF5: the record's JSON in the attribute
    'record', one dataset per array) consolidates to the same numbers, verifies, and resumes: the
    points it lacks are computed into .npz files beside the old ones."""
    spec, path, res = continued
    store = tmp_path / "old"
    shutil.copytree(path, store)
    (store / "consolidated.nc").unlink()
    st = Store.read(store)
    log = []
    for i in range(spec.n_points):
        new = st.point_path(i)
        rec, arrays = point_file.decode(new)
        old = new.with_suffix(".h5")
        with h5py.File(old, "w") as f:
            for k, v in arrays.items():
                f.create_dataset(k, data=v)
            f.attrs["record"] = json.dumps(rec)
        new.unlink()
        log.append(f"{hashlib.sha256(old.read_bytes()).hexdigest()}  points/{old.name}\n")
    (store / CHECKSUMS).write_text("".join(log))
    assert Store.read(store).verify() == []
    _same(res.ds, SweepResult.load(store).ds)
    (store / "consolidated.nc").unlink()
    last = [idx[-1] for _, _, idx in spec.chunk_indices()]
    for i in last:
        st.point_path(i).unlink()
    rep = run_sweep(spec, store, workers=0, progress=False)
    assert rep.computed == len(last) and rep.bad == []
    assert sorted(p.suffix for p in (store / "points").iterdir()).count(".npz") == len(last)
    _same(res.ds, rep.result().ds)


def test_interrupted_continuation_resumes_to_the_same_numbers(continued, tmp_path):
    """Remove the last points of chunks (a sweep killed in the middle): the resumed chunks continue
    from the last stored point's end state and give the uninterrupted run's numbers."""
    spec, path, res = continued
    store = tmp_path / "cut"
    shutil.copytree(path, store)
    st = Store.read(store)
    chunks = spec.chunk_indices()
    removed = [idx[-1] for _, _, idx in chunks if len(idx) >= 2]
    for i in removed:
        st.point_path(i).unlink()
    (store / "consolidated.nc").unlink()
    tasks = spec.tasks(st.done(), st.end_state)
    assert all(t.start is not None and t.position0 >= 1 for t in tasks)  # continued, not from equilibrium
    rep = run_sweep(spec, store, workers=0, progress=False)
    assert rep.computed == len(removed) and rep.skipped == 12 - len(removed)
    _same(res.ds, rep.result().ds)


def test_dask_equals_the_local_pool_on_a_continuation(continued, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, _, res = continued
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        ) as cluster,
        distributed.Client(cluster),
    ):
        rep = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert rep.where.startswith("tcp://") and rep.workers == 2
    dd = rep.result().ds
    _same(res.ds, dd)
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False).result().ds
    _same(res.ds, local)
    assert len({w.split(":")[1] for w in dd.worker.values.ravel()}) == 2


def _slow_points(task, emit):
    for k in range(task):
        emit((k, time.time()))
        time.sleep(0.6)


def test_dask_delivers_each_point_as_it_is_made_and_keeps_them_when_a_task_fails():
    """On Dask the items reach the caller one by one while their task still runs (a progress bar
    per point), and the items of a task that then fails are delivered before the error."""
    distributed = pytest.importorskip("distributed")
    from cosim.executor import Executor, WorkerError

    got = []
    with (
        distributed.LocalCluster(
            n_workers=1, processes=False, dashboard_address=None, silence_logs=40
        ) as cluster,
        distributed.Client(cluster) as client,
        Executor(scheduler=client) as ex,
    ):
        ex.run(_slow_points, [3], lambda k, item: got.append((k, item, time.time())))
        assert [(k, i) for k, (i, _), _ in got] == [(0, 0), (0, 1), (0, 2)]
        assert got[0][2] < got[2][1][1]  # the first point arrived before the task made its last one

        def failing(task, emit):
            emit("kept")
            raise RuntimeError("the FMU diverged")

        kept = []
        with pytest.raises(WorkerError, match="task 0 failed on Dask: RuntimeError: the FMU diverged"):
            ex.run(failing, [0], lambda k, item: kept.append(item))
        assert kept == ["kept"]


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc)."""
    parent = {}
    for e in os.listdir("/proc"):
        if e.isdigit():
            try:
                stat = Path(f"/proc/{e}/stat").read_text()
            except OSError:
                continue
            parent[int(e)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.update(kids)
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigkill_of_the_main_process_leaves_no_worker(tmp_path, fmu_path):
    store = tmp_path / "orphans"
    cmd = [sys.executable, "-m", "cosim.cli", "sweep", "--axis", "omega1=40:80:40", "--t-transient", "0.2",
           "--periods", "10", "--window", "2", "--samples-per-T", "64", "--steps-per-T", "32",
           "--workers", "2", "--store", str(store), "--fmu", str(fmu_path), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: set[int] = set()
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and proc.poll() is None:
            if (store / "points").is_dir() and len(os.listdir(store / "points")) >= 2:
                break
            time.sleep(0.05)
        workers = _descendants(proc.pid)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        assert len(workers) >= 2  # the two workers (and multiprocessing's helper)
        os.kill(proc.pid, signal.SIGKILL)  # the main process only
        proc.wait(timeout=30)
        t_kill = time.monotonic()
        while time.monotonic() < t_kill + 10 and any(_alive(p) for p in workers):
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        assert not left, f"still running 10 s after the SIGKILL: {left}"
    finally:
        for p in workers | _descendants(proc.pid) | {proc.pid}:  # no orphan even when the test fails
            if _alive(p):
                os.kill(p, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.parametrize(
    "args, field",
    [
        (["--axis", "omega1=50,60", "--t-transient", "inf"], "t_transient"),
        (["--axis", "omega1=50,60", "--h-max", "1e-300"], "h_max"),
        (["--axis", "omega1=50,60", "--mesh-steps", "-1"], "mesh_steps"),
        (["--axis", "omega1=50:60:100000000000"], "omega1"),
        (["--axis", "omega1=50,60", "--periods", "-3"], "n_poincare"),
        (["--axis", "omega1=50,nan"], "omega1"),
    ],
)
def test_bad_definitions_are_refused_before_any_work(tmp_path, fmu_path, args, field):
    store = tmp_path / "never"
    cmd = [sys.executable, "-m", "cosim.cli", "sweep", *args, "--store", str(store), "--fmu", str(fmu_path),
           "--no-progress"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert field in r.stderr and "Traceback" not in r.stderr
    assert not store.exists()  # nothing created, nothing computed


# ------------------------------------------------------------------ settling transients, 2-D maps
SETTLE = Settings(t_transient=1.0, t_transient_cont=1.0, n_poincare=100, n_window=2, samples_per_T=64,
                  steps_per_T=1, settle_tol=1e-2, n_poincare_min=16)


def test_a_settled_point_stops_early_and_keeps_its_class(fmu_path):
    """A settled periodic orbit stops after the first block and records 16 periods; a continued
    point has the class of the fixed transient; a chaotic one runs to the cap and keeps the full
    count."""
    from cosim.free_rotation import continue_state
    from cosim.settle import SAMPLED, run_settled
    from cosim.studies import FMURunner, classify
    from gearbox_fmu.parameters import Parameters

    r = FMURunner(fmu_path)
    try:
        q, p = Parameters(omega1=300.0), Parameters(omega1=304.0)
        y = r.run_point(q, None, 3.0, Settings(n_poincare=8, n_window=1, samples_per_T=8)).y_end
        pt, c, used = run_settled(r, q, y, 1.0, SETTLE)  # already on its orbit
        assert (c["settled"], c["n_periods"], len(pt.P)) == (1, 16, 16)
        assert c["n_transient"] == SAMPLED  # the first block
        assert c["motion"] == "1T" and used.n_poincare == 16 and used.n_window == 1  # all of a 1T orbit
        fixed = dataclasses.replace(SETTLE, settle_tol=0.0)
        ref = r.run_point(p, continue_state(y, p), 1.0, fixed)
        pt, c, used = run_settled(r, p, continue_state(y, p), 1.0, SETTLE)
        want = classify(ref, fixed)
        assert c["motion"] == want["motion"] == "1T" and c["impact"] == want["impact"]
        assert c["n_transient"] <= math.ceil(1.0 / p.T - 1e-9) + 16
        ch = Parameters(omega1=108.6)  # chaotic at Table 1 (the studies' Fig. 7)
        pc, cc, _ = run_settled(r, ch, None, 1.0, SETTLE)
        assert cc["settled"] == -1 and cc["n_periods"] == 100 == len(pc.P)
        assert cc["n_transient"] == math.ceil(1.0 / ch.T - 1e-9)
        assert cc["motion"] != "1T"
    finally:
        r.close()


@pytest.fixture(scope="module")
def small_map(tmp_path_factory, fmu_path):
    spec = SweepSpec({"omega1": (300.0, 304.0, 308.0), "er": (30e-6, 40e-6)}, settings=SETTLE,
                     fmu=str(fmu_path), continuation="omega1", n_chunks=1, display_units={"er": "um"})
    rep = run_sweep(spec, tmp_path_factory.mktemp("map") / "store", workers=0, progress=False)
    return spec, rep


def test_a_map_has_both_branches_and_marks_where_they_differ(small_map, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    spec, rep = small_map
    res = rep.result()
    ds = res.ds
    assert ds["status"].dims == ("branch", "omega1", "er") and (ds.status == "ok").all()
    assert (ds.settled.values >= 1).any() and (ds.n_periods.values <= 100).all()
    # rows are continued: one chunk per row and branch, positions 0, 1, 2 along ω
    assert sorted(ds.position.sel(branch="up", er=30e-6).values) == [0, 1, 2]
    ax = res.class_map("motion")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert not any(s.startswith("up ≠ down") for s in labels) or (ds.motion[0] != ds.motion[1]).any()
    changed = ds.copy(deep=True)
    m = changed["motion"].values
    m[1, 0, 0] = "chaotic" if m[0, 0, 0] != "chaotic" else "1T"  # the down branch differs at one point
    m[1, 1:, :] = m[0, 1:, :]
    m[1, 0, 1] = m[0, 0, 1]
    changed["motion"].values[...] = m
    ax = SweepResult(changed).class_map("motion")
    assert "up ≠ down (1)" in [t.get_text() for t in ax.get_legend().get_texts()]
    png = res.plot_maps(tmp_path / "map.png")
    assert png.stat().st_size > 10_000


def test_a_maps_point_is_printed_and_drawn_from_its_store(small_map, tmp_path):
    """``gearbox-cosim sweep --store S --at ...``: the stored classes of the nearest grid point on
    both branches, its figure; a name that is not an axis is refused by name."""
    spec, rep = small_map
    ds = rep.result().ds
    store = rep.store.path
    fig = tmp_path / "point.png"
    cmd = [sys.executable, "-m", "cosim.cli", "sweep", "--store", str(store), "--at", "omega1=305",
           "--at", "er=39@um", "--figure", str(fig), "--orbit"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    pt = ds.sel(omega1=304.0, er=40e-6)
    for b in ("up", "down"):
        at = pt.sel(branch=b)
        assert f"{b} branch: {at.motion.item()}, impact {at.impact.item()}" in r.stdout
    assert "omega1 = 304 rad/s (nearest to 305)" in r.stdout and "er = 40 µm (nearest to 39)" in r.stdout
    for b in ("up", "down"):  # --orbit: each branch's nT class shot through the FMU
        m = str(pt.motion.sel(branch=b).item())
        expect = f"{b} branch: the {m[:-1]}T orbit has |μ|max" if m.endswith("T") else f"{b} branch: {m}, no"
        assert expect in r.stdout
    assert fig.stat().st_size > 10_000
    bad = subprocess.run(cmd[:6] + ["--at", "Tdr=300"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "Tdr: not an axis" in bad.stderr and "Traceback" not in bad.stderr


def test_a_maps_costs_split_its_worker_time_by_kind_of_point(small_map):
    """benchmarks/bench_map_costs.py on a real map store: the kinds cover every point and the
    whole worker time; settled points are those the store marks settled; the least work it could
    have done is below its own."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from bench_map_costs import CAPS, GOAL_WORKERS, costs, least_work
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    _, rep = small_map
    ds = rep.result().ds
    kinds, late = costs(ds)
    assert sum(n for n, _, _ in kinds.values()) == ds["status"].size == 12
    assert sum(share for _, share, _ in kinds.values()) == pytest.approx(1.0)
    assert kinds["settled"][0] == int(np.sum(ds["settled"].values > 0))
    assert list(late) == list(CAPS) and all(0 <= v <= 1 for v in late.values())
    assert list(late.values()) == sorted(late.values(), reverse=True)
    lw = least_work(ds)  # the map's own work at its own rate is its worker time
    assert lw["now"] == pytest.approx(float(np.sum(ds["wall"].values)) / GOAL_WORKERS)
    assert 0 < lw["floor"] < lw["one block"] <= lw["now"] and lw["rate"] > 0


def test_a_map_on_dask_equals_the_local_pool(small_map, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, rep = small_map
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        ) as cluster,
        distributed.Client(cluster),
    ):
        d = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    a, b = rep.result().ds, d.result().ds
    for k in ("poincare", "y_end", "n_transient", "n_periods", "settled", "k01"):
        np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)
    assert (a.motion.values == b.motion.values).all() and (a.impact.values == b.impact.values).all()


def test_a_chaotic_transient_ends_at_the_chaos_check(fmu_path):
    """With ``chaos_stop``, a chaotic point (220 rad/s at Table 1, the studies' chaotic band) ends
    its transient after the first block and records the full count with the class of the capped
    transient; the check says no on a periodic orbit and on a contracting transient, and a
    settled point never runs it."""
    from cosim.free_rotation import continue_state
    from cosim.settle import SAMPLED, chaotic, run_settled
    from cosim.studies import FMURunner
    from gearbox_fmu.parameters import Parameters

    lle = dataclasses.replace(SETTLE, lle_periods=100, lle_on_record=True)
    stop = dataclasses.replace(lle, chaos_stop=1.0)
    r = FMURunner(fmu_path)
    try:
        ch = Parameters(omega1=220.0)
        n_cap = math.ceil(1.0 / ch.T - 1e-9)
        assert n_cap > SAMPLED  # room for the check
        pc, cc, _ = run_settled(r, ch, None, 1.0, stop)
        _, cf, _ = run_settled(r, ch, None, 1.0, lle)
        assert (cc["n_transient"], cc["n_periods"], len(pc.P), cc["settled"]) == (SAMPLED, 100, 100, -1)
        assert cf["n_transient"] == n_cap
        assert cc["motion"] == cf["motion"] == "chaotic" and cc["lle"] * ch.T > 1.0
        q, p = Parameters(omega1=300.0), Parameters(omega1=304.0)
        orbit = r.run_point(q, None, 3.0, Settings(n_poincare=30, n_window=1, samples_per_T=8))
        assert not chaotic(q, orbit.P[:, :16], stop)
        moved = r.run_point(p, continue_state(orbit.y_end, p), 0.0, Settings(n_poincare=30, n_window=1,
                                                                             samples_per_T=8))
        assert not chaotic(p, moved.P[:, :16], stop)  # still transient, contracting
        assert not chaotic(q, orbit.P[:, :16], lle)  # chaos_stop 0: off
        _, c1, _ = run_settled(r, q, orbit.y_end, 1.0, stop)
        assert (c1["motion"], c1["n_transient"]) == ("1T", SAMPLED)
    finally:
        r.close()


def test_an_extrapolated_transient_settles_sooner_and_a_missed_jump_changes_nothing(fmu_path, monkeypatch):
    """With ``extrapolate``, a point continued 4 rad/s from a settled orbit jumps to the fitted
    fixed point and settles in fewer transient periods, with the class of the long transient; at
    a chaotic point the jump (if tried) does not settle, is undone, and the Poincaré record is
    the one without extrapolation."""
    from cosim import settle
    from cosim.free_rotation import continue_state
    from cosim.settle import run_settled
    from cosim.studies import FMURunner, classify
    from gearbox_fmu.parameters import Parameters

    fast = dataclasses.replace(SETTLE, extrapolate=True, settle_tol=1e-3)
    slow = dataclasses.replace(SETTLE, settle_tol=1e-3)
    r = FMURunner(fmu_path)
    try:
        q, p = Parameters(omega1=300.0), Parameters(omega1=304.0)
        y = r.run_point(q, None, 3.0, Settings(n_poincare=8, n_window=1, samples_per_T=8)).y_end
        y = continue_state(y, p)
        _, c_fast, _ = run_settled(r, p, y, 1.0, fast)
        _, c_slow, _ = run_settled(r, p, y, 1.0, slow)
        ref = classify(r.run_point(p, y, 1.0, dataclasses.replace(SETTLE, settle_tol=0.0)), SETTLE)
        assert c_fast["jumps"] == 1 and c_fast["settled"] == 1
        assert c_fast["n_transient"] < c_slow["n_transient"]
        assert c_fast["motion"] == c_slow["motion"] == ref["motion"] == "1T"
        assert c_fast["impact"] == ref["impact"]
        # the jump (stride 1) is checked over VERIFY periods first, which settle here; checked
        # over SAMPLED periods at once, the same class 16 periods later
        assert c_fast["n_transient"] == settle.SAMPLED + settle.VERIFY
        monkeypatch.setattr(settle, "VERIFY", settle.SAMPLED)
        _, c_once, _ = run_settled(r, p, y, 1.0, fast)
        assert c_once["n_transient"] == 2 * settle.SAMPLED and c_once["jumps"] == 1
        assert (c_once["motion"], c_once["impact"]) == (c_fast["motion"], c_fast["impact"])
        ch = Parameters(omega1=108.6)
        pf, cf, _ = run_settled(r, ch, None, 1.0, fast)
        ps, cs, _ = run_settled(r, ch, None, 1.0, slow)
        assert cf["settled"] == cs["settled"] == -1 and cf["motion"] == cs["motion"] != "1T"
        np.testing.assert_allclose(pf.P, ps.P, rtol=1e-9, atol=1e-12)
    finally:
        r.close()


@pytest.mark.parametrize("omega1", [50.0, 150.0, 300.0, 880.0])
def test_the_maps_step_bound_keeps_a_periodic_orbit(omega1):
    """The maps' step bound (h_max 1e-4 s, at least 12 steps per mesh period) moves the δ
    extremes of a 1T orbit by less than 1e-3 of its δ range (the classification's tolerance is
    1e-2) against a 4 times finer step; the FMU gets that bound as its h_max."""
    from cosim.maps import MAP_SETTINGS
    from cosim.studies import fmu_params
    from gearbox_fmu import solve
    from gearbox_fmu.parameters import Parameters

    p = Parameters(omega1=omega1)
    h = MAP_SETTINGS.step_bound(p)
    assert h == min(1e-4, p.Tm / 12) and fmu_params(p, None, MAP_SETTINGS)["h_max"] == h
    n = math.ceil(1.0 / p.T) + 20
    coarse, fine = (solve(p, n * p.T, t_transient=(n - 20) * p.T, h_max=s) for s in (h, h / 4))
    span = fine.delta_max - fine.delta_min
    assert abs(coarse.delta_max - fine.delta_max) < 1e-3 * span
    assert abs(coarse.delta_min - fine.delta_min) < 1e-3 * span


def test_the_map_settings_stand_for_the_full_studies():
    """The maps' settings are the full reproduction's sweep settings but for the settling,
    extrapolation, LLE-along-the-record and step-bound fields (bench_map's reference)."""
    from cosim.maps import MAP_SETTINGS, study_settings
    from cosim.reproduce import make_plan

    assert study_settings(MAP_SETTINGS) == make_plan(False).sweep_settings
    assert MAP_SETTINGS != make_plan(False).sweep_settings


def test_later_settings_fields_at_their_default_leave_the_hash_alone():
    """Stores written before ``mesh_steps`` and ``reset_angle`` existed still open: at their
    defaults those fields are not in the definition; set, they are, and the hash changes."""
    from cosim.free_rotation import continue_state, rigid_coordinate
    from cosim.studies import LATER_FIELDS
    from gearbox_fmu.parameters import Parameters

    base = SweepSpec({"omega1": (300.0, 310.0)}, settings=Settings())
    assert not set(LATER_FIELDS) & set(base.definition()["settings"])
    for change in ({"mesh_steps": 12}, {"reset_angle": True}, {"study_clock": True}, {"lle_stop": 0.5},
                   {"chaos_stop": 1.0}):
        other = SweepSpec({"omega1": (300.0, 310.0)}, settings=dataclasses.replace(Settings(), **change))
        assert set(change) <= set(other.definition()["settings"]) and other.digest() != base.digest()
    p = Parameters(omega1=310.0)
    y = np.zeros(16)
    y[[0, 3, 6, 7]] = 0.3  # a turned free rotation
    assert abs(rigid_coordinate(p, continue_state(y, p, reset_angle=True), rates=False)) < 1e-15
    assert rigid_coordinate(p, continue_state(y, p), rates=False) == pytest.approx(0.3)
    for bad in (-0.1, math.nan):
        for name in ("lle_stop", "chaos_stop"):
            with pytest.raises(ValueError, match=name):
                Settings(**{name: bad})


def test_the_cli_sets_the_step_rule_and_the_angle_reset():
    import argparse

    from cosim.sweep import add_parser, spec_from_args

    ap = argparse.ArgumentParser()
    add_parser(ap.add_subparsers())
    base = ["sweep", "--preset", "omega-er", "--quick", "--store", "unused"]
    plain = spec_from_args(ap.parse_args(base))
    reset = spec_from_args(ap.parse_args([*base, "--reset-angle", "--mesh-steps", "16"]))
    assert not plain.settings.reset_angle and plain.settings.mesh_steps == 12  # the preset's
    assert reset.settings.reset_angle and reset.settings.mesh_steps == 16
    assert reset.digest() != plain.digest()
    # a zoom: an --axis of the preset's replaces it, with the preset's settings and continuation
    zoom = spec_from_args(ap.parse_args([*base, "--axis", "omega1=600:700:50", "--axis", "er=20:40:5@um"]))
    assert zoom.shape == (2, 50, 5) and zoom.settings == plain.settings  # branches, ω, e_r
    assert zoom.continuation == plain.continuation == "omega1" and zoom.branches == plain.branches
    assert zoom.axes["omega1"][0] == 600.0 and zoom.axes["er"][-1] == pytest.approx(40e-6, rel=1e-12)
    assert zoom.display_units == plain.display_units  # er still drawn in µm
    for bad, msg in ((["--axis", "Tdr=0:10:3"], "has the axes omega1, er"),
                     (["--axis", "er=1e-5", "--axis", "er=2e-5"], "twice")):
        with pytest.raises(ValueError, match=msg):
            spec_from_args(ap.parse_args([*base, *bad]))


def test_the_studies_clock_moves_only_the_free_rotation():
    """advance_free_rotation extrapolates ψ at the Poincaré instants by its fitted quadratic and
    moves the angle and speed along the rigid mode only; a settled continued point with
    ``study_clock`` keeps its classes and hands on a turned free rotation."""
    from cosim.free_rotation import advance_free_rotation, continue_state, rigid_coordinate
    from cosim.settle import run_settled
    from cosim.studies import FMURunner
    from gearbox_fmu.model import rigid_mode_speeds
    from gearbox_fmu.parameters import Parameters

    p = Parameters(omega1=300.0)
    rng = np.random.default_rng(1)
    base = rng.normal(size=16) * 1e-6
    k = np.arange(-11, 1)
    P = np.array([base + np.concatenate([rigid_mode_speeds(p, 0.2 + 0.01 * j + 3e-4 * j * j), np.zeros(8)])
                  for j in k])
    y = advance_free_rotation(p, P, P[-1], 10)
    assert rigid_coordinate(p, y, rates=False) - rigid_coordinate(p, P[-1], rates=False) == pytest.approx(
        0.01 * 10 + 3e-4 * 100, rel=1e-9)
    assert rigid_coordinate(p, y) - rigid_coordinate(p, P[-1]) == pytest.approx(2 * 3e-4 * 10 / p.T, rel=1e-9)
    from cosim.analysis.gearbox import observables

    O = observables(p, np.zeros(2), np.vstack([y, P[-1]]))  # bearings and twists stay (δ holds ρ cos φ)
    np.testing.assert_allclose(O[0, 2:], O[1, 2:], rtol=0, atol=1e-12)
    r = FMURunner()
    try:
        q, p = Parameters(omega1=300.0), Parameters(omega1=304.0)
        y0 = r.run_point(q, None, 3.0, Settings(n_poincare=8, n_window=1, samples_per_T=8)).y_end
        y0 = continue_state(y0, p)
        plain = run_settled(r, p, y0, 1.0, SETTLE)
        clock = run_settled(r, p, y0, 1.0, dataclasses.replace(SETTLE, study_clock=True))
        assert clock[1]["motion"] == plain[1]["motion"] == "1T" and clock[1]["impact"] == plain[1]["impact"]
        psi = [rigid_coordinate(p, run[0].y_end, rates=False) for run in (clock, plain)]
        assert psi[0] != psi[1]
    finally:
        r.close()


def test_a_map_row_stands_for_the_studies_sweep_on_that_row():
    from cosim.maps import PRESETS, study_row, study_settings

    spec = PRESETS["omega-er"]()
    ref = study_row(spec)
    assert ref.axes == {"omega1": spec.axes["omega1"]} and ref.base.er == 30e-6
    assert ref.settings == study_settings(spec.settings) and ref.continuation == "omega1"
    assert ref.n_chunks == spec.n_chunks and ref.branches == spec.branches
    assert study_row(spec, 300e-6).base.er == 300e-6
