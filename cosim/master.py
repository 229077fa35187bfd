"""Fixed-step co-simulation master over FMUs and in-process sources: the public entry point.

Build a system (:meth:`Master.add_fmu`, :meth:`Master.add_source`, :meth:`Master.connect`,
:meth:`Master.set_input`, :meth:`Master.record`), then :meth:`Master.run` it; the result is an
xarray Dataset (:mod:`cosim.results`). The parts: :mod:`cosim.fmu_host` (the FMU instances),
:mod:`cosim.components` (FMUs and sources by name), :mod:`cosim.algorithm` (Gauss-Seidel or
Jacobi order, input estimation, step schedules), :mod:`cosim.observers` (recorder, progress bar).

Defaults ``order="gauss-seidel"``, ``inputs="midpoint"``, ``step=1e-4`` s. Measured
(``benchmarks/bench_cosim_accuracy.py``, Poincaré points vs the continuous library solution,
500 r/min): "hold" converges at order 1 (error 4.9e-3 at H = 1e-4 s), "midpoint" at order 2
(8.6e-4 at H = 1e-4 s, 2.1e-4 at 5e-5 s); at 5000 r/min midpoint gives 4.9e-4 at 1e-4 s: below
1e-3 at 500 r/min with the defaults. With a stiff feedback loop (slip-law generator) and Jacobi
order, the extrapolation becomes unstable at large steps (H = 4e-4 s); Gauss-Seidel midpoint
stays second order there.

Connections: every declared input of every component must be connected, given a constant with
:meth:`Master.set_input`, or declared free with :meth:`Master.leave_unconnected` (it then keeps
its start value); anything else raises before the run starts (ValueError/KeyError naming it).

Speed: ``Master.last_loop_stats`` reports per-step times: the FMUs' fmi2DoStep, their
fmi2Get/SetReal, and the master's own remainder (≈ 5 µs/step with tabled sources, measured by
the benchmark).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .algorithm import INPUT_MODES, ORDERS, Loop, System
from .components import Component, FMUComponent, SourceComponent
from .fmu_host import CosimError, Variable
from .observers import Progress, Recorder
from .results import dataset, load, save, version
from .schedule import check_step, communication_points
from .ssd import read_ssp


class Master:
    """Fixed-step co-simulation of FMUs and in-process sources (see the module docstring)."""

    def __init__(
        self,
        step: float = 1e-4,
        order: str = "gauss-seidel",
        inputs: str = "midpoint",
        start: float = 0.0,
        name: str | None = None,
    ) -> None:
        if order not in ORDERS:
            raise ValueError(f"order={order!r} must be one of {ORDERS}")
        if inputs not in INPUT_MODES:
            raise ValueError(f"inputs={inputs!r} must be one of {INPUT_MODES}")
        self.step = check_step(step)
        if not math.isfinite(start):
            raise ValueError(f"start time {start!r} must be finite")
        self.order, self.inputs, self.start = order, inputs, float(start)
        self.name = name  # the system's name (an SSP's), if it has one
        self.components: dict[str, Component] = {}
        self.connections: dict[tuple[str, str], tuple[str, str]] = {}  # dst -> src
        self.constants: dict[tuple[str, str], float] = {}
        self.free_inputs: set[tuple[str, str]] = set()
        self.recorded: dict[str, list[str] | None] = {}
        self.initial_inputs = "outputs"  # "outputs" | "zero" (fmpy.ssp's first step, for comparisons)
        self.last_loop_stats: dict[str, float] = {}
        self._loop: tuple[tuple, Loop] | None = None  # (the system's wiring, its resolved loop)
        self._cleanup: list[Callable[[], object]] = []
        self._closed = False

    # ----------------------------------------------------------------- building
    def _new_name(self, name: str) -> None:
        if not name or "." in name:
            raise ValueError(f"component name {name!r} must be non-empty without '.'")
        if name in self.components:
            raise ValueError(f"component {name!r} already added")

    def add_fmu(self, name: str, path: str | Path, params: Mapping[str, Any] | None = None) -> Master:
        """Load and instantiate an FMU (once); ``params`` are applied before every run."""
        self._new_name(name)
        self.components[name] = FMUComponent(name, path, params)
        return self

    def add_source(self, name: str, source: Any) -> Master:
        """Add an in-process source object (:mod:`cosim.sources` protocol)."""
        self._new_name(name)
        self.components[name] = SourceComponent(name, source)
        return self

    def parameters(self, component: str) -> dict[str, Any]:
        """Current parameter values of a component (FMU start values overridden by the given ones)."""
        if component not in self.components:
            raise KeyError(f"unknown component {component!r} (have {list(self.components)})")
        return dict(self.components[component].params)

    def _split(self, ref: str) -> tuple[Component, Variable]:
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
        for cn, n in self.connections:  # (the connected inputs, not every variable of an FMU)
            c = self.components[cn]
            if c.kind == "fmu" and (v := c.vars[n]).causality == "input" and v.type != "Real":
                raise ValueError(f"input '{cn}.{n}' is {v.type}: only Real inputs can be connected")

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
        or attributes; cheaper for many short runs), a :class:`cosim.observers.Columns`.
        """
        self.validate(t_stop)
        times = communication_points(self.start, self.step, t_stop, schedule)
        loop = self._resolved(times)
        recorder = Recorder(loop.sys.recorded)
        observers = [recorder] if progress is False else [recorder, Progress(progress)]
        try:
            loop.run(observers, recorder_only=progress is False)
        finally:
            self.last_loop_stats = loop.stats
        if not as_dataset:
            return recorder.columns(times)
        return dataset(recorder.columns(), times, self.components, self._settings(schedule is not None))

    def _resolved(self, times: np.ndarray) -> Loop:
        """The step loop of a run over ``times``: the last run's, when the wiring is the same
        (components, connections, constant inputs, recorded variables, settings; a run of many
        short ones resolves it once), else resolved anew."""
        recorded = self._record_list()
        wiring = (self.order, self.inputs, self.initial_inputs, tuple(map(id, self.components.values())),
                  tuple(self.components), tuple(self.connections.items()), tuple(self.constants),
                  tuple(recorded))
        if self._loop is not None and self._loop[0] == wiring:
            loop = self._loop[1]
            loop.restart(times)
            return loop
        gauss_seidel = self.order == "gauss-seidel"
        system = System(
            components=self.components,
            order=self.topological_order() if gauss_seidel else list(self.components),
            connections=self.connections,
            constants=self.constants,
            recorded=recorded,
            jacobi=not gauss_seidel,
            midpoint=self.inputs == "midpoint",
            zero_first=self.initial_inputs == "zero",
        )
        loop = Loop(system, times)
        self._loop = (wiring, loop)
        return loop

    def _settings(self, scheduled: bool) -> dict[str, Any]:
        """The run's description for the Dataset's attributes."""
        return {
            "step": self.step if not scheduled else "variable (schedule)",
            "order": self.order,
            "inputs": self.inputs,
            "start": self.start,
            "version": version(),
            "components": ", ".join(
                f"{cn}={getattr(c, 'model_name', c.kind)}" for cn, c in self.components.items()
            ),
            "connections": "; ".join(
                f"{sc}.{sv}->{dc}.{dv}" for (dc, dv), (sc, sv) in self.connections.items()
            ),
            "constants": "; ".join(f"{c}.{v}={x!r}" for (c, v), x in self.constants.items()),
            "unconnected": "; ".join(f"{c}.{v}" for c, v in sorted(self.free_inputs)),
            "wall_time_s": self.last_loop_stats.get("loop_s", 0.0),
        }

    def reset(self, params: Mapping[str, Mapping[str, Any]] | None = None, step: float | None = None) -> None:
        """New parameters for the next run (fmi2Reset happens when it starts); FMUs stay loaded."""
        for cname, ps in (params or {}).items():
            if cname not in self.components:
                raise KeyError(f"unknown component {cname!r} (have {list(self.components)})")
            self.components[cname].set_params(ps)
        if step is not None:
            self.step = check_step(step)

    def add_cleanup(self, fn: Callable[[], object]) -> Master:
        """Call ``fn()`` when the master closes, after the FMUs are freed (e.g. remove a folder
        the FMUs were unpacked from)."""
        self._cleanup.append(fn)
        return self

    def close(self) -> None:
        """Terminate and free every FMU, remove their unzip folders, run the cleanups."""
        if self._closed:
            return
        self._closed = True
        errors = []
        for c in self.components.values():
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

    # --------------------------------------------------------------------- SSP
    @classmethod
    def from_ssp(
        cls,
        path: str | Path,
        step: float | None = None,
        order: str = "gauss-seidel",
        inputs: str = "midpoint",
    ) -> Master:
        """A master for the system of an .ssp file (FMU components in declared order, connections,
        parameters; inputs the SSD leaves unconnected keep their start values). Its ``name`` is the
        system's; the FMUs' folder is removed when it closes."""
        tmp = Path(tempfile.mkdtemp(prefix="cosim_ssp_"))
        m = None
        try:
            system = read_ssp(path, tmp)
            m = cls(step=step or 1e-4, order=order, inputs=inputs, name=system.name)
            m.add_cleanup(lambda: shutil.rmtree(tmp, ignore_errors=True))
            for c in system.components:
                m.add_fmu(c.name, c.fmu, params=c.params)
            for src, dst in system.connections:
                m.connect(src, dst)
            for c in system.components:
                for n in m.components[c.name].inputs:
                    if (c.name, n) not in m.connections:
                        m.leave_unconnected(f"{c.name}.{n}")
        except BaseException:
            if m is not None:
                m.close()
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return m


__all__ = ["INPUT_MODES", "ORDERS", "CosimError", "Master", "load", "save"]
