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
from collections.abc import Sequence
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

#: which call failed (the second value :func:`run_steps` returns)
DO_STEP, GET_REAL, GET_INTEGER = 0, 1, 2


@intrinsic
def _do_step(typingctx, fn, inst, t, H, flag):
    """fmi2DoStep at address ``fn``: (c, t, H, noSetFMUStatePriorToCurrentPoint) -> status."""
    def codegen(context, builder, sig, args):
        i64, i32 = ir.IntType(64), ir.IntType(32)
        fnty = ir.FunctionType(i32, [i64, ir.DoubleType(), ir.DoubleType(), i32])
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), args[1:])

    return types.int32(types.uint64, types.uint64, types.float64, types.float64, types.int32), codegen


@intrinsic
def _get(typingctx, fn, inst, vr, nvr, value):
    """fmi2GetReal or fmi2GetInteger at address ``fn``: (c, vr, nvr, value) -> status."""
    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(ir.IntType(32), [i64, i64, i64, i64])
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), args[1:])

    return types.int32(types.uint64, types.uint64, types.uint64, types.uint64, types.uint64), codegen


def functions(raw: dict[str, Any]) -> np.ndarray:
    """The addresses of fmi2DoStep, fmi2GetReal and fmi2GetInteger among an FMU's bare ctypes
    functions ``raw`` (uint64)."""
    return np.array([ctypes.cast(raw[n], ctypes.c_void_p).value
                     for n in ("fmi2DoStep", "fmi2GetReal", "fmi2GetInteger")], dtype=np.uint64)


@njit(cache=True)
def _run(fns, inst, times, Hs, k0, vr, nvr, z_out, vri, ni, nbuf, Z, z_int, idx, data):
    step, get_real, get_int = fns[0], fns[1], fns[2]
    for k in range(k0, len(Hs)):
        st = _do_step(step, inst, times[k], Hs[k], np.int32(1))
        if st > 1:
            return k, DO_STEP, st
        if nvr:
            st = _get(get_real, inst, vr, nvr, z_out)
            if st > 1:
                return k, GET_REAL, st
        if ni:
            st = _get(get_int, inst, vri, ni, np.uint64(nbuf.ctypes.data))
            if st > 1:
                return k, GET_INTEGER, st
            for j in range(len(nbuf)):
                Z[z_int + j] = nbuf[j]
        row = data[k + 1]
        for j in range(len(idx)):
            row[j] = Z[idx[j]]
    return len(Hs), -1, 0


def run_steps(fns: np.ndarray, inst: int, times: np.ndarray, Hs: np.ndarray, k0: int, vr: np.ndarray,
              z_out: int, vri: np.ndarray, Z: np.ndarray, z_int: int, idx: np.ndarray,
              data: np.ndarray) -> tuple[int, int, int]:
    """Steps k0 .. len(Hs) − 1: fmi2DoStep(times[k], Hs[k]); fmi2GetReal of the value
    references ``vr`` (uint32) into the doubles at address ``z_out`` (in ``Z``); fmi2GetInteger of
    ``vri``, copied to Z[z_int:]; then the record's row data[k + 1] = Z[idx]. ``fns``:
    :func:`functions` of the FMU, ``inst`` its instance's address.

    Returns (k, call, status): the step and the call (:data:`DO_STEP`, :data:`GET_REAL`,
    :data:`GET_INTEGER`) that returned a status above Warning, or (len(Hs), −1, 0).
    """
    if vr.dtype != np.uint32 or vri.dtype != np.uint32:
        raise TypeError("value references must be uint32")
    nbuf = np.zeros(max(1, len(vri)), np.int32)
    u = np.uint64
    k, call, st = _run(fns, u(inst), times, Hs, k0, u(vr.ctypes.data), u(len(vr)), u(z_out),
                       u(vri.ctypes.data), u(len(vri)), nbuf, Z, z_int, idx, data)
    return int(k), int(call), int(st)


def compiled_rest(n: int, steppers: list, observers: Sequence[Any], moving: bool,
                  keep_P: bool) -> tuple[Any, Any] | None:
    """(the FMU's slot, the recorder) when steps 1 .. n − 1 of a :class:`cosim.algorithm.Loop`
    run can go through :func:`run_steps`: one FMU steps, its inputs are set once (or it has
    none), no tabled value moves, nothing extrapolates (``moving``, ``keep_P``: the loop's) and
    the one observer is the recorder (the loop is told so by its caller)."""
    if n < 2 or len(steppers) != 1 or len(observers) != 1 or keep_P or moving:
        return None
    s = steppers[0]
    if not s.fmu or (s.ins and not s.static_in):
        return None
    return s, observers[0]


def run_rest(s: Any, rec: Any, times: np.ndarray, Hs: np.ndarray, Z: np.ndarray) -> None:
    """Steps 1 .. len(Hs) − 1 of the FMU's slot ``s`` (its outputs into its segments of the loop's
    ``Z``) into the recorder's rows; a call's status above Warning raises as the Python loop's
    check does."""
    host = s.comp.host
    fns, inst = host.compiled_calls()
    idx, data = rec.target()
    z_out = Z.ctypes.data + 8 * s.y.start  # (the outputs' segment, as the slot's real reader)
    k, call, st = run_steps(fns, inst, times, Hs, 1, host.value_references(s.outs), z_out,
                            host.value_references(s.ints), Z, s.n.start, idx, data)
    if call < 0:
        return
    t = float(times[k])
    if call == DO_STEP:
        host.check(st, f"fmi2DoStep(t={t:.9g} s, H={float(Hs[k]):.9g} s)", t)
    host.check(st, "fmi2GetReal" if call == GET_REAL else "fmi2GetInteger", float(times[k + 1]))


__all__ = ["DO_STEP", "GET_INTEGER", "GET_REAL", "compiled_rest", "functions", "run_rest", "run_steps"]
