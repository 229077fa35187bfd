"""An operating point whose transient ends when its Poincaré sequence has settled (the 2-D maps).

:func:`run_settled` runs the transient in blocks of ``SAMPLED`` periods, each one FMU run from
the previous block's end state sampled once per period T, and stops as soon as the Poincaré
observables (:func:`cosim.analysis.gearbox.observables`: δ, bearing motions and shaft twists)
repeat with a period n <= 8 within ``Settings.settle_tol`` × the attractor's size (each
observable's range over the first block's last period, sampled at ``SIZE_SAMPLES`` per period:
a lower bound of the range, so the test can only be stricter than with the classification's
window).

**Extrapolated transients** (``Settings.extrapolate``). The gearbox's lightly damped modes (the
648 rad/s torsional mode, τ ≈ 0.95 s; the bearing modes, τ = 0.4 s) make a nearly settled
sequence converge over hundreds of periods. After the first block that has not settled, the
linear map of its iterates (stride n = 1, 2, 3: the n-period map of an nT orbit) is fitted on
the coordinates free of the free rotation (:class:`cosim.shooting.RigidSplit`) and its fixed
point (:func:`cosim.analysis.extrapolate.extrapolate`) starts the next block, the free rotation
kept from the last iterate. The jump is tried only when every fitted multiplier lies inside the
unit circle (a contraction: the iterates converge to a stable orbit), the fit explains the
iterates (relative residual <= ``FIT_RESIDUAL``) and the fixed point lies within ``MAX_JUMP`` ×
the attractor's size of the last iterate. It is kept only if the next ``SAMPLED`` periods, run
on the true flow from that state, have settled (checked first after ``VERIFY`` of them for a
jump of stride 1 or 2, whose settle test takes the last 8 points); otherwise (or if a run
fails) the point goes back to the
state before the jump and continues as without extrapolation (blocks doubling: 48, 96, ...
periods up to the cap), so a jump can only end a transient early, never send the trajectory
elsewhere. One jump per point.

The cap is the studies' fixed transient (``t_transient`` from the equilibrium,
``t_transient_cont`` when continued). **Chaos** (``Settings.chaos_stop`` > 0) ends a transient
before the cap: the first block that has neither settled nor jumped is checked once
(:func:`chaotic`: a neighbour along its last 23 Poincaré states, the LLE of the last 20), and
motion whose neighbour separates faster than ``chaos_stop`` per period goes to the full record
at once. A settling transient contracts and quasi-periodic motion has an exponent near 0, so
neither is cut; chaos that would still settle before the cap (transient chaos) is recorded as
it is at the check. A settled nT point then records
``max(n_poincare_min, 8 n)`` Poincaré periods (its finely sampled window n periods: all of the
orbit), enough for the period test (which needs 3 repetitions in the last half); a short record
that does not confirm the period was still transient, and the next one follows on (``RECORDS``
short records at most); a point that did not settle, or whose short records do not confirm
the period, records the full ``n_poincare`` (chaos and quasi-periodic motion keep the studies'
count, the 0-1 test and the LLE their input).

**The studies' clock** (``Settings.study_clock``). Continuation resets the free rotation's speed
at every point but carries its angle ψ (:func:`cosim.free_rotation.continue_state`), and within a
point the eccentric terms accelerate it, so ψ, the phase of the gears against the time-based
excitations, grows by about a t²/2 per point: a point that ends early hands on another ψ than
the studies' fixed transient and full record would have, and where attractors coexist ψ selects
one (``benchmarks/bench_map.py``). With the clock, a settled point's free rotation is advanced
(:func:`advance_free_rotation`: a quadratic fitted to ψ at its Poincaré instants) by the periods
it skipped: before its record by the transient periods it did not run, and before it is handed
on (``y_end``) by the record periods it did not take. Only the free rotation moves; the elastic
coordinates follow on the true flow, during the record and the next point's transient.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from gearbox_fmu.parameters import Parameters

from .free_rotation import advance_free_rotation
from .shooting import RigidSplit
from .studies import (
    PointResult,
    PointRunner,
    Settings,
    classify,
    periods,
)

#: Poincaré samples of every transient block (the settle test: periods n <= 8; the fit of an
#: extrapolation: up to 14 free coordinates); without extrapolation each next block doubles
SAMPLED = 24
#: samples per period T of the first block's last period, which give the attractor's size of the
#: settle test (a lower bound: the test can only get stricter; the classification's size comes
#: from the record's window at ``samples_per_T``)
SIZE_SAMPLES = 32
#: periods of the block that checks a jump of stride n <= 2 (the settle test of n <= 2 takes the
#: last 8 points); a jump of stride 3 is checked over SAMPLED periods
VERIFY = 8
#: short records a settled point may take before the full count (each after the last)
RECORDS = 2
#: extrapolations per point, the strides tried (the n-period maps), the largest relative
#: residual of an accepted fit and the largest jump (× the attractor's size, per observable)
JUMPS = 1
STRIDES = (1, 2, 3)
FIT_RESIDUAL = 0.05
MAX_JUMP = 0.2
#: the chaos check of a block (``Settings.chaos_stop``): periods that only align the neighbour's
#: separation, then periods counted (the block's last ones)
CHAOS_ALIGN = 3
CHAOS_PERIODS = 20
CHAOS_STATES = CHAOS_ALIGN + CHAOS_PERIODS + 1  # the block's Poincaré states the check takes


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


@functools.lru_cache(maxsize=4)
def _rigid_split(p: Parameters) -> RigidSplit:
    """The split into free coordinates and the free rotation at ``p`` (one per point's blocks)."""
    return RigidSplit(p)


def jump(p: Parameters, Y: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, int] | None:
    """The extrapolated fixed point of the Poincaré states ``Y`` (rows: full 16-states one period
    apart) and its stride n, or None when no stride gives a contracting, well-fitted map whose
    fixed point lies within ``MAX_JUMP`` × the attractor ``size`` of the last iterate (per
    observable): a jump corrects a small residual transient, it does not move to another orbit."""
    from .analysis.extrapolate import fit
    from .analysis.gearbox import observables

    split = _rigid_split(p)
    Z = Y @ split.L.T  # 14 free coordinates, then ψ, ψ̇
    for n in STRIDES:
        sub = Z[(len(Z) - 1) % n :: n][2 if n == 1 else 0 :]  # stride 1: the first 2 carry fast modes
        if len(sub) < 6:
            break
        try:
            f = fit(sub[:, :14], rcond=1e-8)
            # (the residual first: a fit it rejects needs no eigenvalues)
            e = f.fixed_point() if f.residual <= FIT_RESIDUAL and f.contracting() else None
        except (ValueError, np.linalg.LinAlgError):
            continue
        if e is not None:  # (the fixed point only of a fit that would be taken)
            z = Z[-1].copy()
            z[:14] = e.x
            y = split.y(z)
            O = observables(p, np.zeros(2), np.vstack([Y[-1], y]))
            if np.all(np.abs(O[1] - O[0]) <= MAX_JUMP * np.maximum(size, 1e-12)):
                return y, n
    return None


def chaotic(p: Parameters, P: np.ndarray, st: Settings) -> bool:
    """Whether the Poincaré states ``P`` (rows one period apart, a transient block) are chaotic
    beyond doubt: a neighbour integrated along the last ``CHAOS_ALIGN + CHAOS_PERIODS`` of them
    (:func:`cosim.analysis.largest_lyapunov` on the library's period map, as the classification's
    LLE) separates faster than ``st.chaos_stop`` per period over the last ``CHAOS_PERIODS``.

    A settling transient contracts (a negative exponent), quasi-periodic motion has none (the
    maps' quasi-periodic points: below 0.03 per period); the maps' chaotic points separate at 2.3
    and 5.1 per period (medians over the (ω, T_dr) and (ω, e_r) maps).
    """
    from .analysis import largest_lyapunov
    from .analysis.gearbox import gearbox_period_map

    if st.chaos_stop <= 0 or len(P) < CHAOS_STATES:
        return False
    m = gearbox_period_map(p, st.step_bound(p))
    ref = P[-CHAOS_STATES:]
    ly = largest_lyapunov(m, ref[0], CHAOS_PERIODS, d0=1e-6, norm_scale=m.norm_scale, period=m.T,
                          project=m.project, n_align=CHAOS_ALIGN, reference=ref)
    return ly.lle_per_period > st.chaos_stop


def run_settled(
    runner: PointRunner, p: Parameters, y0: np.ndarray | None, t_cap: float, st: Settings
) -> tuple[PointResult, dict, Settings]:
    """Transient until settled (at most ``t_cap``), then the Poincaré periods the classes need.

    Returns the point, its classes (:func:`cosim.studies.classify`, with the settings of the
    recorded part) with ``n_transient`` (transient periods run), ``n_periods`` (Poincaré periods
    recorded), ``settled`` (the period found, -1: none) and ``jumps`` (extrapolations made), and
    those settings.
    """
    from .analysis.gearbox import observables

    n_cap = periods(p, t_cap, st)[0]
    quiet = dataclasses.replace(st, n_window=1, steps_per_T=1, lle_periods=0, settle_tol=0.0,
                                n_poincare=SAMPLED, n_poincare_min=2)
    y, done, block, n, jumps = y0, 0, SAMPLED, None, 0
    jumped = None  # the true trajectory's state before a jump (to go back to if it does not settle)
    verify = 0  # periods of the check of a jump still to run
    hist = np.empty((0, 14))  # Poincaré observables of the trajectory since the last jump or undo
    size = np.zeros(14)
    checked = False  # the chaos check made (once per point)
    while done < n_cap:
        nb = max(2, min(block if jumped is None else verify, n_cap - done))
        ns = min(SAMPLED, nb)
        fine = min(SIZE_SAMPLES, st.samples_per_T) if done == 0 else 8  # the size from the first block
        blk = dataclasses.replace(quiet, n_poincare=ns, samples_per_T=fine)
        try:
            r = runner.run_point(p, y, (nb - ns) * p.T, blk)  # the rest of the block in one step
        except Exception:
            if jumped is None:
                raise
            y, jumps, jumped, hist = jumped, JUMPS, None, hist[:0]  # the jump left the physical range: undo
            continue
        PO = observables(p, r.tP, r.P[:, :16])
        hist = np.vstack([hist, PO])[-SAMPLED:] if nb == ns else PO  # contiguous periods only
        size = np.maximum(size, np.ptp(observables(p, r.t, r.Yw), axis=0))
        done += nb
        y = r.y_end
        n = settled_period(hist, st.settle_tol, size)
        if n is not None:
            break
        if jumped is not None:
            verify = SAMPLED - len(hist)  # the rest of the check, on from here
            if verify <= 0:  # the jump did not settle: back to the true trajectory, no more jumps
                y, jumps, jumped, hist = jumped, JUMPS, None, hist[:0]
            continue
        j = jump(p, r.P[:, :16], size) if st.extrapolate and jumps < JUMPS and ns >= 8 else None
        if j is not None:
            jumped, y, jumps, hist = y, j[0], jumps + 1, hist[:0]
            verify = VERIFY if j[1] <= 2 else SAMPLED  # a first check; SAMPLED periods in all
        else:
            if not checked and done < n_cap and len(r.P) >= CHAOS_STATES:
                checked = True  # once, on the first block that has not settled
                if chaotic(p, r.P[:, :16], st):
                    break  # chaos beyond doubt: the full record from here
            block *= 2
    out_st = st
    if n is not None:
        k = min(st.n_poincare, max(st.n_poincare_min, 8 * n))
        w = min(st.n_window, n, k)  # n periods of a settled nT orbit cover all of it
        out_st = dataclasses.replace(st, n_poincare=k, n_window=w, n_poincare_min=min(8, k))
        if st.study_clock:  # the transient periods it did not run
            y = advance_free_rotation(p, r.P[:, :16], y, n_cap - done)
    short = n is not None and out_st.n_poincare < st.n_poincare  # a settled point's short record
    r = runner.run_point(p, y, 0.0, out_st)
    c = classify(r, out_st)
    for _ in range(RECORDS - 1):
        if not (short and c["n"] < 0):
            break
        done += len(r.P)  # not confirmed: the short record was more transient, once more
        r = runner.run_point(p, r.y_end, 0.0, out_st)
        c = classify(r, out_st)
    if short and c["n"] < 0:  # still not: the full count
        out_st, done = st, done + len(r.P)
        r = runner.run_point(p, r.y_end, 0.0, st)
        c = classify(r, st)
    if n is not None and st.study_clock:  # hand on the free rotation of a full record
        r.y_end = advance_free_rotation(p, r.P[:, :16], r.y_end, st.n_poincare - len(r.P))
    c.update(n_transient=done, n_periods=len(r.P), settled=-1 if n is None else n, jumps=jumps)
    return r, c, out_st
