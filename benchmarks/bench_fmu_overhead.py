"""FMU overhead per doStep: the gearbox FMU against a do-nothing pythonfmu FMU of the same interface.

Both FMUs are driven as a co-simulation master drives them: per communication step,
setReal of the held torques Td, Tg, doStep, getReal of the 23 Real outputs and getInteger of the
contact flag. The gearbox uses a communication step (1e-9 s) far below its internal grid
step, so no grid step is taken: what remains is the glue, the session, the stepper and the
dense-output sub-step (one RK4 step from the anchor) that every output needs.
The glue runs the host's ``gearbox_fmu`` when the host has imported it (this script does,
for the build), so the working tree's library is what is measured.
Issue 2 asks the ratio gearbox / do-nothing to stay at or below 1.3. That is the worst case, a
drive torque that changes at every step (each step goes through Python). A second pair of runs
sets the torques to the values they have: then the gearbox's C front end steps natively
(fmu_src/fmi2_frontend.c, gearbox_fmu/native.py) and its figure is printed beside the same
do-nothing FMU's.

Usage: python benchmarks/bench_fmu_overhead.py [--steps N]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import textwrap
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

import cosim  # noqa: F401  (its one documented preload, before any pythonfmu FMU)
from fmu_src.build import ROOT, build_fmu

GEARBOX = ROOT / "build" / "GearRotorBearing.fmu"

NULL_SCRIPT = textwrap.dedent('''
    """A pythonfmu FMU with the gearbox's interface that does nothing in do_step."""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

    INPUTS = {inputs!r}
    OUTPUTS = {outputs!r}


    class NullGearboxBench(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            for name in INPUTS:
                setattr(self, name, 0.0)
                self.register_variable(Real(name, causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous))
            for name in OUTPUTS:
                setattr(self, name, 0.0)
                self.register_variable(Real(name, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous))
            self.contact = 0
            self.register_variable(Integer("contact", causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete))

        def do_step(self, current_time, step_size):
            return True
''')


def build_null(folder: Path, inputs: list[str], real_outputs: list[str]) -> Path:
    script = folder / "NullGearboxBench.py"
    script.write_text(NULL_SCRIPT.format(inputs=inputs, outputs=real_outputs))
    return build_fmu(script, folder / "NullGearboxBench.fmu", state=False)


class Driven:
    """An instantiated FMU and the master's per-step calls on it."""

    def __init__(self, path: Path, dt: float) -> None:
        md = read_model_description(path)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.ins = [vr["Td"], vr["Tg"]]
        outs = [v for v in md.modelVariables if v.causality == "output"]
        self.reals = [v.valueReference for v in outs if v.type == "Real"]
        self.ints = [v.valueReference for v in outs if v.type == "Integer"]
        self.unzip = extract(path)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t, self.dt = 0.0, dt

    def run(self, n: int, changing: bool = True) -> float:
        """Wall time [s] of n master steps (``changing``: the drive torque alternates)."""
        fmu, ins, reals, ints, dt = self.fmu, self.ins, self.reals, self.ints, self.dt
        flip = 1 if changing else 0
        t = self.t
        t0 = time.perf_counter()
        for i in range(n):
            fmu.setReal(ins, [400.0 + (i & flip), 400.0])  # a changing input (worst case), or the same
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            fmu.getReal(reals)
            fmu.getInteger(ints)
            t += dt
        wall = time.perf_counter() - t0
        self.t = t
        return wall

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


def time_pair(paths: list[Path], n: int, rounds: int, dt: float, changing: bool = True) -> list[float]:
    """Best µs per step of each FMU over ``rounds`` alternating runs of n steps (load drifts cancel)."""
    driven = [Driven(p, dt) for p in paths]
    try:
        for d in driven:
            d.run(min(n, 1000), changing)  # warm up (compiles / loads the kernels)
        best = [float("inf")] * len(driven)
        for _ in range(rounds):
            for i, d in enumerate(driven):
                best[i] = min(best[i], d.run(n, changing))
    finally:
        for d in driven:
            d.close()
    return [b / n * 1e6 for b in best]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="doSteps per timed run (default 2000)")
    ap.add_argument("--rounds", type=int, default=15, help="alternating timed runs per FMU (default 15)")
    ap.add_argument("--dt", type=float, default=1e-9, help="communication step [s] (default 1e-9)")
    args = ap.parse_args()
    if not GEARBOX.exists():
        raise SystemExit(f"{GEARBOX} missing: run `python -m fmu_src build` first")
    md = read_model_description(GEARBOX)
    real_outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        null = build_null(Path(tmp), inputs, real_outputs)
        import gearbox_fmu

        print(f"library: {Path(gearbox_fmu.__file__).parent}")
        print(f"interface: {len(inputs)} Real inputs (Td, Tg set per step), {len(real_outputs)} Real + "
              f"1 Integer outputs; "
              f"{args.steps} doSteps of {args.dt:g} s per run, best of {args.rounds} alternating runs")
        us_null, us_gear = time_pair([null, GEARBOX], args.steps, args.rounds, args.dt)
        same_null, same_gear = time_pair([null, GEARBOX], args.steps, args.rounds, args.dt, changing=False)
    print("a drive torque that changes at every step:")
    print(f"  do-nothing pythonfmu FMU : {us_null:8.2f} us per step")
    print(f"  GearRotorBearing.fmu     : {us_gear:8.2f} us per step")
    ratio = us_gear / us_null
    print(f"  ratio gearbox / do-nothing: {ratio:.2f} (goal <= 1.3: {'met' if ratio <= 1.3 else 'NOT met'})")
    print("the torques set to the values they have (the gearbox steps natively):")
    print(f"  do-nothing pythonfmu FMU : {same_null:8.2f} us per step")
    print(f"  GearRotorBearing.fmu     : {same_gear:8.2f} us per step")
    print(f"  ratio gearbox / do-nothing: {same_gear / same_null:.2f}")


if __name__ == "__main__":
    main()
