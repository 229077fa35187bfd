"""Shared FMI 2.0 co-simulation glue (pythonfmu) of the source FMUs: variables and hooks only.

Each source FMU script (``HarmonicTorque.py``, ``WindTorque.py``, ``GeneratorLoad.py``) subclasses
:class:`SourceSlave` with its model class; the model (parameters, inputs, outputs, units, equations)
is the plain class in ``cosim/sources.py``, shipped in the FMU's resources as the package
``sgrbs_sources`` (built by ``cosim.build_sources``, which also ships this file). Outputs are
computed on every get from the FMU's current time and inputs (direct feedthrough); ``do_step(t, h)``
moves the time to ``t + h``. No FMI call raises: errors are logged and the step returns False.
FMU states serialise as tagged JSON (never pickle): loading one runs no code.
"""

import json
import math
import os
import sys

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status


def model_class(name, script):
    """The model class: this FMU's bundled ``sgrbs_sources``, else the project's (at build time).

    The bundled package is imported under a name unique to this resources folder, so FMUs from two
    builds in one process never share (possibly different) source code.
    """
    here = os.path.dirname(os.path.abspath(script))
    bundled = os.path.join(here, "sgrbs_sources")
    if not os.path.isdir(bundled):
        import cosim.sources as lib

        return getattr(lib, name)
    import hashlib
    import importlib
    import importlib.util

    pkg = "sgrbs_sources_" + hashlib.sha1(bundled.encode()).hexdigest()[:12]
    if pkg not in sys.modules:
        spec = importlib.util.spec_from_file_location(pkg, os.path.join(bundled, "__init__.py"),
                                                      submodule_search_locations=[bundled])
        module = importlib.util.module_from_spec(spec)
        sys.modules[pkg] = module
        spec.loader.exec_module(module)
    return getattr(importlib.import_module(pkg + ".sources"), name)


def _kind(default):
    return String if isinstance(default, str) else Integer if isinstance(default, int) else Real


class SourceSlave(Fmi2Slave):
    """The FMI face of one ``cosim.sources`` model class (``Model``, set by the subclass)."""

    Model = None
    author = "gearbox-fmu developers"
    version = "0.1.0"
    license = "MIT"

    def __init_subclass__(cls, **kwargs):
        """Description and units (for the build) from the model class."""
        super().__init_subclass__(**kwargs)
        cls.description = cls.Model.description
        cls.units = {n: u for n, u in cls.Model.units.items()
                     if u not in ("", "1") and isinstance(cls.Model.parameters.get(n, 0.0), float)}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        Model = self.Model
        self._model = None
        self._start_time = 0.0
        self._values = dict(self.Model.parameters)
        self._values.update(self.Model.input_start)
        for name, default in self.Model.parameters.items():
            variability = Fmi2Variability.tunable if name in self.Model.tunable else Fmi2Variability.fixed
            self.register_variable(_kind(default)(
                name, causality=Fmi2Causality.parameter, variability=variability,
                description=Model.descriptions.get(name), getter=lambda n=name: self._values[n],
                setter=lambda v, n=name: self._set(n, v)))
        for name in self.Model.inputs:
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=Model.descriptions.get(name), getter=lambda n=name: self._values[n],
                setter=lambda v, n=name: self._set(n, v)))
        for name in self.Model.outputs:
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=Model.descriptions.get(name),
                getter=lambda n=name: self._get(n)))
        for name in self.Model.calculated:
            self.register_variable(Real(
                name, causality=Fmi2Causality.calculatedParameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.calculated, description=Model.descriptions.get(name),
                getter=lambda n=name: self._get(n)))

    # -------------------------------------------------------------- variables
    def _set(self, name, value):
        if self._model is not None:
            try:
                self._model.set(name, value)
            except (ValueError, TypeError) as exc:
                self.log(f"{name}={value!r} refused: {exc}", Fmi2Status.error)
                return
        self._values[name] = value

    def _get(self, name):
        if self._model is None:
            return 0.0
        try:
            return float(self._model.get(name))
        except Exception as exc:  # never raise through FMI
            self.log(f"{name}: {exc}", Fmi2Status.error)
            return float("nan")

    def _build(self, t0):
        model = self.Model(**{n: self._values[n] for n in self.Model.parameters}).setup(t0)
        for n in self.Model.inputs:
            model.set(n, self._values[n])
        return model

    # -------------------------------------------------------------- life cycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def exit_initialization_mode(self):
        try:
            self._model = self._build(self._start_time)
        except (ValueError, TypeError, RuntimeError) as exc:
            self._model = None
            self.log(f"bad parameter: {exc}", Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self._model is None:
            self.log("the model was not initialised (see the earlier error)", Fmi2Status.error)
            return False
        try:
            return self._model.do_step(current_time, step_size)
        except (ValueError, RuntimeError) as exc:
            self.log(str(exc), Fmi2Status.error)
            return False

    # ---------------------------------------------------------- FMU state hooks
    def _get_fmu_state(self):
        return {"values": dict(self._values), "start": self._start_time,
                "time": None if self._model is None else self._model.time}

    def _set_fmu_state(self, state):
        try:
            values, start, time = self._checked_state(state)
        except (ValueError, TypeError, KeyError) as exc:
            self.log(f"cannot restore the FMU state: {exc}", Fmi2Status.error)
            return
        self._values = values
        self._start_time = start
        self._model = None
        if time is not None:
            try:
                self._model = self._build(self._start_time)
                self._model.time = time
            except (ValueError, TypeError, RuntimeError) as exc:
                self._model = None
                self.log(f"state not restored: {exc}", Fmi2Status.error)

    def _checked_state(self, state):
        """(values, start time, model time) of a state dict, or ValueError for anything else."""
        if not isinstance(state, dict) or "_invalid" in state:
            raise ValueError(state.get("_invalid") if isinstance(state, dict) else "not an FMU state")
        values, start, time = state["values"], state["start"], state["time"]
        names = set(self.Model.parameters) | set(self.Model.inputs)
        if not isinstance(values, dict) or set(values) != names:
            raise ValueError(f"the state's variables are not those of {self.Model.__name__}")
        for name, value in values.items():
            kind = type(self._values[name])
            ok = isinstance(value, str) if kind is str else (
                isinstance(value, int | float) and not isinstance(value, bool))
            if not ok:
                raise ValueError(f"{name}={value!r} in the state is not a {kind.__name__}")
        for what, t in (("start time", start), ("time", time)):
            if t is not None and not (isinstance(t, int | float) and math.isfinite(t)):
                raise ValueError(f"{what} {t!r} s in the state is not a finite number")
        if start is None:
            raise ValueError("the state has no start time")
        return dict(values), float(start), None if time is None else float(time)

    @classmethod
    def _state_format(cls):
        return f"sgrbs_sources-state-1/{cls.Model.__name__}"

    @classmethod
    def _fmu_state_to_bytes(cls, state):
        return json.dumps({"format": cls._state_format(), "state": state}).encode()

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        """The state dict of tagged JSON; anything else gives ``{"_invalid": reason}``, refused
        (with that reason) when the state is set."""
        try:
            doc = json.loads(bytes(data).decode())
        except (UnicodeDecodeError, ValueError) as exc:
            return {"_invalid": f"not a serialised {cls.Model.__name__} FMU state ({exc})"}
        if not (isinstance(doc, dict) and doc.get("format") == cls._state_format()
                and isinstance(doc.get("state"), dict)):
            return {"_invalid": f"not a serialised {cls.Model.__name__} FMU state (format tag missing)"}
        return doc["state"]
