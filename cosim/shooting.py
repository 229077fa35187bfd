"""Shooting for nT-periodic orbits of the gearbox through its FMU, and their Floquet multipliers.

The n-period map y(0) ↦ y(nT) is one FMU run (:class:`cosim.orbit_fmu.PeriodMapFMU`); the
forcing of eq. (7) and e(t) has the same phase at every multiple of T, so every evaluation
starts at t = 0.

**The free rotation** (spec "The free rotation"): the torsional chain has no ground, so the
rigid-body mode ψ (θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2) has zero stiffness. The state is written
in coordinates z = L y split from it (:class:`RigidSplit`): 14 free coordinates ξ (the complement
of the rigid mode, orthonormal in the scaled norm of :func:`cosim.analysis.gearbox.state_scales`),
the rigid angle ψ and the rigid speed ψ̇ (the inertia-weighted means of the four angles and
rates, :func:`cosim.free_rotation.rigid_coordinate`). Shooting solves, for the unknowns (ξ(0), ψ̇(0)),

    ξ(nT) − ξ(0) = 0   (14 equations: the orbit repeats in the free coordinates)
    ψ(nT) − ψ(0) = 0   (zero mean drift of the free rotation)

with ψ(0) pinned (the rigid angle of the initial guess). The rigid speed's own periodicity is
not imposed: with balanced mean torques and ρ1 = ρ2 = 0 it holds identically (J ψ̈ = Td −
(rb1/rb2) Tg, whose harmonic parts integrate to zero over T), and with eccentric gears the
eccentric inertia terms give the free rotation a small mean torque that no periodic orbit
cancels (a free rotor slowly changes speed); its residual ψ̇(nT) − ψ̇(0) is reported. So an
orbit here is what the up/down sweep also computes: the motion with a drift-free rotor speed.

**Multipliers**: the monodromy matrix (Jacobian of the n-period map) by forward or central
finite differences, one FMU run per perturbed column (in parallel worker instances with
``workers`` > 1). Its 16 eigenvalues hold the two of the free rotation (1 and 1, a Jordan
pair, when ρ = 0): they are identified by their eigenvectors (largest share in ψ, ψ̇) and kept
apart; stability is decided by the other 14 ("elastic") multipliers: stable when all lie
strictly inside the unit circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gearbox_fmu.parameters import Parameters
from gearbox_fmu.period import rigid_vectors

from .analysis.gearbox import state_scales

#: index of ψ and ψ̇ in the split coordinates z
I_PSI, I_PSIDOT = 14, 15
#: the shooting unknowns (ξ, ψ̇) and residual rows (ξ, ψ) within z
UNKNOWNS = np.r_[0:14, I_PSIDOT]
RESIDUALS = np.r_[0:14, I_PSI]


class ShootingError(RuntimeError):
    """Shooting did not converge (the message names the point and the reason)."""


@dataclass
class RigidSplit:
    """z = L y and y = B z: 14 free coordinates ξ, ψ / (b/rb1), ψ̇ / (ωm b/rb1) (see module doc)."""

    p: Parameters
    scales: np.ndarray | None = None  # default state_scales(p); a branch keeps its first point's
    L: np.ndarray = field(init=False)
    B: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        import scipy.linalg

        p = self.p
        S = state_scales(p) if self.scales is None else np.asarray(self.scales, float)
        J = np.array([p.Jd, p.J1 + p.m1 * p.rho1**2, p.J2 + p.m2 * p.rho2**2, p.Jg])
        ang = [0, 3, 6, 7]
        Rq, Rv = rigid_vectors(p)  # the free rotation in angle and in rate (the library's)
        r = Rq[ang]
        wq = np.zeros(16)
        wv = np.zeros(16)
        w = J * r / ((J * r) @ r)  # ψ = w · (θd, θ1, θ2, θg): exact for a rigid-body motion
        wq[ang] = w
        wv[[i + 8 for i in ang]] = w
        E = scipy.linalg.null_space(np.vstack([wq * S, wv * S]))  # 16 × 14, orthonormal
        a_s, v_s = S[0], S[8]  # b/rb1 and ωm b/rb1
        P = np.eye(16) - np.outer(Rq, wq) - np.outer(Rv, wv)
        self.L = np.vstack([E.T @ np.diag(1.0 / S) @ P, wq / a_s, wv / v_s])
        self.B = np.column_stack([S[:, None] * E, Rq * a_s, Rv * v_s])

    def z(self, y: np.ndarray) -> np.ndarray:
        return self.L @ y

    def y(self, z: np.ndarray) -> np.ndarray:
        return self.B @ z


@dataclass
class Floquet:
    """The multipliers of an orbit: all 16, and the 14 elastic ones (free rotation kept apart)."""

    M: np.ndarray  # monodromy in the split coordinates z (16 × 16)
    mu: np.ndarray  # all 16 eigenvalues
    rigid: np.ndarray  # indices in mu of the free rotation's two
    vectors: np.ndarray  # eigenvectors (columns, z coordinates)

    @property
    def elastic(self) -> np.ndarray:
        keep = np.setdiff1d(np.arange(len(self.mu)), self.rigid)
        return self.mu[keep]

    @property
    def radius(self) -> float:
        """Largest modulus of the elastic multipliers (stable when < 1)."""
        return float(np.max(np.abs(self.elastic)))

    @property
    def stable(self) -> bool:
        return self.radius < 1.0


def floquet(M: np.ndarray) -> Floquet:
    """Eigen-decomposition of a monodromy in z coordinates; the two eigenvectors with the largest
    share in (ψ, ψ̇) are the free rotation's."""
    mu, V = np.linalg.eig(M)
    share = np.linalg.norm(V[[I_PSI, I_PSIDOT]], axis=0) / np.linalg.norm(V, axis=0)
    rigid = np.sort(np.argsort(-share)[:2])
    order = np.argsort(-np.abs(mu))
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return Floquet(M, mu[order], np.sort(inv[rigid]), V[:, order])


def test_functions(mu: np.ndarray) -> dict[str, float]:
    """Bifurcation test functions of the elastic multipliers (sign changes mark the points):
    period doubling ∏(1 + μ) (its sign that of the real ones; over all of them it stays
    continuous where a complex pair meets on the real axis and splits: one through −1); Neimark-Sacker
    ∏(|μ|² − 1) over the complex pairs (a pair through the unit circle), with "NSn" the number
    of complex pairs (a sign change of "NS" counts only where that number stays: real pairs
    that meet and turn complex are no crossing)."""
    real = np.abs(mu.imag) <= 1e-9 * np.maximum(1.0, np.abs(mu))
    pd = float(np.prod(1.0 + mu).real)  # complex pairs add |1 + μ|² > 0: the sign is the real ones'
    cpx = mu[~real & (mu.imag > 0)]
    ns = float(np.prod(np.abs(cpx) ** 2 - 1.0)) if cpx.size else 1.0
    return {"PD": pd, "NS": ns, "NSn": float(cpx.size)}


@dataclass
class Orbit:
    """A converged orbit: parameters, start state (at t = 0, a multiple of T), summary, multipliers."""

    p: Parameters
    n: int  # period in T
    y0: np.ndarray
    z0: np.ndarray
    residual: float  # |G| at convergence (scaled: backlash units)
    psidot_residual: float  # ψ̇(nT) − ψ̇(0) [rad/s] (not imposed, see module doc)
    iterations: int
    delta_max: float
    delta_min: float
    x1_max: float = math.nan
    x1_min: float = math.nan
    floquet: Floquet | None = None
    jacobian: np.ndarray | None = None  # dG/d(unknowns) (15 × 15) at the solution, if computed


class ShootingMap:
    """The n-period map in split coordinates, through an FMU period map (or any object with the
    same ``run(p, y0, n)``), with finite-difference monodromy."""

    def __init__(self, fmu, workers: int = 1, eps: float = 1e-7, central: bool = False) -> None:
        self.fmu = fmu
        self.eps = float(eps)
        self.central = bool(central)
        self.workers = None
        if workers > 1:
            from .orbit_workers import Pool

            self.workers = Pool(fmu.path, fmu.h_max, workers)
        self.evaluations = 0
        self.scales: np.ndarray | None = None  # fixed state scales (a branch sets its own)
        #: internal steps per mesh period (None: the FMU's h_max decides). The integrator's grid
        #: divides the mesh period (gearbox_fmu.integrate.grid_step), so with a fixed h_max the
        #: number of steps jumps as ω1 changes and the discrete map with it (by the RK4 error);
        #: a continuation in ω1 keeps this number fixed instead, so the map is smooth in ω1
        self.steps_per_mesh: int | None = None
        self._split_key = None
        self._split: RigidSplit | None = None

    def split(self, p: Parameters) -> RigidSplit:
        """The split for ``p``: it depends on the rigid mode's shape (inertias, radii) and on the
        scales (fixed along a branch, so that z means the same at every parameter value)."""
        S = state_scales(p) if self.scales is None else self.scales
        key = (p.rb1, p.rb2, p.Jd, p.J1, p.J2, p.Jg, p.m1, p.m2, p.rho1, p.rho2, tuple(S))
        if key != self._split_key:
            self._split, self._split_key = RigidSplit(p, S), key
        return self._split

    def h_max(self, p: Parameters) -> float | None:
        """The FMU's h_max for ``p`` that gives :attr:`steps_per_mesh` steps per mesh period."""
        if self.steps_per_mesh is None:
            return None
        return p.Tm / self.steps_per_mesh * (1.0 + 1e-7)

    def run(self, p: Parameters, y0: np.ndarray, n: int, **kw) -> dict:
        self.evaluations += 1
        return self.fmu.run(p, y0, n, h_max=self.h_max(p), **kw)

    def run_many(self, p: Parameters, ys: list[np.ndarray], n: int) -> list[np.ndarray]:
        """End states of several runs (in parallel when there are workers)."""
        self.evaluations += len(ys)
        if self.workers is not None:
            return self.workers.run_many(p, ys, n, self.h_max(p))
        return [self.fmu.run(p, y, n, h_max=self.h_max(p))["y"] for y in ys]

    def x1_extremes(self, items: list[tuple], samples: int) -> list[tuple[float, float]]:
        """(max, min) of x1 over n T from y0 for each (p, y0, n, h_max): one FMU run sampled
        ``samples`` times a period each (split over the workers when there are)."""
        self.evaluations += len(items)
        if self.workers is not None:
            return self.workers.x1_extremes(items, samples)
        return [self.fmu.x1_range(p, y, n, samples, hm) for p, y, n, hm in items]

    def monodromy(self, p: Parameters, z0: np.ndarray, n: int, zT: np.ndarray | None = None) -> np.ndarray:
        """∂z(nT)/∂z(0) (16 × 16) by finite differences of step ``eps`` (scaled units)."""
        sp = self.split(p)
        h = self.eps
        if self.central:
            ys = [sp.y(z0 + s * h * e) for e in np.eye(16) for s in (1.0, -1.0)]
            out = np.array([sp.z(y) for y in self.run_many(p, ys, n)])
            return ((out[0::2] - out[1::2]) / (2 * h)).T
        if zT is None:
            zT = sp.z(self.run(p, sp.y(z0), n)["y"])
        ys = [sp.y(z0 + h * e) for e in np.eye(16)]
        out = np.array([sp.z(y) for y in self.run_many(p, ys, n)])
        return ((out - zT) / h).T

    def close(self) -> None:
        if self.workers is not None:
            self.workers.close()
            self.workers = None


def shooting_jacobian(Mz: np.ndarray) -> np.ndarray:
    """dG/dX of G = (z(nT) − z(0))[RESIDUALS] with respect to X = z(0)[UNKNOWNS]."""
    return (Mz - np.eye(16))[np.ix_(RESIDUALS, UNKNOWNS)]


def residual(pm: ShootingMap, p: Parameters, z0: np.ndarray, n: int) -> tuple[np.ndarray, dict, np.ndarray]:
    """G(z0) (15), the run's result and z(nT)."""
    sp = pm.split(p)
    r = pm.run(p, sp.y(z0), n)
    zT = sp.z(r["y"])
    return (zT - z0)[RESIDUALS], r, zT


def shoot(
    pm: ShootingMap,
    p: Parameters,
    y_guess: np.ndarray,
    n: int = 1,
    *,
    tol: float = 1e-10,
    max_iter: int = 12,
    where: str = "",
) -> Orbit:
    """Newton on the n-period map from ``y_guess`` (16; its rigid angle is kept); the monodromy
    is recomputed at every iteration (it is also the Jacobian) and at the solution.

    Raises :class:`ShootingError` naming the point (``where``) and the reason.
    """
    sp = pm.split(p)
    z = sp.z(np.asarray(y_guess, float))
    label = where or f"omega1={p.omega1:.6g} rad/s"
    g_norm = math.inf
    G, r, zT = residual(pm, p, z, n)
    g_norm = float(np.linalg.norm(G))
    for it in range(max_iter + 1):
        if not math.isfinite(g_norm):
            raise ShootingError(f"{label}: the {n}T map returned non-finite states")
        M = pm.monodromy(p, z, n, zT)
        J = shooting_jacobian(M)
        if g_norm <= tol:
            return _orbit(pm, p, n, z, zT, r, g_norm, it, M, J)
        try:
            dx = np.linalg.solve(J, -G)
        except np.linalg.LinAlgError:
            raise ShootingError(f"{label}: singular shooting Jacobian (a multiplier at +1?)") from None
        for _ in range(6):  # damped Newton: halve the step while the residual grows
            z_new = z.copy()
            z_new[UNKNOWNS] += dx
            G_new, r_new, zT_new = residual(pm, p, z_new, n)
            g_new = float(np.linalg.norm(G_new))
            if g_new < g_norm or g_new <= tol:
                break
            dx = 0.5 * dx
        z, G, r, zT, g_norm = z_new, G_new, r_new, zT_new, g_new
    raise ShootingError(
        f"{label}: Newton did not converge in {max_iter} iterations (|G| = {g_norm:.3g} "
        f"backlash units; start closer to the orbit, e.g. a longer transient)"
    )


def _orbit(pm, p, n, z, zT, r, g_norm, it, M, J) -> Orbit:
    sp = pm.split(p)
    return Orbit(
        p,
        n,
        sp.y(z),
        z.copy(),
        g_norm,
        float((zT - z)[I_PSIDOT] * sp.B[8, I_PSIDOT]),
        it,
        r["delta_max"],
        r["delta_min"],
        floquet=floquet(M),
        jacobian=J,
    )


def transient_guess(
    pm: ShootingMap, p: Parameters, t_transient: float, y0: np.ndarray | None = None
) -> np.ndarray:
    """A start for shooting: the state after ``t_transient`` (whole periods) from ``y0`` (default the
    spec's equilibrium with the drift-free speed), one FMU run."""
    from gearbox_fmu.model import initial_state

    y = initial_state(p) if y0 is None else np.asarray(y0, float)
    k = max(1, int(math.ceil(t_transient / p.T - 1e-9)))
    return pm.run(p, y, k)["y"]
