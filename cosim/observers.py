"""Observers of a co-simulation run (after libcosim's observers, FMPy's ``Recorder``).

An observer is attached to one run of :class:`cosim.algorithm.Loop`: ``prepare(loop)`` before
the initialisation, ``step_complete(k)`` at every communication point ``t_k`` (k = 0 right after
the initialisation), ``finished()`` at the end. :class:`Recorder` keeps the recorded variables'
values at every point; :class:`Progress` shows a tqdm bar.
"""

from __future__ import annotations

import time as _time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .algorithm import Loop

PROGRESS_AFTER = 3.0  # s: expected run time above which Progress(None) shows a bar


class Recorder:
    """The values of ``variables`` (component, variable) at every communication point.

    A recorded input at ``t_k`` is the value held over the step that ended at ``t_k`` (at ``t_0``:
    the connected output's initial value); a constant input its constant.
    """

    def __init__(self, variables: Sequence[tuple[str, str]]) -> None:
        self.variables = list(variables)
        self.data = np.empty((0, len(self.variables)))

    def prepare(self, loop: Loop) -> None:
        self._idx = np.array([loop.index(cn, vn) for cn, vn in self.variables], dtype=np.intp)
        self._take = loop.Z.take  # (the bound method: numpy's np.take wrapper costs as much again)
        self.data = np.empty((loop.n + 1, len(self.variables)))

    def step_complete(self, k: int) -> None:
        self._take(self._idx, out=self.data[k])

    def target(self) -> tuple[np.ndarray, np.ndarray]:
        """(indices into the loop's Z, the record): row k holds Z[indices] at t_k."""
        return self._idx, self.data

    def finished(self) -> None:
        self._take = None

    def columns(self, times: np.ndarray | None = None) -> Columns:
        """{"comp.var": values at t_0..t_N} (views of one table, see :class:`Columns`), after
        "time": ``times`` when given."""
        return Columns(self.data, [f"{cn}.{vn}" for cn, vn in self.variables], times)


class Columns(dict):
    """A record's columns by name ("comp.var"), views of one table ``data`` (time × variables),
    after "time" when ``times`` are given; :meth:`take` picks several at once."""

    def __init__(self, data: np.ndarray, names: Sequence[str], times: np.ndarray | None = None) -> None:
        super().__init__(() if times is None else (("time", times),))
        self.update(zip(names, data.T, strict=True))
        self.data = data
        self.position = {n: j for j, n in enumerate(names)}

    def take(self, names: Sequence[str], rows: slice | np.ndarray) -> np.ndarray:
        """The columns ``names`` at ``rows`` (a slice or indices), one column each: a new array."""
        return self.data[rows][:, [self.position[n] for n in names]]


class Progress:
    """A tqdm bar over the steps. ``show``: True (from the start), False (never), or None: shown
    when, measured after 550 steps (the first 50 a warm-up), the rest would last over
    :data:`PROGRESS_AFTER` seconds."""

    N_WARM, N_PROBE, EVERY = 50, 550, 1000

    def __init__(self, show: bool | None = None, desc: str = "co-simulation") -> None:
        self.show, self.desc = show, desc
        self.bar: Any = None

    def prepare(self, loop: Loop) -> None:
        self.n = loop.n
        self.n_warm, self.n_probe = min(self.n, self.N_WARM), min(self.n, self.N_PROBE)
        self.t_warm = 0.0
        if self.show:
            self._open(0)

    def _open(self, initial: int) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.n, initial=initial, unit="step", desc=self.desc, leave=False)

    def step_complete(self, k: int) -> None:
        if self.bar is None:
            if k == self.n_warm:
                self.t_warm = _time.perf_counter()
            elif k == self.n_probe and self.n > self.n_probe and self.show is None:
                per = (_time.perf_counter() - self.t_warm) / (self.n_probe - self.n_warm)
                if per * (self.n - self.n_probe) > PROGRESS_AFTER:
                    self._open(self.n_probe)
        elif k % self.EVERY == 0:
            self.bar.update(k - self.bar.n)

    def finished(self) -> None:
        if self.bar is not None:
            self.bar.update(self.n - self.bar.n)
            self.bar.close()
            self.bar = None


__all__ = ["PROGRESS_AFTER", "Columns", "Progress", "Recorder"]
