"""A run's communication steps in compiled code, for a master with nothing to do between them.

When one FMU is the only component that steps, its inputs keep their values (constant sources,
set once) and the observers only record, the master's work at a communication point is three
FMI calls (``fmi2DoStep``, ``fmi2GetReal``, ``fmi2GetInteger``) and a copy into the record.
:func:`run_steps` makes those calls from a numba loop through the FMU's own function pointers,
in the order and with the arguments of :meth:`cosim.algorithm.Loop.run`, so the FMU sees the
same calls and the record holds the same numbers; only the Python between them is gone.

The pointers are called as C functions whose pointer arguments are passed as integers (the
x86-64 and AArch64 calling conventions pass both in the same registers).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
from numba import njit, types

#: fmi2DoStep(c, t, H, noSetFMUStatePriorToCurrentPoint)
_STEP = types.int32(types.uintp, types.float64, types.float64, types.int32)
#: fmi2GetReal / fmi2GetInteger(c, vr, nvr, value)
_GET = types.int32(types.uintp, types.uintp, types.uintp, types.uintp)

#: which call failed (the second value :func:`run_steps` returns)
DO_STEP, GET_REAL, GET_INTEGER = 0, 1, 2


class Function(types.WrapperAddressProtocol):
    """A C function at ``address`` with the numba signature ``sig`` (callable from numba code)."""

    def __init__(self, address: int, sig: Any) -> None:
        self.address, self.sig = int(address), sig

    def __wrapper_address__(self) -> int:
        return self.address

    def signature(self) -> Any:
        return self.sig


def functions(raw: dict[str, Any]) -> tuple[Function, Function, Function]:
    """fmi2DoStep, fmi2GetReal and fmi2GetInteger of an FMU's bare ctypes functions ``raw``."""
    def at(name: str) -> int:
        return ctypes.cast(raw[name], ctypes.c_void_p).value

    return (Function(at("fmi2DoStep"), _STEP), Function(at("fmi2GetReal"), _GET),
            Function(at("fmi2GetInteger"), _GET))


@njit(cache=True)
def _run(step, get_real, get_int, inst, times, Hs, k0, vr, nvr, z_out, vri, ni, nbuf, Z, z_int, idx,
         data):
    for k in range(k0, len(Hs)):
        st = step(inst, times[k], Hs[k], np.int32(1))
        if st > 1:
            return k, DO_STEP, st
        if nvr:
            st = get_real(inst, vr, nvr, z_out)
            if st > 1:
                return k, GET_REAL, st
        if ni:
            st = get_int(inst, vri, ni, nbuf.ctypes.data)
            if st > 1:
                return k, GET_INTEGER, st
            for j in range(len(nbuf)):
                Z[z_int + j] = nbuf[j]
        row = data[k + 1]
        for j in range(len(idx)):
            row[j] = Z[idx[j]]
    return len(Hs), -1, 0


def run_steps(fns: tuple[Function, Function, Function], inst: int, times: np.ndarray, Hs: np.ndarray,
              k0: int, vr: np.ndarray, z_out: int, vri: np.ndarray, Z: np.ndarray, z_int: int,
              idx: np.ndarray, data: np.ndarray) -> tuple[int, int, int]:
    """Steps k0 .. len(Hs) − 1: fmi2DoStep(times[k], Hs[k]); fmi2GetReal of the value
    references ``vr`` into the doubles at address ``z_out`` (in ``Z``); fmi2GetInteger of ``vri``,
    copied to Z[z_int:]; then the record's row data[k + 1] = Z[idx].

    Returns (k, call, status): the step and the call (:data:`DO_STEP`, :data:`GET_REAL`,
    :data:`GET_INTEGER`) that returned a status above Warning, or (len(Hs), −1, 0).
    """
    vr = np.ascontiguousarray(vr, np.uint32)
    vri = np.ascontiguousarray(vri, np.uint32)
    nbuf = np.zeros(max(1, len(vri)), np.int32)
    step, get_real, get_int = fns
    u = np.uintp
    k, call, st = _run(step, get_real, get_int, u(inst), times, Hs, k0, u(vr.ctypes.data), u(len(vr)),
                       u(z_out), u(vri.ctypes.data), u(len(vri)), nbuf, Z, z_int, idx, data)
    return int(k), int(call), int(st)


__all__ = ["DO_STEP", "GET_INTEGER", "GET_REAL", "Function", "functions", "run_steps"]
