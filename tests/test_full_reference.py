"""The full reproduction against its committed claim table (slow: about 15 min on 2 cores).

``tests/data/claims_full.json`` is the committed full run's ``claims.json``
(``gearbox-cosim reproduce --out results-full``); ``test_claims.py`` pins the quick run's
operating-point verdicts in the default suite.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return a == pytest.approx(b, rel=1e-3, abs=1e-12)
    return a == b


@pytest.mark.slow
def test_full_run_gives_the_committed_verdicts_and_values(fmu_path, tmp_path):
    ref = json.loads((ROOT / "tests" / "data" / "claims_full.json").read_text(encoding="utf-8"))
    out = tmp_path / "full"
    run = subprocess.run([sys.executable, "-m", "cosim.reproduce", "--out", str(out), "--fmu", str(fmu_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=3600)
    assert run.returncode == 0, run.stderr[-3000:]
    got = json.loads((out / "claims.json").read_text(encoding="utf-8"))
    assert got["choices"] == ref["choices"]
    want = {c["id"]: c for c in ref["claims"]}
    have = {c["id"]: c for c in got["claims"]}
    assert set(have) == set(want)
    verdicts = {k: (want[k]["verdict"], have[k]["verdict"]) for k in want
                if have[k]["verdict"] != want[k]["verdict"]}
    assert not verdicts, f"verdicts changed (reference -> now): {verdicts}"
    values = {k: (want[k]["values"], have[k]["values"]) for k in want
              if set(want[k]["values"]) != set(have[k]["values"])
              or not all(same(have[k]["values"][v], x) for v, x in want[k]["values"].items())}
    assert not values, f"measured values changed: {values}"
