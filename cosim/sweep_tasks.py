"""A sweep task in a worker: run its points one after the other and reduce each to a record.

:func:`run_task` runs the points of one :class:`cosim.sweep_spec.Task` on this process's runner
(:func:`runner`: one FMU instance, made once, reset for every point). A continued task starts
each point after the first from its predecessor's end state (:func:`cosim.free_rotation.continue_state`,
transient ``Settings.t_transient_cont``); the first from the equilibrium (``Settings.t_transient``)
or, when a chunk resumes in its middle, from the stored predecessor's end state. A point that
fails (a diverging FMU, a parameter the model refuses) gives a record with ``status = "failed"``
and the message; the next point of the chunk then starts at the equilibrium again.

Each record holds the fields of :data:`cosim.store.SCHEMA` (classes and indicators of
:func:`cosim.studies.classify`, the Poincaré samples, start and end states, the amplitude
spectra of the window signals asked for, on the order grid k / n_window = f / f_r) and is
handed to ``emit`` as soon as the point is done.
"""

from __future__ import annotations

import atexit
import os
import socket
import time
from typing import Any

import numpy as np

from gearbox_fmu.parameters import Parameters

from .free_rotation import continue_state
from .settle import run_settled
from .studies import PointResult, PointRunner, Settings, classify, make_runner, start_state
from .sweep_spec import Task

_RUNNER: PointRunner | None = None
_RUNNER_KEY: tuple | None = None


def runner(st: Settings, fmu: str) -> PointRunner:
    """This process's runner of ``st.backend`` (one FMU instance), made once and reused."""
    global _RUNNER, _RUNNER_KEY
    key = (st.backend, str(fmu))
    if _RUNNER is None or _RUNNER_KEY != key:
        close_runner()
        _RUNNER = make_runner(st, fmu)
        _RUNNER_KEY = key
        atexit.register(close_runner)
    return _RUNNER


def close_runner() -> None:
    global _RUNNER, _RUNNER_KEY
    if _RUNNER is not None:
        _RUNNER.close()
    _RUNNER = _RUNNER_KEY = None


def spectrum_orders(st: Settings, z1: int) -> int:
    """Number of spectrum bins kept: orders 0 ... 4 z1 (up to 4 f_m) on the grid 1 / n_window."""
    return 4 * int(z1) * st.n_window + 1


def reduce_point(
    r: PointResult, st: Settings, spectra: tuple[str, ...] = (), classes: dict | None = None
) -> dict[str, Any]:
    """What a sweep keeps of one point: classes (``classes``, else classified here), indicators,
    Poincaré samples, states, spectra."""
    from .analysis import amplitude_spectrum

    out: dict[str, Any] = {"poincare": r.P.astype(np.float64), "y0": r.y0, "y_end": r.y_end, "T": r.params.T}
    out.update(classify(r, st) if classes is None else classes)
    n = spectrum_orders(st, r.params.z1)
    dt = r.params.T / st.samples_per_T
    for name in spectra:  # Hann, amplitude-corrected (cosim.analysis.spectra), bins f_r / n_window
        out["A_" + name] = amplitude_spectrum(r.w[name], dt).amplitude[:n]
    return out


def run_task(task: Task, emit, init: str = "equilibrium", equations: str = "spec") -> None:
    """Run the points of ``task`` in order; ``emit(record)`` gets each point's record.

    ``init``: the start state of a point not continued from a predecessor
    (:func:`cosim.studies.start_state`; the spec's equilibrium by default); ``equations``: the
    library's equation variant (:class:`gearbox_fmu.model.equations`; the library back end only,
    the FMU runs the spec's)."""
    from gearbox_fmu.model import equations as variant

    if equations != "spec" and task.settings.get("backend") != "library":
        raise ValueError(f"equations={equations!r} needs the library back end (the FMU runs the spec's)")
    with variant(equations):
        _run_points(task, emit, init)


def _run_points(task: Task, emit, init: str) -> None:
    import gearbox_fmu

    st = Settings(**task.settings)
    library = os.path.dirname(gearbox_fmu.__file__)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    branch, chunk = task.labels
    y0 = None if task.start is None else np.asarray(task.start[0], float)  # (state, its params)
    position = task.position0
    for index, params in zip(task.indices, task.params, strict=True):
        t0 = time.perf_counter()
        rec: dict[str, Any] = {
            "index": index, "params": params, "worker": worker, "library": library, "t_start": time.time(),
            "branch": branch, "chunk_id": chunk,
        }
        try:
            p = Parameters(**params)
            run = runner(st, task.fmu)
            if y0 is None:
                position = 0
            start = start_state(p, init) if y0 is None else continue_state(y0, p, st.reset_angle)
            t_tr = st.t_transient if y0 is None else st.t_transient_cont
            if st.settle_tol > 0:
                r, classes, rst = run_settled(run, p, start, t_tr, st)
            else:
                r, classes, rst = run.run_point(p, start, t_tr, st), None, st
            if not np.all(np.isfinite(r.P)):
                raise RuntimeError("non-finite Poincaré samples")
            rec.update(reduce_point(r, rst, task.spectra, classes))
            rec.update(status="ok", error="", position=position)
            if task.continued:
                y0 = r.y_end
        except Exception as exc:  # the point failed: record why, keep going
            rec.update(
                status="failed", error=f"{type(exc).__name__}: {exc}", motion="failed", position=position
            )
            y0 = None
        rec["wall"] = time.perf_counter() - t0
        position += 1
        emit(rec)
