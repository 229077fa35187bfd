"""The FMU host: one FMI 2.0 co-simulation instance over fmpy's ``FMU2Slave``.

The one place in the harness that instantiates an FMU (the master's components, the SSP probe
and the tests all go through :class:`FMUHost`), and the one place that touches fmpy internals:
the fast path calls the bare ctypes functions fmpy loaded (``FMU2Slave._functions``), without
fmpy's per-call Python wrapper, and checks their statuses itself.

Every call returns the FMI status (0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal); :meth:`FMUHost.check`
turns a status above Warning into a :class:`CosimError` naming the instance, the time and the FMU's
last logged messages. The FMU's messages arrive through this instance's own logger callback (not
``fmpy.logging.addLoggerProxy``, which keeps one process-wide logger: the last one registered,
dangling once that instance is freed); pythonfmu sends them without format arguments.
"""

from __future__ import annotations

import ctypes
import functools
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


class CosimError(RuntimeError):
    """A component failed during a run (FMU status discard/error/fatal, or a source raised);
    ``status`` is the FMI status (2 discard, 3 error, 4 fatal), None where no FMI call failed."""

    def __init__(self, component: str, t: float, message: str, status: int | None = None) -> None:
        super().__init__(f"component {component!r} failed at t={t:.9g} s: {message}")
        self.component, self.t, self.message, self.status = component, t, message, status


@dataclass
class Variable:
    """A variable of a component: an FMU's (from its model description) or a source's."""

    name: str
    causality: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Enumeration" | "Boolean" | "String"
    vr: int = -1
    unit: str = ""
    description: str = ""
    start: Any = None

    def start_value(self) -> Any:
        """The start value as a Python value of the variable's type (None when there is none)."""
        if self.start is None:
            return None
        if self.type == "Real":
            return float(self.start)
        if self.type in ("Integer", "Enumeration"):
            return int(self.start)
        if self.type == "Boolean":
            return str(self.start).lower() in ("true", "1")
        return self.start


def _model_description(path: Path) -> Any:
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=False)
    if md.coSimulation is None:
        raise ValueError(f"FMU {path} has no co-simulation interface")
    if md.fmiVersion != "2.0":
        raise ValueError(f"FMU {path}: FMI {md.fmiVersion} not supported (2.0 only)")
    return md


class FMUHost:
    """One instantiated FMU: ``FMUHost(path, "gearbox")``, ``.start(0.0, {"km": 4e8})``,
    ``.do_step(t, h)``, ``.get(["x1"])``, ``.close()``.

    ``unpacked``: an already extracted folder and its model description (kept at close; shared by
    several instances); otherwise the FMU is extracted here and the folder removed at close.
    ``fmu``: the fmpy ``FMU2Slave``, for FMI calls the host does not wrap (FMU state).
    """

    def __init__(
        self,
        path: str | Path,
        name: str = "fmu",
        logging_on: bool = True,
        unpacked: tuple[str, Any] | None = None,
    ) -> None:
        from fmpy import extract
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        self.path, self.name = Path(path), name
        if not self.path.is_file():
            raise FileNotFoundError(f"FMU of component {name!r} not found: {self.path}")
        try:
            self.md = unpacked[1] if unpacked else _model_description(self.path)
        except ValueError as exc:
            raise ValueError(f"{exc} (component {name!r})") from None
        self.model_name = self.md.modelName
        self.vars: dict[str, Variable] = {
            v.name: Variable(v.name, v.causality, v.type, v.valueReference, v.unit or "",
                             v.description or "", v.start)
            for v in self.md.modelVariables
        }
        self.messages: list[tuple[int, str, str]] = []  # (status, category, message)
        self._owns_dir = unpacked is None
        self.unzipdir = extract(str(self.path)) if unpacked is None else unpacked[0]

        def logger(env, instance, status, category, message):  # noqa: ARG001
            self.messages.append((int(status), (category or b"").decode("utf-8", "replace"),
                                  (message or b"").decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks, self._logger = cb, logger  # alive as long as the instance
        try:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        except BaseException:
            if self._owns_dir:
                shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise
        self._raw = self.fmu._functions  # fmpy internal: the bare ctypes functions (see the module doc)
        self._inst = self.fmu.component
        self._compiled: Any = None
        self._set_plans: dict[tuple[str, ...], tuple] = {}  # (see set)
        self._vr_arrays: dict[tuple[str, ...], ctypes.Array] = {}  # (see _bound)
        self.initialised = False
        self._terminated = self._freed = False

    # ---------------------------------------------------------------- messages, statuses
    def last_message(self) -> str:
        """The FMU's last three logged messages, or a note that it logged nothing."""
        if not self.messages:
            return "(the FMU logged nothing)"
        return "; ".join(f"[{_LABELS[s] if 0 <= s < 6 else '?'}] {m}" for s, _, m in self.messages[-3:])

    def errors(self) -> list[str]:
        """The messages logged with status Error or Fatal."""
        return [m for s, _, m in self.messages if s >= ERROR]

    def check(self, status: int, what: str, t: float) -> None:
        """Raise :class:`CosimError` for a status above Warning."""
        if status > WARNING:
            label = {2: "discard", 3: "error", 4: "fatal"}.get(status, str(status))
            raise CosimError(self.name, t, f"{what} returned fmi2{label.capitalize()}: {self.last_message()}",
                             status)

    # ---------------------------------------------------------------------- values
    def var(self, name: str) -> Variable:
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"FMU {self.name!r} has no variable {name!r}") from None

    def set_value(self, name: str, value: Any) -> int:
        """Set one variable of any type by name; the FMI status."""
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.vr)
        if v.type == "Real":
            return self._raw["fmi2SetReal"](self._inst, vr, 1, (ctypes.c_double * 1)(float(value)))
        if v.type in ("Integer", "Enumeration"):
            return self._raw["fmi2SetInteger"](self._inst, vr, 1, (ctypes.c_int * 1)(int(value)))
        if v.type == "Boolean":
            return self._raw["fmi2SetBoolean"](self._inst, vr, 1, (ctypes.c_int * 1)(bool(value)))
        if v.type == "String":
            text = (ctypes.c_char_p * 1)(str(value).encode("utf-8"))
            return self._raw["fmi2SetString"](self._inst, vr, 1, text)
        raise ValueError(f"{self.name}.{name}: type {v.type} not supported")

    def set(self, t: float = 0.0, **values: Any) -> None:
        """Set variables by name; a status above Warning raises :class:`CosimError` naming the
        variable. The Reals go in one fmi2SetReal call and the Integers in one fmi2SetInteger
        (a point's 58 parameters: 0.2 ms one by one); a batch that fails is set one by one
        again, to name the culprit."""
        names = tuple(values)
        plan = self._set_plans.get(names)
        if plan is None:
            plan = self._set_plans[names] = self._set_plan(names)
        rest = []
        for keys, vr, ctype, fn, conv in plan[:2]:
            n = len(keys)
            if n > 1:
                x = (ctype * n)(*[conv(values[k]) for k in keys])
                if self._raw[fn](self._inst, vr, n, x) <= WARNING:
                    continue
            rest.extend(keys)
        for k in (*rest, *plan[2]):
            val = values[k]
            self.check(self.set_value(k, val), f"setting {k}={val!r}", t)

    def _set_plan(self, names: tuple[str, ...]) -> tuple:
        """For :meth:`set`: the Real and the Integer names with their value references, the rest."""
        reals = [k for k in names if self.var(k).type == "Real"]
        ints = [k for k in names if self.var(k).type in ("Integer", "Enumeration")]
        batched = set(reals) | set(ints)

        def batch(keys: list[str], ctype: Any, fn: str, conv: Callable) -> tuple:
            return tuple(keys), self._vr_array(tuple(keys)), ctype, fn, conv

        return (batch(reals, ctypes.c_double, "fmi2SetReal", float),
                batch(ints, ctypes.c_int, "fmi2SetInteger", int),
                tuple(k for k in names if k not in batched))

    def get(self, names: Sequence[str]) -> list[float]:
        """Real values by name."""
        n = len(names)
        vr = (ctypes.c_uint * n)(*[self.var(k).vr for k in names])
        buf = (ctypes.c_double * n)()
        self.check(self._raw["fmi2GetReal"](self._inst, vr, n, buf), "fmi2GetReal", 0.0)
        return list(buf)

    def get_int(self, name: str) -> int:
        """One Integer (or Boolean) value by name."""
        vr, buf = (ctypes.c_uint * 1)(self.var(name).vr), (ctypes.c_int * 1)()
        fn = "fmi2GetBoolean" if self.var(name).type == "Boolean" else "fmi2GetInteger"
        self.check(self._raw[fn](self._inst, vr, 1, buf), fn, 0.0)
        return int(buf[0])

    # ------------------------------------------------------------------ life cycle
    def setup(self, t0: float) -> int:
        return self._raw["fmi2SetupExperiment"](self._inst, 0, 0.0, t0, 0, 0.0)

    def enter_initialization(self) -> int:
        return self._raw["fmi2EnterInitializationMode"](self._inst)

    def exit_initialization(self) -> int:
        status = self._raw["fmi2ExitInitializationMode"](self._inst)
        self.initialised = self.initialised or status <= WARNING
        return status

    def reset(self) -> int:
        return self._raw["fmi2Reset"](self._inst)

    def do_step(self, t: float, h: float) -> int:
        """fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint=True); the FMI status."""
        return self._raw["fmi2DoStep"](self._inst, t, h, 1)

    def terminate(self) -> int:
        status = self._raw["fmi2Terminate"](self._inst)
        self._terminated = True
        return status

    def start(self, t0: float, values: Mapping[str, Any] | None = None) -> None:
        """(fmi2Reset if started before,) set up at ``t0``, set ``values``, initialise; raises
        :class:`CosimError` on a failed call."""
        if self.initialised:
            self.check(self.reset(), "fmi2Reset", t0)
        self.messages.clear()
        self._terminated = False
        self.check(self.setup(t0), "fmi2SetupExperiment", t0)
        self.set(t0, **(values or {}))
        self.check(self.enter_initialization(), "fmi2EnterInitializationMode", t0)
        self.check(self.exit_initialization(), "fmi2ExitInitializationMode", t0)

    def close(self) -> None:
        """Terminate (when initialised and the FMU allows it now) and free the instance, then
        remove the folder it was extracted to (if extracted here)."""
        if self._freed:
            return
        self._freed = True
        try:
            if self.initialised and not self._terminated:
                self.terminate()
            self.fmu.freeInstance()
        finally:
            if self._owns_dir:
                shutil.rmtree(self.unzipdir, ignore_errors=True)

    # ------------------------------------------------------------------ fast path
    def real_reader(self, names: Sequence[str], address: int) -> Callable[[], int]:
        """fmi2GetReal of ``names`` into the doubles at ``address`` (a NumPy buffer that outlives
        the call): a no-argument call returning the status, allocation-free."""
        return self._bound("fmi2GetReal", names, ctypes.cast(address, ctypes.POINTER(ctypes.c_double)))

    def real_writer(self, names: Sequence[str], address: int) -> Callable[[], int]:
        """fmi2SetReal of ``names`` from the doubles at ``address`` (see :meth:`real_reader`)."""
        return self._bound("fmi2SetReal", names, ctypes.cast(address, ctypes.POINTER(ctypes.c_double)))

    def integer_reader(self, names: Sequence[str]) -> tuple[Callable[[], int], ctypes.Array]:
        """fmi2GetInteger of ``names`` into a buffer of its own: (call, buffer)."""
        buf = (ctypes.c_int * max(1, len(names)))()
        return self._bound("fmi2GetInteger", names, buf), buf

    def stepper(self) -> Callable[[float, float, int], int]:
        """fmi2DoStep bound to this instance: ``step(t, h, 1)`` returns the status."""
        return functools.partial(self._raw["fmi2DoStep"], self._inst)

    def compiled_calls(self) -> tuple[np.ndarray, int]:
        """The addresses of fmi2DoStep, fmi2GetReal and fmi2GetInteger, which compiled code calls
        (:func:`cosim.fast_steps.run_steps`), and the instance's address."""
        if self._compiled is None:
            from .fast_steps import functions

            self._compiled = functions(self._raw), ctypes.cast(self._inst, ctypes.c_void_p).value
        return self._compiled

    def value_references(self, names: Sequence[str]) -> np.ndarray:
        """The value references of ``names`` (uint32)."""
        return np.array([self.var(k).vr for k in names], dtype=np.uint32)

    def _bound(self, fn: str, names: Sequence[str], buf: Any) -> Callable[[], int]:
        vr = self._vr_array(tuple(names))
        return functools.partial(self._raw[fn], self._inst, vr, len(names), buf)  # holds vr, buf

    def _vr_array(self, names: tuple[str, ...]) -> ctypes.Array:
        """The value references of ``names`` as a C array, made once per list of names (every
        run's loop binds its readers anew)."""
        vr = self._vr_arrays.get(names)
        if vr is None:
            refs = [self.var(k).vr for k in names]
            vr = self._vr_arrays[names] = (ctypes.c_uint * max(1, len(names)))(*refs)
        return vr


__all__ = ["CosimError", "FMUHost", "Variable"]
