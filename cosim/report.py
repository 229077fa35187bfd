"""The reproduction report: render the claims (:mod:`cosim.claims`), their causes
(:mod:`cosim.causes`), the assumption scans (:mod:`cosim.scans`) and the figures into one
self-contained HTML file from the template ``templates/report.html.j2`` (jinja2).

Nothing is decided here: verdicts come from the checks, causes from the measurements.
"""

from __future__ import annotations

import base64
import io
import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from . import claims as cl
from .checks import VERDICTS, Data, case_spectrum, cls, params

TEMPLATE = "report.html.j2"


# --------------------------------------------------------------------- figures
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def case_figures(cases: dict[str, xr.Dataset]) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plots

    figs: dict[str, bytes] = {}
    c5 = cases.get("500rpm")
    if c5 is not None:
        p = params(c5)
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
        n = int(round(3 * p.T / float(c5.time[1] - c5.time[0])))
        t = c5.time.values[:n]
        ax[0].plot(t, c5.theta_d.values[:n] * 1e3, label="θd")
        ax[0].plot(t, c5.theta_1.values[:n] * 1e3, label="θ1")
        ax[0].set_xlabel("time t [s]")
        ax[0].set_ylabel("rotation deviation [mrad]")
        ax[0].legend()
        ax[1].plot(t, c5.x1.values[:n] * 1e6, label="x1")
        ax[1].plot(t, c5.y1.values[:n] * 1e6, label="y1")
        ax[1].set_xlabel("time t [s]")
        ax[1].set_ylabel("displacement [µm]")
        ax[1].legend()
        fig.suptitle("Fig. 3: waveforms at 500 r/min (FMU)")
        figs["fig3"] = _png(fig)
    titles = {
        "500rpm": "Fig. 4: 500 r/min",
        "5000rpm": "Fig. 5: 5000 r/min",
        "er20": "Fig. 8: e_r = 20 µm",
        "er80": "Fig. 9: e_r = 80 µm",
        "Tdr100": "Fig. 12: T_dr = 100 N·m",
        "Tdr500": "Fig. 13: T_dr = 500 N·m",
    }
    for name, title in titles.items():
        ds = cases.get(name)
        if ds is None:
            continue
        p = params(ds)
        fig, ax = plt.subplots(2, 2, figsize=(11, 7))
        t = ds.time.values
        n = min(len(t), int(round(4 * p.T / float(t[1] - t[0]))))
        ax[0, 0].plot(t[:n], ds.x1.values[:n] * 1e6, lw=0.7)
        ax[0, 0].set_xlabel("time t [s]")
        ax[0, 0].set_ylabel("x1 [µm]")
        plots.spectrum(
            case_spectrum(ds, "x1"), ax=ax[0, 1], f_max=3.2 * p.z1 * p.omega1 / (2 * math.pi), log=True
        )
        plots.phase_portrait(
            t, ds.x1.values, ds.x1_dot.values, ax=ax[1, 0], name="x1", T=p.T, t_transient=t[0]
        )
        plots.delta_band(t[:n], ds.delta.values[:n], p.b, ax=ax[1, 1])
        fig.suptitle(
            f"{title} — waveform, spectrum, phase portrait, δ (FMU); motion {cls(ds, 'motion')}, "
            f"impact {cls(ds, 'impact')}"
        )
        fig.tight_layout()
        figs[title.split(":")[0].replace(". ", "").lower()] = _png(fig)
    for key, (a, b, lab) in {
        "fig6": ("500rpm", "5000rpm", ("500 r/min", "5000 r/min")),
        "fig10": ("er20", "er80", ("e_r = 20 µm", "e_r = 80 µm")),
        "fig14": ("Tdr100", "Tdr500", ("T_dr = 100 N·m", "T_dr = 500 N·m")),
    }.items():
        if a in cases and b in cases:
            fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
            for k, nm in enumerate((a, b)):
                ds = cases[nm]
                p = params(ds)
                t = ds.time.values
                n = min(len(t), int(round(4 * p.T / float(t[1] - t[0]))))
                plots.mesh_force(t[:n], ds.Fm.values[:n], ax=ax[k])
                ax[k].set_title(lab[k])
            fig.suptitle(f"Fig. {key[3:]}: mesh force (FMU)")
            fig.tight_layout()
            figs[key] = _png(fig)
    return figs


def sweep_figures(sweeps: dict[str, xr.Dataset]) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plots
    from .analysis import Bifurcation, Waterfall

    figs = {}
    labels = {"fig7": ("ω", "rad/s", 1.0), "fig11": ("e_r", "µm", 1e6), "fig15": ("T_dr", "N·m", 1.0)}
    for key, ds in sweeps.items():
        name, unit, factor = labels[key]
        v = ds.value.values * factor
        fig, ax = plt.subplots(2, 2, figsize=(12, 9))
        fr = 1.0 / ds["T"].sel(branch="up").values  # z1 = z2: T = 2π/ω1
        order = ds.order.values
        for j, br in enumerate(("up", "down")):
            A = ds.A_x1.sel(branch=br).values
            f_common = order * float(np.nanmean(fr)) if key != "fig7" else order
            wf = Waterfall(v, f_common, A, name, unit, "m", "x1", fr)
            f_max = 3 * 20 + 2  # orders: to 3 f_m (z1 = 20), the paper's range
            plots.waterfall(wf, ax=ax[0, j], x="Hz", f_max=f_max if key == "fig7" else f_max * np.nanmean(fr))
            if key == "fig7":
                ax[0, j].set_ylabel("frequency f / f_r [1]")
            ax[0, j].set_title(f"{br} sweep: spectrum of x1")
            P = ds.poincare.sel(branch=br, var="x1").values
            bif = Bifurcation(
                v,
                list(P),
                name,
                unit,
                "x1",
                "m",
                [str(c) for c in ds.motion.sel(branch=br).values],
            )
            plots.bifurcation_diagram(bif, ax=ax[1, j])
            y = P[np.isfinite(P)] * 1e6  # µm, as displayed
            lo, hi = np.percentile(y, [1, 99]) if y.size else (0.0, 1.0)
            pad = 0.2 * (hi - lo) + 1e-9
            clipped = y.size and (y.min() < lo - pad or y.max() > hi + pad)
            if clipped:
                ax[1, j].set_ylim(lo - pad, hi + pad)
            ax[1, j].set_title(
                f"{br}: bifurcation, x1 at t = kT"
                + ("\n(axis clipped to 1-99 % of the points)" if clipped else ""), fontsize=10
            )
        fig.suptitle(
            f"Fig. {key[3:]}: waterfall and bifurcation diagram over {name} (FMU, up/down continuation)"
        )
        fig.tight_layout()
        figs[key] = _png(fig)
    return figs



def our_ranges(ds: xr.Dataset, factor: float, branch: str = "up") -> list[tuple[float, float, str]]:
    """Contiguous ranges of one motion family (nT / quasi-periodic / chaotic) along a branch."""
    from .checks import periodic

    v = ds.value.values * factor
    c = ["nT" if periodic(x) else x for x in ds.motion.sel(branch=branch).values]
    out = []
    start = 0
    for i in range(1, len(c) + 1):
        if i == len(c) or c[i] != c[start]:
            out.append((v[start], v[i - 1], c[start]))
            start = i
    return out


def sweep_tables(sweeps: dict[str, xr.Dataset]) -> list[dict]:
    """Per sweep: the paper's ranges beside our classes, up/down differences, our ranges."""
    out = []
    for key, ds in sweeps.items():
        if key not in cl.SWEEP_RANGES:
            continue
        ranges, factor, _, lab = cl.SWEEP_RANGES[key]
        m = ds.poincare.sel(var="x1").mean("k")
        diff = np.abs(m.sel(branch="up") - m.sel(branch="down")).values
        scale = float(np.nanmax(np.abs(ds.poincare.sel(var="x1").values))) or 1.0
        cls_diff = ds.motion.sel(branch="up").values != ds.motion.sel(branch="down").values
        n_co = int(np.sum((diff > 0.05 * scale) | cls_diff))
        title = f"Fig. {key[3:]}"
        if ds.attrs.get("label"):
            title += f" ({ds.attrs['label']})"
        out.append({
            "title": title, "axis": lab, "rows": cl.range_table(ds, ranges, factor),
            "n_co": n_co, "n": ds.sizes["value"],
            "ours": "; ".join(f"{a:g}-{b:g}: {c}" for a, b, c in our_ranges(ds, factor)),
        })
    return out


def render(context: dict) -> str:
    """The report's HTML from the template and ``context``."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("cosim", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template(TEMPLATE).render(**context)


def _label(a, v) -> str:
    """A chosen value's label; values read back from scans.json are strings."""
    if isinstance(v, str) and isinstance(a.prior, float):
        v = float(v)
    return a.label(v)


def _b64(png: bytes) -> str:
    return base64.b64encode(png).decode()


def write_report(cases: dict[str, xr.Dataset], sweeps: dict[str, xr.Dataset], meta: dict, out: Path,
                 scan=None, forensics: dict | None = None, extra_sweeps: dict | None = None) -> Path:
    """Claims with verdicts and causes, scans, range tables and figures: ``out/report.html``.

    ``scan``: a :class:`cosim.scans.ScanResult` (its choices set the signals read);
    ``extra_sweeps``: sweeps at the assumptions' other values, shown beside the primary ones.
    The orbit section ``out/orbits.html`` (written beside ``orbits.nc`` by ``gearbox-cosim orbits
    --out <run>/orbits.nc``), when present, is included.
    """
    from . import causes
    from . import scans as sc
    from .assumptions import ASSUMPTIONS

    out = Path(out)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    saved = {}
    if scan is None and (out / "scans.json").exists():  # a report rebuilt from an earlier run's data
        saved = json.loads((out / "scans.json").read_text(encoding="utf-8"))
    if scan is None and saved.get("scans") and all("raw" in e for e in saved["scans"]):
        scan = sc.ScanResult.from_table(saved)  # the causes quote the scans' margins
    choice = scan.choice if scan is not None else saved.get("choices", {})
    how = scan.how if scan is not None else saved.get("how", {})
    d = Data(cases, sweeps, spectrum_signal=choice.get("spectrum_signal", "x1"),
             waterfall_signal=choice.get("waterfall_signal", "x1"))
    beside = []
    for label, sw in (extra_sweeps or {}).items():
        d2 = Data(cases, sw, spectrum_signal=d.spectrum_signal, waterfall_signal=d.waterfall_signal)
        beside += [{"label": label, "row": r} for r in cl.evaluate(d2) if r.claim.study.startswith("sweep:")
                   and sw[r.claim.study[6:]] is not sweeps.get(r.claim.study[6:])]
    rows = cl.evaluate(d)
    for r in rows:
        r.cause = causes.cause(r, d, scan, forensics, [b for b in beside if b["row"].claim.id == r.claim.id])
    rows.sort(key=lambda r: r.claim.section)
    figs = {**case_figures(cases), **sweep_figures(sweeps)}
    for k, png in figs.items():
        (figdir / f"{k}.png").write_bytes(png)
    scan_png = None
    if scan is not None and scan.held:
        scan_png = sc.scan_figure(scan, figdir / "assumption_scans.png").read_bytes()
    orbits_file = out / "orbits.html"  # gearbox-cosim orbits' section, when run into this folder
    orbits_html = orbits_file.read_text(encoding="utf-8") if orbits_file.exists() else None
    ctx = {
        "orbits": orbits_html,
        "meta": meta,
        "cs": meta.get("case_settings", {}),
        "ss": meta.get("sweep_settings", {}),
        "rows": rows,
        "counts": cl.counts(rows),
        "verdicts": VERDICTS,
        "assumptions": [
            {"a": a, "chosen": _label(a, choice[a.name]) if a.name in choice else a.label(a.prior),
             "how": how.get(a.name, "not scanned"),
             "wall": scan.wall.get(a.name) if scan is not None else None,
             "points": scan.points.get(a.name) if scan is not None else None}
            for a in ASSUMPTIONS
        ],
        "scan_table": sc.table(scan) if scan is not None else saved.get("scans", []),
        "scan_png": _b64(scan_png) if scan_png else None,
        "beside": beside,
        "forensics": forensics,
        "sweep_search": causes.sweep_rows(forensics),
        "tables": sweep_tables(sweeps),
        "figures": [(k, _b64(figs[k])) for k in sorted(
            figs, key=lambda s: int("".join(ch for ch in s if ch.isdigit()) or 0))],
    }
    path = out / "report.html"
    path.write_text(render(ctx), encoding="utf-8")
    (out / "claims.json").write_text(json.dumps(
        {"mode": meta.get("mode"), "choices": meta.get("choices", {}), "claims": cl.table(rows)},
        indent=1, ensure_ascii=False), encoding="utf-8")
    if scan is not None:
        (out / "scans.json").write_text(json.dumps(
            {"choices": {k: str(v) for k, v in scan.choice.items()}, "how": scan.how,
             "scans": sc.table(scan)}, indent=1, ensure_ascii=False), encoding="utf-8")
    return path
