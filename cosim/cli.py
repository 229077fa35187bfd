"""``gearbox-cosim``: command line of the co-simulation harness.

``gearbox-cosim run``: the gearbox FMU driven by a harmonic (eq. 7) or wind-turbine drive torque
and loaded by a harmonic, region-2 (K ω²) or slip-law generator, co-simulated by
:class:`cosim.master.Master`; writes a netCDF file and a PNG figure (torques, speeds, δ with the
±b band, Fm). Speeds may be given in r/min (``--rpm``) or rad/s (``--omega``); everything inside
is SI. ``reproduce``, ``sweep`` and ``orbits`` are added when :mod:`cosim.reproduce` / :mod:`cosim.sweep` /
:mod:`cosim.orbits` exist.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import sys
from pathlib import Path

from fmu_src import fmu_path

#: ``gearbox-cosim --help``: plain text (the module docstring above is reST, for the API docs)
DESCRIPTION = (
    "Co-simulation harness of the spur gear-rotor-bearing gearbox FMU: run one co-simulation "
    "with drive and load torque sources, reproduce the paper's studies, sweep parameters. "
    "Speeds in r/min (--rpm) or rad/s (--omega); SI units everywhere else."
)
DEFAULT_FMU = fmu_path("GearRotorBearing")
LOADS = {"harmonic": 0, "region2": 1, "slip": 2}


def _positive(kind: type = float):
    def conv(s: str):
        v = kind(s)
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{s!r} must be > 0")
        return v

    return conv


def add_run_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "run",
        help="co-simulate the gearbox with torque sources; write netCDF + PNG",
        description="Co-simulate the gearbox FMU with a drive and a load source.",
    )
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--rpm", type=_positive(), help="input speed omega1 [r/min] (default 500)")
    speed.add_argument("--omega", type=_positive(), help="input speed omega1 [rad/s]")
    p.add_argument(
        "--drive",
        choices=("harmonic", "wind"),
        default="harmonic",
        help="drive torque: harmonic Tdm + Tdr sin(omega1 t) (eq. 7) or wind turbine",
    )
    p.add_argument(
        "--wind-class", choices=("A", "B", "C"), default="A", help="IEC 61400-1 turbulence category"
    )
    p.add_argument("--wind-speed", type=_positive(), default=10.0, help="mean wind speed at hub height [m/s]")
    p.add_argument("--seed", type=int, default=1, help="random seed of the wind series")
    p.add_argument(
        "--wind-feedback",
        action="store_true",
        help="rotor speed from the gearbox drive speed omega_d (default: constant rotor speed)",
    )
    p.add_argument(
        "--load",
        choices=tuple(LOADS),
        default=None,
        help="load law: harmonic (eq. 7), region2 (K omega_g^2), slip (Tgm + k (omega_g - omega_sync)); "
        "default harmonic with the harmonic drive, slip with the wind drive",
    )
    p.add_argument("--Tdm", type=float, default=None, help="mean drive torque [N.m] (default Table 1)")
    p.add_argument("--Tdr", type=float, default=None, help="drive torque fluctuation [N.m] (harmonic drive)")
    p.add_argument("--Tgm", type=float, default=None, help="mean load torque [N.m] (harmonic and slip loads)")
    p.add_argument("--Tgr", type=float, default=None, help="load torque fluctuation [N.m] (harmonic load)")
    p.add_argument("--slip", type=_positive(), default=0.02, help="slip at the nominal load (slip law) [1]")
    p.add_argument("--t-stop", type=_positive(), default=1.0, help="stop time [s]")
    p.add_argument(
        "--step", type=_positive(), default=None, help="communication step [s] (default: master's)"
    )
    p.add_argument("--order", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    p.add_argument(
        "--inputs",
        choices=("midpoint", "hold"),
        default="midpoint",
        help="input estimate held over a step (see cosim.master)",
    )
    p.add_argument(
        "--fmu", type=Path, default=DEFAULT_FMU, help="gearbox FMU (built if the default is missing)"
    )
    p.add_argument("--out", type=Path, default=Path("results") / "run.nc", help="netCDF file to write")
    p.add_argument("--figure", type=Path, default=None, help="PNG to write (default: --out with .png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def build_master(args: argparse.Namespace):
    """The Master of a ``run`` (gearbox + drive + load), not yet run; and the gearbox parameters.

    Talks to the gearbox only through FMI: the defaults (Table 1) are the FMU's start values.
    """
    from .master import Master
    from .sources import RPM, GeneratorLoad, HarmonicTorque, WindTorque
    from .torques import connect_torque

    fmu = Path(args.fmu)
    if not fmu.exists() and fmu.resolve() == DEFAULT_FMU.resolve():
        from fmu_src.build import build_gearbox

        build_gearbox(DEFAULT_FMU.parent)
    omega1 = args.omega if args.omega is not None else (args.rpm if args.rpm is not None else 500.0) * RPM
    load = args.load or ("slip" if args.drive == "wind" else "harmonic")
    m = Master(**({"step": args.step} if args.step else {}), order=args.order, inputs=args.inputs)
    try:
        m.add_fmu("gearbox", fmu)
        d = m.parameters("gearbox")
        p = {
            "omega1": omega1,
            "Tdm": d["Tdm"] if args.Tdm is None else args.Tdm,
            "Tdr": (d["Tdr"] if args.Tdr is None else args.Tdr) if args.drive == "harmonic" else 0.0,
            "Tgm": d["Tgm"] if args.Tgm is None else args.Tgm,
            "Tgr": (d["Tgr"] if args.Tgr is None else args.Tgr) if load == "harmonic" else 0.0,
        }
        m.reset({"gearbox": p})  # Tdr/Tgr also set the drift-free initial speed (init_mode 0)
        p = m.parameters("gearbox")
        w2 = omega1 * p["z1"] / p["z2"]
        if args.drive == "harmonic":
            m.add_source("drive", HarmonicTorque(Tm=p["Tdm"], Tr=p["Tdr"], omega=omega1, phi=p["phid"]))
        else:
            m.add_source(
                "drive",
                WindTorque(
                    V_mean=args.wind_speed,
                    turbulence_class=args.wind_class,
                    seed=args.seed,
                    omega1=omega1,
                    Tdm=p["Tdm"],
                    speed_feedback=int(args.wind_feedback),
                ),
            )
            if args.wind_feedback:
                m.connect("gearbox.omega_d", "drive.omega_d")
            else:
                m.leave_unconnected("drive.omega_d")
        m.add_source(
            "load",
            GeneratorLoad(
                law=LOADS[load],
                Tgm=p["Tgm"],
                Tgr=p["Tgr"],
                omega2=w2,
                phig=p["phig"],
                K=p["Tgm"] / w2**2,
                k=p["Tgm"] / (args.slip * w2),
                omega_sync=w2,
            ),
        )
        connect_torque(m, "drive.T", "gearbox.Td")
        connect_torque(m, "load.Tg", "gearbox.Tg")
        m.connect("gearbox.omega_g", "load.omega_g")
        m.record(
            "gearbox", ["delta", "delta_dot", "Fm", "omega_d", "omega_g", "x1", "y1", "x2", "y2", "contact"]
        )
        m.record("drive")
        m.record("load")
    except BaseException:
        m.close()
        raise
    return m, p, load


def figure(ds, b: float, path: str | Path) -> Path:
    """Torques, speeds (r/min), δ (µm) with the ±b band, Fm (kN) against time; written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import save_png
    from .sources import RPM

    t = ds["time"].values
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(t, ds["drive.T"].values, lw=0.8, label="drive Td")
    ax[0].plot(t, ds["load.Tg"].values, lw=0.8, label="load Tg")
    ax[0].set_ylabel("torque [N·m]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, ds["gearbox.omega_d"].values / RPM, lw=0.8, label="drive shaft omega_d")
    ax[1].plot(t, ds["gearbox.omega_g"].values / RPM, lw=0.8, label="load shaft omega_g")
    ax[1].set_ylabel("speed [r/min]")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].axhspan(-b * 1e6, b * 1e6, color="0.85", label="backlash ±b")
    ax[2].plot(t, ds["gearbox.delta"].values * 1e6, lw=0.6, color="C3", label="delta")
    ax[2].set_ylabel("DTE delta [µm]")
    ax[2].legend(loc="upper right", fontsize=8)
    ax[3].plot(t, ds["gearbox.Fm"].values * 1e-3, lw=0.6, color="C2")
    ax[3].set_ylabel("mesh force Fm [kN]")
    ax[3].set_xlabel("time t [s]")
    fig.suptitle(f"co-simulation: {ds.attrs.get('components', '')}", fontsize=9)
    return save_png(fig, path)


def cmd_run(args: argparse.Namespace) -> int:
    from .master import save

    m, p, load = build_master(args)
    with m:
        ds = m.run(args.t_stop, progress=False if args.no_progress else None)
    ds.attrs.update(drive=args.drive, load=load, rpm=p["omega1"] * 60 / (2 * math.pi))
    if args.drive == "wind":
        ds.attrs.update(wind_class=args.wind_class, wind_speed=args.wind_speed, seed=args.seed)
    out = save(ds, args.out)
    fig = figure(ds, p["b"], args.figure or Path(args.out).with_suffix(".png"))
    st = m.last_loop_stats
    print(
        f"wrote {out} and {fig}: {st['steps']} steps of {m.step:g} s in {st['loop_s']:.2f} s "
        f"(FMU doStep {st['fmu_doStep_us_per_step']:.1f} µs/step, FMU get/set {st['fmu_io_us_per_step']:.1f} "
        f"µs/step, master {st['master_us_per_step']:.1f} µs/step)"
    )
    return 0


def _optional(name: str):
    """The module if it exists; a module that fails to import is reported when its command is used."""
    if importlib.util.find_spec(name) is None:
        return None
    try:
        return importlib.import_module(name)
    except Exception as exc:  # keep `run` usable when another subcommand is broken
        return exc


def parser() -> tuple[argparse.ArgumentParser, dict]:
    ap = argparse.ArgumentParser(prog="gearbox-cosim", description=DESCRIPTION)
    sub = ap.add_subparsers(dest="command", required=True)
    add_run_parser(sub)
    extra = {}
    commands = (("reproduce", "cosim.reproduce"), ("sweep", "cosim.sweep"), ("orbits", "cosim.orbits"),
                ("forensics", "cosim.forensics"))
    for cmd, mod_name in commands:
        mod = _optional(mod_name)
        if isinstance(mod, Exception):
            sub.add_parser(cmd, help=f"(unavailable: {mod_name} failed to import)")
            extra[cmd] = mod
        elif mod is not None:
            mod.add_parser(sub)
            extra[cmd] = mod
    return ap, extra


def main(argv: list[str] | None = None) -> int:
    ap, extra = parser()
    args = ap.parse_args(argv)
    if args.command == "run":
        try:
            return cmd_run(args)
        except (ValueError, KeyError, FileNotFoundError) as exc:
            print(f"gearbox-cosim run: error: {exc}", file=sys.stderr)
            return 2
    mod = extra[args.command]
    if isinstance(mod, Exception):
        print(f"gearbox-cosim {args.command}: unavailable: {type(mod).__name__}: {mod}", file=sys.stderr)
        return 2
    rc = mod.main(args)
    return 0 if rc is None else int(rc)


if __name__ == "__main__":
    sys.exit(main())
