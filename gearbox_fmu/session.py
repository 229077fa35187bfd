"""A stepping session over the integrator: what a co-simulation wrapper drives.

Knows nothing of FMI: it takes parameter values, an initial-state choice and torque inputs
(a held part plus an optional harmonic part each), and reports outputs and errors as plain
values and messages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .integrate import H_MAX, OK, grid_step
from .model import (
    NSTATE,
    OUTPUT_NAMES,
    STATE_NAMES,
    STATE_UNITS,
    initial_state,
    output_vector,
    pack,
    rigid_mode_speeds,
)
from .parameters import ANY, PHASE_LIMIT, STEPS_PER_HARMONIC_PERIOD, TORQUE_LIMIT, Parameters, check_value
from .stepper import Stepper

#: the torque inputs, in the order of the torque law (gearbox_fmu.model)
TORQUE_INPUTS = ("Td", "Td_amp", "Td_omega", "Td_phase", "Tg", "Tg_amp", "Tg_omega", "Tg_phase")

INIT_EQUILIBRIUM = 0  # spec default: static equilibrium, drift-free rigid-body speed (+ dpsi0)
INIT_GIVEN = 1  # the 16 given start values

H_MIN = 1e-9  # smallest accepted h_max [s] (the largest is the mesh period)
#: limits of the initial-state values x0_* by unit (init_mode 1), and of dpsi0
STATE_LIMITS = {"m": 1.0, "rad": 1e9, "m/s": 1e3, "rad/s": 1e5}
#: name -> (unit, limit) of the torque inputs; the frequencies' limit depends on the grid step
INPUT_LIMITS: dict[str, tuple[str, float | None]] = {}
for _s in ("d", "g"):
    INPUT_LIMITS.update({f"T{_s}": ("N.m", TORQUE_LIMIT), f"T{_s}_amp": ("N.m", TORQUE_LIMIT),
                         f"T{_s}_omega": ("rad/s", None), f"T{_s}_phase": ("rad", PHASE_LIMIT)})


_X0_LIMITS = np.array([STATE_LIMITS[u] for u in STATE_UNITS])
_LAST: list = [None, None]  # the values last validated, and their Parameters (frozen)


def _validated(values: dict[str, Any]) -> Parameters:
    """``Parameters(**values)`` (ValueError naming a bad one), or the last one when ``values``
    are the same, type for type: a driver's runs of one operating point differ in their start
    state alone."""
    last, params = _LAST
    if last is not None and last == values and all(type(v) is type(last[k]) for k, v in values.items()):
        return params
    params = Parameters(**values)
    _LAST[:] = dict(values), params
    return params


def omega_limit(h: float) -> float:
    """Largest harmonic input frequency the grid step ``h`` resolves: at least
    STEPS_PER_HARMONIC_PERIOD internal steps per period [rad/s]."""
    return 2.0 * math.pi / (STEPS_PER_HARMONIC_PERIOD * h)


class StepError(Exception):
    """A step that cannot be taken: bad input, bad step, divergence."""


class Session:
    """Parameters, integrator state and outputs of one gearbox instance."""

    def __init__(self, values: dict[str, Any], *, t0: float = 0.0, h_max: float = H_MAX,
                 init_mode: int = INIT_EQUILIBRIUM, x0: np.ndarray | None = None,
                 dpsi0: float = 0.0) -> None:
        """Validate everything; raise ValueError with the offending name and value."""
        self._args = {"values": dict(values), "t0": t0, "h_max": h_max, "init_mode": init_mode,
                      "x0": None if x0 is None else np.array(x0, float), "dpsi0": dpsi0}
        self.params = _validated(values)
        Tm = self.params.Tm
        if not (isinstance(h_max, int | float) and H_MIN <= h_max <= Tm):
            raise ValueError(f"parameter h_max={h_max!r} s must be within [{H_MIN:g}, {Tm!r}] s "
                             f"(the mesh period 2 pi/(z1 omega1))")
        h = grid_step(Tm, h_max)
        if not math.isfinite(t0):
            raise ValueError(f"start time {t0!r} s must be finite")
        check_value("dpsi0", dpsi0, ANY, STATE_LIMITS["rad/s"], "rad/s")
        if init_mode == INIT_EQUILIBRIUM:
            y0 = initial_state(self.params)
            y0[8:] += rigid_mode_speeds(self.params, dpsi0)
        elif init_mode == INIT_GIVEN:
            y0 = np.asarray(x0, float)
            if y0.shape != (NSTATE,) or not np.all(np.isfinite(y0)):
                raise ValueError("the 16 initial state values must be finite")
            if not np.all(np.abs(y0) <= _X0_LIMITS):  # then name the first beyond its limit
                for name, unit, v in zip(STATE_NAMES, STATE_UNITS, y0, strict=True):
                    check_value("x0_" + name, float(v), ANY, STATE_LIMITS[unit], unit)
        else:
            raise ValueError(f"init_mode={init_mode!r} must be {INIT_EQUILIBRIUM} or {INIT_GIVEN}")
        self._pk = pack(self.params)
        self.failure: str | None = None  # set by a diverged step: the session then refuses to go on
        self.h = h
        self._omega_limit = omega_limit(h)
        self.stepper = Stepper(self._pk, h, float(t0), y0)
        self._tq_ok: tuple | None = None  # the torque law last found within its bounds
        self.outputs = np.empty(len(OUTPUT_NAMES))
        output_vector(self.stepper.t, self.stepper.y, self._pk, self.outputs)

    @property
    def t(self) -> float:
        return self.stepper.t

    def step(self, t: float, dt: float, tq: Sequence[float]) -> None:
        """Advance from t to t + dt under the torque law ``tq`` = (Td, Td_amp, Td_omega,
        Td_phase, Tg, Tg_amp, Tg_omega, Tg_phase): each torque a held part plus a harmonic
        part amp·sin(omega·t + phase) (eq. 7 form; zero amplitudes: held torques).

        Raises StepError on a bad request, which leaves the session as it was; after a
        diverged step the session refuses every further step (restore a saved state to go on).
        """
        if self.failure is not None:
            raise StepError(f"{self.failure}; no further steps (restore a saved state)")
        if not (dt > 0 and math.isfinite(dt)):
            raise StepError(f"communication step {dt!r} must be > 0 and finite")
        tq = tuple(tq)  # (a sequence or an array; a tuple is passed through as it is)
        if tq != self._tq_ok:  # (a law checked once holds: the usual step repeats it)
            w = self._omega_limit  # the bounds of INPUT_LIMITS inline (NaN fails every test)
            if not (len(tq) == 8 and abs(tq[0]) <= TORQUE_LIMIT and abs(tq[1]) <= TORQUE_LIMIT
                    and abs(tq[2]) <= w and abs(tq[3]) <= PHASE_LIMIT and abs(tq[4]) <= TORQUE_LIMIT
                    and abs(tq[5]) <= TORQUE_LIMIT and abs(tq[6]) <= w and abs(tq[7]) <= PHASE_LIMIT):
                self._check_inputs(t, tq)
            self._tq_ok = tq
        if not abs(t - self.stepper.t) <= 1e-9 * max(1.0, abs(t)):  # also refuses a NaN t
            raise StepError(f"step starts at t={t!r} s but the model is at t={self.stepper.t!r} s")
        status = self.stepper.advance(t + dt, tq, self.outputs)
        if status != OK:  # outputs keep the last good values
            law = ", ".join(f"{n}={v!r} {INPUT_LIMITS[n][0]}" for n, v in zip(TORQUE_INPUTS, tq, strict=True)
                            if v != 0 or n in ("Td", "Tg"))
            self.failure = (f"integration diverged in [{t!r}, {t + dt!r}] s (state beyond the physical "
                            f"range; check parameters, inputs {law} and h_max={self.h!r} s)")
            raise StepError(self.failure)

    def _check_inputs(self, t: float, tq: Sequence[float]) -> None:
        """StepError naming the first torque input out of its bound (value, unit, bound)."""
        tq = tuple(tq)
        if len(tq) != 8 or not all(math.isfinite(v) for v in tq):
            bad = ", ".join(f"{n}={v!r}" for n, v in zip(TORQUE_INPUTS, tq, strict=False)
                            if not math.isfinite(v))
            raise StepError(f"non-finite torque input {bad or repr(list(tq))} at t={t!r} s")
        for name, v in zip(TORQUE_INPUTS, tq, strict=True):
            unit, limit = INPUT_LIMITS[name]
            try:
                if limit is None:  # a harmonic frequency: at most what the internal grid resolves
                    check_value(name, v, ANY, self._omega_limit, unit, what="input")
                else:
                    check_value(name, v, ANY, limit, unit, what="input")
            except ValueError as exc:
                note = (f" ({STEPS_PER_HARMONIC_PERIOD} internal steps of h={self.h!r} s per period)"
                        if limit is None else "")
                raise StepError(f"{exc}{note} at t={t!r} s") from None

    def get_state(self) -> dict:
        """Everything needed to rebuild this session exactly (see :meth:`from_state`)."""
        return {"args": self._args, "stepper": self.stepper.get_state(), "outputs": self.outputs.copy(),
                "failure": self.failure}

    @classmethod
    def from_state(cls, s: dict) -> Session:
        session = cls(**s["args"])
        session.stepper.set_state(s["stepper"])
        session.outputs = np.array(s["outputs"], float)
        session.failure = s.get("failure")
        return session
