"""Parallel FMU instances for the finite-difference monodromy: the perturbed runs of one Jacobian
split over worker processes (the sweeps' executor, :class:`cosim.executor.Executor`), each with its
own :class:`cosim.orbit_fmu.PeriodMapFMU` kept between tasks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

_FMU = None
_KEY = None


def _run_chunk(task: tuple, emit) -> None:
    """Worker side: the end states of one chunk of runs, emitted as one list."""
    global _FMU, _KEY
    path, h_max_default, p_dict, ys, n, h_max = task
    if _FMU is None or _KEY != (path, h_max_default):
        from .orbit_fmu import PeriodMapFMU

        if _FMU is not None:
            _FMU.close()
        _FMU, _KEY = PeriodMapFMU(path, h_max_default, name="orbits_worker"), (path, h_max_default)
    p = Parameters(**p_dict)
    emit([_FMU.run(p, y, n, h_max=h_max)["y"] for y in ys])


class Pool:
    """``run_many(p, ys, n, h_max)``: the runs split into one chunk per worker."""

    def __init__(self, path: str | Path, h_max: float, workers: int) -> None:
        from .executor import Executor

        self.path, self.h_max = str(path), float(h_max)
        self.n = max(1, int(workers))
        self.executor = Executor(self.n)

    def run_many(self, p: Parameters, ys: list[np.ndarray], n: int, h_max: float | None) -> list[np.ndarray]:
        parts = [c for c in np.array_split(np.arange(len(ys)), self.n) if len(c)]
        tasks = [(self.path, self.h_max, p.as_dict(), [ys[i] for i in c], n, h_max) for c in parts]
        out: list = [None] * len(tasks)

        def keep(k: int, item: list) -> None:
            out[k] = item

        self.executor.run(_run_chunk, tasks, keep, key="orbit-runs")
        return [y for chunk in out for y in chunk]

    def close(self) -> None:
        self.executor.close()
