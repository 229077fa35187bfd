"""An operating point whose transient ends when its Poincaré sequence has settled (the 2-D maps).

:func:`run_settled` runs the transient in blocks of 24, 48, 96, ... periods (each block one run of
the FMU from the previous block's end state: its start in one communication step, its last 24
periods sampled once per period T), and stops as soon as the Poincaré observables
(:func:`cosim.analysis.gearbox.observables`: δ, bearing motions and shaft twists) of those
periods repeat with a period n <= 8 within ``Settings.settle_tol`` × the attractor's size
(each observable's range over the first block's last period, sampled as the classification's
window; a longer period runs to the cap). The maps use the classification's own ``tol``, 1e-2:
a slow bearing oscillation of ~0.5 % of the attractor's size decays over hundreds of periods at
some speeds, so a tighter tolerance rarely settles. The cap is the studies' fixed transient
(``t_transient`` from the equilibrium, ``t_transient_cont`` when continued). A settled nT point
then records ``max(n_poincare_min, 8 n)`` Poincaré periods (its finely sampled window
``max(2, n)`` periods: all of the orbit), enough for the period test (which needs 3 repetitions
in the last half); a point that did not settle, or whose short record does not confirm the
period, records the full ``n_poincare`` (chaos and quasi-periodic motion keep the studies'
count, the 0-1 test and the LLE their input).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gearbox_fmu.parameters import Parameters

from .studies import PointResult, PointRunner, Settings, classify, periods

#: Poincaré samples at the end of every transient block (the settle test: periods n <= 8); the
#: first block is this long, each next one twice the previous, its start run in one step
SAMPLED = 24


def settled_period(PO: np.ndarray, tol: float, size: np.ndarray) -> int | None:
    """The period n <= 32 with which the latest Poincaré observables ``PO`` repeat within ``tol``
    × the attractor ``size`` (per observable, as the classification compares them): the last 8 or
    24 points tested for n <= 2 or 8 (3 repetitions at least, every compared point within the
    tolerance), so that older transient points do not count; or None."""
    from .analysis import poincare_period

    for L in (8, 24):
        if len(PO) < L:
            break
        per = poincare_period(PO[-L:], tol=tol, n_max=L // 3, size=size, tail=1.0)
        if per.n is not None:
            return per.n
    return None


def run_settled(
    runner: PointRunner, p: Parameters, y0: np.ndarray | None, t_cap: float, st: Settings
) -> tuple[PointResult, dict, Settings]:
    """Transient until settled (at most ``t_cap``), then the Poincaré periods the classes need.

    Returns the point, its classes (:func:`cosim.studies.classify`, with the settings of the
    recorded part) with ``n_transient`` (transient periods run), ``n_periods`` (Poincaré periods
    recorded) and ``settled`` (the period found, -1: none), and those settings.
    """
    from .analysis.gearbox import observables

    n_cap = periods(p, t_cap, st)[0]
    quiet = dataclasses.replace(st, n_window=1, steps_per_T=1, lle_periods=0, settle_tol=0.0,
                                n_poincare=SAMPLED, n_poincare_min=2)
    y, done, block, n = y0, 0, SAMPLED, None
    size = np.zeros(14)
    while done < n_cap:
        nb = max(2, min(block, n_cap - done))
        ns = min(SAMPLED, nb)
        fine = st.samples_per_T if done == 0 else 8  # the attractor's size from the first block
        blk = dataclasses.replace(quiet, n_poincare=ns, samples_per_T=fine)
        r = runner.run_point(p, y, (nb - ns) * p.T, blk)  # the rest of the block in one step
        PO = observables(p, r.tP, r.P[:, :16])
        size = np.maximum(size, np.ptp(observables(p, r.t, r.Yw), axis=0))
        done += nb
        y = r.y_end
        n = settled_period(PO, st.settle_tol, size)
        if n is not None:
            break
        block *= 2
    out_st = st
    if n is not None:
        k = min(st.n_poincare, max(st.n_poincare_min, 8 * n))
        w = min(st.n_window, max(2, n), k)  # n periods of a settled nT orbit cover all of it
        out_st = dataclasses.replace(st, n_poincare=k, n_window=w, n_poincare_min=min(8, k))
    r = runner.run_point(p, y, 0.0, out_st)
    c = classify(r, out_st)
    if n is not None and c["n"] < 0 and out_st.n_poincare < st.n_poincare:  # not confirmed: full count
        out_st, done = st, done + len(r.P)  # the short record was more transient
        r = runner.run_point(p, r.y_end, 0.0, st)
        c = classify(r, st)
    c.update(n_transient=done, n_periods=len(r.P), settled=-1 if n is None else n)
    return r, c, out_st
