"""Fixed-step co-simulation master over fmpy's FMU2Slave and in-process sources.

Every component steps from ``t_k`` to ``t_k + H`` holding its inputs (zero-order hold; the
gearbox FMU has no input derivatives). ``order="gauss-seidel"`` (default): components step in
topological order of the connection graph (feedback loops broken in declared order), so a
component reads what its upstream components already produced at ``t_{k+1}``;
``order="jacobi"``: every input comes from the outputs at ``t_k``.

Inputs held over a step, ``inputs=``:

- ``"midpoint"`` (default): an estimate of the input at the step's midpoint. Sources without
  connected inputs are evaluated at ``t_k + H/2`` (exactly); an FMU output already at ``t_{k+1}``
  (Gauss-Seidel upstream) enters as the mean of its values at ``t_k`` and ``t_{k+1}``, one still
  at ``t_k`` as the extrapolation ``1.5 y_k - 0.5 y_{k-1}``; an in-process source with inputs is
  evaluated at ``t_{k+1}`` from its inputs there (upstream) or extrapolated to there.
- ``"hold"``: the latest value (the classical zero-order hold; what fmpy.ssp and libcosim do).

Measured (``benchmarks/bench_cosim_accuracy.py``, Poincaré points vs the continuous library
solution, 500 r/min): "hold" converges at order 1 (error 4.9e-3 at H = 1e-4 s), "midpoint" at
order 2 (8.6e-4 at H = 1e-4 s, 2.1e-4 at 5e-5 s); at 5000 r/min midpoint gives 4.9e-4 at 1e-4 s.
So the defaults are ``inputs="midpoint"``, ``step=1e-4`` s: below 1e-3 at 500 r/min. With a stiff
feedback loop (slip-law generator) and Jacobi order, the extrapolation becomes unstable at large
steps (H = 4e-4 s); Gauss-Seidel midpoint stays second order there.

Connections: every declared input of every component must be connected, given a constant with
:meth:`Master.set_input`, or declared free with :meth:`Master.leave_unconnected` (it then keeps
its start value); anything else raises before the run starts (ValueError/KeyError naming it).

Speed: value references, buffers and the connection plan are resolved once per run; all values
live in one flat array that FMUs read and write in place through ctypes (the bare fmpy
functions, statuses checked here); sources without connected inputs are evaluated vectorised on
the whole time grid before the loop (an FMU whose inputs all come from constant tabled outputs,
such as a harmonic source's signal parts, gets them once, at the first step).
``Master.last_loop_stats`` reports per-step times: the
FMUs' fmi2DoStep, their fmi2Get/SetReal, and the master's own remainder (≈ 5 µs/step with
tabled sources, measured by the benchmark).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import time as _time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg  # noqa: F401  (must be loaded before any pythonfmu FMU: see notes on heap corruption)
import xarray as xr

ORDERS = ("gauss-seidel", "jacobi")
INPUT_MODES = ("midpoint", "hold")
_PROGRESS_AFTER = 3.0  # s: expected run time above which progress=None shows a bar


def _version() -> str:
    """The project's version (from the installed metadata: importing gearbox_fmu here would make
    the gearbox FMU use the host's copy of the library instead of its bundled one)."""
    try:
        from importlib.metadata import version

        return version("gearbox-fmu")
    except Exception:  # pragma: no cover
        return "unknown"


class CosimError(RuntimeError):
    """A component failed during a run (FMU status discard/error/fatal, or a source raised)."""

    def __init__(self, component: str, t: float, message: str) -> None:
        super().__init__(f"component {component!r} failed at t={t:.9g} s: {message}")
        self.component, self.t, self.message = component, t, message


# ------------------------------------------------------------------------- components
@dataclass
class _Var:
    name: str
    causality: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Boolean"
    vr: int = -1
    unit: str = ""
    description: str = ""
    start: Any = None


class _Component:
    """Common bookkeeping: variables, parameters, buffers."""

    kind = "component"

    def __init__(self, name: str) -> None:
        self.name = name
        self.vars: dict[str, _Var] = {}
        self.params: dict[str, Any] = {}

    @property
    def inputs(self) -> list[str]:
        return [v.name for v in self.vars.values() if v.causality == "input"]

    @property
    def outputs(self) -> list[str]:
        return [v.name for v in self.vars.values() if v.causality == "output"]

    def var(self, name: str) -> _Var:
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(
                f"component {self.name!r} has no variable {name!r} "
                f"(inputs {self.inputs}, outputs {self.outputs})"
            ) from None


class _FMUComponent(_Component):
    kind = "fmu"

    def __init__(self, name: str, path: str | Path, params: Mapping[str, Any] | None) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        super().__init__(name)
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"FMU of component {name!r} not found: {self.path}")
        md = read_model_description(str(self.path), validate=False)
        if md.coSimulation is None:
            raise ValueError(f"FMU {self.path} of component {name!r} has no co-simulation interface")
        if md.fmiVersion != "2.0":
            raise ValueError(f"FMU {self.path}: FMI {md.fmiVersion} not supported (2.0 only)")
        self.md = md
        self.model_name = md.modelName
        for v in md.modelVariables:
            if v.causality in ("input", "output", "parameter"):
                self.vars[v.name] = _Var(
                    v.name, v.causality, v.type, v.valueReference, v.unit or "", v.description or "", v.start
                )
        self.defaults = {n: _parse_start(v) for n, v in self.vars.items() if v.causality == "parameter"}
        self.params = dict(self.defaults)
        self._check_params(params or {})
        self.params.update(params or {})
        self.given: dict[str, Any] = dict(params or {})  # what is set before each run
        self.messages: list[str] = []
        self.unzipdir = extract(str(self.path))

        def logger(env, instance, status, category, message):  # noqa: ARG001
            label = (
                ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] if 0 <= status < 6 else "?"
            )
            self.messages.append(f"[{label}] {message.decode('utf-8', 'replace') if message else ''}")

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # no fmpy.logging.addLoggerProxy: it keeps one process-wide logger (the last registered),
        # which dangles once that instance is freed; pythonfmu sends messages without format arguments
        self._callbacks, self._logger = cb, logger
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self._raw = self.fmu._functions  # the bare ctypes functions: statuses checked here
        self._initialised = False
        self._terminated = False

    def _check_params(self, params: Mapping[str, Any]) -> None:
        for k in params:
            if k not in self.vars or self.vars[k].causality != "parameter":
                raise KeyError(f"component {self.name!r} has no parameter {k!r}")

    def last_message(self) -> str:
        return "; ".join(self.messages[-3:]) if self.messages else "(the FMU logged nothing)"

    def _check(self, status: int, what: str, t: float) -> None:
        if status > 1:
            label = {2: "discard", 3: "error", 4: "fatal"}.get(status, str(status))
            raise CosimError(self.name, t, f"{what} returned fmi2{label.capitalize()}: {self.last_message()}")

    def start(self, t0: float, t_stop: float | None, fixed_inputs: Mapping[str, float]) -> None:
        f = self.fmu
        if self._initialised:
            self._check(self._raw["fmi2Reset"](f.component), "fmi2Reset", t0)
        self.messages.clear()
        self._check(
            self._raw["fmi2SetupExperiment"](f.component, 0, 0.0, t0, 0, 0.0), "fmi2SetupExperiment", t0
        )
        for k, val in self.given.items():
            self._set(k, val, t0)
        for k, val in fixed_inputs.items():
            self._set(k, val, t0)
        self._check(self._raw["fmi2EnterInitializationMode"](f.component), "fmi2EnterInitializationMode", t0)
        self._check(self._raw["fmi2ExitInitializationMode"](f.component), "fmi2ExitInitializationMode", t0)
        self._initialised = True

    def _set(self, name: str, value: Any, t: float) -> None:
        v = self.vars[name]
        vr = (ctypes.c_uint * 1)(v.vr)
        if v.type == "Real":
            st = self._raw["fmi2SetReal"](self.fmu.component, vr, 1, (ctypes.c_double * 1)(float(value)))
        elif v.type in ("Integer", "Enumeration"):
            st = self._raw["fmi2SetInteger"](self.fmu.component, vr, 1, (ctypes.c_int * 1)(int(value)))
        elif v.type == "Boolean":
            st = self._raw["fmi2SetBoolean"](self.fmu.component, vr, 1, (ctypes.c_int * 1)(bool(value)))
        elif v.type == "String":
            st = self._raw["fmi2SetString"](
                self.fmu.component, vr, 1, (ctypes.c_char_p * 1)(str(value).encode("utf-8"))
            )
        else:
            raise ValueError(f"{self.name}.{name}: type {v.type} not supported")
        self._check(st, f"setting {name}={value!r}", t)

    def close(self) -> None:
        f = self.fmu
        try:
            if self._initialised and not self._terminated:
                self._raw["fmi2Terminate"](f.component)
            self._terminated = True
            f.freeInstance()
        finally:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def _parse_start(v: _Var) -> Any:
    if v.start is None:
        return None
    if v.type == "Real":
        return float(v.start)
    if v.type in ("Integer", "Enumeration"):
        return int(v.start)
    if v.type == "Boolean":
        return str(v.start).lower() in ("true", "1")
    return v.start


class _SourceComponent(_Component):
    """An in-process source object following the :mod:`cosim.sources` protocol."""

    kind = "source"

    def __init__(self, name: str, obj: Any) -> None:
        super().__init__(name)
        for attr in ("outputs", "evaluate", "setup", "do_step", "set", "get"):
            if not hasattr(obj, attr):
                raise TypeError(
                    f"source {name!r} ({type(obj).__name__}) lacks {attr!r}: "
                    f"it must follow the cosim.sources protocol"
                )
        self.obj = obj
        units = dict(getattr(obj, "units", {}) or {})
        descr = dict(getattr(obj, "descriptions", {}) or {})
        for n in tuple(getattr(obj, "inputs", ())):
            self.vars[n] = _Var(
                n,
                "input",
                "Real",
                unit=units.get(n, ""),
                description=descr.get(n, ""),
                start=getattr(obj, "input_start", {}).get(n, 0.0),
            )
        for n in tuple(obj.outputs):
            self.vars[n] = _Var(n, "output", "Real", unit=units.get(n, ""), description=descr.get(n, ""))
        for n in dict(getattr(obj, "parameters", {})):
            self.vars[n] = _Var(n, "parameter", "Real", unit=units.get(n, ""), description=descr.get(n, ""))
        self.model_name = getattr(obj, "name", type(obj).__name__)
        self.params = self._current_params()

    def _current_params(self) -> dict[str, Any]:
        return {n: self.obj.get(n) for n in dict(getattr(self.obj, "parameters", {}))}

    def set_params(self, params: Mapping[str, Any]) -> None:
        """New parameters: a fresh instance of the same class (fixed parameters cannot change after setup)."""
        for k in params:
            if k not in self.vars or self.vars[k].causality != "parameter":
                raise KeyError(f"source {self.name!r} has no parameter {k!r}")
        self.obj = type(self.obj)(**{**self._current_params(), **params})
        self.params = self._current_params()


# --------------------------------------------------------------------------- master
class Master:
    """Fixed-step co-simulation of FMUs and in-process sources (see the module docstring)."""

    def __init__(
        self, step: float = 1e-4, order: str = "gauss-seidel", inputs: str = "midpoint", start: float = 0.0
    ) -> None:
        if order not in ORDERS:
            raise ValueError(f"order={order!r} must be one of {ORDERS}")
        if inputs not in INPUT_MODES:
            raise ValueError(f"inputs={inputs!r} must be one of {INPUT_MODES}")
        self.step = self._check_step(step)
        if not math.isfinite(start):
            raise ValueError(f"start time {start!r} must be finite")
        self.order, self.inputs, self.start = order, inputs, float(start)
        self.components: dict[str, _Component] = {}
        self.connections: dict[tuple[str, str], tuple[str, str]] = {}  # dst -> src
        self.constants: dict[tuple[str, str], float] = {}
        self.free_inputs: set[tuple[str, str]] = set()
        self.recorded: dict[str, list[str] | None] = {}
        self.initial_inputs = "outputs"  # "outputs" | "zero" (fmpy.ssp's first step, for comparisons)
        self.last_loop_stats: dict[str, float] = {}
        self._cleanup: list[Callable[[], object]] = []
        self._closed = False

    @staticmethod
    def _check_step(step: float) -> float:
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ValueError(f"communication step {step!r} must be a positive finite time [s]")
        return float(step)

    # ----------------------------------------------------------------- building
    def _new_name(self, name: str) -> None:
        if not name or "." in name:
            raise ValueError(f"component name {name!r} must be non-empty without '.'")
        if name in self.components:
            raise ValueError(f"component {name!r} already added")

    def add_fmu(self, name: str, path: str | Path, params: Mapping[str, Any] | None = None) -> Master:
        """Load and instantiate an FMU (once); ``params`` are applied before every run."""
        self._new_name(name)
        self.components[name] = _FMUComponent(name, path, params)
        return self

    def add_source(self, name: str, source: Any) -> Master:
        """Add an in-process source object (:mod:`cosim.sources` protocol)."""
        self._new_name(name)
        self.components[name] = _SourceComponent(name, source)
        return self

    def parameters(self, component: str) -> dict[str, Any]:
        """Current parameter values of a component (FMU start values overridden by the given ones)."""
        if component not in self.components:
            raise KeyError(f"unknown component {component!r} (have {list(self.components)})")
        return dict(self.components[component].params)

    def _split(self, ref: str) -> tuple[_Component, _Var]:
        if not isinstance(ref, str) or "." not in ref:
            raise ValueError(f"{ref!r} must be 'component.variable'")
        c, v = ref.split(".", 1)
        if c not in self.components:
            raise KeyError(f"unknown component {c!r} in {ref!r} (have {list(self.components)})")
        comp = self.components[c]
        return comp, comp.var(v)

    def connect(self, src: str, dst: str) -> Master:
        """Feed output ``src`` ("component.variable") to input ``dst``."""
        sc, sv = self._split(src)
        dc, dv = self._split(dst)
        if sv.causality != "output":
            raise ValueError(f"connection source {src!r} is an {sv.causality}, not an output")
        if dv.causality != "input":
            raise ValueError(f"connection target {dst!r} is an {dv.causality}, not an input")
        key = (dc.name, dv.name)
        if key in self.connections or key in self.constants or key in self.free_inputs:
            raise ValueError(f"input {dst!r} is already connected or set")
        if sc is dc:
            raise ValueError(f"{src!r} -> {dst!r} connects a component to itself")
        self.connections[key] = (sc.name, sv.name)
        return self

    def set_input(self, ref: str, value: float) -> Master:
        """Hold input ``ref`` at a constant ``value`` for the whole run."""
        c, v = self._split(ref)
        if v.causality != "input":
            raise ValueError(f"{ref!r} is an {v.causality}, not an input")
        key = (c.name, v.name)
        if key in self.connections or key in self.free_inputs:
            raise ValueError(f"input {ref!r} is already connected or set")
        if not math.isfinite(float(value)):
            raise ValueError(f"constant for {ref!r} must be finite, got {value!r}")
        self.constants[key] = float(value)
        return self

    def leave_unconnected(self, ref: str) -> Master:
        """Declare that input ``ref`` keeps its start value (no connection, by intent)."""
        c, v = self._split(ref)
        if v.causality != "input":
            raise ValueError(f"{ref!r} is an {v.causality}, not an input")
        key = (c.name, v.name)
        if key in self.connections or key in self.constants:
            raise ValueError(f"input {ref!r} is already connected or set")
        self.free_inputs.add(key)
        return self

    def record(self, component: str, variables: Iterable[str] | None = None) -> Master:
        """Keep these variables (outputs or inputs) of ``component``; default all its outputs.

        Without any ``record`` call every output of every component is kept. A recorded input at
        ``t_k`` is the value held over the step that ended at ``t_k`` (at ``t_0``: the connected
        output's initial value).
        """
        if component not in self.components:
            raise KeyError(f"unknown component {component!r} (have {list(self.components)})")
        comp = self.components[component]
        if variables is None:
            self.recorded[component] = None
        else:
            names = [variables] if isinstance(variables, str) else list(variables)
            for n in names:
                v = comp.var(n)
                if v.causality not in ("input", "output"):
                    raise ValueError(f"{component}.{n} is a {v.causality}: record inputs or outputs")
            self.recorded[component] = list(dict.fromkeys((self.recorded.get(component) or []) + names))
        return self

    # ------------------------------------------------------------------ checks
    def validate(self, t_stop: float | None = None) -> None:
        """Raise ValueError/KeyError for anything that would make a run meaningless."""
        if self._closed:
            raise RuntimeError("the master is closed")
        if not self.components:
            raise ValueError("no components added")
        if t_stop is not None:
            if not (isinstance(t_stop, (int, float)) and math.isfinite(t_stop)):
                raise ValueError(f"stop time {t_stop!r} must be finite")
            if t_stop <= self.start:
                raise ValueError(f"stop time {t_stop!r} must be after the start time {self.start!r}")
        for c in self.components.values():
            for n in c.inputs:
                key = (c.name, n)
                if key not in self.connections and key not in self.constants and key not in self.free_inputs:
                    raise ValueError(
                        f"input '{c.name}.{n}' is not connected: connect it, set it with "
                        f"set_input('{c.name}.{n}', value) or declare "
                        f"leave_unconnected('{c.name}.{n}')"
                    )
            if c.kind == "fmu":
                for n, v in c.vars.items():
                    if v.causality == "input" and v.type != "Real" and (c.name, n) in self.connections:
                        raise ValueError(
                            f"input '{c.name}.{n}' is {v.type}: only Real inputs can be connected"
                        )

    def topological_order(self) -> list[str]:
        """Components in Gauss-Seidel order; loops broken in declared order."""
        names = list(self.components)
        deps = {n: set() for n in names}
        for (dc, _), (sc, _) in self.connections.items():
            deps[dc].add(sc)
        done: list[str] = []
        left = list(names)
        while left:
            ready = [n for n in left if deps[n] <= set(done)]
            pick = ready[0] if ready else left[0]  # a loop: the first declared one goes first
            done.append(pick)
            left.remove(pick)
        return done

    def _record_list(self) -> list[tuple[str, str]]:
        out = []
        for name, c in self.components.items():
            if self.recorded and name not in self.recorded:
                continue
            vs = self.recorded.get(name) if self.recorded else None
            out.extend((name, v) for v in (c.outputs if vs is None else vs))
        return out

    # --------------------------------------------------------------------- run
    def run(
        self,
        t_stop: float,
        progress: bool | None = None,
        schedule: Iterable[tuple[float, float]] | None = None,
        as_dataset: bool = True,
    ) -> xr.Dataset | dict[str, np.ndarray]:
        """Simulate from ``start`` to ``t_stop``; returns the recorded Dataset (time × variables).

        ``t_stop`` is rounded to a whole number of steps (within 1e-9 of a step).
        progress: True/False, or None for a tqdm bar when the run is expected to last over ~3 s.
        schedule: communication steps that change during the run, as ``(t_j, H_j)`` pairs: step
        ``H_j`` from ``t_{j-1}`` (the start for j = 1) to ``t_j``, each span a whole number of
        steps (within 1e-9 of a step), the last ``t_j`` equal to ``t_stop``; None: ``self.step``
        throughout.
        as_dataset: False returns plain arrays instead, {"time": ..., "comp.var": ...} (no units
        or attributes; cheaper for many short runs).
        """
        self.validate(t_stop)
        times = self._times(t_stop, schedule)
        loop = _Loop(self, times)
        try:
            data = loop.run(progress)
        finally:
            self.last_loop_stats = loop.stats
        if not as_dataset:
            return {"time": times, **{f"{cn}.{vn}": data[:, j] for j, (cn, vn) in enumerate(loop.rec_names)}}
        return self._dataset(loop, data, times, schedule is not None)

    def _times(self, t_stop: float, schedule: Iterable[tuple[float, float]] | None) -> np.ndarray:
        """The communication points of a run (see :meth:`run`)."""
        if schedule is None:
            n = int(math.floor((t_stop - self.start) / self.step + 1e-9))
            if n < 1:
                raise ValueError(
                    f"stop time {t_stop!r} is less than one step ({self.step!r} s) after the start"
                )
            return self.start + self.step * np.arange(n + 1)
        parts = [np.array([self.start])]
        t_prev = self.start
        for j, (t_j, h_j) in enumerate(schedule):
            h_j = self._check_step(h_j)
            if not (math.isfinite(t_j) and t_j > t_prev):
                raise ValueError(f"schedule entry {j}: time {t_j!r} must be finite and after {t_prev!r}")
            n = (t_j - t_prev) / h_j
            if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
                raise ValueError(
                    f"schedule entry {j}: [{t_prev!r}, {t_j!r}] s is not a whole number of steps {h_j!r} s"
                )
            parts.append(t_prev + h_j * np.arange(1, round(n) + 1))
            parts[-1][-1] = t_j
            t_prev = t_j
        if len(parts) == 1:
            raise ValueError("schedule is empty")
        if abs(t_prev - t_stop) > 1e-9 * max(1.0, abs(t_stop)):
            raise ValueError(f"schedule ends at {t_prev!r}, not at the stop time {t_stop!r}")
        return np.concatenate(parts)

    def reset(self, params: Mapping[str, Mapping[str, Any]] | None = None, step: float | None = None) -> None:
        """New parameters for the next run (fmi2Reset happens when it starts); FMUs stay loaded."""
        for cname, ps in (params or {}).items():
            if cname not in self.components:
                raise KeyError(f"unknown component {cname!r} (have {list(self.components)})")
            c = self.components[cname]
            if c.kind == "fmu":
                c._check_params(ps)
                c.params.update(ps)
                c.given.update(ps)
            else:
                c.set_params(ps)
        if step is not None:
            self.step = self._check_step(step)

    def close(self) -> None:
        """Terminate and free every FMU, remove their unzip folders."""
        if self._closed:
            return
        self._closed = True
        errors = []
        for c in self.components.values():
            if c.kind == "fmu":
                try:
                    c.close()
                except Exception as exc:  # pragma: no cover
                    errors.append(f"{c.name}: {exc}")
        for f in self._cleanup:
            f()
        if errors:  # pragma: no cover
            raise RuntimeError("closing failed: " + "; ".join(errors))

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- results
    def _dataset(self, loop: _Loop, data: np.ndarray, t: np.ndarray, scheduled: bool) -> xr.Dataset:
        dvars = {}
        for j, (cn, vn) in enumerate(loop.rec_names):
            c = self.components[cn]
            v = c.vars[vn]
            col = data[:, j]
            if v.type in ("Integer", "Enumeration", "Boolean"):
                col = col.astype(np.int32)
            attrs = {"component": cn, "variable": vn, "causality": v.causality}
            if v.unit:
                attrs["units"] = v.unit
            if v.description:
                attrs["description"] = v.description
            dvars[f"{cn}.{vn}"] = ("time", col, attrs)
        params = {}
        for cn, c in self.components.items():
            for k, val in c.params.items():
                if val is None:
                    continue
                if isinstance(val, bool):
                    val = int(val)
                if isinstance(val, (int, float, str, np.integer, np.floating)):
                    params[f"param.{cn}.{k}"] = val
        attrs = {
            "step": self.step if not scheduled else "variable (schedule)",
            "order": self.order,
            "inputs": self.inputs,
            "start": self.start,
            "version": _version(),
            "components": ", ".join(
                f"{cn}={getattr(c, 'model_name', c.kind)}" for cn, c in self.components.items()
            ),
            "connections": "; ".join(
                f"{sc}.{sv}->{dc}.{dv}" for (dc, dv), (sc, sv) in self.connections.items()
            ),
            "constants": "; ".join(f"{c}.{v}={x!r}" for (c, v), x in self.constants.items()),
            "unconnected": "; ".join(f"{c}.{v}" for c, v in sorted(self.free_inputs)),
            "wall_time_s": loop.stats.get("loop_s", 0.0),
            **params,
        }
        ds = xr.Dataset(
            dvars,
            coords={"time": ("time", t, {"units": "s", "description": "communication point"})},
            attrs=attrs,
        )
        return ds

    # --------------------------------------------------------------------- SSP
    @classmethod
    def from_ssp(
        cls,
        path: str | Path,
        step: float | None = None,
        order: str = "gauss-seidel",
        inputs: str = "midpoint",
    ) -> Master:
        """A master for the system of an .ssp file (FMU components, connections, parameters)."""
        from .ssp import master_from_ssp

        return master_from_ssp(path, step=step, order=order, inputs=inputs)


def mid_mode(m: Master) -> bool:
    return m.inputs == "midpoint"


class _Loop:
    """The resolved step loop of one run.

    All values live in one flat float array ``Z`` (segments: each component's outputs, its
    connected inputs, its integer outputs, constants); ``P`` holds each component's outputs
    at the previous communication point. FMUs read and write their segments in place through
    pre-built ctypes pointers, so a step allocates nothing. Sources without connected inputs
    are evaluated once, vectorised, on the whole time grid (and its midpoints).
    """

    def __init__(self, m: Master, times: np.ndarray) -> None:
        self.m, self.times = m, times
        self.n = len(times) - 1
        self.Hs = np.diff(times)
        self.stats: dict[str, float] = {}
        comps = m.components
        names = m.topological_order() if m.order == "gauss-seidel" else list(comps)
        self.seq = [comps[c] for c in names]
        pos = {c: i for i, c in enumerate(names)}
        self.rec_names = m._record_list()
        mid = m.inputs == "midpoint"
        need_out: dict[str, list[str]] = {c: [] for c in comps}
        for (_dc, _dv), (sc, sv) in m.connections.items():
            if sv not in need_out[sc]:
                need_out[sc].append(sv)
        for cn, vn in self.rec_names:
            v = comps[cn].vars[vn]
            if v.causality == "output" and v.type == "Real" and vn not in need_out[cn]:
                need_out[cn].append(vn)
        off = 0
        self.slots: dict[str, dict] = {}
        for c in self.seq:
            s: dict[str, Any] = {"comp": c, "fmu": c.kind == "fmu"}
            s["outs"] = need_out[c.name]
            s["ins"] = [v for v in c.inputs if (c.name, v) in m.connections]
            s["ints"] = (
                [
                    vn
                    for cn, vn in self.rec_names
                    if cn == c.name and c.vars[vn].causality == "output" and c.vars[vn].type != "Real"
                ]
                if c.kind == "fmu"
                else []
            )
            s["tabled"] = c.kind == "source" and not s["ins"]  # evaluated once on the whole grid
            self.slots[c.name] = s
        # layout: all tabled outputs, then all tabled midpoints (two contiguous blocks), then the rest
        tabled = [s for s in self.slots.values() if s["tabled"]]
        for key in ("y", "m"):
            for s in tabled:
                size = len(s["outs"]) if (key == "y" or mid) else 0
                s[key + "sl"] = slice(off, off + size)
                off += size
        self.ty = slice(tabled[0]["ysl"].start if tabled else 0, tabled[-1]["ysl"].stop if tabled else 0)
        self.tm = slice(tabled[0]["msl"].start if tabled else 0, tabled[-1]["msl"].stop if tabled else 0)
        for s in self.slots.values():
            if s["tabled"]:
                s["usl"] = s["nsl"] = slice(off, off)
                continue
            for key, size in (("y", len(s["outs"])), ("u", len(s["ins"])), ("n", len(s["ints"])), ("m", 0)):
                s[key + "sl"] = slice(off, off + size)
                off += size
        const_idx = {}
        for key in m.constants:
            const_idx[key], off = off, off + 1
        self.Z = np.zeros(max(off, 1))
        self.P = np.zeros_like(self.Z)
        for key, j in const_idx.items():
            self.Z[j] = m.constants[key]
        dp = ctypes.POINTER(ctypes.c_double)
        base = self.Z.ctypes.data
        for c in self.seq:
            s = self.slots[c.name]
            if c.kind == "fmu":
                s["ovr"] = (ctypes.c_uint * max(1, len(s["outs"])))(*[c.vars[v].vr for v in s["outs"]])
                s["optr"] = ctypes.cast(base + 8 * s["ysl"].start, dp)
                s["ivr"] = (ctypes.c_uint * max(1, len(s["ins"])))(*[c.vars[v].vr for v in s["ins"]])
                s["iptr"] = ctypes.cast(base + 8 * s["usl"].start, dp)
                s["nvr"] = (ctypes.c_uint * max(1, len(s["ints"])))(*[c.vars[v].vr for v in s["ints"]])
                s["nbuf"] = (ctypes.c_int * max(1, len(s["ints"])))()
                s["raw"] = c._raw
                s["inst"] = c.fmu.component
        # gather plans: (input index in Z, output index in Z, weight on Z, weight on P)
        for c in self.seq:
            s = self.slots[c.name]
            plan, plan0 = [], []
            s["extrapolate"] = []  # (plan entry, c): extrapolation to t_k + c H_k from t_k, t_{k-1}
            for j, v in enumerate(s["ins"]):
                sc, sv = m.connections[(c.name, v)]
                ss = self.slots[sc]
                uj = s["usl"].start + j
                i = ss["outs"].index(sv)
                plan0.append((uj, ss["ysl"].start + i, 1.0, 0.0))  # initial values: plain copies
                upstream = m.order == "gauss-seidel" and pos[sc] < pos[c.name]
                if ss["tabled"] and mid and c.kind == "fmu":
                    plan.append((uj, ss["msl"].start + i, 1.0, 0.0))  # the source at the midpoint
                    continue
                yi = ss["ysl"].start + i
                if not mid:
                    w = (1.0, 0.0)
                elif c.kind == "fmu":  # held over the step: estimate at t_k + H/2
                    w = (0.5, 0.5) if upstream else (1.5, -0.5)
                    if not upstream:
                        s["extrapolate"].append((len(plan), 0.5))
                else:  # an algebraic source answers at t_{k+1}: estimate there
                    w = (1.0, 0.0) if upstream else (2.0, -1.0)
                    if not upstream:
                        s["extrapolate"].append((len(plan), 1.0))
                plan.append((uj, yi, *w))
            s["plan"] = plan
            s["plan0"] = plan0
        idx = []
        for cn, vn in self.rec_names:
            s = self.slots[cn]
            v = comps[cn].vars[vn]
            if v.causality == "output" and v.type == "Real":
                idx.append(s["ysl"].start + s["outs"].index(vn))
            elif v.causality == "output":
                idx.append(s["nsl"].start + s["ints"].index(vn))
            elif (cn, vn) in m.connections:
                idx.append(s["usl"].start + s["ins"].index(vn))
            elif (cn, vn) in m.constants:
                idx.append(const_idx[(cn, vn)])
            else:
                raise ValueError(f"{cn}.{vn} is an unconnected input: it cannot be recorded")
        self.rec_idx = np.array(idx, dtype=np.intp)

    # ---------------------------------------------------------------- pieces
    def _fmu_read(self, s: dict, t: float) -> None:
        n = len(s["outs"])
        if n:
            st = s["raw"]["fmi2GetReal"](s["inst"], s["ovr"], n, s["optr"])
            if st > 1:
                s["comp"]._check(st, "fmi2GetReal", t)
        k = len(s["ints"])
        if k:
            st = s["raw"]["fmi2GetInteger"](s["inst"], s["nvr"], k, s["nbuf"])
            if st > 1:
                s["comp"]._check(st, "fmi2GetInteger", t)
            self.Z[s["nsl"]] = s["nbuf"][:k]

    def _src_out(self, s: dict, t: float) -> None:
        """A source with connected inputs: set them, read its outputs at t."""
        c = s["comp"]
        obj, Z = c.obj, self.Z
        y0 = s["ysl"].start
        try:
            for j, v in enumerate(s["ins"]):
                obj.set(v, Z[s["usl"].start + j])
            out = obj.evaluate(t)
        except Exception as exc:
            raise CosimError(c.name, t, f"{type(exc).__name__}: {exc}") from exc
        for i, v in enumerate(s["outs"]):
            Z[y0 + i] = out[v]

    def _rescale(self, ratio: float) -> None:
        """Extrapolation weights for a step H_k = ratio · H_{k-1}: y_k + c ratio (y_k − y_{k−1})."""
        for s in self.slots.values():
            for j, c in s["extrapolate"]:
                uj, yi, _, _ = s["plan"][j]
                s["plan"][j] = (uj, yi, 1.0 + c * ratio, -c * ratio)

    def _src_step(self, s: dict, t: float, H: float) -> None:
        c = s["comp"]
        try:
            c.obj.do_step(t, H)
        except Exception as exc:
            raise CosimError(c.name, t, f"{type(exc).__name__}: {exc}") from exc

    def _tabulate(self, s: dict, t0: float) -> None:
        c = s["comp"]
        tk = self.times
        tm = tk[:-1] + 0.5 * self.Hs
        try:
            ok = c.obj.evaluate(tk)
            om = c.obj.evaluate(tm) if s["msl"].stop > s["msl"].start else None
        except Exception as exc:
            raise CosimError(c.name, t0, f"{type(exc).__name__}: {exc}") from exc

        def table(out: dict, tt: np.ndarray) -> np.ndarray:
            cols = [np.broadcast_to(np.asarray(out[v], float), tt.shape) for v in s["outs"]]
            return np.column_stack(cols) if cols else np.empty((tt.size, 0))

        s["tab_y"] = table(ok, tk)
        s["tab_m"] = table(om, tm) if om is not None else np.empty((tm.size, 0))

    def _static_inputs(self, s: dict, TY: np.ndarray | None, TM: np.ndarray | None) -> bool:
        """True when every input of ``s`` comes from a tabled source output that is the same at
        every communication point and midpoint of the run (FMI inputs keep their values).

        The tabled outputs' grid block (``ty``, rows of TY) and midpoint block (``tm``, rows of
        TM, midpoint mode only) have the same column order."""
        if not s["ins"]:
            return False
        tables = [T for T in (TY, TM) if T is not None]
        for _uj, yi, _wa, _wb in s["plan"]:
            block = next((b for b in (self.ty, self.tm) if b.start <= yi < b.stop), None)
            if block is None:
                return False
            j = yi - block.start
            v = tables[0][0, j]
            if not all(np.all(T[:, j] == v) for T in tables):
                return False
        return True

    def _gather(self, plan: list) -> None:
        Z, P = self.Z, self.P
        for uj, yi, a, b in plan:
            Z[uj] = a * Z[yi] + b * P[yi] if b else Z[yi]

    def _start(self) -> None:
        m = self.m
        t0 = m.start
        for c in self.seq:
            s = self.slots[c.name]
            fixed = {v: x for (cn, v), x in m.constants.items() if cn == c.name}
            if c.kind == "fmu":
                c.start(t0, None, fixed)
            else:
                try:
                    for k, x in fixed.items():
                        c.obj.set(k, x)
                    c.obj.setup(t0)
                except Exception as exc:
                    raise CosimError(c.name, t0, f"setup failed: {type(exc).__name__}: {exc}") from exc
                if s["tabled"]:
                    self._tabulate(s, t0)
                    self.Z[s["ysl"]] = s["tab_y"][0]
        for s in self.slots.values():  # FMU outputs after initialisation
            if s["fmu"]:
                self._fmu_read(s, t0)
        for s in self.slots.values():  # then sources with inputs, from those initial outputs
            if not s["fmu"] and not s["tabled"]:
                self._gather(s["plan0"])
                self._src_out(s, t0)
        for s in self.slots.values():  # recorded FMU inputs at t_0: the connected initial values
            if s["fmu"]:
                self._gather(s["plan0"])
        self.P[:] = self.Z

    # ------------------------------------------------------------------- loop
    def run(self, progress: bool | None) -> np.ndarray:
        m, n = self.m, self.n
        times, Hs = self.times.tolist(), self.Hs.tolist()
        perf = _time.perf_counter
        self._start()
        Z, P = self.Z, self.P
        data = np.empty((n + 1, len(self.rec_idx)))
        np.take(Z, self.rec_idx, out=data[0])
        jacobi = m.order == "jacobi"
        seq = [self.slots[c.name] for c in self.seq]
        zero_first = m.initial_inputs == "zero"
        tabled = [s for s in seq if s["tabled"]]
        TY = np.hstack([s["tab_y"] for s in tabled]) if tabled else None
        TM = np.hstack([s["tab_m"] for s in tabled]) if tabled and mid_mode(m) else None
        ty, tm = self.ty, self.tm
        steppers = [s for s in seq if not s["tabled"]]
        plans = [s["plan"] for s in steppers]
        for s in steppers:  # inputs fed only by constant tabled outputs: set once, at the first step
            s["static_in"] = s["fmu"] and not zero_first and self._static_inputs(s, TY, TM)
        bar = None
        if progress:  # asked for: from the start
            from tqdm.auto import tqdm

            bar = tqdm(total=n, unit="step", desc="co-simulation", leave=False)
        n_warm, n_probe = min(n, 50), min(n, 550)
        t_warm = 0.0
        fmu_time = io_time = 0.0
        wall0 = perf()
        for k in range(n):
            t, H = times[k], Hs[k]
            if k and H != Hs[k - 1]:  # a new step size (schedule): the extrapolations follow
                self._rescale(H / Hs[k - 1])
            if TM is not None:  # tabled sources at this step's midpoint
                Z[tm] = TM[k]
            if TY is not None and not jacobi:  # Gauss-Seidel: they are upstream, already at t_{k+1}
                P[ty] = Z[ty]
                Z[ty] = TY[k + 1]
            first_zero = k == 0 and zero_first
            if first_zero:  # fmpy.ssp's convention: every connected input starts at 0
                for s in steppers:
                    Z[s["usl"]] = 0.0
            elif jacobi:
                for plan in plans:
                    for uj, yi, wa, wb in plan:
                        Z[uj] = wa * Z[yi] + wb * P[yi] if wb else Z[yi]
            for s in steppers:
                if not (jacobi or first_zero or (k and s["static_in"])):  # (static: gathered at k = 0)
                    for uj, yi, wa, wb in s["plan"]:
                        Z[uj] = wa * Z[yi] + wb * P[yi] if wb else Z[yi]
                ysl = s["ysl"]
                P[ysl] = Z[ysl]
                if s["fmu"]:
                    c = s["comp"]
                    raw, inst = s["raw"], s["inst"]
                    ni = len(s["ins"])
                    a = perf()
                    if ni and not (k and s["static_in"]):
                        st = raw["fmi2SetReal"](inst, s["ivr"], ni, s["iptr"])
                        if st > 1:
                            c._check(st, "fmi2SetReal", t)
                    b = perf()
                    st = raw["fmi2DoStep"](inst, t, H, 1)
                    e = perf()
                    if st > 1:
                        c._check(st, f"fmi2DoStep(t={t:.9g} s, H={H:.9g} s)", t)
                    self._fmu_read(s, times[k + 1])
                    f = perf()
                    fmu_time += e - b
                    io_time += (b - a) + (f - e)
                else:
                    self._src_step(s, t, H)
                    self._src_out(s, times[k + 1])
            if TY is not None and jacobi:  # Jacobi readers took t_k already
                P[ty] = Z[ty]
                Z[ty] = TY[k + 1]
            np.take(Z, self.rec_idx, out=data[k + 1])
            if bar is None:
                if k + 1 == n_warm:
                    t_warm = perf()
                elif k + 1 == n_probe and n > n_probe:  # rate after the first (warm-up) steps
                    per = (perf() - t_warm) / (n_probe - n_warm)
                    show = progress if progress is not None else per * (n - n_probe) > _PROGRESS_AFTER
                    if show:
                        from tqdm.auto import tqdm

                        bar = tqdm(total=n, initial=n_probe, unit="step", desc="co-simulation", leave=False)
            elif (k + 1) % 1000 == 0:
                bar.update(k + 1 - bar.n)
        wall = perf() - wall0
        if bar is not None:
            bar.update(n - bar.n)
            bar.close()
        for s in seq:
            if s["tabled"]:
                s["comp"].obj.time = times[-1]  # the clock, as if stepped
        self.stats = {
            "loop_s": wall,
            "fmu_doStep_s": fmu_time,
            "fmu_io_s": io_time,
            "steps": n,
            "master_us_per_step": (wall - fmu_time - io_time) / n * 1e6,
            "fmu_doStep_us_per_step": fmu_time / n * 1e6,
            "fmu_io_us_per_step": io_time / n * 1e6,
        }
        return data


# ------------------------------------------------------------------------- files
def _engine() -> str:
    """h5netcdf when its HDF5 backend (h5py) is importable, else netCDF4 (same file format)."""
    import importlib.util

    return "h5netcdf" if importlib.util.find_spec("h5py") is not None else "netcdf4"


def save(ds: xr.Dataset, path: str | Path) -> Path:
    """Write a result Dataset to netCDF-4 (h5netcdf engine; netCDF4 where h5py is missing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(path, engine=_engine())
    return path


def load(path: str | Path) -> xr.Dataset:
    """Read a result Dataset written by :func:`save` (fully loaded, file closed)."""
    with xr.open_dataset(path, engine=_engine()) as ds:
        return ds.load()


__all__ = ["CosimError", "Master", "load", "save"]
