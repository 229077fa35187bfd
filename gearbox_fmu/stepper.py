"""The stepper a co-simulation driver (the FMU's session) advances, one communication step at a time."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .forcing import NO_TABLE, forcing_table
from .integrate import work
from .runs import advance, advance_outputs


def _clock(i: int, doc: str) -> property:
    """A float of the stepper's clock array ``_f[i]``."""
    return property(lambda self: float(self._f[i]), lambda self, v: self._f.__setitem__(i, v), doc=doc)


class Stepper:
    """Integrator state for a stepping driver (an FMU): the torque law switches at step starts.

    The anchor ``(t_a, y_a)`` is a grid point, or the time the torque law last changed; with a
    constant law (held torques, or a whole harmonic signal) the trajectory does not depend on
    how the time is cut into steps. The clock (t_a, t) lives in an array, so that the C step
    (:func:`gearbox_fmu.native.c_step`, on :meth:`native_arrays`) and this object share it.
    """

    t_a = _clock(0, "the anchor's time [s]")
    t = _clock(1, "the current time [s]")
    h = _clock(3, "the grid step [s]")

    def __init__(self, p: np.ndarray, h: float, t: float, y: np.ndarray,
                 tq: np.ndarray | None = None) -> None:
        self.p = p
        self.tq = np.zeros(8) if tq is None else np.array(tq, float)
        self._f = np.array([float(t), float(t), float(t), float(h)])  # t_a, t, t_b (C step), h
        self.y_a = np.array(y, float)
        self.y = self.y_a.copy()
        self._w = work()
        self._tq_seen: tuple | None = None  # the law of the last advance (None: check it afresh)
        self._tab_key: tuple | None = None
        self._tab = NO_TABLE
        self._tab_builds = 0

    def advance(self, t_end: float, tq: Sequence[float], out: np.ndarray | None = None) -> int:
        """Integrate from the current time to ``t_end`` under the torque law ``tq`` (8 values,
        see :mod:`gearbox_fmu.model`). Returns a status. With ``out`` (the outputs at the current
        time, len(OUTPUT_NAMES)), the outputs at ``t_end`` are written there, δ max and δ min over
        the internal steps that cover the interval included (:func:`advance_outputs`)."""
        tq = tuple(tq)
        if tq != self._tq_seen:  # (a tuple compare: the per-step cost when nothing changed)
            self._switch(tq)
        f, y_b = self._f, self.y  # (y is overwritten in place: the arrays stay those of native_arrays)
        if out is None:
            t_a, status = advance(f[0], self.y_a, t_end, f[3], self.p, self.tq, y_b, self._w, self._tab)
        else:
            t_a, status = advance_outputs(f[0], self.y_a, f[1], t_end, f[3], self.p, self.tq, y_b, self._w,
                                          self._tab, out)
        f[0] = t_a
        f[1] = t_end
        return status

    def native_arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays :data:`gearbox_fmu.native.step` works on, in its argument order (f, y_a, p,
        tq, y_b, w, tab): a C caller that steps on them advances this stepper. The arrays are
        updated in place, the forcing table excepted: a new torque frequency or phase makes a new
        one (and :meth:`set_state` new arrays), so ask again after each :meth:`advance`."""
        return self._f, self.y_a, self.p, self.tq, self.y, self._w, self._tab

    def _switch(self, tq: tuple) -> None:
        """A new torque law from the current time on; the grid table for its frequencies and phases."""
        self._tq_seen = tq
        law = np.array(tq, float)
        if not np.array_equal(law, self.tq):
            if self.t > self.t_a:  # switch exactly at the current time
                self.y_a[:] = self.y
                self.t_a = self.t
            self.tq[:] = law
        key = (self.tq[2], self.tq[3], self.tq[6], self.tq[7])
        if key != self._tab_key:
            self._tab_builds += 1  # a driver that keeps changing them gets computed terms instead
            self._tab = forcing_table(self.p, self.tq, self.h) if self._tab_builds <= 8 else NO_TABLE
            self._tab_key = key

    def get_state(self) -> dict:
        """A copy of everything the stepper carries."""
        return {"h": self.h, "t": self.t, "y": self.y.copy(), "t_a": self.t_a,
                "y_a": self.y_a.copy(), "tq": self.tq.copy(), "p": self.p.copy(),
                "tab_builds": self._tab_builds}

    def set_state(self, s: dict) -> None:
        self.h, self.t, self.t_a = float(s["h"]), float(s["t"]), float(s["t_a"])
        self.y = np.array(s["y"], float)
        self.y_a = np.array(s["y_a"], float)
        self.tq = np.array(s["tq"], float)
        self.p = np.array(s["p"], float)
        self._tq_seen = self._tab_key = None
        # the table is rebuilt (same content) unless the original had given tables up already
        self._tab_builds = max(int(s.get("tab_builds", 0)) - 1, 0)
