"""Parallel FMU instances for the finite-difference monodromy: the perturbed runs of one Jacobian
split over worker processes (the sweeps' pool, :class:`cosim.sweep_runner.Workers`), each with its
own :class:`cosim.orbit_fmu.PeriodMapFMU` kept between tasks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gearbox_fmu.parameters import Parameters

_FMU = None
_KEY = None


class _NoBar:
    def update(self, n: int) -> None:
        pass


def _run_chunk(task: tuple, queue=None) -> list[np.ndarray]:  # noqa: ARG001  (the pool's signature)
    """Worker side: the end states of one chunk of runs."""
    global _FMU, _KEY
    path, h_max_default, p_dict, ys, n, h_max = task
    if _FMU is None or _KEY != (path, h_max_default):
        from .orbit_fmu import PeriodMapFMU

        if _FMU is not None:
            _FMU.close()
        _FMU, _KEY = PeriodMapFMU(path, h_max_default, name="orbits_worker"), (path, h_max_default)
    p = Parameters(**p_dict)
    return [_FMU.run(p, y, n, h_max=h_max)["y"] for y in ys]


class Pool:
    """``run_many(p, ys, n, h_max)``: the runs split into one chunk per worker."""

    def __init__(self, path: str | Path, h_max: float, workers: int) -> None:
        from .sweep_runner import Workers

        self.path, self.h_max = str(path), float(h_max)
        self.workers = Workers(int(workers))

    def run_many(self, p: Parameters, ys: list[np.ndarray], n: int, h_max: float | None) -> list[np.ndarray]:
        k = max(1, self.workers.n)
        parts = [c for c in np.array_split(np.arange(len(ys)), k) if len(c)]
        tasks = [(self.path, self.h_max, p.as_dict(), [ys[i] for i in c], n, h_max) for c in parts]
        out = self.workers.map_tasks(_run_chunk, tasks, [0] * len(tasks), _NoBar())
        return [y for chunk in out for y in chunk]

    def close(self) -> None:
        self.workers.close()
