"""SGRBS: the 8-DOF spur gear-rotor-bearing system, its integrator and its FMU build.

The public library API (what the harness may use besides the FMU): ``Parameters`` (Table 1),
``solve`` (one run on the compiled kernel, a ``Solution``), ``period_map`` (the n-period map
for Lyapunov and Floquet analyses) and ``state_scales``. The kernel's names load on first use,
so that ``import gearbox_fmu`` (or its parameters) does not import numba (unless
``NUMBA_CACHE_DIR`` is set: numba's rule for its folders there finds the stale files to drop).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Any

from .cache import drop_stale_kernels
from .parameters import RPM, Parameters

drop_stale_kernels(Path(__file__).resolve().parent, os.environ.get("NUMBA_CACHE_DIR"))

_LAZY = {"H_MAX": "integrate", "grid_step": "integrate", "Solution": "solution", "solve": "solution",
         "PeriodMap": "period", "period_map": "period", "state_scales": "period"}

__all__ = ["RPM", "Parameters", *_LAZY]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
