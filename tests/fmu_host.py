"""The FMU tests' host: :class:`cosim.fmu_host.FMUHost` with the tests' conveniences.

Real FMI calls only: parameters and inputs by name, a status for every step (the FMI status
code, never an exception), and the messages the FMU sends through the FMI logger callback.
FMI calls the host does not wrap (FMU state get/set/serialise) go to ``host.fmu``, fmpy's
``FMU2Slave``. The one test that needs a host without the harness (no scipy loaded, see
test_fmu_state.py) drives fmpy directly.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from cosim.fmu_host import DISCARD, ERROR, FATAL, OK, WARNING, FMUHost

__all__ = ["DISCARD", "ERROR", "FATAL", "OK", "WARNING", "REAL_OUTPUTS", "STATES", "Host"]

STATES = ["theta_d", "x1", "y1", "theta_1", "x2", "y2", "theta_2", "theta_g"]
STATES += [n + "_dot" for n in STATES]
REAL_OUTPUTS = STATES + ["delta", "delta_dot", "Fm", "omega_d", "omega_g"]


@functools.cache
def unpacked(fmu_path: Path) -> tuple[str, object]:
    """Unzip the FMU once per process; (folder, model description)."""
    return extract(str(fmu_path)), read_model_description(str(fmu_path))


class Host(FMUHost):
    """One FMU instance: ``Host(fmu).init(km=4e8)``, ``.step(h)``, ``.get([...])``."""

    def __init__(self, fmu_path: Path, name: str = "gearbox", logging_on: bool = True,
                 folder: str | None = None) -> None:
        """``folder``: an unzip folder of this FMU of its own (default: one per process)."""
        md = unpacked(Path(fmu_path))
        super().__init__(fmu_path, name, logging_on=logging_on,
                         unpacked=md if folder is None else (folder, md[1]))
        self.t = 0.0

    def get(self, names: list[str] | tuple[str, ...] = REAL_OUTPUTS) -> np.ndarray:
        return np.array(super().get(names))

    def init(self, start_time: float = 0.0, **params: float) -> Host:
        """Set ``params``, set up at ``start_time``, initialise."""
        self.set(start_time, **params)
        self.check(self.setup(start_time), "fmi2SetupExperiment", start_time)
        self.check(self.enter_initialization(), "fmi2EnterInitializationMode", start_time)
        self.check(self.exit_initialization(), "fmi2ExitInitializationMode", start_time)
        self.t = start_time
        return self

    def step(self, h: float, **inputs: float) -> int:
        """Set inputs, doStep(t, h); advance t on success. Returns the FMI status (Warning as OK)."""
        self.set(self.t, **inputs)
        status = self.do_step(self.t, h)
        if status > WARNING:
            return status
        self.t += h
        return OK

    def run(self, steps, names=REAL_OUTPUTS, **inputs: float) -> tuple[np.ndarray, np.ndarray]:
        """Take the given steps; (times, outputs after each step); stops at a failed step."""
        times, rows = [], []
        for h in steps:
            status = self.step(h, **inputs)
            assert status == OK, (status, self.messages)
            times.append(self.t)
            rows.append(self.get(names))
        return np.array(times), np.array(rows)

    def free(self) -> None:
        """Terminate (whatever the FMU answers now) and free the instance; the folder stays."""
        self.terminate()
        self.close()
