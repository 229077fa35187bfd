"""FMI 2.0 co-simulation glue for the SGRBS gearbox (pythonfmu): variables and hooks only.

All physics lives in the ``gearbox_fmu`` library, shipped in this FMU's resources.
"""

import ctypes
import operator
import os
import sys

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status


def _load_library():
    """Import gearbox_fmu: the host's copy if already imported, else the bundled one.

    The bundled copy (with the numba kernels compiled at build time) is first mirrored to a
    lasting, private cache folder keyed by its content hash, so that numba's compiled code
    survives the FMU's temporary unzip folder. Without such a folder it runs from the unzip
    folder. Returns the interface module and the notes for the first instance to log.
    """
    notes = []
    if "gearbox_fmu" not in sys.modules:
        here = os.path.dirname(os.path.abspath(__file__))
        bundled = os.path.join(here, "gearbox_fmu")
        if os.path.isdir(bundled):
            sys.path.insert(0, here)
            from gearbox_fmu.cache import lasting_copy

            sys.path.remove(here)
            try:
                target = lasting_copy(bundled)
            except OSError as exc:
                target = here
                notes.append(f"gearbox_fmu: {exc}. Running the library from the FMU's unzip folder "
                             f"{here}: code numba compiles here is not kept for later runs.")
            if target != here:
                for name in [m for m in sys.modules if m == "gearbox_fmu" or m.startswith("gearbox_fmu.")]:
                    del sys.modules[name]
            sys.path.insert(0, target)
    import gearbox_fmu.interface as lib

    return lib, notes


lib, _notes = _load_library()
# pythonfmu executes this file again in the same globals at each instantiation (after importing
# it): notes not yet logged are kept, and only the first load makes any
_load_notes = globals().get("_load_notes", []) + _notes


def _announce(slave):
    """Through the first instance's logger (sent at its next FMI call, before any kernel runs):
    the load notes, and, once per process, that numba must compile the kernels, if it must."""
    global _load_notes
    notes, _load_notes = _load_notes, []
    for text in notes:
        slave.log(text, Fmi2Status.warning)
    try:
        from gearbox_fmu.precompile import prepare_kernels

        text = prepare_kernels()
    except Exception as exc:  # the notice must never stop the FMU
        text = f"gearbox_fmu: cannot tell whether the kernels are compiled ({type(exc).__name__}: {exc})"
    if text:
        slave.log(text, Fmi2Status.ok, category="info")


_torque_inputs = operator.attrgetter(*lib.TORQUE_INPUTS)  # do_step's inputs, in the session's order


def _unpollute_sys_path(resources):
    """Undo pythonfmu's sys.path.insert(0, resources) (one per instantiation): the library is
    already imported, and a host's later imports or spawned workers must not pick up this
    temporary folder's copies."""
    try:
        if resources not in sys.path:  # inserted once per instance; fmi2Reset does not insert it again
            return
        target = os.path.realpath(resources)
        sys.path[:] = [p for p in sys.path if not (p and os.path.realpath(p) == target)]
    except Exception:
        pass


# pythonfmu 0.7.0's findClass releases a borrowed reference to this module's globals once
# per instantiation (Py_DECREF on PyModule_GetDict's result); without one pinned reference
# per instance, fmi2FreeInstance eventually frees the live dict and corrupts the heap.
_PINNED_GLOBALS = []


def _unused(*_args):
    raise RuntimeError("the FMU's accessors serve its variables")


def _make_interface():
    """The FMU's variables in value-reference order (pythonfmu's ``vars``) and the accessors'
    tables: value reference -> name of the Real and the Integer parameters and inputs, -> index
    in the output vector of the Real and the Integer outputs."""
    vars_, reals, ints, real_outputs, int_outputs = {}, {}, {}, {}, {}

    def add(var, table, key):
        vr = var.value_reference = len(vars_)
        var.getter = var.setter = _unused  # the class's accessors serve every request
        vars_[vr] = var
        table[vr] = key

    for name, (_default, _unit, desc, kind) in lib.PARAMETERS.items():
        add((Integer if kind == "int" else Real)(
            name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed, description=desc),
            ints if kind == "int" else reals, name)
    for name, (_default, _unit, desc) in lib.INPUTS.items():
        add(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                 description=desc), reals, name)
    for i, (name, desc, kind) in enumerate(lib.OUTPUTS):
        add((Integer if kind == "int" else Real)(
            name, causality=Fmi2Causality.output,
            variability=Fmi2Variability.discrete if kind == "int" else Fmi2Variability.continuous,
            initial=Fmi2Initial.calculated, description=desc),
            int_outputs if kind == "int" else real_outputs, i)
    return vars_, reals, ints, real_outputs, int_outputs


# made once per process and shared by every instance (one per fmi2Instantiate and one per
# fmi2Reset, which runs __init__ again): registering the 86 variables anew cost 0.5 ms a reset.
# A variable holds no reference to an instance. (This file runs again, in the same globals, at
# each instantiation.)
_INTERFACE = globals().get("_INTERFACE") or _make_interface()
_VARIABLES, _REALS, _INTS, _REAL_OUTPUTS, _INT_OUTPUTS = _INTERFACE
#: every parameter and input at its start value (an instance's attributes after __init__)
_DEFAULTS = {name: v[0] for table in (lib.PARAMETERS, lib.INPUTS) for name, v in table.items()}


class _NativeStep(ctypes.Structure):
    """fe_native of the C front end (fmu_src/fmi2_frontend.c), field for field: the library's C
    step (gearbox_fmu.native) and the arrays of the session's stepper it works on."""

    _fields_ = ([("step", ctypes.c_void_p)]
                + [(n, ctypes.c_void_p) for n in ("f", "y_a", "p", "tq", "y_b", "w", "tab", "out")]
                + [(n, ctypes.c_longlong) for n in ("n_p", "n_tab", "n_out", "n_y")]
                + [("out_index", ctypes.c_void_p), ("n_vr", ctypes.c_longlong)])


def _native_binder(resources):
    """The front end's gearbox_native_bind, or None: GEARBOX_FMU_NATIVE=0, pythonfmu's own
    binary (other platforms), or a front end without it. The library's C step is compiled (or
    loaded from numba's cache) here, once per process."""
    try:
        return _BINDERS[resources]
    except KeyError:
        pass
    _BINDERS[resources] = None
    if os.environ.get("GEARBOX_FMU_NATIVE", "1") != "0":
        try:
            so = os.path.join(os.path.realpath(resources), os.pardir, "binaries", "linux64",
                              "GearRotorBearing.so")
            bind = ctypes.CDLL(os.path.normpath(so)).gearbox_native_bind  # the loaded front end itself
            bind.argtypes, bind.restype = [ctypes.c_void_p], ctypes.c_int
            import numpy as np

            from gearbox_fmu.native import c_step

            index = np.full(len(_VARIABLES), -1, dtype=np.intc)
            for vr, i in (*_REAL_OUTPUTS.items(), *_INT_OUTPUTS.items()):
                index[vr] = i
            _BINDERS[resources] = (bind, c_step().address, index)
        except (OSError, AttributeError):
            pass
    return _BINDERS[resources]


_BINDERS = globals().get("_BINDERS", {})


def _named(table, vr):
    try:
        return table[vr]
    except KeyError:
        raise _not_of_type(vr) from None


def _assign(slave, table, vrs, values):
    try:  # (one try around the loop: a host's inputs are set at every step)
        for vr, value in zip(vrs, values, strict=True):
            setattr(slave, table[vr], value)
    except KeyError as exc:
        raise _not_of_type(exc.args[0]) from None


def _not_of_type(vr):
    return TypeError(f"no variable of this type with value reference {vr}")


class GearRotorBearing(Fmi2Slave):
    author = "gearbox-fmu developers"
    description = ("8-DOF spur gear-rotor-bearing system (SGRBS): backlash, static transmission "
                   "error, eccentricity, gravity; inputs drive and load torques (held part plus an "
                   "optional harmonic part each)")
    version = lib.VERSION
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-3)
    units = lib.UNITS
    no_direct_feedthrough = True  # outputs depend on the state only (inputs act over the next step)
    log_categories = {**Fmi2Slave.log_categories,
                      "info": "one-time work of the FMU: compiling its kernels for this machine, how long"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _PINNED_GLOBALS.append(globals())
        self._resources = kwargs.get("resources") or os.path.dirname(os.path.abspath(__file__))
        _announce(self)
        self._session = None
        self._error = None
        self._start_time = 0.0
        self._restored = False  # a state set before initialisation survives exit_initialization_mode
        self.__dict__.update(_DEFAULTS)  # every parameter and input at its start value
        self._set_outputs(lib.initial_outputs())
        self._in_init = False
        self._preview_values = None
        self.vars = _VARIABLES
        self._native = None  # (arrays, _NativeStep) last handed to the front end
        self._native_told = False

    def _set_outputs(self, out):
        self._out = out
        self._vals = out.tolist()  # list indexing is the cheapest getter

    def _preview(self):
        """Outputs during initialization mode (a master may read them before exit): the initial
        state for the parameters set so far, or zeros while they are invalid."""
        values = {name: getattr(self, name) for name in lib.PARAMETERS}
        if values != self._preview_values:
            self._preview_values = values
            try:
                self._set_outputs(lib.start(values, self._start_time).outputs)
            except Exception:  # reported at exit_initialization_mode
                self._set_outputs(lib.initial_outputs())

    def _bind_native(self):
        """Hand the front end the C step and the stepper's arrays (again if they changed): the
        next steps run there until any other call (fmu_src/fmi2_frontend.c, native stepping)."""
        try:
            binder = _native_binder(self._resources)
            if binder is None:
                return
            bind, address, index = binder
            arrays = (*self._session.stepper.native_arrays(), self._out)
            if self._native is None or any(a is not b for a, b in zip(arrays, self._native[0], strict=True)):
                f, y_a, p, _tq, _y_b, _w, tab, out = arrays
                spec = _NativeStep(address, *(a.ctypes.data for a in arrays), len(p), tab.shape[1], len(out),
                                   len(y_a), index.ctypes.data, len(index))
                self._native = (arrays, spec)  # (kept alive while the front end holds the pointers)
            if bind(ctypes.addressof(self._native[1])) and not self._native_told:
                self._native_told = True
                self.log("native stepping: fmi2DoStep and the outputs' fmi2Get run in C while nothing "
                         "else is called (a changed input, a state, a reset go through Python)",
                         Fmi2Status.ok, category="logAll")
        except Exception as exc:  # never fatal: the steps stay in Python
            _BINDERS[self._resources] = None
            self.log(f"native stepping off: {type(exc).__name__}: {exc}", Fmi2Status.warning)

    # The accessors serve every value reference themselves (the C front end has checked it is one
    # of this type and may be set): the shared variables hold no reference to an instance.
    def get_real(self, vrs):
        if self._in_init:
            self._preview()
        vals = self._vals if self._native is None else self._out.tolist()  # (native steps write _out)
        try:  # outputs only (the usual request): straight from the output list
            return [vals[_REAL_OUTPUTS[vr]] for vr in vrs]
        except KeyError:
            return [vals[_REAL_OUTPUTS[vr]] if vr in _REAL_OUTPUTS else self._value(_REALS, vr, float)
                    for vr in vrs]

    def get_integer(self, vrs):
        if self._in_init:
            self._preview()
        vals = self._vals if self._native is None else self._out.tolist()
        return [int(vals[_INT_OUTPUTS[vr]]) if vr in _INT_OUTPUTS else self._value(_INTS, vr, int)
                for vr in vrs]

    def _value(self, table, vr, kind):
        return kind(getattr(self, _named(table, vr)))

    def set_real(self, vrs, values):
        _assign(self, _REALS, vrs, values)

    def set_integer(self, vrs, values):
        _assign(self, _INTS, vrs, values)

    # -------------------------------------------------------------- life cycle
    # pythonfmu turns a Python exception into fmi2Fatal: no hook below lets one escape. An error
    # logged here is the call's status: the FMU's C front end (fmu_src/fmi2_frontend.c) returns
    # fmi2Error for it (fmi2Discard from do_step), and it checks states, value references, types,
    # causality and variability before these hooks run.
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def enter_initialization_mode(self):
        self._in_init = True
        _unpollute_sys_path(self._resources)  # here, not in __init__: the builder instantiates too

    def exit_initialization_mode(self):
        self._in_init = False
        if self._restored:
            self._restored = False
            return
        values = {name: getattr(self, name) for name in lib.PARAMETERS}
        try:
            self._session = lib.start(values, self._start_time)
            self._set_outputs(self._session.outputs)
            self._error = None
        except Exception as exc:  # bad parameters: reported, never raised
            self._session = None
            self._error = f"cannot initialise the model: {exc}"
            self.log(self._error, Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self._session is None:
            self.log(self._error or "the model was not initialised", Fmi2Status.error)
            return False
        try:
            self._session.step(current_time, step_size, _torque_inputs(self))
        except lib.StepError as exc:
            self.log(str(exc), Fmi2Status.error)
            return False
        except Exception as exc:
            self.log(f"step failed: {type(exc).__name__}: {exc}", Fmi2Status.error)
            return False
        self._set_outputs(self._session.outputs)
        self._bind_native()
        return True

    # ---------------------------------------------------------- FMU state hooks
    def _get_fmu_state(self):
        state = {name: getattr(self, name) for name in lib.PARAMETERS}
        state.update({n: getattr(self, n) for n in lib.TORQUE_INPUTS})
        state.update(_start_time=self._start_time, _error=self._error,
                     _session=None if self._session is None else self._session.get_state())
        return state

    def _set_fmu_state(self, state):
        try:
            state = dict(state)
            if "_invalid" in state:
                raise ValueError(state["_invalid"])
            session = state.pop("_session")
            restored = None if session is None else lib.restore(session)
            for name, value in state.items():
                setattr(self, name, value)
            self._session = restored
            self._set_outputs(lib.initial_outputs() if restored is None else restored.outputs)
            self._restored = restored is not None
        except Exception as exc:
            self._session = None
            self._error = f"cannot restore the FMU state: {exc}"
            self.log(self._error, Fmi2Status.error)

    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            return lib.state_to_bytes(state)
        except Exception as exc:  # a state that restores as an error
            return lib.state_to_bytes({"_invalid": f"the state could not be serialised: {exc}"})

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return lib.state_from_bytes(data)
        except Exception as exc:  # reported when the state is set
            return {"_invalid": str(exc)}
