"""Benchmark: where a map point's worker time goes (the kernel, FMI, the classification).

Three measurements, all in this process, on this machine, in the same run:

1. **The kernel**: the library integrator (the same compiled steps the FMU takes) over 1 s of
   simulated time after 0.5 s of transient, at speeds across the maps' range, at the maps' step
   bound and at the studies' 2e-5 s (best of 3, samples at T only). Printed: ms per simulated
   second, grid steps and located crossings of δ = ±b per second, and the least-squares fit
   ``time = a · steps + c · crossings``.
2. **FMI**: one FMU point through the harness (:class:`cosim.studies.FMURunner`) with a 6-period
   window at T/8 and at T/320: the cost of one communication step (the FMI calls from the
   harness's compiled steps, the FMU's front end stepping natively, outputs read back and
   recorded), the same through the Python loop, and of the smallest run (reset, parameters,
   start state, initialisation, 2 periods).
2b. **The kernel's floor**: a bare RK4 loop over the same right-hand side, in registers (no crossing test,
   no tables, no memo, the time terms from libm at every stage) against the integrator, at
   60 rad/s (no crossings) and the maps' step, best of 7: how much of a step is bookkeeping.
3. **One row**: the up branch of a map row (``--row``, default the (ω, e_r) map's Table-1 row;
   200 points, the map's settings) run in this process, with the time of the FMU runs (their step
   loops, the loops' start and the steps in compiled code: the time of a run outside its FMI step
   calls, per run), the classification, its LLE and the extrapolation fits summed; the
   kernel's share estimated from (1) and each point's simulated time.

    .venv/bin/python benchmarks/bench_map_split.py [--points 200] [--row omega-Tdr:600]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

SPEEDS = (60.0, 150.0, 300.0, 500.0, 650.0, 800.0, 900.0)


def kernel_rates(step_bound) -> list[tuple[float, float, float, float]]:
    """(ω, steps/s, crossings/s, s per simulated s) at each of SPEEDS with ``step_bound(p)``."""
    from gearbox_fmu import grid_step, solve
    from gearbox_fmu.parameters import Parameters

    out = []
    for w in SPEEDS:
        p = Parameters(omega1=w)
        hb = step_bound(p)
        y = solve(p, 0.5, t_eval=np.array([0.5]), h_max=hb).yP[-1]  # (compiles; a transient)
        best, nc = math.inf, 0
        for _ in range(3):
            t0 = time.perf_counter()
            s = solve(p, 1.0, y0=y, t_eval=np.array([1.0]), h_max=hb)
            best, nc = min(best, time.perf_counter() - t0), s.n_crossings
        out.append((w, 1.0 / grid_step(p.Tm, hb), float(nc), best))
    return out


def kernel_floor() -> tuple[float, float]:
    """(s per step of a bare RK4 loop over the integrator's right-hand side, s per step of the
    integrator) at 60 rad/s and the maps' step bound, best of 7 each, interleaved."""
    from numba import njit

    from cosim.maps import MAP_SETTINGS
    from gearbox_fmu import integrate as K
    from gearbox_fmu import solve
    from gearbox_fmu.model import harmonic_torques, initial_state, pack
    from gearbox_fmu.parameters import Parameters

    @njit
    def bare(y, h, n, p, tq, w):
        sa, ca = K._prepare(p, tq, w)
        ys = (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7],
              y[8], y[9], y[10], y[11], y[12], y[13], y[14], y[15])
        for k in range(n):
            t = k * h
            Td, Tg, e, de = K._forcing(t, p, tq)
            ph1 = p[K.OMEGA1] * t + ys[3]
            ph2 = p[K.OMEGA2] * t + ys[6]
            S1, C1, S2, C2 = math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)
            k1, _, _ = K._rhs_t(ys, p, sa, ca, Td, Tg, e, de, S1, C1, S2, C2)
            ys = K._rk4_t(ys, k1, h, p, sa, ca, S1, C1, S2, C2,
                          K._forcing(t + 0.5 * h, p, tq), K._forcing(t + h, p, tq))
        return ys[0]

    par = Parameters(omega1=60.0)
    hb = MAP_SETTINGS.step_bound(par)
    h = K.grid_step(par.Tm, hb)
    n = int(round(1.0 / h))
    p, tq, y = pack(par), harmonic_torques(par), np.array(initial_state(par))
    bare(y, h, 10, p, tq, K.work())
    solve(par, 0.1, t_eval=np.array([0.1]), h_max=hb)
    b_bare = b_int = math.inf
    for _ in range(7):
        t0 = time.perf_counter()
        bare(y, h, n, p, tq, K.work())
        t1 = time.perf_counter()
        solve(par, n * h, t_eval=np.array([n * h]), h_max=hb)
        t2 = time.perf_counter()
        b_bare, b_int = min(b_bare, t1 - t0), min(b_int, t2 - t1)
    return b_bare / n, b_int / n


def fmi_costs() -> tuple[float, float, float]:
    """(s per communication step, s per smallest run, s per communication step in the Python
    loop) through FMURunner at 300 rad/s. The runner's runs step in compiled code
    (cosim.fast_steps); the same master with a second observer (the progress bar's check) keeps
    its steps in the Python loop."""
    from cosim.maps import MAP_SETTINGS
    from cosim.studies import FMURunner, Settings
    from gearbox_fmu.parameters import Parameters

    r = FMURunner()
    try:
        p = Parameters(omega1=300.0)
        y = r.run_point(p, None, 1.0, Settings(n_poincare=8, n_window=1, samples_per_T=8)).y_end

        def best(st) -> float:
            b = math.inf
            for _ in range(5):
                t0 = time.perf_counter()
                r.run_point(p, y, 0.0, st)
                b = min(b, time.perf_counter() - t0)
            return b

        base = dataclasses.replace(MAP_SETTINGS, n_poincare=6, n_window=6, settle_tol=0.0, lle_periods=0)
        coarse = best(dataclasses.replace(base, samples_per_T=8))
        fine = best(dataclasses.replace(base, samples_per_T=320))
        small = best(dataclasses.replace(base, n_poincare=2, n_window=1, samples_per_T=8))

        def loop(progress: bool | None, spt: int) -> float:
            b, T = math.inf, p.T
            for _ in range(5):
                t0 = time.perf_counter()
                r.master.run(6 * T, progress=progress, schedule=[(6 * T, T / spt)], as_dataset=False)
                b = min(b, time.perf_counter() - t0)
            return b

        python = (loop(None, 320) - loop(None, 8)) / (6 * (320 - 8))
        return (fine - coarse) / (6 * (320 - 8)), small, python
    finally:
        r.close()


def row_split(n_points: int, preset: str = "omega-er",
              value: float = 30e-6) -> tuple[dict[str, float], int, float, list, int]:
    """Seconds per part over the up branch of one map row (``preset``'s second axis at ``value``;
    default the Table-1 row), points, total, the records, the FMU runs."""
    import cosim.algorithm as algorithm
    import cosim.analysis as analysis
    import cosim.settle as settle
    from cosim.maps import PRESETS
    from cosim.studies import FMURunner
    from cosim.sweep_tasks import run_task

    acc: dict[str, float] = {}
    calls: dict[str, int] = {}
    saved = []

    def timed(owner, name: str, key: str) -> None:
        f = getattr(owner, name)
        saved.append((owner, name, f))

        def g(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0
                calls[key] += 1

        setattr(owner, name, g)
        acc[key] = 0.0  # (printed in this order)
        calls[key] = 0

    timed(FMURunner, "run_point", "FMU runs (kernel + FMI)")
    timed(algorithm.Loop, "run", "  the step loops")  # the first FMI step (often long), then compiled
    timed(algorithm.Loop, "_start", "    their start (reset, parameters, init)")
    timed(algorithm, "run_rest", "    the steps after the first, compiled")
    timed(settle, "classify", "classification (incl. its LLE)")
    timed(settle, "chaotic", "chaos checks (an LLE each)")
    timed(analysis, "largest_lyapunov", "  the LLE in those two")
    timed(settle, "jump", "extrapolation fits")
    try:
        full = PRESETS[preset]()
        second = full.names[1]
        spec = dataclasses.replace(full, axes={"omega1": full.axes["omega1"][:n_points], second: (value,)})
        tasks = [t for t in spec.tasks(set()) if t.labels[0] == "up"]
        recs: list = []
        run_task(tasks[0], lambda r: None)  # warm: imports, the FMU instance, compiled kernels
        recs.clear()
        t0 = time.perf_counter()
        acc.update(dict.fromkeys(acc, 0.0))
        calls.update(dict.fromkeys(calls, 0))
        for t in tasks:
            run_task(t, recs.append)
        return dict(acc), len(recs), time.perf_counter() - t0, recs, calls["FMU runs (kernel + FMI)"]
    finally:
        for owner, name, f in saved:
            setattr(owner, name, f)


def main() -> None:
    from bench_map import lle_periods

    from cosim.maps import MAP_SETTINGS, study_settings

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=200, help="speeds of the row (from 50 rad/s up)")
    ap.add_argument("--row", default="omega-er:30e-6",
                    help="PRESET:VALUE, the map row of part 3 (default: Table 1's e_r; e.g. omega-Tdr:600)")
    a = ap.parse_args()
    preset, value = a.row.split(":")
    print(f"cpu_count {os.cpu_count()}; load {os.getloadavg()[0]:.1f}")
    fits = {}
    for name, st in (("maps' step", MAP_SETTINGS), ("studies' 2e-5 s", study_settings())):
        rows = kernel_rates(st.step_bound)
        A = np.array([[s, c] for _, s, c, _ in rows])
        coef, *_ = np.linalg.lstsq(A, np.array([t for *_, t in rows]), rcond=None)
        fits[name] = rows
        print(f"kernel at the {name}: " + "; ".join(
            f"{w:.0f} rad/s {t * 1e3:.1f} ms/s ({s / 1e3:.1f}k steps, {c / 1e3:.2f}k crossings)"
            for w, s, c, t in rows))
        print(f"  fit: {coef[0] * 1e6:.3f} µs per grid step + {coef[1] * 1e6:.2f} µs per located crossing")
    b_bare, b_int = kernel_floor()
    print(f"kernel floor at 60 rad/s: a bare RK4 loop over the same right-hand side "
          f"{b_bare * 1e6:.3f} µs per step, the integrator {b_int * 1e6:.3f} µs ({b_int / b_bare:.2f}x)")
    per_step, per_run, per_step_py = fmi_costs()
    print(f"FMI: {per_step * 1e6:.1f} µs per communication step (the window's T/160 sample costs "
          f"~1 µs of integration); {per_run * 1e3:.2f} ms for the smallest run (reset, parameters, "
          "state, initialisation, 2 periods)")
    print(f"  the same steps in the Python loop (a second observer): {per_step_py * 1e6:.1f} µs per "
          f"communication step, {per_step_py / per_step:.1f}x the compiled steps' (cosim.fast_steps)")
    acc, n, total, recs, n_runs = row_split(a.points, preset, float(value))
    w = np.array([r["params"]["omega1"] for r in recs])
    T = 2 * np.pi / w
    n_tr = np.array([max(r.get("n_transient", 0), 0) for r in recs])
    n_rec = np.array([max(r.get("n_periods", 0), 0) for r in recs])
    lle = lle_periods(np.array([r.get("lle", math.nan) for r in recs], float), n_rec)
    sim = (n_tr + n_rec + lle) * T
    ws, ts = np.array([r[0] for r in fits["maps' step"]]), np.array([r[3] for r in fits["maps' step"]])
    rate = np.interp(w, ws, ts)  # s per simulated s at each point's speed
    k_runs, k_lle = float(np.sum((n_tr + n_rec) * T * rate)), float(np.sum(lle * T * rate))
    print(f"the up branch of the {a.row} row: {n} points in {total:.2f} s "
          f"({total / n * 1e3:.1f} ms per point, {sim.mean():.2f} s simulated per point, "
          f"{n_runs / n:.2f} FMU runs a point)")
    for k, v in acc.items():
        print(f"  {k:<44s} {v / n * 1e3:6.1f} ms per point ({v / total:.0%})")
    fmu = acc.get("FMU runs (kernel + FMI)", 0.0)
    steps = acc["  the step loops"] - acc["    their start (reset, parameters, init)"]
    print(f"  an FMU run's time outside its FMI step calls (start, the loop, the record): "
          f"{(fmu - steps) / n_runs * 1e3:.2f} ms a run, {(fmu - steps) / total:.0%} of the row")
    rest = fmu - k_runs
    print(f"  estimated from the kernel's rates x simulated time: the kernel in the FMU runs "
          f"{k_runs / n * 1e3:.1f} ms per point ({k_runs / total:.0%}), FMI and harness "
          f"{rest / n * 1e3:.1f} ms "
          f"({rest / total:.0%}); the LLE neighbour's kernel at most {k_lle / n * 1e3:.1f} ms "
          f"({k_lle / total:.0%}; every LLE period counted, though Settings.lle_stop may end it early)")


if __name__ == "__main__":
    main()
