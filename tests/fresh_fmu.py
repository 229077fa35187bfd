"""A fresh process that starts the gearbox FMU once, for the tests of its first start.

``python tests/fresh_fmu.py '<json spec>'`` prints one line ``RESULT <json>``. Spec keys: ``fmu``;
``params``, ``inputs`` (by name), ``step`` and ``n_steps`` for a run; ``names`` (Real outputs
to record each step, ``contact`` recorded too); ``instances`` (default 1); ``announce_only``
(instantiate and setupExperiment only, then report the messages); ``barrier`` and ``parties``
(wait until that many processes have reached the start). The result has the wall time from
the first instantiate to the end of the run, numba's cache hits and misses over the library's
kernels (a miss is a compile), the folder the library was imported from and the FMI log.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path


def _wait(barrier: Path, parties: int) -> None:
    barrier.mkdir(parents=True, exist_ok=True)
    (barrier / str(os.getpid())).touch()
    deadline = time.monotonic() + 120
    while len(list(barrier.iterdir())) < parties:
        if time.monotonic() > deadline:
            raise TimeoutError("the other processes did not start")
        time.sleep(0.001)


def _numba_stats() -> dict:
    """numba's cache hits and misses over the library's kernels (those of the FMU's copy)."""
    return sys.modules["gearbox_fmu.precompile"].cache_stats()


def main() -> None:
    spec = json.loads(sys.argv[1])
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from fmu_host import OK, Host

    if spec.get("barrier"):
        _wait(Path(spec["barrier"]), int(spec["parties"]))
    t0 = time.perf_counter()
    hosts = [Host(Path(spec["fmu"]), name=f"gearbox{i}") for i in range(int(spec.get("instances", 1)))]
    result: dict = {}
    if spec.get("announce_only"):
        for host in hosts:
            host.fmu.setupExperiment(startTime=0.0)
    else:
        host = hosts[0].init(**spec.get("params", {}))
        rows, contact = [], []
        for _ in range(int(spec["n_steps"])):
            status = host.step(spec["step"], **spec.get("inputs", {}))
            if status != OK:
                raise RuntimeError(f"doStep status {status}: {host.messages}")
            rows.append(host.get(spec["names"]).tolist())
            contact.append(host.get_int("contact"))
        result.update(seconds=time.perf_counter() - t0, rows=rows, contact=contact, **_numba_stats(),
                      lib=str(Path(sys.modules["gearbox_fmu"].__file__).parent))
    result["messages"] = [m for h in hosts for m in h.messages]
    print("RESULT " + json.dumps(result), flush=True)
    os._exit(0)  # no fmi2FreeInstance: the process ends here (pythonfmu's heap note in conftest)


if __name__ == "__main__":
    main()
