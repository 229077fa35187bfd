"""Following orbit branches from seeds, and switching onto the 2nT branch at period doublings.

:func:`follow` shoots a seed (a brute-force sweep's state, or a transient), continues it
(:class:`cosim.continuation.Continuation`) until it leaves the range, fails or stalls in a tangle of
folds, and starts the next piece from the next seed beyond the largest parameter value reached.
:func:`switch_at_pd`: at a PD point of an nT branch the critical eigenvector v (μ = −1) is tangent
to the 2nT branch; the 2nT problem (on which the nT orbit is a branch point) is corrected from
U* + h (v, 0) with the condition (v, 0) · (U − U*) = h, for h = ±0.3, ±0.075, ±0.019 (backlash
units) until one converges to an orbit that does not already repeat after nT. The 2nT branch is
followed until it ends like any other, or until it rejoins the nT branch (at another period
doubling of it: a closed period-doubling bubble).
"""

from __future__ import annotations

import numpy as np

from gearbox_fmu.parameters import Parameters

from .continuation import Continuation, ContinuationSettings, Point
from .orbit_branch import Branch, Event
from .orbit_events import refine
from .orbit_fmu import OrbitFMUError
from .shooting import UNKNOWNS, ShootingError, ShootingMap, shoot, transient_guess


def switch_at_pd(cont: Continuation, E: Point, h: float = 0.3) -> tuple[Continuation, Point]:
    """The first point of the 2nT branch at the period doubling ``E`` of ``cont``'s branch, and the
    continuation that follows it (same parameter range and settings)."""
    f = E.orbit.floquet
    el = np.setdiff1d(np.arange(16), f.rigid)
    k = el[np.argmin(np.abs(f.mu[el] + 1.0))]
    v = np.real(f.vectors[:, k])
    d = np.append(v[UNKNOWNS], 0.0)
    d /= np.linalg.norm(d)
    c2 = Continuation(cont.pm, cont.base, cont.param, cont.lo, cont.hi, 2 * cont.n, cont.st, cont.progress)
    c2.sigma = cont.sigma
    c2.sub_n = cont.n
    lam = cont._lam(E.U)
    psi = E.z[14]
    last = None
    for hs in (h, -h, h / 4, -h / 4, h / 16, -h / 16):  # shorter where the 2nT branch bends fast
        # the Jacobian at the predictor: at the PD point itself the 2nT problem is singular along v
        try:
            _, _, zT = c2._G(E.U + hs * d, psi)
            J, _ = c2._jac(E.U + hs * d, psi, zT)
            base = Point(E.U, E.z, J, d, E.orbit, {})
            U, r, zT, _ = c2._correct(base, hs, direction=d)
        except (ShootingError, OrbitFMUError, FloatingPointError) as exc:
            last = exc
            continue
        # the hyperplane keeps U off E itself, but the nT branch crosses it too: a U that repeats
        # after nT already is that branch, not the 2nT one
        if not cont.repeats_after(U, psi, cont.n):
            away = (U - E.U) / np.linalg.norm(U - E.U)
            Q = c2._point(U, psi, r, zT, away)
            return c2, Q
        last = None
    raise ShootingError(
        f"branch switching at the period doubling {cont.param}={lam:.6g} {cont.unit} failed: "
        f"{last or 'the corrector returned to the nT orbit'}"
    )


def follow(
    pm: ShootingMap,
    base: Parameters,
    param: str,
    lo: float,
    hi: float,
    *,
    n: int = 1,
    seeds: list[tuple[float, np.ndarray | None]] | None = None,
    t_transient: float = 2.0,
    gap: float | None = None,
    settings: ContinuationSettings | None = None,
    progress: bool = False,
    switch_pd: bool = False,
) -> list[Branch]:
    """The nT orbits over [lo, hi], continued upwards in λ from seeds.

    A seed (λ, y) is shot from y (e.g. a brute-force sweep's end state there; None: the state after
    ``t_transient`` from the equilibrium) and continued until the branch leaves the range, fails or
    stalls (a tangle of folds that makes no progress in λ); then the next seed beyond the largest λ
    reached starts a new piece. Without ``seeds``: λ = lo, then a transient start every ``gap``
    (default 2 % of the range) beyond each piece. With ``switch_pd`` the 2nT branch is followed
    from each period doubling met. Failures are kept as messages of the next piece (or of an
    empty branch when none follows); the pieces computed so far are returned.
    """
    cont = Continuation(pm, base, param, lo, hi, n, settings, progress)
    gap = 0.02 * (hi - lo) if gap is None else float(gap)
    given = sorted(seeds, key=lambda s: s[0]) if seeds else None
    reached = lo - 1.0 - abs(lo)  # below every seed
    lam_next = lo
    out: list[Branch] = []
    log: list[str] = []
    while True:
        if given is not None:
            nxt = [s for s in given if s[0] > reached + 1e-9 * max(1.0, abs(reached))]
            if not nxt:
                break
            lam0, y = nxt[0]
        else:
            lam0, y = lam_next, None
            if lam0 > hi:
                break
        lam_next = lam0 + gap
        try:
            p0 = cont.params(lam0)
            pm.steps_per_mesh = cont.grid_for(lam0)
            y = transient_guess(pm, p0, t_transient) if y is None else y
            orbit = shoot(pm, p0, y, n, tol=cont.st.tol, where=f"{param}={lam0:.6g} {cont.unit}")
        except (ShootingError, OrbitFMUError, FloatingPointError) as exc:
            log.append(f"no start orbit: {exc}")
            reached = max(reached, lam0)
            continue
        b = cont.run(cont.start(orbit, 1.0), Branch(param, cont.unit, n))
        b.messages = log + b.messages
        log = []
        out.append(b)
        reached = max(reached, max(b.lam))
        lam_next = max(lam_next, reached + gap)
        if switch_pd:
            for E, P, Q, h in cont._pd_points:
                try:
                    c2, Q = switch_at_pd(cont, refine(cont, E, P, Q, h))
                except (ShootingError, OrbitFMUError, FloatingPointError) as exc:
                    b.messages.append(str(exc))
                    continue
                b2 = Branch(param, cont.unit, c2.n)
                b2.events.append(
                    Event(
                        "BP",
                        c2._lam(Q.U),
                        0,
                        Q.orbit.y0,
                        Q.orbit.floquet.elastic,
                        Q.orbit.delta_max,
                        Q.orbit.delta_min,
                        f"from the {n}T branch",
                    )
                )
                out.append(c2.run(Q, b2))
        cont._pd_points = []
        if reached >= hi:
            break
    if log:
        out.append(Branch(param, cont.unit, n, messages=log))
    return out
