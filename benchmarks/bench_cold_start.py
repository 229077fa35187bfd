"""First fmi2Instantiate → first fmi2DoStep of the gearbox FMU in a fresh process.

``python benchmarks/bench_cold_start.py [--fmu build/GearRotorBearing.fmu] [--repeat 3] [--no-jit]``

Each run is a new Python process that unzips the FMU with fmpy (untimed) and times
instantiate, setupExperiment, enter/exit initialization mode and one 1 ms doStep, as a host on a
colleague's machine would see them. Cases:

- ``cold``: an empty cache folder (``GEARBOX_FMU_CACHE`` a new folder; ``NUMBA_CACHE_DIR``
  unset, so numba uses the ``__pycache__`` folders of the FMU's lasting copy);
- ``warm``: the cache folder the first cold run filled;
- ``jit`` (baseline, once): cold, the same FMU with its compiled kernels removed, i.e. numba
  compiling them (what every first start cost before the kernels were shipped).

Prints each case's median, min and max wall time, the kernels numba compiled (its cache
misses), the median CPU time of the process over the same span (less sensitive to a loaded
machine than the wall time), the ratios and whether the cold start meets the 3 s goal.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_S = 3.0

CHILD = r"""
import json, os, sys, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
t0, c0 = time.perf_counter(), time.process_time()
slave.instantiate(loggingOn=False)
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(0.0, 1e-3)
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
misses = sys.modules["gearbox_fmu.precompile"].cache_stats()["misses"]  # the FMU's library copy
print("RESULT " + json.dumps({"seconds": seconds, "cpu": cpu, "misses": misses,
                              "lib": sys.modules["gearbox_fmu"].__file__}), flush=True)
os._exit(0)  # no fmi2FreeInstance: the process ends here
"""


def run_once(fmu: Path, cache: Path, workdir: Path) -> dict:
    """One fresh process; its RESULT line."""
    env = dict(os.environ, GEARBOX_FMU_CACHE=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", CHILD, str(fmu)], env=env, cwd=workdir,
                         capture_output=True, text=True, timeout=1800)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if out.returncode != 0 or not lines:
        raise SystemExit(f"child failed ({out.returncode}):\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def without_kernels(fmu: Path, dest: Path) -> Path:
    """A copy of ``fmu`` without the numba files in its resources."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if "/__pycache__/" not in item.filename:
                zout.writestr(item, zin.read(item.filename))
    return dest


def summary(label: str, runs: list[dict]) -> float:
    s = [r["seconds"] for r in runs]
    med = statistics.median(s)
    cpu = statistics.median(r["cpu"] for r in runs)
    print(f"{label:5s} {med:9.2f} {min(s):8.2f} {max(s):8.2f} {cpu:8.2f} {len(s):5d}   "
          f"{', '.join(str(r['misses']) for r in runs)}")
    return med


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, default=ROOT / "build" / "GearRotorBearing.fmu")
    ap.add_argument("--repeat", type=int, default=3, help="cold and warm runs each (default 3)")
    ap.add_argument("--no-jit", action="store_true", help="skip the JIT baseline (a minute or more)")
    args = ap.parse_args(argv)
    if not args.fmu.is_file():
        raise SystemExit(f"{args.fmu} missing: run `make fmu` first")
    with tempfile.TemporaryDirectory(prefix="bench_cold_start_") as tmp:
        tmp = Path(tmp)
        cold, warm = [], []
        for i in range(args.repeat):
            print(f"cold run {i + 1}/{args.repeat} ...", file=sys.stderr, flush=True)
            cold.append(run_once(args.fmu, tmp / f"cache{i}", tmp))
        for i in range(args.repeat):
            print(f"warm run {i + 1}/{args.repeat} ...", file=sys.stderr, flush=True)
            warm.append(run_once(args.fmu, tmp / "cache0", tmp))
        jit = []
        if not args.no_jit:
            print("jit baseline (numba compiles) ...", file=sys.stderr, flush=True)
            jit.append(run_once(without_kernels(args.fmu, tmp / "nokernels.fmu"), tmp / "cache-jit", tmp))
        print(f"\nfirst instantiate -> first doStep, fresh process ({args.fmu.name}); load: "
              f"{os.getloadavg()[0]:.1f} (1-min average, {os.cpu_count()} cores)")
        print("case  median_s    min_s    max_s    cpu_s  runs   kernels compiled per run")
        c = summary("cold", cold)
        w = summary("warm", warm)
        print(f"cold / warm: {c / w:.2f}")
        if jit:
            j = summary("jit", jit)
            print(f"jit / cold: {j / c:.1f}x faster first start with the shipped kernels")
        print(f"goal cold <= {GOAL_S:.0f} s: {'met' if c <= GOAL_S else 'NOT met'} ({c:.2f} s)")


if __name__ == "__main__":
    main()
