"""Parallel FMU instances for the finite-difference monodromy: the perturbed runs of one Jacobian
split over worker processes (the sweeps' executor, :class:`cosim.executor.Executor`), each with its
own :class:`cosim.orbit_fmu.PeriodMapFMU` kept between tasks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

_FMU = None
_KEY = None


def _fmu(path: str, h_max_default: float):
    """This worker's FMU period map (kept between tasks)."""
    global _FMU, _KEY
    if _FMU is None or _KEY != (path, h_max_default):
        from .orbit_fmu import PeriodMapFMU

        if _FMU is not None:
            _FMU.close()
        _FMU, _KEY = PeriodMapFMU(path, h_max_default, name="orbits_worker"), (path, h_max_default)
    return _FMU


def _run_chunk(task: tuple, emit) -> None:
    """Worker side: the end states of one chunk of runs, emitted as one list."""
    path, h_max_default, p_dict, ys, n, h_max = task
    fmu = _fmu(path, h_max_default)
    p = Parameters(**p_dict)
    emit([fmu.run(p, y, n, h_max=h_max)["y"] for y in ys])


def _extremes_chunk(task: tuple, emit) -> None:
    """Worker side: x1 (max, min) of one chunk of sampled runs, emitted as one list."""
    path, h_max_default, items, samples = task
    fmu = _fmu(path, h_max_default)
    emit([fmu.x1_range(Parameters(**d), y, n, samples, hm) for d, y, n, hm in items])


class Pool:
    """``run_many(p, ys, n, h_max)``: the runs split into one chunk per worker."""

    def __init__(self, path: str | Path, h_max: float, workers: int) -> None:
        from .executor import Executor

        self.path, self.h_max = str(path), float(h_max)
        self.n = max(1, int(workers))
        self.executor = Executor(self.n)

    def _map(self, fn, count: int, task) -> list:
        """``fn`` over ``count`` items split into one chunk per worker (``task(indices)`` builds
        a chunk's task); the items' results in order."""
        parts = [c for c in np.array_split(np.arange(count), self.n) if len(c)]
        out: list = [None] * len(parts)

        def keep(k: int, item: list) -> None:
            out[k] = item

        self.executor.run(fn, [task(c) for c in parts], keep, key="orbit-runs")
        return [y for chunk in out for y in chunk]

    def run_many(self, p: Parameters, ys: list[np.ndarray], n: int, h_max: float | None) -> list[np.ndarray]:
        d = p.as_dict()
        return self._map(
            _run_chunk, len(ys), lambda c: (self.path, self.h_max, d, [ys[i] for i in c], n, h_max)
        )

    def x1_extremes(self, items: list[tuple], samples: int) -> list[tuple[float, float]]:
        """x1 (max, min) of sampled runs (p, y0, n, h_max) (:meth:`cosim.orbit_fmu.PeriodMapFMU.x1_range`)."""
        rows = [(p.as_dict(), y, n, hm) for p, y, n, hm in items]
        return self._map(
            _extremes_chunk, len(rows), lambda c: (self.path, self.h_max, [rows[i] for i in c], samples)
        )

    def close(self) -> None:
        self.executor.close()
