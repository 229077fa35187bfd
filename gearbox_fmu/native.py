"""The stepper's communication step as a C function: what the FMU's C front end calls per step.

:func:`c_step` compiles (or loads from numba's cache) :func:`_step`, which is
:func:`~gearbox_fmu.runs.advance_outputs` behind a C signature of raw pointers (a numba
``cfunc``), so that a host's ``fmi2DoStep`` needs no Python call while the inputs stay as they
were. It works on :meth:`~gearbox_fmu.stepper.Stepper.native_arrays`: the same compiled
arithmetic on the same arrays as :meth:`~gearbox_fmu.stepper.Stepper.advance`, so the
trajectory is the same bit for bit.
"""

from __future__ import annotations

from numba import carray, types

from .integrate import _NW, _WCOL, OK
from .model import NSTATE
from .runs import advance_outputs

_D = types.CPointer(types.float64)
#: int64 step(f, y_a, p, tq, y_b, w, tab, out, n_p, n_tab, n_out)
SIGNATURE = types.int64(_D, _D, _D, _D, _D, _D, _D, _D, types.int64, types.int64, types.int64)


def _step(f, y_a, p, tq, y_b, w, tab, out, n_p, n_tab, n_out):  # pragma: no cover (compiled)
    """One communication step from f[1] to f[2] (f = [t_a, t, t_b, h], the stepper's clock): the
    anchor (f[0], y_a) moves on, the state at f[2] goes to y_b and the outputs to ``out``; f[1]
    becomes f[2] on success. Returns the status (0: OK)."""
    t_a, status = advance_outputs(f[0], carray(y_a, NSTATE), f[1], f[2], f[3], carray(p, n_p), carray(tq, 8),
                                  carray(y_b, NSTATE), carray(w, (_NW, _WCOL)), carray(tab, (2, n_tab, 4)),
                                  carray(out, n_out))
    f[0] = t_a
    if status == OK:
        f[1] = f[2]
    return status


_compiled = None


def c_step():
    """The compiled C function (a numba ``CFunc``: ``.address``, ``.ctypes``), made on first use."""
    global _compiled
    if _compiled is None:
        from numba import cfunc

        _compiled = cfunc(SIGNATURE, cache=True)(_step)
    return _compiled
