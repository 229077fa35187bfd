"""Equations of motion of the 8-DOF SGRBS as fixed by ``shared/spec/model.md``.

State ``y = [X, Ẋ]`` with ``X = [θd, x1, y1, θ1, x2, y2, θ2, θg]`` (eq. 8), angles as
deviations from the nominal rotation (eq. 1). The compiled kernels take the parameters
packed in a float array (:func:`pack`) and the torque law ``tq`` (8 values), eq. (7) with
the frequencies explicit: ``Td = tq[0] + tq[1] sin(tq[2] t + tq[3])``,
``Tg = tq[4] + tq[5] sin(tq[6] t + tq[7])`` (eq. 7 itself has tq[2] = ω1, tq[6] = ω2; a torque
input held constant over a step is ``tq = [Td, 0, 0, 0, Tg, 0, 0, 0]``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .parameters import Parameters

NDOF = 8
NSTATE = 16
DOF_NAMES = ("theta_d", "x1", "y1", "theta_1", "x2", "y2", "theta_2", "theta_g")
STATE_NAMES = DOF_NAMES + tuple(n + "_dot" for n in DOF_NAMES)
STATE_UNITS = ("rad", "m", "m", "rad", "m", "m", "rad", "rad") + (
    "rad/s", "m/s", "m/s", "rad/s", "m/s", "m/s", "rad/s", "rad/s")

# packed parameter vector: order of the compiled kernels
PACKED = ("z1", "z2", "rb1", "rb2", "m1", "m2", "J1", "J2", "Jd", "Jg", "alpha", "km", "cm",
          "rho1", "rho2", "kt1", "kt2", "ct1", "ct2", "kx1", "ky1", "kx2", "ky2", "cx1",
          "cy1", "cx2", "cy2", "em", "er", "phim", "b", "omega1", "g")
(Z1, Z2, RB1, RB2, M1, M2, J1, J2, JD, JG, ALPHA, KM, CM, RHO1, RHO2, KT1, KT2, CT1, CT2,
 KX1, KY1, KX2, KY2, CX1, CY1, CX2, CY2, EM, ER, PHIM, B, OMEGA1, G) = range(len(PACKED))
# derived entries after them (computed once by pack: the kernels multiply instead of divide);
# "eta1": the sign of ρ1 sin φ1 in gear 1's kinetic coupling, −1 as the spec derives it from
# eq. (2) (yg1 = y1 − ρ1 sin φ1), +1 in the paper's printed F_N (see EQUATIONS)
DERIVED = ("omega2", "1/Jd", "1/Jg", "1/J1", "1/J2", "1/m1", "1/m2", "eta1")
OMEGA2, IJD, IJG, IJ1, IJ2, IM1, IM2, ETA1 = range(len(PACKED), len(PACKED) + len(DERIVED))

#: the equations a packed vector selects: "spec" (the default: ``shared/spec/model.md``) or
#: "printed" (the paper's F_N of eq. 12 as printed: gear 1's y and θ rows with the signs of
#: yg1 = y1 + ρ1 sin φ1, against its own eq. 2 and 4; δ stays eq. 4). The other printed
#: slips cannot run as printed and keep the spec's form: F_L's +Tg (both mean torques would
#: accelerate the free rotation without bound), R's stiffnesses as dampings (eq. 12's own C
#: prints the dampings), e(t) without t (a constant: no mesh excitation at all).
EQUATIONS = ("spec", "printed")
_equations = ["spec"]


class equations:
    """Context manager selecting the equations :func:`pack` uses by default (library variant)::

        with equations("printed"):
            sol = solve(p, 2.0)
    """

    def __init__(self, name: str) -> None:
        if name not in EQUATIONS:
            raise ValueError(f"equations={name!r}: one of {', '.join(EQUATIONS)}")
        self.name = name

    def __enter__(self) -> equations:
        _equations.append(self.name)
        return self

    def __exit__(self, *exc: object) -> None:
        _equations.pop()


def pack(p: Parameters, equations: str | None = None) -> np.ndarray:
    """Parameters as the float vector the kernels read (:data:`PACKED`, then :data:`DERIVED`);
    ``equations``: "spec" or "printed" (default: the innermost :class:`equations` context, else spec)."""
    eq = _equations[-1] if equations is None else equations
    if eq not in EQUATIONS:
        raise ValueError(f"equations={eq!r}: one of {', '.join(EQUATIONS)}")
    v = [float(getattr(p, n)) for n in PACKED]
    v.append(v[OMEGA1] * v[Z1] / v[Z2])
    v.extend(1.0 / v[i] for i in (JD, JG, J1, J2, M1, M2))
    v.append(-1.0 if eq == "spec" else 1.0)
    return np.array(v)


def harmonic_torques(p: Parameters) -> np.ndarray:
    """Torque law of eq. (7) with the parameters' Tdm, Tdr, φd, Tgm, Tgr, φg (at ω1 and ω2)."""
    return np.array([p.Tdm, p.Tdr, p.omega1, p.phid, p.Tgm, p.Tgr, p.omega2, p.phig])


def constant_torques(Td: float, Tg: float) -> np.ndarray:
    """Torque law of constant Td, Tg (an FMU's held inputs)."""
    return np.array([Td, 0.0, 0.0, 0.0, Tg, 0.0, 0.0, 0.0])


@njit(cache=True, inline="always")
def backlash(delta: float, b: float) -> float:
    """Backlash function f(δ), eq. (6)."""
    if delta > b:
        return delta - b
    if delta < -b:
        return delta + b
    return 0.0


# The kernels share two cores so that each sine is computed once per evaluation: the
# time-only terms (torques of eq. 7, e(t) and ė) and the state terms (δ, δ̇, ẏ). The
# integrator calls the cores directly, computing the time terms once per stage time and
# sin α, cos α once per call. The cores divide only by validated positive parameters, so
# error_model="numpy" (no zero-divisor test) changes no result.
@njit(cache=True, inline="always", error_model="numpy")
def _error(t, p):
    """Static transmission error e(t) = em + er sin(ωm t + φm) and ė."""
    if p[ER] == 0.0:
        return p[EM], 0.0
    wm = p[Z1] * p[OMEGA1]
    arg = wm * t + p[PHIM]
    return p[EM] + p[ER] * math.sin(arg), p[ER] * wm * math.cos(arg)


@njit(cache=True, inline="always", error_model="numpy")
def _forcing(t, p, tq):
    """Time-only terms at t: Td, Tg of eq. (7), e and ė (a zero amplitude costs no sine)."""
    Td = tq[0]
    s1 = 0.0
    a1 = 0.0
    if tq[1] != 0.0:
        a1 = tq[2] * t + tq[3]
        s1 = math.sin(a1)
        Td = tq[0] + tq[1] * s1
    Tg = tq[4]
    if tq[5] != 0.0:
        a2 = tq[6] * t + tq[7]
        Tg = tq[4] + tq[5] * (s1 if (tq[1] != 0.0 and a2 == a1) else math.sin(a2))
    e, de = _error(t, p)
    return Td, Tg, e, de


@njit(cache=True, inline="always", error_model="numpy")
def _mesh_core(t, Y, iy, p, sa, ca, e, de):
    """δ, δ̇ (eq. 4) and sin, cos of φ1 and φ2 at the state Y[iy]."""
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    ph1 = w1 * t + Y[iy, 3]
    ph2 = w2 * t + Y[iy, 6]
    s1, c1 = math.sin(ph1), math.cos(ph1)
    s2, c2 = math.sin(ph2), math.cos(ph2)
    delta, ddelta = _mesh_sc(Y, iy, p, sa, ca, e, de, s1, c1, s2, c2)
    return delta, ddelta, s1, c1, s2, c2


@njit(cache=True, inline="always")
def _row(Y, iy):
    """The 16 states of row ``iy`` of ``Y`` as a tuple (values in registers, not an array view)."""
    return (Y[iy, 0], Y[iy, 1], Y[iy, 2], Y[iy, 3], Y[iy, 4], Y[iy, 5], Y[iy, 6], Y[iy, 7],
            Y[iy, 8], Y[iy, 9], Y[iy, 10], Y[iy, 11], Y[iy, 12], Y[iy, 13], Y[iy, 14], Y[iy, 15])


@njit(cache=True, inline="always")
def _put_row(D, rd, v):
    """Write the 16-tuple ``v`` into row ``rd`` of ``D``."""
    for i in range(NSTATE):
        D[rd, i] = v[i]


@njit(cache=True, inline="always", error_model="numpy")
def _mesh_t(y, p, sa, ca, e, de, s1, c1, s2, c2):
    """δ, δ̇ (eq. 4) at the state tuple ``y`` given sin, cos of φ1 = ω1 t + θ1 and φ2 = ω2 t + θ2."""
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    dph1 = w1 + y[11]
    dph2 = w2 + y[14]
    r1, r2 = p[RHO1], p[RHO2]
    delta = (p[RB1] * y[3] - p[RB2] * y[6]
             + (y[1] - y[4] + r1 * c1 - r2 * c2) * sa
             + (y[2] - y[5] - r1 * s1 - r2 * s2) * ca - e)
    ddelta = (p[RB1] * y[11] - p[RB2] * y[14]
              + (y[9] - y[12] - r1 * s1 * dph1 + r2 * s2 * dph2) * sa
              + (y[10] - y[13] - r1 * c1 * dph1 - r2 * c2 * dph2) * ca - de)
    return delta, ddelta


@njit(cache=True, inline="always", error_model="numpy")
def _mesh_sc(Y, iy, p, sa, ca, e, de, s1, c1, s2, c2):
    """:func:`_mesh_t` at row ``iy`` of ``Y``."""
    return _mesh_t(_row(Y, iy), p, sa, ca, e, de, s1, c1, s2, c2)


@njit(cache=True, inline="always", error_model="numpy")
def _rhs_core(t, Y, iy, p, sa, ca, Td, Tg, e, de, D, rd):
    """ẏ into D[rd] at the state Y[iy] given the time terms; returns δ, δ̇ (see :func:`rhs`)."""
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    s1, c1 = math.sin(w1 * t + Y[iy, 3]), math.cos(w1 * t + Y[iy, 3])
    s2, c2 = math.sin(w2 * t + Y[iy, 6]), math.cos(w2 * t + Y[iy, 6])
    return _rhs_sc(Y, iy, p, sa, ca, Td, Tg, e, de, D, rd, s1, c1, s2, c2)


@njit(cache=True, inline="always", error_model="numpy")
def _rhs_sc(Y, iy, p, sa, ca, Td, Tg, e, de, D, rd, s1, c1, s2, c2):
    """:func:`_rhs_t` from row ``iy`` of ``Y`` into row ``rd`` of ``D``; returns δ, δ̇."""
    dy, d, dd = _rhs_t(_row(Y, iy), p, sa, ca, Td, Tg, e, de, s1, c1, s2, c2)
    _put_row(D, rd, dy)
    return d, dd


@njit(cache=True, inline="always", error_model="numpy")
def _rhs_t(y, p, sa, ca, Td, Tg, e, de, s1, c1, s2, c2):
    """ẏ at the state tuple ``y`` given the time terms and sin, cos of φ1 and φ2 (the integrator
    rotates them between stages): (ẏ as a tuple, δ, δ̇). The state stays in registers."""
    w1 = p[OMEGA1]
    w2 = p[OMEGA2]
    d, dd = _mesh_t(y, p, sa, ca, e, de, s1, c1, s2, c2)
    Fm = p[CM] * dd + p[KM] * backlash(d, p[B])

    # drive and load inertias
    tw1 = p[KT1] * (y[0] - y[3]) + p[CT1] * (y[8] - y[11])  # torque in the input shaft
    tw2 = p[KT2] * (y[6] - y[7]) + p[CT2] * (y[14] - y[15])  # torque in the output shaft
    a_d = (Td - tw1) * p[IJD]
    a_g = (tw2 - Tg) * p[IJG]

    # gear 1: xg1 = x1 + ρ1 cos φ1, yg1 = y1 + η ρ1 sin φ1 (η = p[ETA1]: −1 spec, +1 printed;
    # η² = 1 and the products with η = −1 are exact, so the spec's numbers are unchanged)
    m, r = p[M1], p[RHO1]
    s, c = s1, c1
    eta = p[ETA1]
    dph2 = (w1 + y[11]) ** 2
    rx = m * r * dph2 * c - p[CX1] * y[9] - p[KX1] * y[1] - Fm * sa
    ry = eta * m * r * dph2 * s - m * p[G] - p[CY1] * y[10] - p[KY1] * y[2] - Fm * ca
    rt = tw1 - Fm * p[RB1]
    a_t1 = (rt + r * (s * rx - eta * c * ry)) * p[IJ1]
    a_x1 = rx * p[IM1] + r * s * a_t1
    a_y1 = ry * p[IM1] - eta * r * c * a_t1

    # gear 2: xg2 = x2 + ρ2 cos φ2, yg2 = y2 + ρ2 sin φ2
    m, r = p[M2], p[RHO2]
    s, c = s2, c2
    dph2 = (w2 + y[14]) ** 2
    rx = m * r * dph2 * c - p[CX2] * y[12] - p[KX2] * y[4] + Fm * sa
    ry = m * r * dph2 * s - m * p[G] - p[CY2] * y[13] - p[KY2] * y[5] + Fm * ca
    rt = -tw2 + Fm * p[RB2]
    a_t2 = (rt + r * (s * rx - c * ry)) * p[IJ2]
    a_x2 = rx * p[IM2] + r * s * a_t2
    a_y2 = ry * p[IM2] - r * c * a_t2

    dy = (y[8], y[9], y[10], y[11], y[12], y[13], y[14], y[15],
          a_d, a_x1, a_y1, a_t1, a_x2, a_y2, a_t2, a_g)
    return dy, d, dd


@njit(cache=True)
def mesh(t: float, y: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """DTE δ of eq. (4) and its full time derivative δ̇ (eccentric terms and ė)."""
    e, de = _error(t, p)
    d, dd, _, _, _, _ = _mesh_core(t, y[None, :], 0, p, math.sin(p[ALPHA]), math.cos(p[ALPHA]), e, de)
    return d, dd


@njit(cache=True)
def mesh_force(t: float, y: np.ndarray, p: np.ndarray) -> float:
    """Mesh force Fm = cm δ̇ + km f(δ), eq. (5)."""
    d, dd = mesh(t, y, p)
    return p[CM] * dd + p[KM] * backlash(d, p[B])


@njit(cache=True)
def rhs(t: float, y: np.ndarray, p: np.ndarray, tq: np.ndarray, dy: np.ndarray) -> None:
    """ẏ = F(t, y): the spec's equations of motion, mass coupling solved exactly.

    Each gear's (x, y, θ) block has the closed-form inverse
    J θ̈ = r_θ + ρ (sin φ r_x ∓ cos φ r_y), m ẍ = r_x + mρ sin φ θ̈, m ÿ = r_y ± mρ cos φ θ̈.
    """
    Td, Tg, e, de = _forcing(t, p, tq)
    # the cores address states as rows of 2-D arrays: (1, 16) views of y and dy
    _rhs_core(t, y[None, :], 0, p, math.sin(p[ALPHA]), math.cos(p[ALPHA]), Td, Tg, e, de, dy[None, :], 0)


# ---------------------------------------------------------------- python-level API
def derivative(p: Parameters, t: float, y: np.ndarray, tq: np.ndarray | None = None) -> np.ndarray:
    """ẏ at (t, y) with the harmonic torques of eq. (7) unless ``tq`` is given."""
    dy = np.empty(NSTATE)
    rhs(float(t), np.asarray(y, float), pack(p), harmonic_torques(p) if tq is None else tq, dy)
    return dy


@njit(cache=True)
def _mesh_rows(t: np.ndarray, Y: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """:func:`mesh` at every row of ``Y`` (times ``t``) into ``out`` (n × 2): one compiled call."""
    sa, ca = math.sin(p[ALPHA]), math.cos(p[ALPHA])
    for i in range(len(t)):
        e, de = _error(t[i], p)
        d, dd, _, _, _, _ = _mesh_core(t[i], Y, i, p, sa, ca, e, de)
        out[i, 0] = d
        out[i, 1] = dd


def delta(p: Parameters, t: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """δ and δ̇ (eq. 4) along a sampled trajectory ``Y`` (n × 16)."""
    t = np.atleast_1d(np.asarray(t, float))
    Y = np.ascontiguousarray(np.atleast_2d(np.asarray(Y, float)))
    if Y.shape != (len(t), NSTATE):
        raise ValueError(f"Y must be {len(t)} x {NSTATE} states (one row per time), not {Y.shape}")
    out = np.empty((len(t), 2))
    _mesh_rows(t, Y, pack(p), out)
    return out[:, 0], out[:, 1]


def Fm(p: Parameters, d: np.ndarray, dd: np.ndarray) -> np.ndarray:
    """Mesh force of eq. (5) from δ and δ̇ arrays."""
    f = np.where(d > p.b, d - p.b, np.where(d < -p.b, d + p.b, 0.0))
    return p.cm * dd + p.km * f


def contact(p: Parameters, d: np.ndarray) -> np.ndarray:
    """Contact state: 1 drive side (δ > b), 0 inside the backlash, −1 back side (δ < −b)."""
    return np.where(d > p.b, 1, np.where(d < -p.b, -1, 0))


def rigid_inertia(p: Parameters) -> float:
    """Inertia of the free rotation referred to the input side (ρ terms included)."""
    n = p.rb1 / p.rb2
    return p.Jd + p.J1 + p.m1 * p.rho1**2 + n * n * (p.J2 + p.m2 * p.rho2**2 + p.Jg)


def drift_free_speed(p: Parameters, Tdr: float | None = None, Tgr: float | None = None,
                     phid: float | None = None, phig: float | None = None) -> float:
    """Rigid-body speed deviation ψ̇0 (input side) giving zero mean drift under eq. (7).

    The free rotation ψ (θd = θ1 = ψ, θ2 = θg = ψ rb1/rb2) obeys J ψ̈ = Td − (rb1/rb2) Tg;
    the mean of ψ̇ vanishes when ψ̇0 = −[Tdr cos φd / ω1 − (rb1/rb2) Tgr cos φg / ω2] / J.
    """
    Tdr = p.Tdr if Tdr is None else Tdr
    Tgr = p.Tgr if Tgr is None else Tgr
    phid = p.phid if phid is None else phid
    phig = p.phig if phig is None else phig
    n = p.rb1 / p.rb2
    return -(Tdr * math.cos(phid) / p.omega1 - n * Tgr * math.cos(phig) / p.omega2) / rigid_inertia(p)


def rigid_mode_speeds(p: Parameters, psi_dot: float) -> np.ndarray:
    """Velocity vector (8) of the free rotation with input-side speed ψ̇."""
    n = p.rb1 / p.rb2
    return np.array([psi_dot, 0, 0, psi_dot, 0, 0, n * psi_dot, n * psi_dot])


def static_equilibrium(p: Parameters) -> np.ndarray:
    """Positions X (8) of the static equilibrium under Tdm, the mean error em and gravity.

    δ = b + Fmean/km with Fmean = Tdm/rb1; eccentric terms averaged out; the free
    rotation is fixed by θ2 = 0 (output gear at its nominal angle).
    """
    F = p.Tdm / p.rb1
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    x1 = -F * sa / p.kx1
    y1 = (-p.m1 * p.g - F * ca) / p.ky1
    x2 = F * sa / p.kx2
    y2 = (-p.m2 * p.g + F * ca) / p.ky2
    d = p.b + F / p.km if F >= 0 else -p.b + F / p.km
    th2 = 0.0
    th1 = (d - (x1 - x2) * sa - (y1 - y2) * ca + p.em + p.rb2 * th2) / p.rb1
    thd = th1 + p.Tdm / p.kt1
    thg = th2 - F * p.rb2 / p.kt2
    return np.array([thd, x1, y1, th1, x2, y2, th2, thg])


def initial_state(p: Parameters, psi_dot: float | None = None) -> np.ndarray:
    """Default initial state (spec): static equilibrium, drift-free rigid-body speed."""
    w = drift_free_speed(p) if psi_dot is None else psi_dot
    return np.concatenate([static_equilibrium(p), rigid_mode_speeds(p, w)])


# ----------------------------------------------------------------- linearisation
def mesh_gradient(p: Parameters) -> np.ndarray:
    """∂δ/∂X for ρ = 0 (the line-of-action direction vector)."""
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    return np.array([0.0, sa, ca, p.rb1, -sa, -ca, -p.rb2, 0.0])


def linear_matrices(p: Parameters, in_contact: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K (8 × 8) of the system linearised about ρ = 0; mesh in contact or separated."""
    M = np.diag([p.Jd, p.m1, p.m1, p.J1 + p.m1 * p.rho1**2, p.m2, p.m2,
                 p.J2 + p.m2 * p.rho2**2, p.Jg])
    C = np.zeros((8, 8))
    K = np.zeros((8, 8))
    for i, j, k, c in ((0, 3, p.kt1, p.ct1), (6, 7, p.kt2, p.ct2)):
        K[i, i] += k
        K[j, j] += k
        K[i, j] -= k
        K[j, i] -= k
        C[i, i] += c
        C[j, j] += c
        C[i, j] -= c
        C[j, i] -= c
    for i, k, c in ((1, p.kx1, p.cx1), (2, p.ky1, p.cy1), (4, p.kx2, p.cx2), (5, p.ky2, p.cy2)):
        K[i, i] += k
        C[i, i] += c
    if in_contact:
        gvec = mesh_gradient(p)
        K += p.km * np.outer(gvec, gvec)
        C += p.cm * np.outer(gvec, gvec)
    return M, C, K


def natural_frequencies(p: Parameters, in_contact: bool = True) -> np.ndarray:
    """Undamped natural frequencies [rad/s], ascending (ρ = 0)."""
    import scipy.linalg

    M, _, K = linear_matrices(p, in_contact)
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    return np.sqrt(np.clip(lam, 0.0, None))


# ------------------------------------------------------------------------- outputs
OUTPUT_NAMES = STATE_NAMES + ("delta", "delta_dot", "Fm", "omega_d", "omega_g", "contact", "delta_max",
                              "delta_min")
OUTPUT_UNITS = STATE_UNITS + ("m", "m/s", "N", "rad/s", "rad/s", "1", "m", "m")
_DOF_DESCRIPTIONS = ("drive rotation deviation", "driving gear centre, x", "driving gear centre, y",
                     "driving gear rotation deviation", "driven gear centre, x", "driven gear centre, y",
                     "driven gear rotation deviation", "load rotation deviation")
OUTPUT_DESCRIPTIONS = _DOF_DESCRIPTIONS + tuple("rate of " + d for d in _DOF_DESCRIPTIONS) + (
    "dynamic transmission error along the line of action (eq. 4)",
    "time derivative of delta",
    "mesh force (eq. 5)",
    "absolute drive shaft speed omega1 + d(theta_d)/dt",
    "absolute load shaft speed omega2 + d(theta_g)/dt",
    "contact: 1 drive side (delta > b), 0 inside the backlash, -1 back side (delta < -b)",
    "largest delta over the last communication step (between internal steps too)",
    "smallest delta over the last communication step (between internal steps too)")


@njit(cache=True)
def output_vector(t: float, y: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (len(OUTPUT_NAMES)) with the state, δ, δ̇, Fm, ωd, ωg, contact and δ as both
    extremes (a stepper overwrites those with the extremes over its step)."""
    for i in range(NSTATE):
        out[i] = y[i]
    d, dd = mesh(t, y, p)
    out[16] = d
    out[17] = dd
    out[18] = p[CM] * dd + p[KM] * backlash(d, p[B])
    out[19] = p[OMEGA1] + y[8]
    out[20] = p[OMEGA2] + y[15]
    out[21] = 1.0 if d > p[B] else (-1.0 if d < -p[B] else 0.0)
    out[22] = d
    out[23] = d
