"""Torque sources for the gearbox: harmonic torque (eq. 7), wind-turbine drive, generator load.

No FMI here: each model is a plain class; ``fmu_src/<Name>.py`` wraps the same class as an FMU
(built by ``cosim.build_sources``), so a master can run a source in-process or as its FMU alike.

The protocol (all values SI; every model is algebraic: no state but its clock and inputs)
------------------------------------------------------------------------------------------
Class attributes, read by the FMU glue and by a master:

- ``name`` (str): the model's and the FMU's name (``build/<name>.fmu``).
- ``parameters`` (dict name -> default): the type of the default gives the FMI type
  (float -> Real, int -> Integer, str -> String).
- ``tunable`` (frozenset): parameters that may change after :meth:`setup` (FMI ``tunable``);
  the others are ``fixed``.
- ``inputs`` (tuple of Real input names), ``input_start`` (dict name -> start value).
- ``outputs`` (tuple of Real output names).
- ``calculated`` (tuple): derived read-only values, defined after :meth:`setup`
  (FMI ``calculatedParameter``).
- ``units`` (dict name -> unit string, dimensionless names absent), ``descriptions`` (dict).

Instance methods:

- ``Model(**params)``: parameters by name (unknown names: ValueError).
- ``set(name, value)``: a parameter (before :meth:`setup`, or a tunable one at any time) or an input.
- ``setup(t0=0.0) -> self``: validate the parameters (ValueError naming the parameter, its value
  and the bound) and precompute (the wind series); the clock starts at ``t0``.
- ``do_step(t, h) -> True``: advance the clock from ``t`` to ``t + h`` (the FMI ``doStep``).
- ``get(name)``: an output at the current clock with the current inputs (direct feedthrough: set an
  input, then get the output that answers it at the same instant); or a parameter, input or
  calculated value.
- ``evaluate(t, **inputs) -> dict``: the outputs at time(s) ``t`` (scalar or array) for the given
  inputs (missing ones: the current input values); no side effects.

So a master at communication point ``t`` does: set inputs, get outputs (valid at ``t``), then
``do_step(t, h)``. The FMU behaves the same: its outputs are computed on every ``fmi2GetReal`` from
its current time and inputs, and ``fmi2DoStep(t, h)`` moves its time to ``t + h``.

Models
------
- :class:`HarmonicTorque`: ``T = Tm + Tr sin(omega t + phi)`` (paper eq. 7); drive (omega = omega1)
  or load (omega = omega2).
- :class:`WindTorque`: IEC 61400-1 Kaimal turbulence at hub height through ``Cp(lambda, beta)`` into
  the torque at the gearbox input (see its docstring and :mod:`cosim.wind`).
- :class:`GeneratorLoad`: ``Tg`` from the output-shaft speed input ``omega_g``; three laws.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from . import wind

RPM = 2.0 * math.pi / 60.0  # rad/s per r/min
# Table 1 / operating-point defaults of the gearbox (gearbox_fmu.Parameters; repeated here because the
# FMUs run without the project installed; tests check that they agree)
OMEGA1 = 500.0 * RPM  # rad/s, nominal input speed
OMEGA2 = OMEGA1  # rad/s, z1 = z2
TDM = 400.0  # N.m
TDR = 300.0  # N.m
TGM = 400.0  # N.m
TGR = 300.0  # N.m


def _finite(name: str, v: float, unit: str) -> None:
    if not math.isfinite(v):
        raise ValueError(f"parameter {name}={v!r} [{unit}] must be finite")


def _positive(name: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"parameter {name}={v!r} [{unit}] must be > 0")


def _nonneg(name: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"parameter {name}={v!r} [{unit}] must be >= 0")


def _scalar(x):
    return float(x) if np.ndim(x) == 0 else x


class Source:
    """Base class of the protocol (see the module docstring)."""

    name: ClassVar[str] = "Source"
    description: ClassVar[str] = ""
    parameters: ClassVar[dict[str, Any]] = {}
    tunable: ClassVar[frozenset[str]] = frozenset()
    inputs: ClassVar[tuple[str, ...]] = ()
    input_start: ClassVar[dict[str, float]] = {}
    outputs: ClassVar[tuple[str, ...]] = ()
    calculated: ClassVar[tuple[str, ...]] = ()
    units: ClassVar[dict[str, str]] = {}
    descriptions: ClassVar[dict[str, str]] = {}
    #: physical limits of the real parameters {name: (lo, hi)}, inclusive, in their units
    limits: ClassVar[dict[str, tuple[float, float]]] = {}

    def __init__(self, **params: Any) -> None:
        self._p: dict[str, Any] = dict(self.parameters)
        self._u: dict[str, float] = {n: float(self.input_start.get(n, 0.0)) for n in self.inputs}
        self._c: dict[str, float] = {}
        self.time = 0.0
        self.ready = False
        self._cache = None
        for k, v in params.items():
            self.set(k, v)

    # ------------------------------------------------------------------ values
    def _coerce(self, name: str, value: Any) -> Any:
        default = self.parameters[name]
        if isinstance(default, str):
            return str(value)
        if isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) \
                    or value != int(value):
                raise ValueError(f"parameter {name}={value!r} must be an integer")
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"parameter {name}={value!r} must be a real number")
        return float(value)

    def set(self, name: str, value: Any) -> None:
        """Set a parameter (before setup, or a tunable one) or an input."""
        if name in self._u:
            self._u[name] = float(value)
        elif name in self._p:
            if self.ready and name not in self.tunable:
                raise ValueError(f"parameter {name} of {self.name} is fixed: set it before setup()")
            old = self._p[name]
            self._p[name] = self._coerce(name, value)
            if self.ready:
                try:
                    self._check()
                except ValueError:
                    self._p[name] = old
                    raise
        else:
            raise ValueError(f"{self.name} has no parameter or input {name!r}")

    def get(self, name: str) -> Any:
        """An output (at the current time, current inputs), parameter, input or calculated value."""
        if name in self.outputs:
            key = (self.time, *self._u.values(), *self._p.values())
            if self._cache is None or self._cache[0] != key:  # one evaluation for all outputs at t
                self._cache = (key, self.evaluate(self.time))
            return self._cache[1][name]
        if name in self._u:
            return self._u[name]
        if name in self._p:
            return self._p[name]
        if name in self.calculated:
            if not self.ready:
                raise ValueError(f"{self.name}.{name} is defined after setup()")
            return self._c[name]
        raise ValueError(f"{self.name} has no variable {name!r}")

    # ------------------------------------------------------------------ life cycle
    def setup(self, t0: float = 0.0) -> Source:
        """Validate the parameters, precompute, start the clock at ``t0``."""
        self._check()
        self._prepare()
        self._cache = None
        self.time = float(t0)
        self.ready = True
        return self

    def do_step(self, t: float, h: float) -> bool:
        """Advance the clock from ``t`` to ``t + h``."""
        if not self.ready:
            raise RuntimeError(f"{self.name}: call setup() before do_step()")
        if not (math.isfinite(h) and h >= 0):
            raise ValueError(f"step size h={h!r} s must be >= 0")
        self.time = float(t) + float(h)
        return True

    def evaluate(self, t, **inputs: Any) -> dict[str, Any]:
        """Outputs at time(s) ``t`` [s] for the given inputs (default: the current ones)."""
        if not self.ready:
            raise RuntimeError(f"{self.name}: call setup() before evaluate()")
        unknown = set(inputs) - set(self.inputs)
        if unknown:
            raise ValueError(f"{self.name} has no input(s) {sorted(unknown)}")
        u = {n: inputs.get(n, self._u[n]) for n in self.inputs}
        out = self._evaluate(np.asarray(t, dtype=float), u)
        return {k: _scalar(v) for k, v in out.items()}

    # ------------------------------------------------------------------ to override
    def _validate(self) -> None:
        pass

    def _prepare(self) -> None:
        pass

    def _evaluate(self, t: np.ndarray, u: dict[str, Any]) -> dict[str, Any]:
        raise NotImplementedError

    def _check(self) -> None:
        """Every parameter within its physical limits, then the model's own checks (:meth:`_validate`)."""
        for name, (lo, hi) in self.limits.items():
            v = self._p[name]
            if not lo <= v <= hi:  # (NaN too)
                unit = self.units.get(name, "1")
                raise ValueError(f"parameter {name}={v!r} {unit} of {self.name} must be within "
                                 f"[{lo:g}, {hi:g}] {unit}")
        self._validate()


class HarmonicTorque(Source):
    """Harmonic torque, paper eq. (7): ``T = Tm + Tr sin(omega t + phi)`` [N.m].

    Besides ``T`` it outputs the signal's parts (``T_mean``, ``T_amp``, ``T_omega``, ``T_phase``),
    constant in time: connected to the gearbox FMU's ``Td``, ``Td_amp``, ``Td_omega``, ``Td_phase``
    (or the ``Tg`` ones) they hand over the whole signal, so the torque is exact within every
    communication step of any size (what FMI 2.0's input derivatives approximate by a polynomial).
    """

    name = "HarmonicTorque"
    description = "harmonic torque T = Tm + Tr sin(omega t + phi) (eq. 7 of the SGRBS paper)"
    parameters = {"Tm": TDM, "Tr": TDR, "omega": OMEGA1, "phi": 0.0}
    tunable = frozenset(parameters)
    outputs = ("T", "T_mean", "T_amp", "T_omega", "T_phase")
    units = {"Tm": "N.m", "Tr": "N.m", "omega": "rad/s", "phi": "rad", "T": "N.m", "T_mean": "N.m",
             "T_amp": "N.m", "T_omega": "rad/s", "T_phase": "rad"}
    limits = {"Tm": (-1e10, 1e10), "Tr": (-1e10, 1e10), "omega": (0.0, 1e6), "phi": (-1e6, 1e6)}
    descriptions = {"Tm": "mean torque", "Tr": "torque fluctuation amplitude",
                    "omega": "angular frequency of the fluctuation", "phi": "phase of the fluctuation",
                    "T": "torque", "T_mean": "the signal's mean part (= Tm)",
                    "T_amp": "the signal's harmonic amplitude (= Tr)",
                    "T_omega": "the signal's angular frequency (= omega)",
                    "T_phase": "the signal's phase at t = 0 (= phi)"}

    def _validate(self) -> None:
        p = self._p
        for n in ("Tm", "Tr", "phi"):
            _finite(n, p[n], self.units[n])
        _nonneg("omega", p["omega"], "rad/s")

    def _evaluate(self, t, u):
        p = self._p
        const = np.ones_like(t)
        return {"T": p["Tm"] + p["Tr"] * np.sin(p["omega"] * t + p["phi"]), "T_mean": p["Tm"] * const,
                "T_amp": p["Tr"] * const, "T_omega": p["omega"] * const, "T_phase": p["phi"] * const}


class WindTorque(Source):
    """Wind-turbine drive torque at the gearbox input from IEC 61400-1 Kaimal turbulence.

    Wind: the hub-height longitudinal speed ``V(t) = V_mean + u(t)``, ``u`` a periodic Kaimal series
    (:func:`cosim.wind.synthesize`; length ``duration``, step ``dt_wind``, seed ``seed``; turbulence
    category ``turbulence_class`` A/B/C, or ``I_ref >= 0`` to override its I_ref; 0 = steady wind),
    linearly interpolated at any ``t`` (periodic).

    Rotor: ``T_rotor = 0.5 rho pi R^2 V^3 Cp(lambda, beta) / omega_rotor``, ``lambda = omega_rotor R / V``,
    ``Cp`` from the set ``cp_set`` (:data:`cosim.wind.CP_SETS`, pitch ``beta`` [rad], fixed), clipped
    at 0 (no motoring); ``V`` floored at 0.1 m/s. Assumptions:

    - rigid rotor, lossless gear stage of ratio ``gear_ratio = omega1 / omega_rotor`` between the rotor
      and the gearbox input; the output ``T = T_rotor / gear_ratio``;
    - ``omega_rotor = lambda_opt V_mean / R``: the rotor runs at the optimum tip-speed ratio at the mean
      wind. With ``speed_feedback = 0`` (default) the rotor speed stays at that value (constant-speed
      turbine, the gearbox held near omega1); with ``speed_feedback = 1`` it is ``omega_d / gear_ratio``
      from the input ``omega_d`` (the gearbox's drive-shaft speed), floored at 5 % of nominal;
    - ``R <= 0`` (default): the rotor is sized so that the torque at the mean wind is ``Tdm``,
      ``R = sqrt(2 Tdm omega1 / (rho pi V_mean^3 Cp_max))``. At the defaults (Tdm 400 N.m,
      omega1 = 500 r/min, V_mean 10 m/s, Heier Cp_max 0.48 at lambda 8.1) that is a ~21 kW turbine,
      R = 4.76 m, rotor 162 r/min, gear ratio 3.08. With ``R > 0`` given, the mean torque is
      ``P(V_mean) / omega1`` instead.

    ``T`` at the mean wind equals ``Tdm``; the time mean of ``T`` exceeds it slightly (``V^3`` is convex).
    """

    name = "WindTorque"
    description = ("wind-turbine drive torque at the gearbox input: IEC 61400-1 Kaimal turbulence, "
                   "Cp(lambda, beta)")
    parameters = {
        "V_mean": 10.0, "z_hub": 30.0, "turbulence_class": "A", "I_ref": -1.0, "seed": 1,
        "duration": 600.0, "dt_wind": 0.05, "rho": 1.225, "R": 0.0, "beta": 0.0, "cp_set": "heier",
        "omega1": OMEGA1, "Tdm": TDM, "speed_feedback": 0,
    }
    inputs = ("omega_d",)
    input_start = {"omega_d": OMEGA1}
    outputs = ("T", "V")
    calculated = ("R_rotor", "omega_rotor", "gear_ratio", "lambda_opt", "Cp_max", "sigma1", "L1")
    units = {"V_mean": "m/s", "z_hub": "m", "I_ref": "1", "duration": "s", "dt_wind": "s", "rho": "kg/m3",
             "R": "m", "beta": "rad", "omega1": "rad/s", "Tdm": "N.m", "omega_d": "rad/s", "T": "N.m",
             "V": "m/s", "R_rotor": "m", "omega_rotor": "rad/s", "sigma1": "m/s", "L1": "m"}
    descriptions = {
        "V_mean": "mean wind speed at hub height", "z_hub": "hub height",
        "turbulence_class": "IEC 61400-1 turbulence category A, B or C (I_ref 0.16, 0.14, 0.12)",
        "I_ref": "turbulence intensity at 15 m/s; < 0: from turbulence_class; 0: steady wind",
        "seed": "random seed of the wind series (same seed, same series)",
        "duration": "period of the synthetic wind series", "dt_wind": "time step of the wind series",
        "rho": "air density", "R": "rotor radius; <= 0: sized so that T(V_mean) = Tdm",
        "beta": "blade pitch angle", "cp_set": "Cp(lambda, beta) coefficient set: heier or slootweg2003",
        "omega1": "nominal gearbox input speed", "Tdm": "gearbox input torque at the mean wind (R <= 0)",
        "speed_feedback": "0: constant rotor speed; 1: rotor speed from the input omega_d",
        "omega_d": "gearbox drive-shaft speed (used when speed_feedback = 1)",
        "T": "drive torque at the gearbox input", "V": "hub-height wind speed",
        "R_rotor": "rotor radius used", "omega_rotor": "nominal rotor speed lambda_opt V_mean / R",
        "gear_ratio": "omega1 / omega_rotor", "lambda_opt": "optimum tip-speed ratio at beta",
        "Cp_max": "maximum power coefficient at beta", "sigma1": "longitudinal turbulence standard deviation",
        "L1": "longitudinal integral scale parameter 8.1 Lambda1",
    }
    V_MIN = 0.1  # m/s
    limits = {"V_mean": (0.0, 100.0), "z_hub": (0.0, 1000.0), "duration": (0.0, 1e7),
              "dt_wind": (0.0, 3600.0), "rho": (0.0, 100.0), "R": (-1e3, 1e3), "beta": (-math.pi, math.pi),
              "omega1": (0.0, 1e5), "Tdm": (0.0, 1e10), "I_ref": (-1.0, 1.0)}
    MAX_SAMPLES = 10_000_000  # of the synthetic wind series (duration / dt_wind)

    def _validate(self) -> None:
        p = self._p
        for n in ("V_mean", "z_hub", "duration", "dt_wind", "rho", "omega1", "Tdm"):
            _positive(n, p[n], self.units[n])
        for n in ("I_ref", "R", "beta"):
            _finite(n, p[n], self.units[n])
        if p["I_ref"] < 0:
            wind.turbulence(p["V_mean"], p["z_hub"], p["turbulence_class"])  # checks the class
        wind.cp_coefficients(p["cp_set"])
        if p["speed_feedback"] not in (0, 1):
            raise ValueError(f"parameter speed_feedback={p['speed_feedback']!r} must be 0 or 1")
        if p["duration"] < 4 * p["dt_wind"]:
            raise ValueError(f"parameter duration={p['duration']!r} s must be >= 4 dt_wind")
        if p["duration"] > self.MAX_SAMPLES * p["dt_wind"]:
            raise ValueError(f"parameter duration={p['duration']!r} s must be <= {self.MAX_SAMPLES} dt_wind "
                             f"(dt_wind={p['dt_wind']!r} s): the wind series would not fit in memory")

    def _prepare(self) -> None:
        p = self._p
        sigma1, L1 = wind.turbulence(p["V_mean"], p["z_hub"], p["turbulence_class"],
                                     None if p["I_ref"] < 0 else p["I_ref"])
        self._series = wind.synthesize(p["V_mean"], sigma1, L1, p["duration"], p["dt_wind"], p["seed"])
        self._cp = wind.cp_coefficients(p["cp_set"])
        self._beta_deg = math.degrees(p["beta"])
        lam_opt, cp_max = wind.cp_optimum(self._cp, self._beta_deg)
        if cp_max <= 0:
            raise ValueError(f"parameter beta={p['beta']!r} rad leaves no positive Cp")
        R = p["R"] if p["R"] > 0 else math.sqrt(2.0 * p["Tdm"] * p["omega1"]
                                                   / (p["rho"] * math.pi * p["V_mean"] ** 3 * cp_max))
        omega_rotor = lam_opt * p["V_mean"] / R
        self._c = {"R_rotor": R, "omega_rotor": omega_rotor, "gear_ratio": p["omega1"] / omega_rotor,
                   "lambda_opt": lam_opt, "Cp_max": cp_max, "sigma1": sigma1, "L1": L1}

    # ------------------------------------------------------------------ physics
    def series(self) -> tuple[np.ndarray, np.ndarray]:
        """The synthetic wind series (t [s], V [m/s]) over one period (after setup)."""
        if not self.ready:
            raise RuntimeError(f"{self.name}: call setup() first")
        return np.arange(self._series.size) * self._p["dt_wind"], self._series.copy()

    def wind_speed(self, t):
        """Hub-height wind speed V(t) [m/s]: the periodic series, linearly interpolated."""
        v = self._series
        s = np.asarray(t, dtype=float) / self._p["dt_wind"]
        i = np.floor(s)
        w = s - i
        i = i.astype(np.int64) % v.size
        return _scalar(v[i] * (1.0 - w) + v[(i + 1) % v.size] * w)

    def torque(self, V, omega_d=None):
        """Torque at the gearbox input [N.m] for wind speed ``V`` [m/s] and drive-shaft speed
        ``omega_d`` [rad/s] (None or speed_feedback = 0: the constant nominal rotor speed)."""
        p, c = self._p, self._c
        n = c["gear_ratio"]
        if omega_d is None or p["speed_feedback"] == 0:
            omega_r = c["omega_rotor"]
        else:
            omega_r = np.maximum(np.asarray(omega_d, dtype=float) / n, 0.05 * c["omega_rotor"])
        V = np.maximum(np.asarray(V, dtype=float), self.V_MIN)
        R = c["R_rotor"]
        lam = omega_r * R / V
        cpv = np.maximum(wind.cp(lam, self._beta_deg, self._cp), 0.0)
        return _scalar(0.5 * p["rho"] * math.pi * R**2 * V**3 * cpv / omega_r / n)

    def _evaluate(self, t, u):
        if t.ndim == 0 and np.ndim(u["omega_d"]) == 0:
            return self._evaluate_scalar(float(t), float(u["omega_d"]))
        V = self.wind_speed(t)
        return {"T": self.torque(V, u["omega_d"]), "V": V}

    def _evaluate_scalar(self, t: float, omega_d: float) -> dict[str, float]:
        """:meth:`_evaluate` for one instant in plain floats (the FMU's per-step path)."""
        p, c, cc, v = self._p, self._c, self._cp, self._series
        s = t / p["dt_wind"]
        i = math.floor(s)
        w = s - i
        i %= v.size
        V = float(v[i] * (1.0 - w) + v[(i + 1) % v.size] * w)
        n, R = c["gear_ratio"], c["R_rotor"]
        omega_r = c["omega_rotor"] if p["speed_feedback"] == 0 else max(omega_d / n, 0.05 * c["omega_rotor"])
        Ve = max(V, self.V_MIN)
        lam, beta = omega_r * R / Ve, self._beta_deg
        inv_li = 1.0 / (lam + cc.c8 * beta) - cc.c9 / (beta**3 + 1.0)
        pitch = cc.c4 * abs(beta) ** cc.c5 if cc.c4 else 0.0
        cpv = (cc.c1 * (cc.c2 * inv_li - cc.c3 * beta - pitch - cc.c6) * math.exp(-cc.c7 * inv_li)
               + cc.c10 * lam)
        T = 0.5 * p["rho"] * math.pi * R**2 * Ve**3 * max(cpv, 0.0) / omega_r / n
        return {"T": T, "V": V}


class GeneratorLoad(Source):
    """Load torque ``Tg`` [N.m] on the output shaft from its speed ``omega_g`` [rad/s].

    ``law`` = 0: harmonic, ``Tg = Tgm + Tgr sin(omega2 t + phig)`` (paper eq. 7, no feedback);
    1: region-2 (optimal-torque) law ``Tg = K omega_g |omega_g|`` (``K omega_g^2`` for forward speed);
    2: slip law ``Tg = Tgm + k (omega_g - omega_sync)`` (linearised induction machine: ``omega_sync``
    is the speed at which the load is Tgm; the machine's synchronous speed is ``omega_sync - Tgm/k``).

    Defaults: K = Tgm / omega2^2 and omega_sync = omega2 (the load is Tgm at the nominal speed),
    k = Tgm / (0.02 omega2) (2 % slip at the nominal load).
    """

    name = "GeneratorLoad"
    description = "generator load torque from the output shaft speed: harmonic, K omega^2 or slip law"
    parameters = {"law": 0, "Tgm": TGM, "Tgr": TGR, "omega2": OMEGA2, "phig": 0.0,
                  "K": TGM / OMEGA2**2, "k": TGM / (0.02 * OMEGA2), "omega_sync": OMEGA2}
    tunable = frozenset(parameters) - {"law"}
    inputs = ("omega_g",)
    input_start = {"omega_g": OMEGA2}
    outputs = ("Tg",)
    LAWS = {0: "harmonic", 1: "region-2 K omega^2", 2: "slip"}
    limits = {"Tgm": (-1e10, 1e10), "Tgr": (-1e10, 1e10), "omega2": (0.0, 1e6), "phig": (-1e6, 1e6),
              "K": (0.0, 1e10), "k": (0.0, 1e12), "omega_sync": (-1e6, 1e6)}
    units = {"Tgm": "N.m", "Tgr": "N.m", "omega2": "rad/s", "phig": "rad", "K": "N.m.s2/rad2",
             "k": "N.m.s/rad", "omega_sync": "rad/s", "omega_g": "rad/s", "Tg": "N.m"}
    descriptions = {"law": "0 harmonic (eq. 7), 1 region-2 K omega_g^2, 2 slip "
                           "Tgm + k (omega_g - omega_sync)",
                    "Tgm": "mean load torque (laws 0, 2)", "Tgr": "load torque fluctuation (law 0)",
                    "omega2": "angular frequency of the fluctuation (law 0)",
                    "phig": "phase of the fluctuation (law 0)", "K": "region-2 gain (law 1)",
                    "k": "slip-law slope (law 2)", "omega_sync": "speed at which the slip-law load is Tgm",
                    "omega_g": "output (load) shaft speed", "Tg": "load torque"}

    def _validate(self) -> None:
        p = self._p
        if p["law"] not in self.LAWS:
            raise ValueError(f"parameter law={p['law']!r} must be one of {sorted(self.LAWS)} "
                             f"({', '.join(f'{k} {v}' for k, v in self.LAWS.items())})")
        for n in ("Tgm", "Tgr", "phig", "omega_sync"):
            _finite(n, p[n], self.units[n])
        for n in ("omega2", "K", "k"):
            _nonneg(n, p[n], self.units[n])

    def _evaluate(self, t, u):
        p = self._p
        w = np.asarray(u["omega_g"], dtype=float)
        law = p["law"]
        if law == 0:
            tg = p["Tgm"] + p["Tgr"] * np.sin(p["omega2"] * t + p["phig"]) + 0.0 * w
        elif law == 1:
            tg = p["K"] * w * np.abs(w) + 0.0 * t
        else:
            tg = p["Tgm"] + p["k"] * (w - p["omega_sync"]) + 0.0 * t
        return {"Tg": tg}


SOURCES: dict[str, type[Source]] = {c.name: c for c in (HarmonicTorque, WindTorque, GeneratorLoad)}

__all__ = ["OMEGA1", "OMEGA2", "RPM", "SOURCES", "GeneratorLoad", "HarmonicTorque", "Source", "WindTorque"]
