"""Co-simulation accuracy against the continuous library solution, and the master's cost per step.

    .venv/bin/python benchmarks/bench_cosim_accuracy.py [--quick]

1. Relative error of the Poincaré points (cosim.accuracy: gearbox FMU + two HarmonicTorque sources vs
   gearbox_fmu.integrate.solve with eq. 7 inside) against the communication step H = T/N at 500 and
   5000 r/min, zero-order hold of the latest value ("hold") and of the midpoint estimate
   ("midpoint"), with the observed order between successive steps.
2. Per-step cost of our master beyond the FMU's own calls (fmi2DoStep, fmi2Get/SetReal), for a
   time-only source system, a generator feedback loop and all outputs recorded; and the per-step
   wall time of fmpy.ssp.simulate_ssp against our master on the same .ssp (same order), measured here.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.accuracy import GEARBOX_FMU, accuracy_table, format_table  # noqa: E402
from cosim.master import Master  # noqa: E402
from cosim.sources import RPM, GeneratorLoad, HarmonicTorque  # noqa: E402
from cosim.torques import connect_torque  # noqa: E402


def overhead(n_steps: int) -> None:
    w1 = 500 * RPM
    cases = []

    def harmonic(record_all: bool):
        m = Master(step=1e-4)
        m.add_fmu("gearbox", GEARBOX_FMU, params={"omega1": w1})
        m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=300.0, omega=w1))
        m.add_source("load", HarmonicTorque(Tm=400.0, Tr=300.0, omega=w1))
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        connect_torque(m, "load.T", "gearbox.Tg", whole=False)
        if not record_all:
            m.record("gearbox", ["delta", "Fm"])
        return m

    def generator():
        m = Master(step=1e-4)
        m.add_fmu("gearbox", GEARBOX_FMU, params={"omega1": w1, "Tdr": 0.0, "Tgr": 0.0})
        m.add_source("drive", HarmonicTorque(Tm=400.0, Tr=0.0, omega=w1))
        m.add_source("gen", GeneratorLoad(law=2, omega2=w1, omega_sync=w1))
        connect_torque(m, "drive.T", "gearbox.Td", whole=False)
        connect_torque(m, "gen.Tg", "gearbox.Tg", whole=False)
        m.connect("gearbox.omega_g", "gen.omega_g")
        m.record("gearbox", ["delta", "Fm", "omega_g"])
        return m

    cases = [
        ("2 harmonic sources (tabled), record delta, Fm", lambda: harmonic(False)),
        ("2 harmonic sources (tabled), record all 24", lambda: harmonic(True)),
        ("harmonic drive + slip generator (per step), record 3", generator),
    ]
    print(f"\nper-step cost, {n_steps} steps of 1e-4 s at 500 r/min (Gauss-Seidel, midpoint):")
    print(f"{'case':<55} {'doStep µs':>10} {'FMU get/set µs':>15} {'master µs':>10} {'master/doStep':>14}")
    for name, make in cases:
        with make() as m:
            m.run(0.01, progress=False)  # warm-up (JIT cache, first calls)
            runs = []
            for _ in range(3):  # the least disturbed of three (shared machine)
                m.run(n_steps * 1e-4, progress=False)
                runs.append(dict(m.last_loop_stats))
            s = min(runs, key=lambda r: r["master_us_per_step"])
        print(
            f"{name:<55} {s['fmu_doStep_us_per_step']:10.1f} {s['fmu_io_us_per_step']:15.1f} "
            f"{s['master_us_per_step']:10.1f} {s['master_us_per_step'] / s['fmu_doStep_us_per_step']:14.2f}"
        )


def versus_fmpy(n_steps: int) -> None:
    import subprocess

    from cosim.ssp import run_fmpy, run_master, wind_gearbox_generator_ssp

    tmp = Path(tempfile.mkdtemp(prefix="bench_ssp_"))
    try:
        # in a subprocess: after running a pythonfmu FMU, this process's `pythonfmu` is the FMU's copy
        subprocess.run(
            [sys.executable, "-m", "cosim.build_sources", "--dest", str(tmp)], check=True, cwd=ROOT
        )
        shutil.copy(GEARBOX_FMU, tmp / "GearRotorBearing.fmu")
        ssp = wind_gearbox_generator_ssp(tmp / "system.ssp", tmp)
        t_stop = n_steps * 1e-4
        run_master(ssp, 0.01, 1e-4)  # warm-up
        t0 = time.perf_counter()
        run_master(ssp, t_stop, 1e-4, order="jacobi", inputs="hold", initial_inputs="zero")
        ours = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_fmpy(ssp, t_stop, 1e-4)
        theirs = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"\nwind → gearbox → generator .ssp, {n_steps} steps (Jacobi, hold; all outputs recorded, "
        f"includes loading and instantiating the 3 FMUs):"
    )
    print(f"  our master   {ours:7.2f} s  ({ours / n_steps * 1e6:7.1f} µs/step)")
    print(
        f"  fmpy.ssp     {theirs:7.2f} s  ({theirs / n_steps * 1e6:7.1f} µs/step)   ratio fmpy/ours "
        f"{theirs / ours:5.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    ns = (120, 240, 600, 1200) if args.quick else (120, 240, 600, 1200, 2400, 4800)
    rows = accuracy_table(rpms=(500, 5000), n_per_T=ns, modes=("hold", "midpoint"))
    print(
        "Poincaré-point relative error vs the continuous library solution "
        "(500 r/min: window 4T..8T = 0.48..0.96 s; 5000 r/min: 0.048..0.096 s):"
    )
    print(format_table(rows))
    ok = [r for r in rows if r.rpm == 500 and r.inputs == "midpoint" and r.error < 1e-3]
    if ok:
        best = max(ok, key=lambda r: r.H)
        print(
            f"\nlargest step keeping the 500 r/min error below 1e-3 (midpoint): H = T/{best.n_per_T} = "
            f"{best.H:.3g} s (error {best.error:.2e}); master default step 1e-4 s"
        )
    hold = [r for r in rows if r.rpm == 500 and r.inputs == "hold"]
    mid = [r for r in rows if r.rpm == 500 and r.inputs == "midpoint"]
    for a, b in zip(hold, mid, strict=True):
        if a.n_per_T == 1200:
            print(f"at H = 1e-4 s: hold error / midpoint error = {a.error / b.error:.1f}")
    n = 5000 if args.quick else 20000
    overhead(n)
    versus_fmpy(n // 4)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
