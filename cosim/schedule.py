"""Communication points of a run: a fixed step, or a schedule of steps that change during it."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def check_step(step: float) -> float:
    """A communication step [s]: positive and finite, else ValueError."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"communication step {step!r} must be a positive finite time [s]")
    return float(step)


def communication_points(
    start: float, step: float, t_stop: float, schedule: Iterable[tuple[float, float]] | None = None
) -> np.ndarray:
    """The communication points ``t_0 .. t_N`` of a run from ``start`` to ``t_stop``.

    Fixed ``step``: ``t_stop`` rounded to a whole number of steps (within 1e-9 of a step).
    ``schedule``: ``(t_j, H_j)`` pairs, step ``H_j`` from ``t_{j-1}`` (``start`` for j = 1) to
    ``t_j``, each span a whole number of steps (within 1e-9), the last ``t_j`` equal to ``t_stop``.
    """
    if schedule is None:
        n = int(math.floor((t_stop - start) / step + 1e-9))
        if n < 1:
            raise ValueError(f"stop time {t_stop!r} is less than one step ({step!r} s) after the start")
        return start + step * np.arange(n + 1)
    parts = [np.array([start])]
    t_prev = start
    for j, (t_j, h_j) in enumerate(schedule):
        h_j = check_step(h_j)
        if not (math.isfinite(t_j) and t_j > t_prev):
            raise ValueError(f"schedule entry {j}: time {t_j!r} must be finite and after {t_prev!r}")
        n = (t_j - t_prev) / h_j
        if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"schedule entry {j}: [{t_prev!r}, {t_j!r}] s is not a whole number of steps {h_j!r} s"
            )
        parts.append(t_prev + h_j * np.arange(1, round(n) + 1))
        parts[-1][-1] = t_j
        t_prev = t_j
    if len(parts) == 1:
        raise ValueError("schedule is empty")
    if abs(t_prev - t_stop) > 1e-9 * max(1.0, abs(t_stop)):
        raise ValueError(f"schedule ends at {t_prev!r}, not at the stop time {t_stop!r}")
    return np.concatenate(parts)


__all__ = ["check_step", "communication_points"]
