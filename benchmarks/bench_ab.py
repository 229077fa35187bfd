"""Benchmark: the working tree against an earlier revision, map rows run at the same moment.

This host's speed drifts by 40-70 % within an hour, so two runs one after the other do not
compare. Here the revision and the working tree each run one map row (up branch, ``--points``
speeds of the preset's ω axis at one value of its second axis) in their own process, both at
once, one per core: whatever the host does at that moment slows both alike. Printed per row:
the worker time per point of each and old / new; then the mean ratio. The revision runs from a
temporary ``git worktree`` with its own gearbox FMU built there (its source FMUs copied from
``build/``); every process imports the packages of its own tree.

    .venv/bin/python benchmarks/bench_ab.py [--rev HEAD~1] [--rows omega-Tdr:600 omega-er:30e-6]
        [--points 200] [--repeat 1]

It also says whether both trees gave the same records (classes, Poincaré points, end states):
a change meant to be bit-identical should give "same records" on every row.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: fields of a record that are timings or paths, not results
UNTIMED = {"wall", "t_start", "worker", "library"}


def run_row(preset: str, value: float, n: int) -> dict:
    """The up branch of one row in this process (the tree this process imports): ms a point of
    worker time and a digest of the records."""
    import dataclasses

    import numpy as np

    from cosim.maps import PRESETS
    from cosim.sweep_tasks import run_task

    full = PRESETS[preset]()
    x, yname = full.names

    def up_tasks(k: int) -> list:
        spec = dataclasses.replace(full, axes={x: full.axes[x][:k], yname: (value,)})
        return [t for t in spec.tasks(set()) if t.labels[0] == "up"]

    run_task(up_tasks(2)[0], lambda r: None)  # imports, the FMU's first start
    recs: list = []
    c0 = time.process_time()
    for t in up_tasks(n):
        run_task(t, recs.append)
    cpu = time.process_time() - c0
    h = hashlib.sha1()
    for r in recs:
        for k in sorted(r):
            v = r[k]
            if k in UNTIMED:
                continue
            if isinstance(v, np.ndarray):
                h.update(np.ascontiguousarray(v).tobytes())
            elif isinstance(v, int | float | str):
                h.update(repr(v).encode())
    return {"ms": 1e3 * cpu / len(recs), "points": len(recs), "digest": h.hexdigest()}


def _worktree(rev: str, where: Path) -> Path:
    """A worktree of ``rev`` under ``where`` with its gearbox FMU built and the source FMUs copied."""
    tree = where / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev], check=True,
                   capture_output=True)
    (tree / "build").mkdir(exist_ok=True)
    for f in (ROOT / "build").glob("*.fmu"):
        if f.name != "GearRotorBearing.fmu":
            shutil.copy2(f, tree / "build" / f.name)
    print(f"building the gearbox FMU of {rev} (about a minute) ...", flush=True)
    subprocess.run([sys.executable, "-m", "fmu_src", "build", "--dest", "build"], cwd=tree, check=True,
                   capture_output=True, env={**os.environ, "PYTHONPATH": str(tree)})
    return tree


def _start(tree: Path, preset: str, value: float, n: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--_row", preset, repr(value), str(n)],
        cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}, stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"a row run failed (exit {proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rev", default="HEAD~1", help="the revision to compare with (git)")
    ap.add_argument("--rows", nargs="+", default=["omega-Tdr:600", "omega-er:30e-6"],
                    help="PRESET:VALUE (the second axis's value, SI)")
    ap.add_argument("--points", type=int, default=200, help="speeds of the row (from the first)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each row (each pair at once)")
    ap.add_argument("--_row", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._row:
        print(json.dumps(run_row(a._row[0], float(a._row[1]), int(a._row[2]))))
        return
    from cosim.maps import PRESETS

    rows = []
    for r in a.rows:
        preset, sep, v = r.partition(":")
        if not sep or preset not in PRESETS:
            raise SystemExit(f"--rows {r!r}: PRESET:VALUE with PRESET one of {', '.join(sorted(PRESETS))}")
        try:
            rows.append((preset, float(v)))
        except ValueError:
            raise SystemExit(f"--rows {r!r}: the value must be a number (SI)") from None
    if not 2 <= a.points <= 200 or a.repeat < 1:
        raise SystemExit("--points must be in [2, 200] and --repeat >= 1")
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", a.rev + "^{commit}"],
                      capture_output=True).returncode != 0:
        raise SystemExit(f"--rev {a.rev!r} is not a revision of this repository")
    with tempfile.TemporaryDirectory(prefix="bench-ab-") as tmp:
        old = _worktree(a.rev, Path(tmp))
        try:
            print(f"{'row':24s} {'old ms/pt':>10s} {'new ms/pt':>10s} {'old/new':>8s}  records")
            ratios = []
            for preset, v in rows:
                for _ in range(a.repeat):
                    po, pn = _start(old, preset, v, a.points), _start(ROOT, preset, v, a.points)
                    ro, rn = _result(po), _result(pn)
                    ratios.append(ro["ms"] / rn["ms"])
                    same = "same records" if ro["digest"] == rn["digest"] else "records differ"
                    print(f"{preset + ' ' + format(v, 'g'):24s} {ro['ms']:10.2f} {rn['ms']:10.2f} "
                          f"{ratios[-1]:8.3f}  {same}", flush=True)
            print(f"mean old/new over {len(ratios)} row runs: {sum(ratios) / len(ratios):.3f} "
                  f"(from {min(ratios):.3f} to {max(ratios):.3f}) "
                  f"(worker CPU time a point, {a.points} points a row, {a.rev} against the working tree, "
                  f"both at once on {os.cpu_count()} cores)")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           capture_output=True)


if __name__ == "__main__":
    main()
