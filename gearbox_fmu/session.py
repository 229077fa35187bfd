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

from .integrate import H_MAX, OK, Stepper, grid_step
from .model import NSTATE, OUTPUT_NAMES, initial_state, output_vector, pack, rigid_mode_speeds
from .parameters import Parameters

#: the torque inputs, in the order of the torque law (gearbox_fmu.model)
TORQUE_INPUTS = ("Td", "Td_amp", "Td_omega", "Td_phase", "Tg", "Tg_amp", "Tg_omega", "Tg_phase")

INIT_EQUILIBRIUM = 0  # spec default: static equilibrium, drift-free rigid-body speed (+ dpsi0)
INIT_GIVEN = 1  # the 16 given start values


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
        self.params = Parameters(**values)
        h = grid_step(self.params.Tm, h_max)
        if not math.isfinite(t0):
            raise ValueError(f"start time {t0!r} must be finite")
        if not math.isfinite(dpsi0):
            raise ValueError(f"dpsi0={dpsi0!r} must be finite")
        if init_mode == INIT_EQUILIBRIUM:
            y0 = initial_state(self.params)
            y0[8:] += rigid_mode_speeds(self.params, dpsi0)
        elif init_mode == INIT_GIVEN:
            y0 = np.asarray(x0, float)
            if y0.shape != (NSTATE,) or not np.all(np.isfinite(y0)):
                raise ValueError("the 16 initial state values must be finite")
        else:
            raise ValueError(f"init_mode={init_mode!r} must be {INIT_EQUILIBRIUM} or {INIT_GIVEN}")
        self._pk = pack(self.params)
        self.failure: str | None = None  # set by a diverged step: the session then refuses to go on
        self.stepper = Stepper(self._pk, h, float(t0), y0)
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
        if len(tq) != 8 or not all(math.isfinite(v) for v in tq):
            bad = ", ".join(f"{n}={v!r}" for n, v in zip(TORQUE_INPUTS, tq, strict=False)
                            if not math.isfinite(v))
            raise StepError(f"non-finite torque input {bad or repr(list(tq))} at t={t!r}")
        if abs(t - self.stepper.t) > 1e-9 * max(1.0, abs(t)):
            raise StepError(f"step starts at t={t!r} but the model is at t={self.stepper.t!r}")
        status = self.stepper.advance(t + dt, tq, self.outputs)
        if status != OK:  # outputs keep the last good values
            self.failure = (f"integration diverged in [{t!r}, {t + dt!r}] s (state beyond the physical "
                            f"range; check parameters, inputs Td={tq[0]!r}, Tg={tq[4]!r} N.m and h_max)")
            raise StepError(self.failure)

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
