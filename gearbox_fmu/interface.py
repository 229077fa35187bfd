"""The gearbox FMU's public interface as plain data: names, start values, units, texts.

Read by the FMU glue (``fmu_src/GearRotorBearing.py``), by the build (units in the model
description) and by the README table. No FMI imports here.
"""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any

import numpy as np

from . import __version__
from .integrate import H_MAX
from .model import OUTPUT_DESCRIPTIONS, OUTPUT_NAMES, OUTPUT_UNITS, STATE_NAMES, STATE_UNITS
from .parameters import Parameters
from .session import INIT_EQUILIBRIUM, INIT_GIVEN, TORQUE_INPUTS, Session, StepError

VERSION = __version__

#: name -> (start value, unit, description, "real" | "int")
PARAMETERS: dict[str, tuple[Any, str, str, str]] = {}
for _f in fields(Parameters):
    _kind = "int" if _f.metadata["bound"] == "positive integer" else "real"
    _desc = _f.metadata["description"]
    if _f.name in ("Tdr", "Tgr", "phid", "phig"):
        _desc += "; sets the drift-free initial rigid-body speed only (the inputs drive the model)"
    PARAMETERS[_f.name] = (_f.default, _f.metadata["unit"], _desc, _kind)
PARAMETERS["h_max"] = (H_MAX, "s", "largest internal integration step (the grid divides the mesh period)",
                       "real")
PARAMETERS["init_mode"] = (INIT_EQUILIBRIUM, "1",
                           f"initial state: {INIT_EQUILIBRIUM} static equilibrium with drift-free "
                           f"rigid-body speed (+ dpsi0), {INIT_GIVEN} the x0_* values", "int")
PARAMETERS["dpsi0"] = (0.0, "rad/s", "extra initial rigid-body speed deviation (input side), init_mode 0",
                       "real")
for _n, _u in zip(STATE_NAMES, STATE_UNITS, strict=True):
    PARAMETERS["x0_" + _n] = (0.0, _u, f"initial value of {_n} (init_mode {INIT_GIVEN})", "real")

#: name -> (start value, unit, description), in the order of the session's torque law: each
#: torque is its held part plus amp * sin(omega * t + phase) (t: simulation time), so that a
#: harmonic source (eq. 7) can pass its whole signal and any communication step is exact
INPUTS: dict[str, tuple[float, str, str]] = {}
for _s, _what, _default in (("d", "drive torque acting on theta_d", Parameters().Tdm),
                            ("g", "load torque acting (with a minus sign) on theta_g", Parameters().Tgm)):
    INPUTS[f"T{_s}"] = (_default, "N.m", f"{_what}: held part (the whole torque unless T{_s}_amp is set)")
    INPUTS[f"T{_s}_amp"] = (0.0, "N.m", f"amplitude of the harmonic part of T{_s} (0: none)")
    INPUTS[f"T{_s}_omega"] = (0.0, "rad/s", f"angular frequency of the harmonic part of T{_s}")
    INPUTS[f"T{_s}_phase"] = (0.0, "rad", f"phase of the harmonic part of T{_s} at t = 0")
assert tuple(INPUTS) == TORQUE_INPUTS

#: (name, description, "real" | "int") in output order
OUTPUTS: list[tuple[str, str, str]] = [(n, d, "int" if n == "contact" else "real")
                                      for n, d in zip(OUTPUT_NAMES, OUTPUT_DESCRIPTIONS, strict=True)]

UNITS: dict[str, str] = {n: v[1] for n, v in PARAMETERS.items()}
UNITS.update({n: v[1] for n, v in INPUTS.items()})
UNITS.update({n: u for n, u in zip(OUTPUT_NAMES, OUTPUT_UNITS, strict=True) if n != "contact"})
for _n in list(UNITS):
    if UNITS[_n] == "1" or PARAMETERS.get(_n, (0, 0, 0, "real"))[3] == "int":
        del UNITS[_n]  # dimensionless: no unit attribute


def initial_outputs() -> np.ndarray:
    return np.zeros(len(OUTPUT_NAMES))


def start(values: dict[str, Any], t0: float) -> Session:
    """A session from the FMU's parameter values (physical ones plus the integrator's)."""
    values = dict(values)
    h_max = float(values.pop("h_max"))
    init_mode = int(values.pop("init_mode"))
    dpsi0 = float(values.pop("dpsi0"))
    x0 = np.array([float(values.pop("x0_" + n)) for n in STATE_NAMES])
    for n in ("z1", "z2"):
        values[n] = int(values[n])
    return Session(values, t0=t0, h_max=h_max, init_mode=init_mode, x0=x0, dpsi0=dpsi0)


def restore(state: dict) -> Session:
    """A session rebuilt from :meth:`Session.get_state`."""
    return Session.from_state(state)


STATE_FORMAT = "gearbox_fmu-state-1"


def _plain(obj: Any) -> Any:
    """JSON-able copy: arrays and tuples to lists, numpy scalars to Python numbers."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def state_to_bytes(state: dict) -> bytes:
    """Serialise a wrapper's state (plain values, arrays, a session state) exactly.

    JSON with Python's shortest round-trip float repr: every float comes back bit for bit.
    """
    return json.dumps({"format": STATE_FORMAT, "version": VERSION, "state": _plain(state)}).encode()


def state_from_bytes(data: bytes) -> dict:
    """Inverse of :func:`state_to_bytes`; ValueError for bytes it did not write."""
    try:
        doc = json.loads(bytes(data).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not a serialised gearbox FMU state ({exc})") from None
    if not (isinstance(doc, dict) and doc.get("format") == STATE_FORMAT
            and isinstance(doc.get("state"), dict)):
        raise ValueError("not a serialised gearbox FMU state (format tag missing)")
    return doc["state"]


__all__ = ["INPUTS", "OUTPUTS", "PARAMETERS", "TORQUE_INPUTS", "UNITS", "VERSION", "StepError",
           "initial_outputs", "restore", "start", "state_from_bytes", "state_to_bytes"]
