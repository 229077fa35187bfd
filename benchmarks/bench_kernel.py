"""Kernel speed at verified accuracy: our RK4 grid integrator against scipy's DOP853 on NumPy.

For each speed (500 and 5000 r/min, Table 1 otherwise, the spec's default initial state):

1. a converged reference: our integrator with a small step h_ref, checked against h_ref/2;
   the Poincaré point compared is the state at the multiple k T of the forcing period
   nearest 1 s (shortened to the last k whose reference is reproducible to 1e-9 if the
   motion amplifies round-off, e.g. chaos; printed);
2. error of a run = max_i |y_i(kT) − y_ref,i(kT)| / max_j |y_ref,i(jT)| over the 16
   components (j over the reference run's Poincaré samples);
3. ours: the largest h_max of a list whose error is ≤ 1e-6; wall time (best of 3);
4. scipy ``solve_ivp(method="DOP853")`` on a right-hand side written as a user would
   (NumPy: constant K, C, the φ-dependent mass matrix assembled and solved with
   ``numpy.linalg.solve``; checked against ``model.derivative`` at random states): the
   loosest rtol of a list (atol_i = rtol · max_j |y_ref,i(jT)|) whose error is ≤ 1e-6,
   timed over a horizon capped at ``--scipy-horizon`` and scaled to 1 s when capped.

Prints h, the errors, the wall time per second of physical time and the speed ratio
scipy / ours (issue 2 asks ≥ 50).

Usage: python benchmarks/bench_kernel.py [--scipy-horizon S] [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from gearbox_fmu import grid_step, model, solve
from gearbox_fmu.parameters import RPM, Parameters

TOL = 1e-6
H_LIST = tuple(1.0e-4 * 0.9**k for k in range(30))  # 1e-4 s down to 4.7e-6 s, 10 % apart
RTOL_LIST = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)


# ----------------------------------------------------------------- what a user would write
def numpy_rhs(p: Parameters, tq: np.ndarray):
    """ẏ(t, y) of the spec's equations, NumPy style: M(φ) Ẍ = −C Ẋ − K X + forces."""
    sa, ca = math.sin(p.alpha), math.cos(p.alpha)
    w1, w2, wm = p.omega1, p.omega2, p.omegam
    K = np.zeros((8, 8))
    C = np.zeros((8, 8))
    for i, j, k, c in ((0, 3, p.kt1, p.ct1), (6, 7, p.kt2, p.ct2)):
        K[np.ix_([i, j], [i, j])] += k * np.array([[1, -1], [-1, 1]])
        C[np.ix_([i, j], [i, j])] += c * np.array([[1, -1], [-1, 1]])
    for i, k, c in ((1, p.kx1, p.cx1), (2, p.ky1, p.cy1), (4, p.kx2, p.cx2), (5, p.ky2, p.cy2)):
        K[i, i], C[i, i] = k, c
    Fdir = np.array([0, -sa, -ca, -p.rb1, sa, ca, p.rb2, 0])  # generalised mesh force per unit Fm
    grav = np.array([0, 0, -p.m1 * p.g, 0, 0, -p.m2 * p.g, 0, 0])
    r1, r2, m1, m2 = p.rho1, p.rho2, p.m1, p.m2
    M = np.diag([p.Jd, m1, m1, p.J1 + m1 * r1**2, m2, m2, p.J2 + m2 * r2**2, p.Jg])

    def f(t, y):
        X, V = y[:8], y[8:]
        ph1, ph2 = w1 * t + X[3], w2 * t + X[6]
        dph1, dph2 = w1 + V[3], w2 + V[6]
        s1, c1, s2, c2 = np.sin(ph1), np.cos(ph1), np.sin(ph2), np.cos(ph2)
        e = p.em + p.er * np.sin(wm * t + p.phim)
        de = p.er * wm * np.cos(wm * t + p.phim)
        d = (p.rb1 * X[3] - p.rb2 * X[6] + (X[1] - X[4] + r1 * c1 - r2 * c2) * sa
             + (X[2] - X[5] - r1 * s1 - r2 * s2) * ca - e)
        dd = (p.rb1 * V[3] - p.rb2 * V[6] + (V[1] - V[4] - r1 * s1 * dph1 + r2 * s2 * dph2) * sa
              + (V[2] - V[5] - r1 * c1 * dph1 - r2 * c2 * dph2) * ca - de)
        Fm = p.cm * dd + p.km * (d - p.b if d > p.b else (d + p.b if d < -p.b else 0.0))
        Td = tq[0] + tq[1] * np.sin(tq[2] * t + tq[3])  # the 8-entry torque law (gearbox_fmu.model)
        Tg = tq[4] + tq[5] * np.sin(tq[6] * t + tq[7])
        Mq = M.copy()
        Mq[1, 3] = Mq[3, 1] = -m1 * r1 * s1
        Mq[2, 3] = Mq[3, 2] = -m1 * r1 * c1
        Mq[4, 6] = Mq[6, 4] = -m2 * r2 * s2
        Mq[5, 6] = Mq[6, 5] = m2 * r2 * c2
        rhs = -C @ V - K @ X + grav + Fm * Fdir
        rhs += [Td, m1 * r1 * dph1**2 * c1, -m1 * r1 * dph1**2 * s1, 0,
                m2 * r2 * dph2**2 * c2, m2 * r2 * dph2**2 * s2, 0, -Tg]
        return np.concatenate([V, np.linalg.solve(Mq, rhs)])

    return f


def check_numpy_rhs(p: Parameters) -> float:
    """Largest relative difference of numpy_rhs and model.derivative at random states."""
    rng = np.random.default_rng(2)
    f = numpy_rhs(p, model.harmonic_torques(p))
    worst = 0.0
    for _ in range(20):
        y = model.initial_state(p) + rng.normal(size=16) * np.r_[np.full(8, 5e-5), np.full(8, 0.05)]
        t = rng.uniform(0, 1)
        a, b = f(t, y), model.derivative(p, t, y)
        worst = max(worst, np.max(np.abs(a - b)) / np.max(np.abs(b)))
    return worst


# ----------------------------------------------------------------------------- measuring
def rel_err(y: np.ndarray, y_ref: np.ndarray, scale: np.ndarray) -> float:
    return float(np.max(np.abs(y - y_ref) / scale))


def ours(p: Parameters, t_end: float, h_max: float) -> np.ndarray:
    """Poincaré samples (every T up to t_end) of our integrator."""
    return solve(p, t_end, t_eval=np.array([0.0]), h_max=h_max).yP


def best_time(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_speed(rpm: float, scipy_horizon: float, quick: bool) -> None:
    p = Parameters(omega1=rpm * RPM)
    print(f"\n=== {rpm:g} r/min: T = {p.T * 1e3:.3f} ms, Tm = {p.Tm * 1e3:.4f} ms")
    print(f"NumPy rhs vs model.derivative at 20 random states: max rel diff {check_numpy_rhs(p):.1e}")
    k = max(1, round(1.0 / p.T))
    # reference (h_ref and h_ref/2) and the horizon it reproduces
    h_ref = grid_step(p.Tm, 2.5e-6)
    ref = ours(p, k * p.T, h_ref)
    ref2 = ours(p, k * p.T, h_ref / 2)
    scale = np.max(np.abs(ref2), axis=0)
    scale[scale == 0] = 1.0
    diffs = np.array([rel_err(a, b, scale) for a, b in zip(ref, ref2, strict=True)])
    bad = np.nonzero(diffs > 1e-9)[0]
    kk = k if not len(bad) else max(1, int(bad[0]) - 1)
    if kk < k:
        print(f"reference not reproducible to 1e-9 beyond {kk} T (h_ref vs h_ref/2 differ by "
              f"{diffs[bad[0]]:.1e} at {bad[0]} T): horizon shortened to {kk * p.T:.4f} s")
    t_P = kk * p.T
    y_ref = ref2[kk]
    print(f"reference: h_ref = {h_ref:.3e} s vs h_ref/2 at t = {t_P:.4f} s ({kk} T): {diffs[kk]:.1e}")

    # ours: the largest step that meets the tolerance
    chosen = None
    for h_max in H_LIST:
        err = rel_err(ours(p, t_P, h_max)[kk], y_ref, scale)
        if err <= TOL:
            chosen = (h_max, err)
            break
    if chosen is None:
        raise SystemExit("no h_max in the list meets the tolerance")
    h_max, err = chosen
    h = grid_step(p.Tm, h_max)
    ours(p, 0.01, h_max)  # compiled already; warm caches
    t_ours = best_time(lambda: ours(p, t_P, h_max), repeats=5) / t_P
    print(f"ours   : h = {h:.3e} s (h_max {h_max:.1e}), error {err:.1e}, "
          f"{t_ours * 1e3:8.1f} ms per s of physical time")

    # scipy DOP853 on the NumPy right-hand side
    t_S = min(t_P, scipy_horizon)
    kS = max(1, round(t_S / p.T))
    t_S = kS * p.T
    f = numpy_rhs(p, model.harmonic_torques(p))
    y0 = model.initial_state(p)
    y_refS = ref2[kS]
    found = None
    for rtol in RTOL_LIST:
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0.0, t_S), y0, method="DOP853", rtol=rtol, atol=rtol * scale, t_eval=[t_S])
        wall = time.perf_counter() - t0
        err_s = rel_err(sol.y[:, -1], y_refS, scale)
        print(f"  scipy rtol {rtol:.0e}: error {err_s:.1e}, {sol.nfev} rhs calls, {wall:.2f} s "
              f"for {t_S:.4f} s")
        if err_s <= TOL:
            found = (rtol, err_s, wall, sol.nfev)
            break
    if found is None:
        print("scipy: no rtol in the list meets the tolerance")
        return
    rtol, err_s, wall, nfev = found
    if not quick:  # time once more (the first run included no compilation, but be fair)
        t0 = time.perf_counter()
        solve_ivp(f, (0.0, t_S), y0, method="DOP853", rtol=rtol, atol=rtol * scale, t_eval=[t_S])
        wall = min(wall, time.perf_counter() - t0)
    t_scipy = wall / t_S
    capped = f" (horizon {t_S:.4f} s = {kS} T, scaled to 1 s)" if t_S < t_P - 1e-12 else ""
    print(f"scipy  : DOP853 rtol {rtol:.0e}, atol = rtol * scale, error {err_s:.1e}, {nfev} rhs calls, "
          f"{t_scipy:8.2f} s per s of physical time{capped}")
    ratio = t_scipy / t_ours
    verdict = "met" if ratio >= 50 else "NOT met"
    print(f"speed ratio scipy / ours: {ratio:.0f}x (issue 2 asks >= 50x: {verdict})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scipy-horizon", type=float, default=1.0,
                    help="longest physical time given to scipy [s] (default 1; time scaled to 1 s)")
    ap.add_argument("--quick", action="store_true", help="time scipy once")
    args = ap.parse_args()
    print(f"accuracy target: Poincaré point error <= {TOL:g} (max over components, relative to the "
          "component's largest Poincaré value)")
    for rpm in (500.0, 5000.0):
        bench_speed(rpm, args.scipy_horizon, args.quick)


if __name__ == "__main__":
    main()
