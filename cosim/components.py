"""The master's components: an FMU (through :class:`cosim.fmu_host.FMUHost`) or an in-process source.

Both expose their variables by name (inputs, outputs, parameters, with units and descriptions)
and their current parameter values; the co-simulation algorithm (:mod:`cosim.algorithm`) steps
them.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .fmu_host import FMUHost, Variable


class Component:
    """Common bookkeeping: variables by name, current parameter values."""

    kind = "component"

    def __init__(self, name: str) -> None:
        self.name = name
        self.vars: dict[str, Variable] = {}
        self.params: dict[str, Any] = {}
        self.model_name = ""
        self._names_key: tuple | None = None  # (see _named)
        self._names: dict[str, tuple[str, ...]] = {}

    @property
    def inputs(self) -> list[str]:
        return list(self._named("input"))

    @property
    def outputs(self) -> list[str]:
        return list(self._named("output"))

    def _named(self, causality: str) -> tuple[str, ...]:
        """The names of the variables of ``causality``, in order (kept until ``vars`` changes:
        every run's loop asks)."""
        key = (id(self.vars), len(self.vars))
        if self._names_key != key:
            self._names_key, self._names = key, {}
        if causality not in self._names:
            self._names[causality] = tuple(v.name for v in self.vars.values() if v.causality == causality)
        return self._names[causality]

    def var(self, name: str) -> Variable:
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(
                f"component {self.name!r} has no variable {name!r} "
                f"(inputs {self.inputs}, outputs {self.outputs})"
            ) from None


class FMUComponent(Component):
    """An FMU, loaded and instantiated once; ``params`` are set before every run."""

    kind = "fmu"

    def __init__(self, name: str, path: str | Path, params: Mapping[str, Any] | None) -> None:
        super().__init__(name)
        self.path = Path(path)
        self.host = FMUHost(self.path, name)  # FileNotFoundError / ValueError naming the component
        try:
            self.model_name = self.host.model_name
            kept = ("input", "output", "parameter")
            self.vars = {n: v for n, v in self.host.vars.items() if v.causality in kept}
            self.defaults = {n: v.start_value() for n, v in self.vars.items() if v.causality == "parameter"}
            self.params = dict(self.defaults)
            self.check_params(params or {})
        except BaseException:
            self.host.close()
            raise
        self.params.update(params or {})
        self.given: dict[str, Any] = dict(params or {})  # what is set before each run

    def check_params(self, params: Mapping[str, Any]) -> None:
        for k in params:
            if k not in self.vars or self.vars[k].causality != "parameter":
                raise KeyError(f"component {self.name!r} has no parameter {k!r}")

    def set_params(self, params: Mapping[str, Any]) -> None:
        """New parameters for the next run (set when it starts, after fmi2Reset)."""
        self.check_params(params)
        self.params.update(params)
        self.given.update(params)

    def start(self, t0: float, fixed_inputs: Mapping[str, float]) -> None:
        """Set up at ``t0`` with the given parameters and constant inputs; initialise."""
        self.host.start(t0, {**self.given, **fixed_inputs})

    def close(self) -> None:
        self.host.close()


class SourceComponent(Component):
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
            self.vars[n] = Variable(
                n,
                "input",
                "Real",
                unit=units.get(n, ""),
                description=descr.get(n, ""),
                start=getattr(obj, "input_start", {}).get(n, 0.0),
            )
        params = dict(getattr(obj, "parameters", {}))
        for causality, names in (("output", tuple(obj.outputs)), ("parameter", params)):
            for n in names:
                self.vars[n] = Variable(n, causality, "Real", unit=units.get(n, ""),
                                        description=descr.get(n, ""))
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

    def close(self) -> None:
        """Nothing to free: the object goes with the master."""


__all__ = ["Component", "FMUComponent", "SourceComponent"]
