"""Special points of an orbit branch: their test functions, detection and location.

Between two points of a branch (:class:`cosim.continuation.Continuation`) a special point is
detected by a sign change of its test function and located by regula falsi on the step:

- fold (LP): the tangent's λ component dλ/ds (a real multiplier through +1);
- period doubling (PD): ∏(1 + μ) over the real elastic multipliers (one through −1);
- Neimark-Sacker (NS): ∏(|μ|² − 1) over the complex pairs (a pair through the unit circle);
- grazing (GR): δmax − b, δmin − b, δmax + b, δmin + b over the orbit (the contact set changes).
"""

from __future__ import annotations

import math

import numpy as np

from .orbit_branch import Branch, Event
from .orbit_fmu import OrbitFMUError
from .shooting import Orbit, ShootingError, test_functions


def tests(orbit: Orbit, t: np.ndarray) -> dict[str, float]:
    """The test functions at an orbit with unit tangent ``t`` (its last component along λ)."""
    out = dict(test_functions(orbit.floquet.elastic))
    out["LP"] = float(t[-1])
    b = orbit.p.b
    out.update(
        {
            "GR:max=+b": orbit.delta_max - b,
            "GR:min=+b": orbit.delta_min - b,
            "GR:max=-b": orbit.delta_max + b,
            "GR:min=-b": orbit.delta_min + b,
        }
    )
    return out


def detect(cont, br: Branch, P, Q, h: float) -> list:
    """Append to ``br`` the special points whose test functions change sign between the points
    P and Q of ``cont`` (a :class:`cosim.continuation.Continuation`; Q after a step h from P),
    each located by :func:`locate`; a point that cannot be located is kept at Q with a message.
    Returns the located period doublings as (Point, P, Q, h) (for branch switching, which
    may locate them closer: :func:`refine`)."""
    found = []
    pds = []
    for key, a in P.tests.items():
        kind = key.split(":")[0]
        b = Q.tests[key]
        if kind == "NS" and P.tests["NSn"] != Q.tests["NSn"]:
            continue
        if kind in cont.st.events and a * b < 0 and math.isfinite(a * b):
            found.append((key, kind))
    for key, kind in found:
        try:
            E = locate(cont, P, Q, h, key)
        except (ShootingError, OrbitFMUError, FloatingPointError) as exc:
            br.messages.append(
                f"{kind} between {cont.param}={cont._lam(P.U):.6g} and "
                f"{cont._lam(Q.U):.6g} {cont.unit} not located: {exc}"
            )
            E = Q
        note = key.split(":")[1] if ":" in key else ""
        if isinstance(E, Event):  # a grazing located without multipliers
            E.index, E.note = len(br) - 1, note
            br.events.append(E)
            continue
        o = E.orbit
        br.events.append(
            Event(
                kind,
                cont._lam(E.U),
                len(br) - 1,
                o.y0.copy(),
                o.floquet.elastic.copy(),
                o.delta_max,
                o.delta_min,
                note,
            )
        )
        if kind == "PD":
            pds.append((E, P, Q, h))
    return pds


def locate(cont, P, Q, h: float, key: str):
    """Regula falsi (Illinois) on the step from P for the sign change of test ``key``, until
    the bracket is below ``locate_tol`` × the step or ``locate_lam_tol`` × σ in λ, or after
    ``locate_iter`` trials (in a tangle of folds the steps are short: Q itself is the point).

    Grazing tests need only the corrected orbit's δ extremes: their trials skip the monodromy
    and the result is an :class:`Event` without multipliers; the others return the Point."""
    graze = key.startswith("GR:")
    sign, bound = (1.0 if key.endswith("+b") else -1.0), ("delta_max" if ":max" in key else "delta_min")
    a, fa, la = h, Q.tests[key], cont._lam(Q.U)  # the retained end (its λ)
    b, fb, lb = 0.0, P.tests[key], cont._lam(P.U)  # the latest iterate
    best = Q
    for _ in range(cont.st.locate_iter):
        if abs(a - b) <= cont.st.locate_tol * h or abs(la - lb) <= cont.st.locate_lam_tol * cont.sigma:
            break
        s = (a * fb - b * fa) / (fb - fa)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        U, r, zT, _ = cont._correct(P, s)
        lam = cont._lam(U)
        if graze:
            y0 = cont.pm.split(cont.params(lam)).y(cont._z(U, P.z[14]))
            best = Event("GR", lam, 0, y0, np.zeros(0, complex), r["delta_max"], r["delta_min"])
            fs = r[bound] - sign * cont.params(lam).b
        else:
            best = cont._point(U, P.z[14], r, zT, P.t)
            fs = best.tests[key]
        if fs == 0.0:
            break
        if fs * fb < 0:
            a, fa, la = b, fb, lb
        else:
            fa *= 0.5
        b, fb, lb = s, fs, lam
    return best



def refine(cont, E, P, Q, h: float, key: str = "PD", mu_tol: float = 1e-3):
    """The special point E (from P, Q and step h) located again to full precision (8 trials, no
    λ tolerance) if its multiplier is farther than ``mu_tol`` from −1 (PD) or +1 (LP); else E."""
    import dataclasses

    target = -1.0 if key == "PD" else 1.0
    if min(abs(m - target) for m in E.orbit.floquet.elastic) <= mu_tol:
        return E
    st = cont.st
    cont.st = dataclasses.replace(st, locate_iter=8, locate_tol=1e-8, locate_lam_tol=0.0)
    try:
        F = locate(cont, P, Q, h, key)
    finally:
        cont.st = st
    return F if not isinstance(F, Event) else E
