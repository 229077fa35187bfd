"""The time-only terms of the kernels tabulated on the integration grid (eq. 7 torques, e(t)).

Tabulated once per run over the common period of the mesh and the torque frequencies, they
replace three libm calls per stage time in the kernels (``integrate._terms``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .model import EM, ER, OMEGA1, PHIM, Z1

_MAX_TABLE = 16384  # rows per kind of the grid table (P = q N, N steps per mesh period)
NO_TABLE = np.zeros((2, 0, 4))  # no table: the kernels compute every term
_CACHE: dict[tuple, np.ndarray] = {}  # the last few tables (a period map re-runs the same law)
_CACHE_SIZE = 4


def forcing_table(p: np.ndarray, tq: Sequence[float], h: float) -> np.ndarray:
    """The time-only terms on the grid: (2, P, 4) rows [sin(ωd t + φd), sin(ωg t + φg), e, ė] at
    t = j h (kind 0) and (j + ½) h (kind 1), j < P, P the period of all of them in steps.

    The kernels then take these at grid steps instead of three libm calls per stage time
    (:func:`_terms`); the torque amplitudes and means stay in ``tq``, so a change of those
    needs no new table. An empty table (no common period within 64 mesh periods, or P >
    16384) makes the kernels compute every term. The last few tables are kept (the kernels only
    read them): runs of the same grid and law, e.g. a monodromy's perturbed runs, share one.
    """
    key = (h, p[Z1], p[OMEGA1], p[EM], p[ER], p[PHIM], tq[2], tq[3], tq[6], tq[7])
    tab = _CACHE.get(key)
    if tab is None:
        tab = _build(p, tq, h)
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = tab
    return tab


def _build(p: np.ndarray, tq: Sequence[float], h: float) -> np.ndarray:
    Tm = 2.0 * math.pi / (p[Z1] * p[OMEGA1])
    N = round(Tm / h)
    if N < 1 or abs(Tm / h - N) > 1e-9 * N:
        return NO_TABLE
    q = np.arange(1.0, 65.0)  # the smallest q <= 64 mesh periods holding whole torque periods
    whole = np.ones(q.size, bool)
    for w in (tq[2], tq[6]):
        cycles = q * Tm * w / (2.0 * math.pi)
        whole &= np.abs(cycles - np.round(cycles)) <= 1e-9 * np.maximum(1.0, np.abs(cycles))
    if not whole.any() or (q_ok := int(np.argmax(whole)) + 1) * N > _MAX_TABLE:
        return NO_TABLE
    P = q_ok * N
    tab = np.empty((2, P, 4))
    wm = p[Z1] * p[OMEGA1]
    for kind in (0, 1):
        t = (np.arange(P) + 0.5 * kind) * h
        tab[kind, :, 0] = np.sin(tq[2] * t + tq[3])
        tab[kind, :, 1] = np.sin(tq[6] * t + tq[7])
        if p[ER] == 0.0:
            tab[kind, :, 2] = p[EM]
            tab[kind, :, 3] = 0.0
        else:
            arg = wm * t + p[PHIM]
            tab[kind, :, 2] = p[EM] + p[ER] * np.sin(arg)
            tab[kind, :, 3] = p[ER] * wm * np.cos(arg)
    return tab
