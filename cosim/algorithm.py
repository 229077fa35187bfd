"""The fixed-step co-simulation algorithm: step order and input estimation (the step schedules:
:mod:`cosim.schedule`).

Every component steps from ``t_k`` to ``t_k + H_k`` holding its inputs (zero-order hold; the
gearbox FMU has no input derivatives). ``order="gauss-seidel"``: components step in topological
order of the connection graph (feedback loops broken in declared order), so a component reads
what its upstream components already produced at ``t_{k+1}``; ``order="jacobi"``: every input
comes from the outputs at ``t_k``.

Inputs held over a step, ``inputs=``:

- ``"midpoint"``: an estimate of the input at the step's midpoint. Sources without connected
  inputs are evaluated at ``t_k + H/2`` (exactly); an FMU output already at ``t_{k+1}``
  (Gauss-Seidel upstream) enters as the mean of its values at ``t_k`` and ``t_{k+1}``, one still
  at ``t_k`` as the extrapolation ``1.5 y_k - 0.5 y_{k-1}``; an in-process source with inputs is
  evaluated at ``t_{k+1}`` from its inputs there (upstream) or extrapolated to there. With a
  step schedule the extrapolation weights follow the ratio of consecutive steps.
- ``"hold"``: the latest value (the classical zero-order hold; what fmpy.ssp and libcosim do).

Resolved once per run (:class:`Loop`): all values live in one flat float array ``Z`` (segments:
each component's outputs, its connected inputs, its integer outputs, constants); ``P`` holds the
outputs at the previous communication point. FMUs read and write their segments in place through
the host's bound calls (:mod:`cosim.fmu_host`), so a step allocates nothing. Sources without
connected inputs are evaluated once, vectorised, on the whole time grid (and its midpoints);
an FMU whose inputs all come from constant tabled outputs gets them once, at the first step.
The per-component state of the loop is a :class:`Slot`; observers (:mod:`cosim.observers`) see
``Z`` after the initialisation and after every step. When one FMU steps with inputs set once and
the only observer records, the steps after the first run in compiled code
(:mod:`cosim.fast_steps`): the same FMI calls, without the Python between them.
"""

from __future__ import annotations

import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .components import Component
from .fast_steps import compiled_rest, run_rest
from .fmu_host import CosimError

ORDERS = ("gauss-seidel", "jacobi")
INPUT_MODES = ("midpoint", "hold")

#: a gather plan entry: (input index in Z, output index in Z, weight on Z, weight on P)
Gather = tuple[int, int, float, float]


@dataclass(frozen=True)
class System:
    """What the algorithm needs of a master: components in order, the wiring, the settings."""

    components: dict[str, Component]
    order: Sequence[str]  # stepping order (Gauss-Seidel: topological)
    connections: dict[tuple[str, str], tuple[str, str]]  # (dst comp, var) -> (src comp, var)
    constants: dict[tuple[str, str], float]
    recorded: Sequence[tuple[str, str]]
    jacobi: bool
    midpoint: bool
    zero_first: bool  # fmpy.ssp's convention: every connected input 0 on the first step


class Observer(Protocol):
    """Sees the loop's values: ``prepare`` before the initialisation (may refuse with ValueError),
    ``step_complete(k)`` at ``t_k`` (k = 0 after the initialisation), ``finished()`` at the end."""

    def prepare(self, loop: Loop) -> None: ...

    def step_complete(self, k: int) -> None: ...

    def finished(self) -> None: ...


def _empty() -> slice:
    return slice(0, 0)


@dataclass(slots=True, eq=False)
class Slot:
    """One component's part of the loop: its segments of ``Z``, its gather plans, its calls."""

    comp: Any  # FMUComponent | SourceComponent
    fmu: bool
    outs: list[str]  # Real outputs kept in Z (connected or recorded)
    ins: list[str]  # connected inputs
    ints: list[str]  # recorded integer outputs (FMUs)
    tabled: bool  # a source without connected inputs: evaluated once on the whole grid
    y: slice = field(default_factory=_empty)  # outputs at t_k (t_{k+1} once stepped)
    m: slice = field(default_factory=_empty)  # tabled outputs at the step's midpoint
    u: slice = field(default_factory=_empty)  # connected inputs
    n: slice = field(default_factory=_empty)  # integer outputs
    plan: list[Gather] = field(default_factory=list)  # inputs held over a step
    plan0: list[Gather] = field(default_factory=list)  # inputs at t_0: plain copies
    extrapolate: list[tuple[int, float]] = field(default_factory=list)  # (plan entry, c): to t_k + c H_k
    static_in: bool = False  # inputs constant over the run: set once, at the first step
    tab_y: np.ndarray | None = None
    tab_m: np.ndarray | None = None
    read_y: Any = None  # FMU: fmi2GetReal of outs into Z[y]
    read_n: Any = None  # FMU: fmi2GetInteger of ints into nbuf
    nbuf: Any = None
    write_u: Any = None  # FMU: fmi2SetReal of ins from Z[u]
    step: Any = None  # FMU: fmi2DoStep(t, H, 1)


class Loop:
    """The resolved step loop of one run over the communication points ``times``."""

    def __init__(self, system: System, times: np.ndarray) -> None:
        self.sys = system
        comps = system.components
        self.seq = [comps[c] for c in system.order]
        self.slots: dict[str, Slot] = {}
        self._layout()
        self._plans()
        self._plans0 = {name: list(s.plan) for name, s in self.slots.items()}  # (_rescale edits plans)
        self.restart(times)

    def restart(self, times: np.ndarray) -> None:
        """Ready for a run over ``times``: values and plans as resolved (the constant inputs'
        values as the system has them now), the FMUs' calls still bound to the same ``Z``."""
        self.times = times
        self.n = len(times) - 1
        self.Hs = np.diff(times)
        self.stats: dict[str, float] = {}
        self.Z[:] = 0.0
        self.P[:] = 0.0
        for key, j in self.const_idx.items():
            self.Z[j] = self.sys.constants[key]
        for name, s in self.slots.items():
            s.plan[:] = self._plans0[name]

    # ------------------------------------------------------------------ layout
    def _layout(self) -> None:
        sys_, comps = self.sys, self.sys.components
        mid = sys_.midpoint
        need_out: dict[str, list[str]] = {c: [] for c in comps}
        for (_dc, _dv), (sc, sv) in sys_.connections.items():
            if sv not in need_out[sc]:
                need_out[sc].append(sv)
        for cn, vn in sys_.recorded:
            v = comps[cn].vars[vn]
            if v.causality == "output" and v.type == "Real" and vn not in need_out[cn]:
                need_out[cn].append(vn)
        for c in self.seq:
            ins = [v for v in c.inputs if (c.name, v) in sys_.connections]
            ints = (
                [vn for cn, vn in sys_.recorded
                 if cn == c.name and c.vars[vn].causality == "output" and c.vars[vn].type != "Real"]
                if c.kind == "fmu"
                else []
            )
            self.slots[c.name] = Slot(c, c.kind == "fmu", need_out[c.name], ins, ints,
                                      tabled=c.kind == "source" and not ins)
        # layout: all tabled outputs, then all tabled midpoints (two contiguous blocks), then the rest
        off = 0
        tabled = [s for s in self.slots.values() if s.tabled]
        for s in tabled:
            s.y, off = slice(off, off + len(s.outs)), off + len(s.outs)
        for s in tabled:
            size = len(s.outs) if mid else 0
            s.m, off = slice(off, off + size), off + size
        self.ty = slice(tabled[0].y.start if tabled else 0, tabled[-1].y.stop if tabled else 0)
        self.tm = slice(tabled[0].m.start if tabled else 0, tabled[-1].m.stop if tabled else 0)
        for s in self.slots.values():
            if s.tabled:
                s.u = s.n = slice(off, off)
                continue
            s.y, off = slice(off, off + len(s.outs)), off + len(s.outs)
            s.u, off = slice(off, off + len(s.ins)), off + len(s.ins)
            s.n, off = slice(off, off + len(s.ints)), off + len(s.ints)
            s.m = slice(off, off)
        self.const_idx: dict[tuple[str, str], int] = {}
        for key in sys_.constants:
            self.const_idx[key], off = off, off + 1
        self.Z = np.zeros(max(off, 1))
        self.P = np.zeros_like(self.Z)
        for key, j in self.const_idx.items():
            self.Z[j] = sys_.constants[key]
        base = self.Z.ctypes.data
        for c in self.seq:
            s = self.slots[c.name]
            if s.fmu:
                h = c.host
                s.read_y = h.real_reader(s.outs, base + 8 * s.y.start)
                s.write_u = h.real_writer(s.ins, base + 8 * s.u.start)
                s.read_n, s.nbuf = h.integer_reader(s.ints)
                s.step = h.stepper()

    def _plans(self) -> None:
        """Gather plans: where each connected input takes its value from, with which weights."""
        sys_ = self.sys
        mid = sys_.midpoint
        pos = {c.name: i for i, c in enumerate(self.seq)}
        for c in self.seq:
            s = self.slots[c.name]
            for j, v in enumerate(s.ins):
                sc, sv = sys_.connections[(c.name, v)]
                ss = self.slots[sc]
                uj = s.u.start + j
                i = ss.outs.index(sv)
                s.plan0.append((uj, ss.y.start + i, 1.0, 0.0))  # initial values: plain copies
                upstream = not sys_.jacobi and pos[sc] < pos[c.name]
                if ss.tabled and mid and s.fmu:
                    s.plan.append((uj, ss.m.start + i, 1.0, 0.0))  # the source at the midpoint
                    continue
                yi = ss.y.start + i
                if not mid:
                    w = (1.0, 0.0)
                elif s.fmu:  # held over the step: estimate at t_k + H/2
                    w = (0.5, 0.5) if upstream else (1.5, -0.5)
                    if not upstream:
                        s.extrapolate.append((len(s.plan), 0.5))
                else:  # an algebraic source answers at t_{k+1}: estimate there
                    w = (1.0, 0.0) if upstream else (2.0, -1.0)
                    if not upstream:
                        s.extrapolate.append((len(s.plan), 1.0))
                s.plan.append((uj, yi, *w))

    def index(self, component: str, variable: str) -> int:
        """Where a recordable variable's value is in ``Z`` (ValueError for an unconnected input)."""
        s = self.slots[component]
        v = self.sys.components[component].vars[variable]
        key = (component, variable)
        if v.causality == "output" and v.type == "Real":
            return s.y.start + s.outs.index(variable)
        if v.causality == "output":
            return s.n.start + s.ints.index(variable)
        if key in self.sys.connections:
            return s.u.start + s.ins.index(variable)
        if key in self.sys.constants:
            return self.const_idx[key]
        raise ValueError(f"{component}.{variable} is an unconnected input: it cannot be recorded")

    # ------------------------------------------------------------------ pieces
    def _fmu_read(self, s: Slot, t: float) -> None:
        if s.outs:
            st = s.read_y()
            if st > 1:
                s.comp.host.check(st, "fmi2GetReal", t)
        k = len(s.ints)
        if k:
            st = s.read_n()
            if st > 1:
                s.comp.host.check(st, "fmi2GetInteger", t)
            self.Z[s.n] = s.nbuf[:k]

    def _src_out(self, s: Slot, t: float) -> None:
        """A source with connected inputs: set them, read its outputs at t."""
        c = s.comp
        obj, Z = c.obj, self.Z
        y0 = s.y.start
        try:
            for j, v in enumerate(s.ins):
                obj.set(v, Z[s.u.start + j])
            out = obj.evaluate(t)
        except Exception as exc:
            raise CosimError(c.name, t, f"{type(exc).__name__}: {exc}") from exc
        for i, v in enumerate(s.outs):
            Z[y0 + i] = out[v]

    def _src_step(self, s: Slot, t: float, H: float) -> None:
        c = s.comp
        try:
            c.obj.do_step(t, H)
        except Exception as exc:
            raise CosimError(c.name, t, f"{type(exc).__name__}: {exc}") from exc

    def _rescale(self, ratio: float) -> None:
        """Extrapolation weights for a step H_k = ratio · H_{k-1}: y_k + c ratio (y_k − y_{k−1})."""
        for s in self.slots.values():
            for j, c in s.extrapolate:
                uj, yi, _, _ = s.plan[j]
                s.plan[j] = (uj, yi, 1.0 + c * ratio, -c * ratio)

    def _tabulate(self, s: Slot, t0: float) -> None:
        c = s.comp
        tk = self.times
        tm = tk[:-1] + 0.5 * self.Hs
        try:
            ok = c.obj.evaluate(tk)
            om = c.obj.evaluate(tm) if s.m.stop > s.m.start else None
        except Exception as exc:
            raise CosimError(c.name, t0, f"{type(exc).__name__}: {exc}") from exc

        def table(out: dict, tt: np.ndarray) -> np.ndarray:
            T = np.empty((tt.size, len(s.outs)))
            for j, v in enumerate(s.outs):
                T[:, j] = out[v]  # (a constant output broadcast down its column)
            return T

        s.tab_y = table(ok, tk)
        s.tab_m = table(om, tm) if om is not None else np.empty((tm.size, 0))

    def _static_inputs(self, s: Slot, still: np.ndarray | None) -> bool:
        """True when every input of ``s`` comes from a tabled source output that is the same at
        every communication point and midpoint of the run (FMI inputs keep their values).

        ``still``: per column of the tabled outputs (the grid block ``ty`` and the midpoint block
        ``tm`` have the same column order), whether it keeps its first value (:meth:`_still`)."""
        if not s.ins or still is None:
            return False
        for _uj, yi, _wa, _wb in s.plan:
            block = next((b for b in (self.ty, self.tm) if b.start <= yi < b.stop), None)
            if block is None or not still[yi - block.start]:
                return False
        return True

    @staticmethod
    def _still(TY: np.ndarray | None, TM: np.ndarray | None) -> np.ndarray | None:
        """For :meth:`_static_inputs`: per column, whether TY and TM (when given) equal TY's first
        row throughout."""
        if TY is None:
            return None
        v = TY[0]
        still = np.all(TY == v, axis=0)
        if TM is not None:
            still &= np.all(TM == v, axis=0)
        return still

    def _gather(self, plan: list[Gather]) -> None:
        Z, P = self.Z, self.P
        for uj, yi, a, b in plan:
            Z[uj] = a * Z[yi] + b * P[yi] if b else Z[yi]

    def _start(self) -> None:
        sys_ = self.sys
        t0 = float(self.times[0])
        for c in self.seq:
            s = self.slots[c.name]
            fixed = {v: x for (cn, v), x in sys_.constants.items() if cn == c.name}
            if s.fmu:
                c.start(t0, fixed)
            else:
                try:
                    for k, x in fixed.items():
                        c.obj.set(k, x)
                    c.obj.setup(t0)
                except Exception as exc:
                    raise CosimError(c.name, t0, f"setup failed: {type(exc).__name__}: {exc}") from exc
                if s.tabled:
                    self._tabulate(s, t0)
                    self.Z[s.y] = s.tab_y[0]
        for s in self.slots.values():  # FMU outputs after initialisation
            if s.fmu:
                self._fmu_read(s, t0)
        for s in self.slots.values():  # then sources with inputs, from those initial outputs
            if not s.fmu and not s.tabled:
                self._gather(s.plan0)
                self._src_out(s, t0)
        for s in self.slots.values():  # recorded FMU inputs at t_0: the connected initial values
            if s.fmu:
                self._gather(s.plan0)
        self.P[:] = self.Z

    # -------------------------------------------------------------------- loop
    def run(self, observers: Sequence[Observer] = (), recorder_only: bool = False) -> dict[str, float]:
        """Initialise, take every step; the observers see each communication point. Returns
        (and keeps in ``stats``) the loop's timings. ``recorder_only``: the one observer is a
        :class:`cosim.observers.Recorder` (the caller's own), so the steps may run in compiled
        code (:mod:`cosim.fast_steps`)."""
        n = self.n
        times, Hs = self.times.tolist(), self.Hs.tolist()
        perf = _time.perf_counter
        for o in observers:
            o.prepare(self)
        self._start()
        notify = [o.step_complete for o in observers]
        for f in notify:
            f(0)
        Z, P = self.Z, self.P
        jacobi, zero_first = self.sys.jacobi, self.sys.zero_first
        seq = [self.slots[c.name] for c in self.seq]
        tabled = [s for s in seq if s.tabled]
        TY = np.hstack([s.tab_y for s in tabled]) if tabled else None
        TM = np.hstack([s.tab_m for s in tabled]) if tabled and self.sys.midpoint else None
        ty, tm = self.ty, self.tm
        steppers = [s for s in seq if not s.tabled]
        plans = [s.plan for s in steppers]
        still = self._still(TY, TM)
        for s in steppers:  # inputs fed only by constant tabled outputs: set once, at the first step
            s.static_in = s.fmu and not zero_first and self._static_inputs(s, still)
        # tabled sources whose outputs never change (e.g. a harmonic torque handed over whole): Z
        # holds them from the start; P (the values before a step) only feeds extrapolating inputs
        moving = not all(T is None or bool((T == T[0]).all()) for T in (TY, TM))
        if not moving and TM is not None:
            Z[tm] = TM[0]
        keep_P = any(wb for s in steppers for *_, wb in s.plan) or any(s.extrapolate for s in steppers)
        fast = compiled_rest(self.n, steppers, observers, moving, keep_P) if recorder_only else None
        fmu_time = io_time = 0.0
        changed = False  # the weights hold the ratio of a real step change (not a float's spacing)
        wall0 = perf()
        for k in range(n):
            if k == 1 and fast is not None:  # the rest in compiled code: the same FMI calls
                a = perf()
                try:
                    run_rest(*fast, self.times, self.Hs, self.Z)
                finally:
                    fmu_time += perf() - a
                break
            t, H = times[k], Hs[k]
            if keep_P and k and (H != Hs[k - 1] or changed):  # a new step size: the extrapolations follow
                ratio = H / Hs[k - 1]
                self._rescale(ratio)
                changed = abs(ratio - 1.0) > 1e-9
            if moving and TM is not None:  # tabled sources at this step's midpoint
                Z[tm] = TM[k]
            if moving and TY is not None and not jacobi:  # Gauss-Seidel: upstream, already at t_{k+1}
                P[ty] = Z[ty]
                Z[ty] = TY[k + 1]
            first_zero = k == 0 and zero_first
            if first_zero:  # fmpy.ssp's convention: every connected input starts at 0
                for s in steppers:
                    Z[s.u] = 0.0
            elif jacobi:
                for plan in plans:
                    for uj, yi, wa, wb in plan:
                        Z[uj] = wa * Z[yi] + wb * P[yi] if wb else Z[yi]
            for s in steppers:
                if not (jacobi or first_zero or (k and s.static_in)):  # (static: gathered at k = 0)
                    for uj, yi, wa, wb in s.plan:
                        Z[uj] = wa * Z[yi] + wb * P[yi] if wb else Z[yi]
                if keep_P:
                    P[s.y] = Z[s.y]
                if s.fmu:
                    a = perf()
                    if s.ins and not (k and s.static_in):
                        st = s.write_u()
                        if st > 1:
                            s.comp.host.check(st, "fmi2SetReal", t)
                    b = perf()
                    st = s.step(t, H, 1)
                    e = perf()
                    if st > 1:
                        s.comp.host.check(st, f"fmi2DoStep(t={t:.9g} s, H={H:.9g} s)", t)
                    self._fmu_read(s, times[k + 1])
                    f = perf()
                    fmu_time += e - b
                    io_time += (b - a) + (f - e)
                else:
                    self._src_step(s, t, H)
                    self._src_out(s, times[k + 1])
            if moving and TY is not None and jacobi:  # Jacobi readers took t_k already
                P[ty] = Z[ty]
                Z[ty] = TY[k + 1]
            for f in notify:
                f(k + 1)
        wall = perf() - wall0
        for o in observers:
            o.finished()
        for s in seq:
            if s.tabled:
                s.comp.obj.time = times[-1]  # the clock, as if stepped
        self.stats = {
            "loop_s": wall,
            "fmu_doStep_s": fmu_time,
            "fmu_io_s": io_time,
            "steps": n,
            "compiled_steps": n - 1 if fast is not None else 0,  # (their FMI calls: in fmu_doStep_s)
            "master_us_per_step": (wall - fmu_time - io_time) / n * 1e6,
            "fmu_doStep_us_per_step": fmu_time / n * 1e6,
            "fmu_io_us_per_step": io_time / n * 1e6,
        }
        return self.stats


__all__ = [
    "INPUT_MODES", "ORDERS", "Loop", "Observer", "Slot", "System",
]
