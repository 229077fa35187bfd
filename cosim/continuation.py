"""Pseudo-arclength continuation of periodic orbits through the FMU, with special points.

Unknowns U = (X, λ/σ): the shooting unknowns X (:mod:`cosim.shooting`: free coordinates and
rigid speed, in backlash units) and the parameter λ (any :class:`~gearbox_fmu.parameters.Parameters`
field) over its scale σ. A step of arclength h from a point U_k with unit tangent t_k predicts
U_k + h t_k + h²/2 κ_k (κ_k the change of tangent per arclength from the previous point, where
the two turn by less than ~25°) and corrects with Newton on {G(U) = 0, t_k · (U − U_k) = h}, the
Jacobian taken from U_k and updated by Broyden's rule (recomputed once, at iteration
``refresh_at``, if the correction is slow); the converged point gets its own monodromy by finite
differences (its multipliers and the next Jacobian) and ∂G/∂λ by one more run. Step control: the
step grows after a correction in ≤ ``grow_iter`` iterations, shrinks after one that needed the
Jacobian refreshed, and is halved and retried after a failed correction or a tangent that turned
by more than ~37°; folds are passed because the arclength, not λ, parametrises the branch.

A branch ends where λ leaves the range, where it stalls (``stall_points`` points or
``stall_folds`` folds without a new largest λ by 0.1 σ: a tangle of folds), or where the orbit
becomes too unstable for single shooting (largest multiplier above ``max_radius``: the
corrector's basin shrinks like its inverse). The x1 extremes of the points come from one sampled
run each after the branch (over the workers when there are).

Special points (folds, period doublings, Neimark-Sacker points, grazing) between two points:
:mod:`cosim.orbit_events`.
Branch switching at period doublings and the seeding of pieces: :mod:`cosim.orbit_driver`.

Failures (an orbit that does not converge, a parameter out of its bound, a diverging FMU run)
end the branch with a message naming the parameter value and the reason; the points computed
so far are kept.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from gearbox_fmu.parameters import Parameters, info

from .analysis.gearbox import state_scales
from .orbit_branch import Branch, Event
from .orbit_events import detect
from .orbit_events import tests as event_tests
from .orbit_fmu import OrbitFMUError
from .shooting import (
    RESIDUALS,
    UNKNOWNS,
    Orbit,
    ShootingError,
    ShootingMap,
    floquet,
    shooting_jacobian,
)


@dataclass
class ContinuationSettings:
    """Step control and tolerances of a continuation (arclength in backlash units)."""

    h0: float = 0.5
    h_min: float = 1e-3
    h_max: float = 15.0
    tol: float = 1e-8  # |G| at convergence, relative to |X| (at least 1 backlash unit)
    max_iter: int = 12
    refresh_at: int = 7  # corrector iteration at which the Jacobian is recomputed (16 + 1 runs)
    grow_iter: int = 5  # the step grows after a correction in at most this many iterations
    quadratic: bool = True  # predictor with the curvature from the last two tangents
    min_turn_cos: float = 0.8  # a step whose tangent turns more (cos below this) is retried shorter
    max_points: int = 1000
    lam_scale: float | None = None  # σ (SI); default 1 % of the range
    events: tuple[str, ...] = ("LP", "PD", "NS", "GR")
    stall_points: int = 80  # stop a branch that goes this many points without progress in λ
    stall_folds: int = 4  # ... or passes this many folds without it (a tangle of folds)
    stall_progress: float = 0.1  # progress: a new largest λ by at least this × σ
    max_radius: float = 1e3  # stop where the largest multiplier's modulus exceeds this
    locate_iter: int = 4
    locate_tol: float = 1e-4  # a special point is located when its bracket is below this × the step
    locate_lam_tol: float = 1e-3  # ... or below this × σ in λ (a step already that short: none)
    samples_per_T: int = 320  # sampled run for the x1 extremes of each point (0: none)


@dataclass
class Point:
    """A converged point of a branch: unknowns, split state, Jacobian, tangent, orbit, test values."""

    U: np.ndarray  # (X, λ/σ)
    z: np.ndarray  # full z (16)
    J: np.ndarray  # [G_X, G_λ] (15 × 16)
    t: np.ndarray  # unit tangent
    orbit: Orbit
    tests: dict


class Continuation:
    """Follows one branch of nT orbits in parameter ``param`` over [lo, hi] (SI)."""

    def __init__(
        self,
        pm: ShootingMap,
        base: Parameters,
        param: str,
        lo: float,
        hi: float,
        n: int = 1,
        settings: ContinuationSettings | None = None,
        progress: bool = False,
    ) -> None:
        info(param)  # KeyError for an unknown name
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"the range [{lo!r}, {hi!r}] of {param} must be finite with lo < hi")
        self.pm, self.base, self.param, self.lo, self.hi, self.n = (
            pm,
            base,
            param,
            float(lo),
            float(hi),
            int(n),
        )
        self.st = settings or ContinuationSettings()
        self.sigma = self.st.lam_scale or 0.01 * (hi - lo)
        self.unit = info(param)["unit"]
        self.progress = progress
        self.sub_n = 0  # a 2nT branch switched onto from an nT one: n (it ends where it rejoins it)
        pm.scales = state_scales(base)

    # ------------------------------------------------------------- helpers
    def params(self, lam: float) -> Parameters:
        try:
            return self.base.replace(**{self.param: float(lam)})
        except ValueError as exc:
            raise ShootingError(f"{self.param}={lam:.6g} {self.unit}: {exc}") from None

    def _lam(self, U: np.ndarray) -> float:
        return float(U[-1] * self.sigma)

    def _z(self, U: np.ndarray, psi: float) -> np.ndarray:
        z = np.empty(16)
        z[UNKNOWNS] = U[:-1]
        z[14] = psi
        return z

    def _G(self, U: np.ndarray, psi: float) -> tuple[np.ndarray, dict, np.ndarray]:
        p = self.params(self._lam(U))
        z = self._z(U, psi)
        sp = self.pm.split(p)
        r = self.pm.run(p, sp.y(z), self.n)
        zT = sp.z(r["y"])
        return (zT - z)[RESIDUALS], r, zT

    def _jac(self, U: np.ndarray, psi: float, zT: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[G_X, G_λ] (15 × 16) at U (monodromy by finite differences, one more run for λ) and M."""
        p = self.params(self._lam(U))
        z = self._z(U, psi)
        M = self.pm.monodromy(p, z, self.n, zT)
        dl = 1e-6
        G1, _, _ = self._G(U + dl * np.eye(len(U))[-1], psi)
        return np.column_stack([shooting_jacobian(M), (G1 - (zT - z)[RESIDUALS]) / dl]), M

    def _point(self, U: np.ndarray, psi: float, r: dict, zT: np.ndarray, t_prev: np.ndarray | None) -> Point:
        """Monodromy, ∂G/∂λ, tangent and summary at a converged U."""
        lam = self._lam(U)
        p = self.params(lam)
        z = self._z(U, psi)
        J, M = self._jac(U, psi, zT)
        G0 = (zT - z)[RESIDUALS]
        t = _tangent(J, t_prev)
        sp = self.pm.split(p)
        orbit = Orbit(
            p,
            self.n,
            sp.y(z),
            z,
            float(np.linalg.norm(G0)),
            float((zT - z)[15] * sp.B[8, 15]),
            0,
            r["delta_max"],
            r["delta_min"],
            floquet=floquet(M),
            jacobian=J[:, :-1],
        )
        tests = event_tests(orbit, t)
        return Point(U.copy(), z, J, t, orbit, tests)

    def _correct(
        self,
        P: Point,
        h: float,
        direction: np.ndarray | None = None,
        fix_lam: float | None = None,
        curvature: np.ndarray | None = None,
    ):
        """Corrector from P along ``direction`` (default its tangent) at arclength h, or at λ = fix_lam.
        ``curvature`` (dt/ds from the last two points) adds h²/2 of it to the prediction.

        Returns (U, run, zT, iterations); raises ShootingError."""
        d = P.t if direction is None else direction
        if fix_lam is not None:
            U = P.U + d * ((fix_lam / self.sigma - P.U[-1]) / d[-1] if d[-1] else 0.0)
            U[-1] = fix_lam / self.sigma
            row = np.eye(len(U))[-1]
            rhs = lambda U_: U_[-1] - fix_lam / self.sigma  # noqa: E731
        else:
            U = P.U + h * d if curvature is None else P.U + h * d + 0.5 * h * h * curvature
            row = d
            rhs = lambda U_: d @ (U_ - P.U) - h  # noqa: E731
        psi = P.z[14]
        A = np.vstack([P.J, row])
        G, r, zT = self._G(U, psi)
        H = np.append(G, rhs(U))
        for it in range(1, self.st.max_iter + 1):
            if not np.all(np.isfinite(H)):
                break
            try:
                dU = np.linalg.solve(A, -H)
            except np.linalg.LinAlgError:
                raise ShootingError(
                    f"{self.param}={self._lam(U):.6g} {self.unit}: singular corrector"
                ) from None
            if np.linalg.norm(dU) > 10.0 * max(abs(h), 1.0):
                raise ShootingError(f"{self.param}={self._lam(U):.6g} {self.unit}: the corrector diverges "
                                    f"(a Newton step of {np.linalg.norm(dU):.3g} scaled units)")
            U = U + dU
            G2, r, zT = self._G(U, psi)
            H2 = np.append(G2, rhs(U))
            scale = max(1.0, np.linalg.norm(U[:-1]))  # the noise floor of G grows with the orbit
            small = np.linalg.norm(dU) <= 1e-6 * max(1.0, np.linalg.norm(U))
            if np.linalg.norm(G2) <= self.st.tol * scale and small:
                return U, r, zT, it
            if it == self.st.refresh_at:  # slow: the Jacobian moved (multipliers turn fast with λ)
                A[:-1] = self._jac(U, psi, zT)[0]
            else:
                y = H2 - H
                A[:-1] += np.outer(y[:-1] - A[:-1] @ dU, dU) / (dU @ dU)  # Broyden (G rows)
            H = H2
        raise ShootingError(
            f"{self.param}={self._lam(U):.6g} {self.unit}: the corrector did not converge in "
            f"{self.st.max_iter} iterations (|G| = {np.linalg.norm(H[:-1]):.3g} backlash units)"
        )

    def _extremes(self, br: Branch, pending: list[tuple[int, Orbit, float | None]]) -> None:
        """The x1 extremes of the branch's new points: one sampled run each, all at the end of
        the branch (split over the workers when there are), so a step retried or a special point
        located costs none."""
        if not (self.st.samples_per_T and pending):
            return
        try:
            ext = self.pm.x1_extremes([(o.p, o.y0, o.n, hm) for _, o, hm in pending], self.st.samples_per_T)
        except (OrbitFMUError, RuntimeError) as exc:
            br.messages.append(f"x1 extremes not computed: {exc}")
            return
        for (i, _, _), (hi, lo) in zip(pending, ext, strict=True):
            br.x1_max[i], br.x1_min[i] = hi, lo

    def _append(self, br: Branch, P: Point, pending: list) -> None:
        o = P.orbit
        pending.append((len(br), o, self.pm.h_max(o.p)))
        f = o.floquet
        br.lam.append(self._lam(P.U))
        br.y0.append(o.y0.copy())
        br.delta_max.append(o.delta_max)
        br.delta_min.append(o.delta_min)
        br.x1_max.append(math.nan)  # filled by _extremes
        br.x1_min.append(math.nan)
        br.mu.append(f.elastic)
        br.mu_rigid.append(f.mu[f.rigid])
        br.psidot_residual.append(o.psidot_residual)

    # ------------------------------------------------------------- main loop
    def start(self, orbit: Orbit, direction: float = 1.0) -> Point:
        """The first point from a converged orbit (:func:`cosim.shooting.shoot`); tangent towards
        increasing λ when ``direction`` > 0."""
        U = np.append(orbit.z0[UNKNOWNS], getattr(orbit.p, self.param) / self.sigma)
        sp = self.pm.split(orbit.p)
        r = self.pm.run(orbit.p, orbit.y0, self.n)
        t0 = np.zeros(len(U))
        t0[-1] = math.copysign(1.0, direction)
        return self._point(U, orbit.z0[14], r, sp.z(r["y"]), t0)

    def run(self, first: Point, br: Branch | None = None) -> Branch:
        """Continue from ``first`` until λ leaves [lo, hi], max_points, or a failure."""
        st = self.st
        br = Branch(self.param, self.unit, self.n) if br is None else br  # (an empty Branch is falsy)
        br.attrs.update(
            base={k: float(v) for k, v in self.base.as_dict().items()},
            lo=self.lo,
            hi=self.hi,
            sigma=self.sigma,
        )
        t_start = time.perf_counter()
        ev0 = self.pm.evaluations
        pending: list[tuple[int, Orbit, float | None]] = []  # points whose x1 extremes are due
        self._prev = None
        self._append(br, first, pending)
        P = first
        h = st.h0
        best, since, folds = self._lam(first.U), 0, 0
        ref = best  # the largest λ when the stall counters last restarted
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=round(self.hi - self.lo, 6),
                desc=f"{self.n}T branch in {self.param}",
                unit=self.unit,
                bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} {unit} [{elapsed}]",
            )
        try:
            while len(br) < st.max_points:
                lam_k = self._lam(P.U)
                try:
                    P = self._regrid(P)
                    lam_pred = self._lam(P.U + h * P.t)
                    fix = None
                    if lam_pred > self.hi or lam_pred < self.lo:
                        fix = self.hi if lam_pred > self.hi else self.lo
                        if abs(fix - lam_k) <= 1e-12 * max(1.0, abs(fix)):
                            br.messages.append(
                                f"reached the end of the range at {self.param}={fix:.6g} {self.unit}"
                            )
                            break
                    U, r, zT, it = self._correct(P, h, fix_lam=fix, curvature=self._curvature(P))
                    Q = self._point(U, P.z[14], r, zT, P.t)
                    if fix is None and float(P.t @ Q.t) < st.min_turn_cos:
                        turn = math.degrees(math.acos(max(-1.0, min(1.0, float(P.t @ Q.t)))))
                        raise ShootingError(
                            f"{self.param}={self._lam(U):.6g} {self.unit}: the tangent turned by "
                            f"{turn:.0f} deg in one step"
                        )
                except (ShootingError, OrbitFMUError, FloatingPointError) as exc:
                    h *= 0.5
                    if h < st.h_min:
                        br.messages.append(
                            f"stopped after {self.param}={lam_k:.6g} {self.unit}: step failed "
                            f"down to h={h * 2:.3g} ({exc})"
                        )
                        break
                    continue
                self._events(br, P, Q, h)
                self._append(br, Q, pending)
                if bar is not None:
                    bar.n = round(min(max(self._lam(Q.U), self.lo), self.hi) - self.lo, 6)
                    bar.refresh()
                folds += int(P.tests["LP"] * Q.tests["LP"] < 0)
                self._prev = (P, float(np.linalg.norm(Q.U - P.U)))
                if self.sub_n and self.repeats_after(Q.U, Q.z[14], self.sub_n):
                    br.messages.append(
                        f"rejoined the {self.sub_n}T branch at {self.param}={self._lam(Q.U):.6g} {self.unit} "
                        f"(the orbit repeats after {self.sub_n}T: a period doubling closes this branch)"
                    )
                    break
                P = Q
                lam_q = self._lam(Q.U)
                best = max(best, lam_q)
                if best > ref + st.stall_progress * self.sigma:
                    ref, since, folds = best, 0, 0
                else:
                    since += 1
                radius = Q.orbit.floquet.radius
                if radius > st.max_radius:
                    br.messages.append(
                        f"stopped at {self.param}={lam_q:.6g} {self.unit}: the orbit is too unstable for "
                        f"single shooting over {self.n}T (largest multiplier {radius:.3g} > max_radius="
                        f"{st.max_radius:g}: the corrector's basin shrinks with it)"
                    )
                    break
                if since >= st.stall_points or folds >= st.stall_folds:
                    br.messages.append(
                        f"stalled: {since} points and {folds} folds without passing {self.param}="
                        f"{ref + st.stall_progress * self.sigma:.6g} {self.unit} (a tangle of folds; the "
                        f"largest reached {best:.6g}), last at {lam_q:.6g}"
                    )
                    break
                if fix is not None:
                    br.events.append(
                        Event(
                            "END",
                            fix,
                            len(br) - 1,
                            Q.orbit.y0,
                            Q.orbit.floquet.elastic,
                            Q.orbit.delta_max,
                            Q.orbit.delta_min,
                        )
                    )
                    br.messages.append(f"reached the end of the range at {self.param}={fix:.6g} {self.unit}")
                    break
                h = min(st.h_max, h * (1.6 if it <= st.grow_iter else (1.0 if it < st.refresh_at else 0.6)))
            else:
                br.messages.append(f"stopped at max_points={st.max_points}")
        finally:
            self._extremes(br, pending)
            if bar is not None:
                bar.close()
            br.attrs["wall_s"] = br.attrs.get("wall_s", 0.0) + time.perf_counter() - t_start
            br.attrs["evaluations"] = br.attrs.get("evaluations", 0) + self.pm.evaluations - ev0
        self._last = P
        return br

    def repeats_after(self, U: np.ndarray, psi: float, m: int) -> bool:
        """Whether the orbit at U (rigid angle ψ) repeats after m T already in its 14 free
        coordinates (one run of m T; the rigid angle's drift over m T does not tell orbits apart)."""
        p = self.params(self._lam(U))
        sp = self.pm.split(p)
        z = self._z(U, psi)
        zT = sp.z(self.pm.run(p, sp.y(z), m)["y"])
        return float(np.linalg.norm((zT - z)[:14])) <= 1e-5 * max(1.0, float(np.linalg.norm(U[:-1])))

    def _curvature(self, P: Point) -> np.ndarray | None:
        """dt/ds at P from its tangent and the previous point's (None where the two turn by more
        than ~25°, e.g. in a tangle of folds, or without ``quadratic`` prediction)."""
        prev = getattr(self, "_prev", None)
        if not self.st.quadratic or prev is None:
            return None
        Q, ds = prev
        if ds <= 0.0 or P.t @ Q.t < 0.9:
            return None
        return (P.t - Q.t) / ds

    def grid_for(self, lam: float) -> int:
        """Steps per mesh period for λ: h = Tm/N at most the FMU's h_max / 1.1."""
        return int(math.ceil(1.1 * self.params(lam).Tm / self.pm.fmu.h_max))

    def _regrid(self, P: Point) -> Point:
        """Keep the internal steps per mesh period fixed (a smooth map in ω1) while h stays within
        [h_max / 1.3, 1.05 h_max]; outside, a new step count and P corrected again at its λ (the
        orbit moves by the integrator's error)."""
        lam = self._lam(P.U)
        if self.pm.steps_per_mesh is not None:
            h = self.params(lam).Tm / self.pm.steps_per_mesh
            if self.pm.fmu.h_max / 1.3 <= h <= 1.05 * self.pm.fmu.h_max:
                return P
        self.pm.steps_per_mesh = self.grid_for(lam)
        U, r, zT, _ = self._correct(P, 0.0, fix_lam=lam)
        return self._point(U, P.z[14], r, zT, P.t)

    # ------------------------------------------------------------- special points
    def _events(self, br: Branch, P: Point, Q: Point, h: float) -> None:
        """Special points between P and Q (:func:`cosim.orbit_events.detect`); PD points kept."""
        self._pd_points = getattr(self, "_pd_points", [])
        self._pd_points += detect(self, br, P, Q, h)

    @property
    def pd_points(self) -> list[Point]:
        return [E for E, *_ in getattr(self, "_pd_points", [])]


def _tangent(J: np.ndarray, t_prev: np.ndarray | None) -> np.ndarray:
    """Unit null vector of J (15 × 16), oriented along t_prev."""
    m = J.shape[1]
    ref = t_prev if t_prev is not None else np.eye(m)[-1]
    try:
        t = np.linalg.solve(np.vstack([J, ref]), np.eye(m)[-1])
    except np.linalg.LinAlgError:
        t = np.linalg.svd(J)[2][-1]
    t /= np.linalg.norm(t)
    return t if t @ ref >= 0 else -t
