"""The period map of the gearbox FMU: one FMI run of n forcing periods from a given state.

The one place where the orbit tools (:mod:`cosim.shooting`, :mod:`cosim.continuation`) touch
FMI, through the harness's FMU host (:class:`cosim.fmu_host.FMUHost`). Every evaluation resets the
instance (``fmi2Reset``), sets the parameters and the start state through the FMU's ``x0_*``
parameters (``init_mode`` 1), initialises at t = 0, hands the eq. (7) torques to the harmonic
inputs (``Td_amp``, ``Td_omega``, ...: the whole signal, so one ``fmi2DoStep`` of n T is exact)
and reads the 16 states and the δ extremes back. The forcing has the same phase at every multiple
of T, so a map evaluation always starts at t = 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gearbox_fmu.model import STATE_NAMES
from gearbox_fmu.parameters import Parameters

#: the harmonic torque inputs (held part, amplitude, frequency, phase) from the eq. (7) parameters
_INPUTS = ("Td", "Td_amp", "Td_omega", "Td_phase", "Tg", "Tg_amp", "Tg_omega", "Tg_phase")


class OrbitFMUError(RuntimeError):
    """An FMI call that failed (message of the FMU included)."""


class PeriodMapFMU:
    """``run(p, y0, n)``: the state after n periods T from ``y0`` at t = 0, through FMI.

    ``samples`` > 0 also returns outputs at ``samples`` instants per period (one communication
    step each; the trajectory does not depend on the steps).
    """

    def __init__(self, path: str | Path, h_max: float = 2.0e-5, name: str = "orbits") -> None:
        from .fmu_host import FMUHost

        self.path = Path(path)
        self.host = FMUHost(self.path, name)  # the one wrapper of fmpy's FMU2Slave
        md = self.host.md
        try:
            if not md.coSimulation.canGetAndSetFMUstate:
                raise ValueError(f"{self.path}: needs a co-simulation FMU with canGetAndSetFMUstate")
            self.vars = self.host.vars
            missing = [
                n for n in ("init_mode", *("x0_" + s for s in STATE_NAMES), *_INPUTS) if n not in self.vars
            ]
            if missing:
                raise ValueError(f"{self.path}: not the gearbox FMU (no {', '.join(missing)})")
        except ValueError:
            self.host.close()
            raise
        self.h_max = float(h_max)
        self.fmu = self.host.fmu
        self._initialised = False
        self._real = [n for n, v in self.vars.items() if v.causality == "parameter" and v.type == "Real"]
        self._int = [n for n, v in self.vars.items() if v.causality == "parameter" and v.type == "Integer"]
        self._vr_real = [self.vars[n].vr for n in self._real]
        self._vr_int = [self.vars[n].vr for n in self._int]
        self._vr_in = [self.vars[n].vr for n in _INPUTS]
        self._vr_out = [self.vars[n].vr for n in (*STATE_NAMES, "delta_max", "delta_min")]
        self.runs = 0

    def _values(self, p: Parameters, y0: np.ndarray, h_max: float | None) -> dict[str, float]:
        v: dict[str, float] = dict(p.as_dict())
        v.update(h_max=self.h_max if h_max is None else h_max, init_mode=1, dpsi0=0.0)
        v.update({"x0_" + n: float(x) for n, x in zip(STATE_NAMES, y0, strict=True)})
        return v

    def _call(self, what: str, fn, *args):
        from fmpy.fmi1 import FMICallException

        try:
            return fn(*args)
        except FMICallException as exc:
            msg = "; ".join(m for _, _, m in self.host.messages[-3:] if m) or "(no message)"
            raise OrbitFMUError(f"{what} failed (status {exc.status}): {msg}") from None

    def start(self, p: Parameters, y0: np.ndarray, h_max: float | None = None) -> None:
        """Reset, set parameters and start state, initialise at t = 0, set the eq. (7) inputs."""
        f = self.fmu
        self.host.messages.clear()
        if self._initialised:
            self._call("fmi2Reset", f.reset)
        self._call("fmi2SetupExperiment", f.setupExperiment, None, 0.0)
        v = self._values(p, np.asarray(y0, float), h_max)
        self._call("fmi2SetReal (parameters)", f.setReal, self._vr_real, [float(v[n]) for n in self._real])
        self._call("fmi2SetInteger (parameters)", f.setInteger, self._vr_int, [int(v[n]) for n in self._int])
        self._call("fmi2EnterInitializationMode", f.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", f.exitInitializationMode)
        self._initialised = True
        self._call(
            "fmi2SetReal (inputs)",
            f.setReal,
            self._vr_in,
            [p.Tdm, p.Tdr, p.omega1, p.phid, p.Tgm, p.Tgr, p.omega2, p.phig],
        )

    def run(
        self,
        p: Parameters,
        y0: np.ndarray,
        n: int = 1,
        samples: int = 0,
        names: tuple[str, ...] = ("x1", "delta"),
        h_max: float | None = None,
    ) -> dict[str, np.ndarray | float]:
        """State after ``n`` periods from ``y0`` (16) at t = 0; δ max/min over the run [m].
        ``h_max``: the FMU's internal step bound for this run (default the instance's).

        Returns {"y": state (16), "delta_max", "delta_min"} and, with ``samples``, "t" and the
        ``names`` outputs at ``samples`` instants per period (end of each step).
        """
        if not (isinstance(n, int | np.integer) and n >= 1):
            raise ValueError(f"n={n!r} periods must be a positive integer")
        self.start(p, y0, h_max)
        f = self.fmu
        T = p.T
        out: dict[str, np.ndarray | float] = {}
        if samples:
            vr = [self.vars[m].vr for m in names]
            k = n * samples
            rows = np.empty((k, len(names)))
            ext = np.empty((k, 2))
            for i in range(k):
                t0, t1 = i * T / samples, (i + 1) * T / samples
                self._call(f"fmi2DoStep at t={t0:.6g} s", f.doStep, t0, t1 - t0)
                rows[i] = f.getReal(vr)
                ext[i] = f.getReal(self._vr_out[16:])
            out["t"] = (np.arange(k) + 1) * T / samples
            out.update({m: rows[:, j] for j, m in enumerate(names)})
            y = np.array(f.getReal(self._vr_out[:16]))
            dmax, dmin = float(ext[:, 0].max()), float(ext[:, 1].min())
        else:
            self._call(f"fmi2DoStep over {n} period(s) T={T:.6g} s", f.doStep, 0.0, n * T)
            r = np.array(f.getReal(self._vr_out))
            y, dmax, dmin = r[:16], float(r[16]), float(r[17])
        self.runs += 1
        if not np.all(np.isfinite(y)) or not (math.isfinite(dmax) and math.isfinite(dmin)):
            raise OrbitFMUError("the FMU returned non-finite states")
        out.update(y=y, delta_max=dmax, delta_min=dmin)
        return out

    def x1_range(
        self, p: Parameters, y0: np.ndarray, n: int, samples: int, h_max: float | None = None
    ) -> tuple[float, float]:
        """(max, min) of x1 [m] over n T from ``y0`` (the start included): one run sampled
        ``samples`` times a period."""
        r = self.run(p, y0, n, samples=samples, names=("x1",), h_max=h_max)
        x1 = np.concatenate([[y0[1]], r["x1"]])
        return float(x1.max()), float(x1.min())

    def close(self) -> None:
        if self.fmu is not None:
            self.fmu = None
            self.host.close()

    def __enter__(self) -> PeriodMapFMU:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
