"""``solve``: one run of the SGRBS on the compiled kernels (the library's entry point, like
``solve_ivp``), and its result object."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .forcing import forcing_table
from .integrate import _SNAP, H_MAX, OK, extrema, grid_step, reset_extrema, work
from .model import NSTATE
from .runs import sample


@dataclass
class Solution:
    """Result of :func:`solve`: samples at ``t`` and Poincaré samples at ``tP`` (every T)."""

    params: object
    t: np.ndarray
    y: np.ndarray
    tP: np.ndarray
    yP: np.ndarray
    h: float
    n_crossings: int
    status: int
    delta_max: float = math.nan  # δ extremes over [t_transient, t_end] (between grid points too)
    delta_min: float = math.nan

    @property
    def success(self) -> bool:
        return self.status == OK

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """δ and δ̇ (eq. 4) at the sample times."""
        from .model import delta

        return delta(self.params, self.t, self.y)

    def Fm(self) -> np.ndarray:
        """Mesh force (eq. 5) at the sample times."""
        from .model import Fm

        return Fm(self.params, *self.mesh())

    def __getitem__(self, name: str) -> np.ndarray:
        """A state column by name (``'x1'``, ``'theta_1_dot'``, ...)."""
        from .model import STATE_NAMES

        return self.y[:, STATE_NAMES.index(name)]


def solve(p, t_end: float, *, y0: np.ndarray | None = None, t_eval: np.ndarray | None = None,
          dt: float | None = None, t_transient: float = 0.0, h_max: float = H_MAX,
          tq: np.ndarray | None = None) -> Solution:
    """Integrate the SGRBS from t = 0 to ``t_end`` (one entry point, like ``solve_ivp``).

    p: :class:`~gearbox_fmu.parameters.Parameters`; y0: initial state (16), default the
    spec's (:func:`~gearbox_fmu.model.initial_state`); t_eval: sample times, or a uniform
    grid of step ``dt`` (default Tm/16) from ``t_transient``; Poincaré samples at every
    multiple of T in [t_transient, t_end]; tq: torque law (default eq. 7 harmonic).
    """
    from .model import harmonic_torques, initial_state, pack

    if not (t_end > 0 and math.isfinite(t_end)):
        raise ValueError(f"t_end={t_end!r} must be a positive finite time [s]")
    if not 0.0 <= t_transient <= t_end:
        raise ValueError(f"t_transient={t_transient!r} must lie in [0, t_end]")
    h = grid_step(p.Tm, h_max)
    n_steps = int(math.ceil(t_end / h - _SNAP))
    if t_eval is None:
        step = p.Tm / 16 if dt is None else dt
        if not step > 0:
            raise ValueError(f"dt={dt!r} must be > 0")
        t_eval = t_transient + step * np.arange(int((t_end - t_transient) / step * (1 + 1e-12)) + 1)
    t_eval = np.asarray(t_eval, float)
    if t_eval.size and (np.any(np.diff(t_eval) < 0) or t_eval[0] < 0 or t_eval[-1] > t_end * (1 + 1e-12)):
        raise ValueError("t_eval must be sorted and within [0, t_end]")
    kP = np.arange(math.ceil(t_transient / p.T - 1e-9), math.floor(t_end / p.T + 1e-9) + 1)
    tP = kP * p.T
    t_all = np.concatenate([t_eval, tP])
    order = np.argsort(t_all, kind="stable")
    y = np.array(initial_state(p) if y0 is None else y0, float)
    if y.shape != (NSTATE,) or not np.all(np.isfinite(y)):
        raise ValueError("y0 must be 16 finite numbers")
    Y = np.full((len(t_all), NSTATE), np.nan)
    t_sorted = t_all[order]
    pk, law, w = pack(p), harmonic_torques(p) if tq is None else np.asarray(tq, float), work()
    tab = forcing_table(pk, law, h)
    # two calls, split at the grid point that starts the transient's end, so that the δ
    # extremes cover [t_transient, t_end] only (the grid trajectory is the same as one call's)
    k_tr = min(int(math.floor(t_transient / h + _SNAP)), n_steps)
    j_tr = int(np.searchsorted(t_sorted, k_tr * h * (1 + 1e-15) + 1e-300, side="right")) if k_tr else 0
    ncross, status = sample(0.0, y, h, k_tr, t_sorted[:j_tr], pk, law, Y[:j_tr], w, tab) if k_tr else (0, OK)
    if status == OK:
        from .model import mesh

        reset_extrema(w, mesh(k_tr * h, y, pk)[0])
        n2, status = sample(k_tr * h, y, h, n_steps - k_tr, t_sorted[j_tr:], pk, law, Y[j_tr:], w, tab)
        ncross += n2
    Yall = np.empty_like(Y)
    Yall[order] = Y
    ne = len(t_eval)
    return Solution(p, t_eval, Yall[:ne], tP, Yall[ne:], h, int(ncross), int(status), *extrema(w))
