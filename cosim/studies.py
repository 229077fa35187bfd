"""The paper's parametric studies (section 3): operating points and up/down continuation.

One operating point runs from a given state (or the spec's equilibrium) for a transient of
whole forcing periods T, then ``n_poincare`` periods in which the state is sampled at every
multiple of T (the Poincaré section, spec "Period and Poincaré section"); the last
``n_window`` of those periods are also sampled ``samples_per_T`` times per period (waveforms,
spectra, δ extremes). The point ends at a multiple of T, so its final state can start the
next point of a sweep: the forcing phase at t = 0 equals the phase at any multiple of T.

Two back ends run a point, behind one function (:meth:`PointRunner.run_point`):

- :class:`FMURunner`: the gearbox FMU driven by harmonic torque sources through
  :class:`cosim.master.Master` (FMI only; the studies' path);
- :class:`LibraryRunner`: :func:`gearbox_fmu.integrate.solve` with the exact eq. (7)
  torques (the benchmark baseline and the reference).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from fmu_src import fmu_path
from gearbox_fmu.model import STATE_NAMES, drift_free_speed, rigid_mode_speeds
from gearbox_fmu.parameters import RPM, Parameters

#: signals sampled in the recorded window (all FMU outputs)
WINDOW_VARS = ("theta_d", "x1", "y1", "theta_1", "x1_dot", "theta_1_dot", "delta", "delta_dot", "Fm")
#: signals sampled on the Poincaré section: the 16 states and δ
POINCARE_VARS = STATE_NAMES + ("delta",)
#: the gearbox FMU's δ extremes over each communication step
EXTREMES = ("delta_max", "delta_min")

UNITS = {
    "theta_d": "rad",
    "x1": "m",
    "y1": "m",
    "theta_1": "rad",
    "x1_dot": "m/s",
    "theta_1_dot": "rad/s",
    "delta": "m",
    "delta_dot": "m/s",
    "Fm": "N",
    "x2": "m",
    "y2": "m",
    "theta_2": "rad",
    "theta_g": "rad",
}
DEFAULT_FMU = fmu_path("GearRotorBearing")


@dataclass(frozen=True)
class Settings:
    """How long and how finely one operating point is simulated (times in s)."""

    t_transient: float = 3.0  # transient of a point started from equilibrium (a chunk's first point)
    t_transient_cont: float = 3.0  # transient of a point continued from the previous point's state
    n_poincare: int = 100  # Poincaré points (periods T) after the transient
    n_window: int = 10  # last periods sampled finely (spectrum, δ extremes, waveforms)
    samples_per_T: int = 320  # window sampling: 16 per mesh period for z1 = 20
    steps_per_T: int = 1  # FMU communication steps per period outside the window (the harmonic
    #                       torques reach the FMU whole: the step does not change the result)
    h_max: float = 2.0e-5  # internal integrator step bound [s] (FMU parameter h_max)
    mesh_steps: int = 0  # > 0: the step bound at a point is min(h_max, Tm / mesh_steps) (the mesh
    #                      period resolved by that many steps, see :meth:`step_bound`); 0: h_max
    lle_periods: int = 0  # periods of the largest Lyapunov exponent (library period map) at points
    #                       with no period <= n_max; 0: the 0-1 test alone decides
    tol: float = 1e-2  # Poincaré clustering tolerance, fraction of the attractor size
    backend: str = "fmu"  # "fmu" or "library"
    settle_tol: float = 0.0  # > 0: the transient ends once the Poincaré sequence repeats with a period
    #                          n <= 32 within settle_tol (observables scaled by b), capped at the fixed
    #                          transient; a settled point then records n_poincare_min (or 8 n) periods
    #                          (cosim.settle); 0: fixed transients and n_poincare periods
    n_poincare_min: int = 16  # Poincaré periods of a settled point (at least 8 n)
    lle_on_record: bool = False  # the LLE along the recorded Poincaré states (the neighbour alone
    #                              integrated; lle_periods then at most the record less n_align)
    extrapolate: bool = False  # with settle_tol > 0: jump to the fixed point of the fitted Poincaré
    #                            map when the transient converges slowly (cosim.settle)
    reset_angle: bool = False  # a continued point starts with the free rotation's angle ψ at 0 (else
    #                            ψ is carried on: it grows within each point, see continue_state)
    lle_stop: float = 0.0  # > 0: the LLE stops once 20 periods are counted and its running value per
    #                        period exceeds this (chaotic whatever the 0-1 test says above 0.05, see
    #                        cosim.analysis.motion); 0: every one of the lle_periods
    study_clock: bool = False  # with settle_tol > 0: a settled point's free rotation is advanced, before
    #                            its record and before it is handed on, to where the fixed transient and
    #                            full record would have left it (cosim.free_rotation.advance_free_rotation)
    chaos_stop: float = 0.0  # > 0, with settle_tol > 0: the transient also ends when the first block
    #                          that has not settled shows a largest Lyapunov exponent above this per
    #                          period (cosim.settle.chaotic); 0: such points run to the cap

    def __post_init__(self) -> None:
        for name in ("t_transient", "t_transient_cont", "h_max", "tol", "settle_tol", "lle_stop",
                     "chaos_stop"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"settings.{name} = {v!r}: must be a finite number")
        for name in ("t_transient", "t_transient_cont"):
            if not 0 <= getattr(self, name) <= 1e4:
                raise ValueError(f"settings.{name} = {getattr(self, name)!r} s: must be in [0, 1e4] s")
        if not 1e-8 <= self.h_max <= 1e-3:
            raise ValueError(f"settings.h_max = {self.h_max!r} s: the step bound must be in [1e-8, 1e-3] s")
        counts = ("n_poincare", "n_window", "samples_per_T", "steps_per_T", "lle_periods", "n_poincare_min",
                  "mesh_steps")
        for name in counts:
            if not 0 <= getattr(self, name) <= 100_000:
                raise ValueError(f"settings.{name} = {getattr(self, name)!r}: must be in [0, 100000]")
        for name in ("lle_stop", "chaos_stop"):
            if (v := getattr(self, name)) < 0:
                raise ValueError(f"settings.{name} = {v!r}: must be >= 0 (per period; 0: off)")
        if not 0 <= self.settle_tol <= 0.1:
            raise ValueError(f"settings.settle_tol = {self.settle_tol!r}: must be in [0, 0.1]")
        if not 2 <= self.n_poincare_min:
            raise ValueError(f"settings.n_poincare_min = {self.n_poincare_min!r}: must be >= 2")
        if self.n_poincare < 1 or self.n_window < 1 or self.n_window > self.n_poincare:
            raise ValueError(f"need 1 <= n_window ({self.n_window}) <= n_poincare ({self.n_poincare})")
        if self.samples_per_T < 8 or self.steps_per_T < 1:
            raise ValueError("samples_per_T must be >= 8 and steps_per_T >= 1")
        if self.samples_per_T % self.steps_per_T:
            raise ValueError(
                f"samples_per_T ({self.samples_per_T}) must be a multiple of steps_per_T ({self.steps_per_T})"
            )
        if self.backend not in ("fmu", "library"):
            raise ValueError(f"backend={self.backend!r} must be 'fmu' or 'library'")

    def as_dict(self) -> dict:
        return asdict(self)

    def identity(self) -> dict:
        """The settings that define a sweep's results (a store's hash): :meth:`as_dict` without
        the fields added after stores were written (:data:`LATER_FIELDS`) while they hold their
        default, which is the earlier behaviour, so that those stores still open and resume."""
        d = self.as_dict()
        for name in LATER_FIELDS:
            if d[name] == Settings.__dataclass_fields__[name].default:
                del d[name]
        return d

    def step_bound(self, p: Parameters) -> float:
        """The integrator's step bound at the point ``p`` [s]: ``h_max``, or with ``mesh_steps``
        the smaller of ``h_max`` and Tm / mesh_steps, so that a large ``h_max`` (set by the fastest
        mode at low speed) still resolves the mesh excitation e(t) of eq. (4) at high speed. The
        FMU and the library then take h = Tm / ceil(Tm / bound) (:func:`gearbox_fmu.grid_step`)."""
        return self.h_max if self.mesh_steps <= 0 else min(self.h_max, p.Tm / self.mesh_steps)


#: Settings fields that earlier versions did not have; at their default they change nothing
LATER_FIELDS = ("mesh_steps", "reset_angle", "study_clock", "lle_stop", "chaos_stop")


@dataclass
class PointResult:
    """One operating point: the Poincaré samples, the sampled window and the end state."""

    params: Parameters
    y0: np.ndarray  # initial state (16)
    y_end: np.ndarray  # state at the last Poincaré instant (a multiple of T)
    tP: np.ndarray  # Poincaré instants [s]
    P: np.ndarray  # (n_poincare, len(POINCARE_VARS))
    t: np.ndarray  # window sample times [s]
    w: dict[str, np.ndarray] = field(default_factory=dict)  # window signals, WINDOW_VARS
    Yw: np.ndarray | None = None  # window states (len(t) × 16)
    wall: float = 0.0  # wall time [s]
    delta_max: float = float("nan")  # δ extremes from the first to the last Poincaré instant [m]
    delta_min: float = float("nan")

    def poincare(self, name: str) -> np.ndarray:
        return self.P[:, POINCARE_VARS.index(name)]


class PointRunner(Protocol):
    def run_point(
        self, p: Parameters, y0: np.ndarray | None, t_transient: float, st: Settings
    ) -> PointResult: ...

    def close(self) -> None: ...


def periods(p: Parameters, t_transient: float, st: Settings) -> tuple[int, int]:
    """(transient periods, total periods) of a point."""
    n_tr = int(math.ceil(t_transient / p.T - 1e-9))
    return n_tr, n_tr + st.n_poincare


def window_times(p: Parameters, st: Settings, n_total: int) -> np.ndarray:
    """Sample times of the window: the last n_window periods, samples_per_T per period, end excluded."""
    k0 = (n_total - st.n_window) * st.samples_per_T
    return (k0 + np.arange(st.n_window * st.samples_per_T)) * (p.T / st.samples_per_T)


class LibraryRunner:
    """Operating points through :func:`gearbox_fmu.integrate.solve` (eq. 7 torques, exact)."""

    def run_point(
        self, p: Parameters, y0: np.ndarray | None, t_transient: float, st: Settings
    ) -> PointResult:
        from gearbox_fmu import solve
        from gearbox_fmu.model import Fm, delta

        t0 = time.perf_counter()
        n_tr, n_tot = periods(p, t_transient, st)
        tw = window_times(p, st, n_tot)
        sol = solve(p, n_tot * p.T, y0=y0, t_eval=tw, t_transient=(n_tr + 1) * p.T, h_max=st.step_bound(p))
        if not sol.success:
            raise RuntimeError(f"integration diverged at {describe(p)}")
        if len(sol.tP) != st.n_poincare:
            raise RuntimeError(f"expected {st.n_poincare} Poincaré samples, got {len(sol.tP)}")
        dP, _ = delta(p, sol.tP, sol.yP)
        d, dd = delta(p, sol.t, sol.y)
        w = {n: sol[n] for n in WINDOW_VARS if n in STATE_NAMES}
        w.update(delta=d, delta_dot=dd, Fm=Fm(p, d, dd))
        from gearbox_fmu.model import initial_state

        y_start = initial_state(p) if y0 is None else np.asarray(y0, float)
        return PointResult(
            p,
            y_start,
            sol.yP[-1].copy(),
            sol.tP,
            np.column_stack([sol.yP, dP]),
            sol.t,
            w,
            sol.y,
            time.perf_counter() - t0,
            sol.delta_max,
            sol.delta_min,
        )

    def close(self) -> None:
        pass


def source_params(p: Parameters) -> tuple[dict[str, float], dict[str, float]]:
    """Parameters of the harmonic drive and load torque sources of eq. (7) for ``p``."""
    return (
        {"Tm": p.Tdm, "Tr": p.Tdr, "omega": p.omega1, "phi": p.phid},
        {"Tm": p.Tgm, "Tr": p.Tgr, "omega": p.omega2, "phi": p.phig},
    )


def sources(p: Parameters) -> tuple[object, object]:
    """The harmonic drive and load torque sources (:class:`cosim.sources.HarmonicTorque`)."""
    from cosim.sources import HarmonicTorque

    d, g = source_params(p)
    return HarmonicTorque(**d), HarmonicTorque(**g)


def fmu_params(p: Parameters, y0: np.ndarray | None, st: Settings) -> dict[str, float]:
    """The gearbox FMU's parameter values for a point: Table 1 values, h_max, the start state.

    Tdr/Tgr/phid/phig are the sources' values, so that the FMU's equilibrium start (init_mode 0)
    has the drift-free rigid-body speed; a given state starts the point with init_mode 1.
    """
    values: dict[str, float] = {k: float(v) for k, v in p.as_dict().items()}
    values["h_max"] = st.step_bound(p)
    if y0 is None:
        values["init_mode"] = 0
        values["dpsi0"] = 0.0
    else:
        values["init_mode"] = 1
        values.update({"x0_" + n: float(v) for n, v in zip(STATE_NAMES, y0, strict=True)})
    return values


def start_state(p: Parameters, kind: str) -> np.ndarray | None:
    """The start state of ``kind`` (:data:`cosim.assumptions.INITIAL_STATES`): None for
    "equilibrium" (the spec's start, the FMU's init_mode 0); "undeformed": all displacements and
    rates zero but the drift-free rigid-body speed; "zero": all 16 states zero."""
    if kind == "equilibrium":
        return None
    if kind == "undeformed":
        return np.concatenate([np.zeros(8), rigid_mode_speeds(p, drift_free_speed(p))])
    if kind == "zero":
        return np.zeros(16)
    raise ValueError(f"unknown initial state {kind!r}")


def describe(p: Parameters) -> str:
    return (
        f"omega1={p.omega1:.4g} rad/s ({p.omega1 / RPM:.4g} r/min), er={p.er * 1e6:.4g} um, "
        f"Tdr={p.Tdr:.4g} N.m"
    )


#: control parameters of the sweeps: name -> (Parameters field, unit shown, factor SI -> shown)
CONTROLS = {"omega1": ("omega1", "rad/s", 1.0), "er": ("er", "um", 1e6), "Tdr": ("Tdr", "N.m", 1.0)}


def point_params(base: Parameters, control: str, value: float) -> Parameters:
    """``base`` with the control parameter set to ``value`` (SI)."""
    if control not in CONTROLS:
        raise KeyError(f"unknown control parameter {control!r}; one of {', '.join(CONTROLS)}")
    return base.replace(**{CONTROLS[control][0]: float(value)})


def run_case(runner: PointRunner, p: Parameters, st: Settings) -> PointResult:
    """A single operating point from the spec's equilibrium (Figs 3-6, 8-10, 12-14)."""
    return runner.run_point(p, None, st.t_transient, st)


def make_runner(st: Settings, fmu: str | Path = DEFAULT_FMU) -> PointRunner:
    """The runner of ``st.backend``."""
    if st.backend == "library":
        return LibraryRunner()
    return FMURunner(fmu)


# ------------------------------------------------------------------------ FMU path
class FMURunner:
    """Operating points through the gearbox FMU and harmonic torque sources (cosim.master).

    One Master (one FMU instance) serves every point of a process: each point resets it with
    the point's parameters, sources and start state. A point is one run with three
    communication steps (:meth:`cosim.master.Master.run`'s schedule): the transient in one step,
    the Poincaré periods at T/steps_per_T, the window at T/samples_per_T. The sources hand the
    FMU their whole harmonic signals (:func:`cosim.torques.connect_torque`), so the steps change nothing in
    the trajectory: it is the library's (same grid, same torque law).
    """

    def __init__(self, fmu: str | Path = DEFAULT_FMU) -> None:
        self.fmu = Path(fmu)
        if not self.fmu.exists():
            raise FileNotFoundError(f"{self.fmu}: build it with `python -m fmu_src build`")
        self.master = None
        self.stats: dict[str, float] = {"steps": 0, "runs": 0}

    def _master(self, p: Parameters, params: dict[str, float]):
        """The process's Master, set up (first call) or reset for the point's parameters."""
        from cosim.master import Master
        from cosim.torques import connect_torque

        if self.master is None:
            drive, load = sources(p)
            m = Master(order="gauss-seidel")
            m.add_fmu("gearbox", str(self.fmu), params=params)
            m.add_source("drive", drive)
            m.add_source("load", load)
            connect_torque(m, "drive.T", "gearbox.Td")  # the whole harmonic signals
            connect_torque(m, "load.T", "gearbox.Tg")
            m.record("gearbox", list(dict.fromkeys(POINCARE_VARS + WINDOW_VARS + EXTREMES)))
            self.master = m
            d, g = source_params(p)
            self._given = {"gearbox": dict(params), "drive": d, "load": g}  # what the components hold
            return m
        # only what changed since the last run: a point's runs differ in their start state alone
        d, g = source_params(p)
        changed = {c: diff for c, ps in (("gearbox", params), ("drive", d), ("load", g))
                   if (diff := {k: v for k, v in ps.items() if self._given[c].get(k, _UNSET) != v})}
        self.master.reset(params=changed)
        for c, diff in changed.items():
            self._given[c].update(diff)
        return self.master

    def run_point(
        self, p: Parameters, y0: np.ndarray | None, t_transient: float, st: Settings
    ) -> PointResult:
        t0 = time.perf_counter()
        n_tr, n_tot = periods(p, t_transient, st)
        n_a = n_tot - st.n_window  # periods before the window
        T = p.T
        schedule = []
        if n_tr > 0:
            schedule.append((n_tr * T, n_tr * T))  # the transient: one communication step
        if n_a > n_tr:
            schedule.append((n_a * T, T / st.steps_per_T))
        schedule.append((n_tot * T, T / st.samples_per_T))
        m = self._master(p, fmu_params(p, y0, st))
        ds = m.run(n_tot * T, progress=False, schedule=schedule, as_dataset=False)
        self.stats["steps"] += len(ds["time"]) - 1
        self.stats["runs"] += 1
        k = ds["time"] / T
        on_T = np.abs(k - np.round(k)) < 1e-9
        iP = np.flatnonzero(on_T & (np.round(k) >= n_tr + 1))  # Poincaré instants (n_tr + 1 ... n_tot) T
        i_w = int(np.flatnonzero(on_T & (np.round(k) == n_a))[0])  # window start n_a T
        if len(iP) != st.n_poincare:
            raise RuntimeError(f"expected {st.n_poincare} Poincaré samples, got {len(iP)}")
        P = ds.take(_GB_POINCARE, iP)
        tP = (n_tr + 1 + np.arange(len(P))) * T
        w = {n: ds[f"gearbox.{n}"][i_w:-1].copy() for n in WINDOW_VARS}
        t = ds["time"][i_w:-1].copy()
        y_start = ds.take(_GB_STATES, slice(0, 1))[0]  # read back from the FMU at t = 0
        Yw = ds.take(_GB_STATES, slice(i_w, -1))
        ext = ds.take(_GB_EXTREMES, slice(iP[0] + 1, None))  # the steps after the first Poincaré instant
        return PointResult(
            p, y_start, P[-1, :16].copy(), tP, P, t, w, Yw, time.perf_counter() - t0,
            float(ext[:, 0].max()), float(ext[:, 1].min()),
        )

    def close(self) -> None:
        if self.master is not None:
            self.master.close()
            self.master = None


#: the recorded columns of the FMU runs (cosim.observers.Columns names); a value no parameter has
_GB_POINCARE, _GB_STATES, _GB_EXTREMES = (tuple(f"gearbox.{n}" for n in v)
                                          for v in (POINCARE_VARS, STATE_NAMES, EXTREMES))
_UNSET = object()


def classify(r: PointResult, st: Settings) -> dict:
    """Motion and impact classes of a point from measured indicators (cosim.analysis).

    Motion: Poincaré observables free of the free rotation (δ, bearing motions, shaft twists,
    scaled by b); nT when they repeat with period n <= 32 within ``st.tol`` × the window's
    attractor size; else the 0-1 test K on δ at the sections (>= 100 points) and, with
    ``st.lle_periods`` > 0, the largest Lyapunov exponent of the library's period map from the
    end state (the LLE decides when they disagree). Impact: δmax, δmin over all periods from
    the first to the last Poincaré instant (the FMU's extremes outputs), the sample fractions
    over the window.
    """
    from cosim.analysis import classify_motion, impact_class, measure_motion
    from cosim.analysis.gearbox import gearbox_period_map, observables

    p = r.params
    PO = observables(p, r.tP, r.P[:, :16])
    size = np.ptp(observables(p, r.t, r.Yw), axis=0)  # one attractor size per observable
    out: dict = {}
    try:
        measured = measure_motion(PO, size=size, tol=st.tol, observable=PO[:, 0])  # (once: the LLE adds none)
        mo = classify_motion(PO, size=size, tol=st.tol, observable=PO[:, 0], measured=measured)
        if mo.n is None and st.lle_periods > 0:
            from cosim.analysis import largest_lyapunov

            m = gearbox_period_map(p, st.step_bound(p))
            n_align = 20  # align the separation first: unbiased on periodic orbits
            ref = r.P[:, :16] if st.lle_on_record and len(r.P) > n_align + 1 else None
            n_lle = st.lle_periods if ref is None else min(st.lle_periods, len(ref) - n_align - 1)
            ly = largest_lyapunov(
                m, r.y_end, n_lle, d0=1e-6, norm_scale=m.norm_scale, period=m.T, project=m.project,
                n_align=n_align, reference=ref, stop_above=st.lle_stop or None,
            )
            mo = classify_motion(
                PO, size=size, tol=st.tol, observable=PO[:, 0], lle=ly.lle, lle_per_period=ly.lle_per_period,
                measured=measured,
            )
        out.update(
            motion=mo.cls,
            n=-1 if mo.n is None else mo.n,
            n_clusters=mo.n_clusters,
            k01=mo.k01,
            d2=mo.d2,
            lle=np.nan if mo.lle is None else mo.lle,
            reason=mo.reason,
        )
    except ValueError as exc:  # too few points for a decision
        out.update(
            motion="undecided", n=-1, n_clusters=-1, k01=np.nan, d2=np.nan, lle=np.nan, reason=str(exc)
        )
    imp = impact_class(r.w["delta"], p.b, extremes=(r.delta_max, r.delta_min))
    out.update(impact=imp.paper, contact=imp.contact, delta_max=imp.delta_max, delta_min=imp.delta_min)
    return out
