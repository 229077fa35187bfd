"""cosim.sweep / cosim.store / cosim.maps: grids of independent points through the real FMU, a real
local process pool and a real Dask LocalCluster, a real SIGKILL and resume, real files."""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import cosim  # noqa: F401  (its one documented preload, before any pythonfmu FMU)
from cosim.maps import class_map, cost_map, plot_maps
from cosim.store import Store, StoreMismatchError
from cosim.studies import FMURunner, Settings, run_case
from cosim.sweep import open_store, parse_axis, run_sweep
from cosim.sweep_spec import SweepSpec, axis_values
from gearbox_fmu.parameters import Parameters

ROOT = Path(__file__).resolve().parent.parent
# tiny points: 0.2 s transient, 10 Poincaré periods
ST = Settings(t_transient=0.2, n_poincare=10, n_window=2, samples_per_T=64, steps_per_T=32)
ST_ARGS = [
    "--t-transient",
    "0.2",
    "--periods",
    "10",
    "--window",
    "2",
    "--samples-per-T",
    "64",
    "--steps-per-T",
    "32",
]


def test_units_axes_and_hash():
    # unit conversion at the edge: 600 r/min = 20 pi rad/s, 30 µm = 3e-5 m
    assert axis_values("omega1", [600.0], "rpm")[0] == pytest.approx(20 * math.pi, rel=1e-12)
    assert axis_values("er", [30.0], "um")[0] == 30e-6  # exactly Table 1's value, not 30 * 1e-6
    assert axis_values("er", [1e-5, 2.5e-5]) == (1e-5, 2.5e-5)  # SI values in exponent notation
    assert axis_values("er", [1.5e-3], "um") == (1.5e-9,) and parse_axis("er=1e-5,2e-5")[1] == (1e-5, 2e-5)
    with pytest.raises(ValueError, match="unit of rad/s"):
        axis_values("er", [1.0], "rpm")
    with pytest.raises(KeyError, match="unknown sweep axis"):
        SweepSpec({"omega": (1.0,)})
    with pytest.raises(ValueError, match="repeat"):
        SweepSpec({"Tdr": (1.0, 1.0)})
    name, vals, unit = parse_axis("omega1=300:600:4@rpm")
    assert name == "omega1" and unit == "rpm" and len(vals) == 4
    assert vals[0] == pytest.approx(10 * math.pi) and vals[-1] == pytest.approx(20 * math.pi)
    assert parse_axis("Tdr=0,300,900")[1] == (0.0, 300.0, 900.0)
    with pytest.raises(argparse.ArgumentTypeError):
        parse_axis("er=1:2:3@kg")
    a = SweepSpec({"omega1": (50.0, 60.0), "er": (1e-5,)}, settings=ST)
    assert a.shape == (2, 1) and a.point(1) == {"omega1": 60.0, "er": 1e-5}
    same = SweepSpec({"omega1": (50.0, 60.0), "er": (1e-5,)}, settings=ST, display_units={"er": "um"})
    assert same.digest() == a.digest()  # display units do not define results
    other = SweepSpec(
        {"omega1": (50.0, 60.0), "er": (1e-5,)},
        settings=Settings(t_transient=0.3, n_poincare=10, n_window=2, samples_per_T=64, steps_per_T=32),
    )
    assert other.digest() != a.digest()
    assert SweepSpec({"er": (1e-5,), "omega1": (50.0, 60.0)}, settings=ST).digest() != a.digest()


def test_store_of_another_sweep_is_refused(tmp_path):
    a = SweepSpec({"omega1": (50.0, 60.0)}, settings=ST)
    open_store(a, tmp_path / "s")
    open_store(a, tmp_path / "s")  # same definition: reopened
    b = SweepSpec(
        {"omega1": (50.0, 60.0)},
        settings=Settings(t_transient=0.4, n_poincare=10, n_window=2, samples_per_T=64, steps_per_T=32),
    )
    with pytest.raises(StoreMismatchError, match=r"another sweep definition.*settings\.t_transient"):
        run_sweep(b, tmp_path / "s", workers=0, progress=False)
    c = SweepSpec({"omega1": (50.0, 61.0)}, settings=ST)
    with pytest.raises(StoreMismatchError, match="axes"):
        open_store(c, tmp_path / "s")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.txt").write_text("x")
    with pytest.raises(StoreMismatchError, match="not a store"):
        open_store(a, tmp_path / "junk")
    # the command line reports it as an error (exit code 2), nothing computed
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim.cli",
            "sweep",
            "--axis",
            "omega1=50,60",
            *ST_ARGS[:1],
            "0.5",
            *ST_ARGS[2:],
            "--store",
            str(tmp_path / "s"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 2 and "another sweep definition" in r.stderr
    assert not Store.read(tmp_path / "s").done()


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory, fmu_path):
    """2 × 2 grid on a local 2-process pool; Tdr = 1e7 N·m makes the FMU diverge (fmi2Discard).

    An FMU stays loaded in this process meanwhile (its resources folder is in sys.path, which
    spawned workers inherit), and gives the reference point computed here.
    """
    spec = SweepSpec(
        {"omega1": (40.0, 60.0), "Tdr": (300.0, 1e7)},
        settings=ST,
        fmu=str(fmu_path),
        display_units={"omega1": "rpm"},
    )
    path = tmp_path_factory.mktemp("pool") / "store"
    runner = FMURunner(fmu_path)
    try:
        ref = run_case(runner, Parameters(omega1=60.0), ST)
        rep = run_sweep(spec, path, workers=2, progress=True)
    finally:
        runner.close()
    return spec, path, rep, ref


def test_local_pool_sweep_records_points_and_failures(pool_sweep):
    spec, path, rep, ref = pool_sweep
    assert (rep.computed, rep.failed, rep.skipped, rep.workers) == (4, 2, 0, 2)
    ds = Store.read(path).load()
    assert ds["status"].dims == ("omega1", "Tdr")
    assert list(ds["status"].sel(Tdr=300.0).values) == ["ok", "ok"]
    assert list(ds["status"].sel(Tdr=1e7).values) == ["failed", "failed"]
    for e in ds["error"].sel(Tdr=1e7).values:
        assert "CosimError" in e and "diverged" in e
    assert list(ds["motion"].sel(Tdr=1e7).values) == ["failed", "failed"]
    ok = ds.sel(Tdr=300.0)
    assert set(ok["impact"].values) <= {"I", "II", "III"} and all(ok["impact"].values != "")
    assert np.all(np.isfinite(ok["poincare"].values)) and np.all(np.isfinite(ok["delta_max"].values))
    # both workers' processes, neither is this one
    pids = {w.split(":")[1] for w in ds["worker"].values.ravel()}
    assert str(os.getpid()) not in pids
    # the workers used the installed library, not the copy in this process's FMU folder
    assert set(ds["library"].sel(Tdr=300.0).values) == {str(ROOT / "gearbox_fmu")}
    # stored Poincaré points equal an independent run of the same point in this process
    np.testing.assert_allclose(ok["poincare"].sel(omega1=60.0).values, ref.P, rtol=1e-12, atol=0)
    # nothing left to do: a second call computes nothing
    again = run_sweep(spec, path, workers=2, progress=False)
    assert (again.computed, again.skipped) == (0, 4)


def test_invalid_parameter_value_fails_only_its_point(tmp_path, fmu_path, capsys):
    spec = SweepSpec({"b": (40e-6, -1.0)}, settings=ST, fmu=str(fmu_path))
    rep = run_sweep(spec, tmp_path / "b", workers=0, progress=True)
    bar = capsys.readouterr().err  # the tqdm bar: points done, failed, remaining
    assert "2/2" in bar and "failed=1" in bar and "remaining=0" in bar
    assert (rep.computed, rep.failed, rep.where) == (2, 1, "in-process")
    ds = rep.dataset()
    assert list(ds["status"].values) == ["ok", "failed"]
    assert "b=-1" in str(ds["error"].values[1]) and ">= 0" in str(ds["error"].values[1])


def test_maps_have_legends_and_units(pool_sweep, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    spec, path, _, _ = pool_sweep
    ds = Store.read(path).load()
    ax = class_map(ds, "motion")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "failed (2)" in labels and len(labels) >= 2
    assert ax.get_xlabel().endswith("[r/min]") and ax.get_ylabel().endswith("[N·m]")
    # the x axis shows r/min: 40 rad/s = 381.97 r/min is inside the plotted range
    lo, hi = ax.get_xlim()
    assert lo < 40 * 60 / (2 * math.pi) < hi < 1000
    ax = class_map(ds, "impact")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "failed (2)" in labels and any(s.startswith(("I ", "II ", "III ")) for s in labels)
    png = plot_maps(ds, tmp_path / "maps.png")
    assert png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="2-D"):
        class_map(ds.isel(Tdr=0), "motion")
    # the cost map: each cell the worker time of its point in ms, failed points left blank
    ax = cost_map(ds)
    cells = np.ma.masked_invalid(ax.collections[0].get_array())
    ok = ds["status"].values == "ok"
    assert cells.count() == ok.sum() and ok.sum() < ok.size
    assert float(cells.sum()) == pytest.approx(1e3 * float(ds["wall"].values[ok].sum()), rel=1e-9)
    assert ax.get_xlabel().endswith("[r/min]") and "[ms]" in ax.figure.axes[-1].get_ylabel()
    with pytest.raises(ValueError, match="2-D"):
        cost_map(ds.isel(Tdr=0))


def _points(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        e.name: (e.stat().st_ino, e.stat().st_mtime_ns)
        for e in os.scandir(folder)
        if e.name.endswith((".npz", ".h5"))
    }


def test_sigkill_then_resume_loses_and_recomputes_nothing(tmp_path, fmu_path):
    store = tmp_path / "killed"
    n = 32
    cmd = [
        sys.executable,
        "-m",
        "cosim.cli",
        "sweep",
        "--axis",
        f"omega1=40:80:{n}",
        *ST_ARGS,
        "--workers",
        "1",
        "--store",
        str(store),
        "--fmu",
        str(fmu_path),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        t_end = time.monotonic() + 90
        while time.monotonic() < t_end and proc.poll() is None:
            if (store / "points").is_dir() and len(_points(store / "points")) >= 3:
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker, mid-run
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "the sweep ended before it could be killed"
    before = _points(store / "points")
    assert 3 <= len(before) < n
    spec = SweepSpec(
        {"omega1": axis_values("omega1", np.linspace(40, 80, n))}, settings=ST, fmu=str(fmu_path)
    )
    rep = run_sweep(spec, store, workers=0, progress=False)
    assert rep.skipped == len(before) and rep.computed == n - len(before) and rep.failed == 0
    after = _points(store / "points")
    assert len(after) == n
    assert {k: after[k] for k in before} == before  # stored points untouched (same inode, same mtime)
    assert not [e for e in os.listdir(store / "points") if e.endswith(".tmp")]
    ds = rep.dataset()
    assert (ds["status"] == "ok").all()
    # the points computed now come from memory, the others from their files: the same Dataset
    # as one read wholly from the files
    assert rep.store.written and len(rep.store.written) == n - len(before)
    xr.testing.assert_identical(ds, Store.read(store).load(cache=False))
    # every file holds the point of its grid index
    st = Store.read(store)
    for i in (0, n // 2, n - 1):
        assert st.read_point(i)["param.omega1"] == pytest.approx(ds["omega1"].values[i], rel=1e-15)


def test_dask_local_cluster_with_worker_processes(tmp_path, fmu_path):
    distributed = pytest.importorskip("distributed")
    spec = SweepSpec({"omega1": (45.0, 55.0), "er": (20e-6, 40e-6)}, settings=ST, fmu=str(fmu_path))
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        worker_pids = {str(p) for p in client.run(os.getpid).values()}
        assert len(worker_pids) == 2 and str(os.getpid()) not in worker_pids
        rep = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert (rep.computed, rep.failed, rep.workers) == (4, 0, 2) and rep.where.startswith("tcp://")
    ds = rep.dataset()
    assert (ds["status"] == "ok").all()
    assert {w.split(":")[1] for w in ds["worker"].values.ravel()} <= worker_pids
    assert np.all(np.isfinite(ds["poincare"].values))
    assert set(ds["library"].values.ravel()) == {str(ROOT / "gearbox_fmu")}


def _emit_task(task, emit):
    """A task for the executor's workers: ``n`` items, a pause before item 1, optionally a failure."""
    kind, n, pause = task
    for i in range(n):
        if pause and i == 1:
            time.sleep(pause)
        emit((kind, i))
    if kind == "fails":
        raise ValueError("this task fails on purpose")


def test_executor_batches_fast_items_and_delivers_each_in_time():
    """Worker processes hand their items on in batches: every item arrives, in order; an item
    waits at most about BATCH_S (the first of a slow task arrives long before the second)."""
    from cosim.executor import BATCH_S, Executor

    got = []
    with Executor(2) as ex:
        ex.run(_emit_task, [("fast", 400, 0.0), ("slow", 2, 2.0)],
               lambda k, item: got.append((k, item, time.monotonic())))
    assert [item for k, item, _ in got if k == 0] == [("fast", i) for i in range(400)]
    slow = [(item, t) for k, item, t in got if k == 1]
    assert [item for item, _ in slow] == [("slow", 0), ("slow", 1)]
    assert slow[1][1] - slow[0][1] > 2.0 - 2 * BATCH_S


def test_executor_delivers_what_a_failing_task_made_before_its_error():
    from cosim.executor import Executor, WorkerError

    got = []
    with Executor(1) as ex, pytest.raises(WorkerError, match="fails on purpose"):
        ex.run(_emit_task, [("fails", 50, 0.0)], lambda k, item: got.append(item))
    assert got == [("fails", i) for i in range(50)]
