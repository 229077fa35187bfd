"""Parameters of the SGRBS: Table 1 of the paper plus the operating point, SI units.

Every field carries its unit, a description, a bound kind and a physical magnitude limit;
:meth:`Parameters.validate` refuses bad values with a message naming the parameter, its value
and unit, and the bound. The limits are generous (far beyond any real gearbox) and exist so
that a mistyped value is refused at once instead of overflowing or hanging the integrator.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

RPM = 2.0 * math.pi / 60.0  # rad/s per r/min (conversion at the edges only)

# bound kinds
POS = "positive"  # > 0
NONNEG = "non-negative"  # >= 0
ANY = "finite"
INT_POS = "positive integer"
ANGLE = "in (0, pi/2)"


def _p(value: float, unit: str, description: str, bound: str = ANY, limit: float = 1e6) -> Any:
    """A field; ``limit``: the largest physical magnitude |value| accepted."""
    return field(default=value, metadata={"unit": unit, "description": description, "bound": bound,
                                          "limit": limit})


#: limits of the torque inputs (gearbox_fmu.session): |torque| and |phase|
TORQUE_LIMIT = 1e10  # N.m
PHASE_LIMIT = 1e6  # rad
#: fewest internal grid steps per period of a harmonic torque input (the grid resolves it)
STEPS_PER_HARMONIC_PERIOD = 8


def bound_text(bound: str, limit: float, unit: str) -> str:
    """The accepted range in words, e.g. ``> 0 and <= 1e+14 N/m``."""
    u = "" if unit == "1" else f" {unit}"
    if bound == INT_POS:
        return f"a {INT_POS} <= {limit:g}"
    if bound == ANGLE:
        return "in (0, pi/2) rad"
    if bound == POS:
        return f"> 0 and <= {limit:g}{u}"
    if bound == NONNEG:
        return f">= 0 and <= {limit:g}{u}"
    return f"within [-{limit:g}, {limit:g}]{u}"


def check_value(name: str, value: Any, bound: str, limit: float, unit: str, what: str = "parameter") -> None:
    """Raise ValueError unless ``value`` satisfies ``bound`` and |value| <= ``limit``.

    The message names the variable, its value and unit, and the bound.
    """
    if bound == INT_POS:  # (an integer: 20.0 breaks gcd in T)
        if isinstance(value, bool) or not hasattr(value, "__index__") or not 0 < value <= limit:
            raise ValueError(f"{what} {name}={value!r} must be {bound_text(bound, limit, unit)}")
        return
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} {name}={value!r} must be a real number ({bound_text(bound, limit, unit)})")
    u = "" if unit == "1" else f" {unit}"
    if not math.isfinite(value):
        raise ValueError(f"{what} {name}={value!r}{u} must be finite ({bound_text(bound, limit, unit)})")
    if bound == POS:
        ok = 0 < value <= limit
    elif bound == NONNEG:
        ok = 0 <= value <= limit
    elif bound == ANGLE:
        ok = 0 < value < math.pi / 2
    else:
        ok = abs(value) <= limit
    if not ok:
        raise ValueError(f"{what} {name}={value!r}{u} must be {bound_text(bound, limit, unit)}")


@dataclass(frozen=True)
class Parameters:
    """SGRBS parameters (Table 1 defaults, SI units). Names follow the paper."""

    z1: int = _p(20, "1", "number of teeth of the driving gear", INT_POS, 1000)
    z2: int = _p(20, "1", "number of teeth of the driven gear", INT_POS, 1000)
    rb1: float = _p(0.1, "m", "base radius of the driving gear", POS, 10.0)
    rb2: float = _p(0.1, "m", "base radius of the driven gear", POS, 10.0)
    m1: float = _p(100.0, "kg", "mass of the driving gear", POS, 1e6)
    m2: float = _p(100.0, "kg", "mass of the driven gear", POS, 1e6)
    J1: float = _p(1.0, "kg.m2", "moment of inertia of the driving gear", POS, 1e6)
    J2: float = _p(1.0, "kg.m2", "moment of inertia of the driven gear", POS, 1e6)
    Jd: float = _p(0.3, "kg.m2", "moment of inertia of the drive", POS, 1e6)
    Jg: float = _p(0.3, "kg.m2", "moment of inertia of the load", POS, 1e6)
    alpha: float = _p(math.radians(20.0), "rad", "pressure angle", ANGLE)
    km: float = _p(500e6, "N/m", "mesh stiffness", POS, 1e14)
    cm: float = _p(1.2e3, "N.s/m", "mesh damping", NONNEG, 1e9)
    rho1: float = _p(15e-6, "m", "eccentricity of the driving gear", NONNEG, 0.1)
    rho2: float = _p(15e-6, "m", "eccentricity of the driven gear", NONNEG, 0.1)
    kt1: float = _p(9.0e6, "N.m/rad", "torsional stiffness of the input shaft", POS, 1e14)
    kt2: float = _p(9.0e6, "N.m/rad", "torsional stiffness of the output shaft", POS, 1e14)
    ct1: float = _p(400.0, "N.m.s/rad", "torsional damping of the input shaft", NONNEG, 1e9)
    ct2: float = _p(400.0, "N.m.s/rad", "torsional damping of the output shaft", NONNEG, 1e9)
    kx1: float = _p(100e6, "N/m", "lateral stiffness x, driving gear bearing", POS, 1e14)
    ky1: float = _p(100e6, "N/m", "lateral stiffness y, driving gear bearing", POS, 1e14)
    kx2: float = _p(100e6, "N/m", "lateral stiffness x, driven gear bearing", POS, 1e14)
    ky2: float = _p(100e6, "N/m", "lateral stiffness y, driven gear bearing", POS, 1e14)
    cx1: float = _p(500.0, "N.s/m", "lateral damping x, driving gear bearing", NONNEG, 1e9)
    cy1: float = _p(500.0, "N.s/m", "lateral damping y, driving gear bearing", NONNEG, 1e9)
    cx2: float = _p(500.0, "N.s/m", "lateral damping x, driven gear bearing", NONNEG, 1e9)
    cy2: float = _p(500.0, "N.s/m", "lateral damping y, driven gear bearing", NONNEG, 1e9)
    em: float = _p(20e-6, "m", "mean static transmission error", ANY, 0.01)
    er: float = _p(30e-6, "m", "static transmission error fluctuation", NONNEG, 0.01)
    phim: float = _p(0.0, "rad", "phase of the transmission error", ANY, PHASE_LIMIT)
    Tdm: float = _p(400.0, "N.m", "mean drive torque", ANY, TORQUE_LIMIT)
    Tgm: float = _p(400.0, "N.m", "mean load torque", ANY, TORQUE_LIMIT)
    Tdr: float = _p(300.0, "N.m", "drive torque fluctuation (eq. 7)", ANY, TORQUE_LIMIT)
    Tgr: float = _p(300.0, "N.m", "load torque fluctuation (eq. 7)", ANY, TORQUE_LIMIT)
    phid: float = _p(0.0, "rad", "phase of the drive torque fluctuation", ANY, PHASE_LIMIT)
    phig: float = _p(0.0, "rad", "phase of the load torque fluctuation", ANY, PHASE_LIMIT)
    b: float = _p(40e-6, "m", "half backlash along the line of action", NONNEG, 0.01)
    omega1: float = _p(500.0 * RPM, "rad/s", "nominal input speed", POS, 1e5)
    g: float = _p(9.81, "m/s2", "gravitational acceleration (along -y)", NONNEG, 100.0)

    def __post_init__(self) -> None:
        self.validate()

    # ----------------------------------------------------------------- derived
    @property
    def omega2(self) -> float:
        """Nominal output speed ω2 = ω1 z1 / z2 [rad/s]."""
        return self.omega1 * self.z1 / self.z2

    @property
    def omegam(self) -> float:
        """Mesh frequency ωm = z1 ω1 [rad/s]."""
        return self.z1 * self.omega1

    @property
    def T(self) -> float:
        """Common forcing period T = (2π/ω1) z2 / gcd(z1, z2) [s] (Poincaré period)."""
        return 2.0 * math.pi / self.omega1 * self.z2 / math.gcd(self.z1, self.z2)

    @property
    def Tm(self) -> float:
        """Mesh period 2π/ωm [s]."""
        return 2.0 * math.pi / self.omegam

    # -------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raise ValueError naming the first parameter out of its bound."""
        for f in fields(self):
            m = f.metadata
            check_value(f.name, getattr(self, f.name), m["bound"], m["limit"], m["unit"])

    # --------------------------------------------------------------- utilities
    def replace(self, **changes: Any) -> Parameters:
        """A copy with some values changed (validated)."""
        unknown = set(changes) - set(names())
        if unknown:
            raise KeyError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_toml(self, path: str | Path) -> None:
        """Write the parameters as TOML, one table of values, units in comments-free form."""
        import tomli_w  # only needed here: an FMU host need not have it

        doc = {
            "parameters": self.as_dict(),
            "units": {f.name: f.metadata["unit"] for f in fields(self)},
        }
        Path(path).write_bytes(tomli_w.dumps(doc).encode())

    @classmethod
    def from_toml(cls, path: str | Path) -> Parameters:
        """Read parameters written by :meth:`to_toml` (missing keys take Table 1 values)."""
        doc = tomllib.loads(Path(path).read_text())
        values = doc.get("parameters", doc)
        unknown = set(values) - set(names())
        if unknown:
            raise KeyError(f"{path}: unknown parameter(s): {', '.join(sorted(unknown))}")
        return cls(**values)


def names() -> tuple[str, ...]:
    """Parameter names in declaration order."""
    return tuple(f.name for f in fields(Parameters))


def info(name: str) -> dict[str, Any]:
    """Unit, description, bound (kind, limit and the range in words) and default of one parameter."""
    for f in fields(Parameters):
        if f.name == name:
            m = f.metadata
            return {"unit": m["unit"], "description": m["description"], "bound": m["bound"],
                    "limit": m["limit"], "range": bound_text(m["bound"], m["limit"], m["unit"]),
                    "default": f.default}
    raise KeyError(name)
