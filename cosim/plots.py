"""Figure functions (matplotlib): spectra, waterfall, bifurcation diagram, phase portrait, δ with
the ±b band, mesh force. Each takes SI arrays, converts for display only (µm, kN) and labels
every axis with its unit; each returns the Axes it drew on (a new figure when ``ax`` is None).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .analysis.section import poincare_section

__all__ = ["spectrum", "waterfall", "bifurcation_diagram", "phase_portrait", "delta_band", "mesh_force",
           "lyapunov_convergence", "save_png", "DISPLAY"]


def save_png(fig, path: str | Path, dpi: int = 110) -> Path:
    """Lay out ``fig``, write it as a PNG (parent folders made) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path

# display conversions: SI unit -> (display unit, factor)
DISPLAY = {"m": ("µm", 1e6), "N": ("kN", 1e-3), "m/s": ("mm/s", 1e3), "rad": ("mrad", 1e3),
           "rad/s": ("rad/s", 1.0), "N.m": ("N·m", 1.0), "1": ("1", 1.0)}


def _ax(ax, projection: str | None = None, figsize=(7, 4)):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize)
    return fig.add_subplot(111, projection=projection)


def _disp(unit: str) -> tuple[str, float]:
    return DISPLAY.get(unit, (unit, 1.0))


def _faxis(f: np.ndarray, x: str, f_r: float | None, f_m: float | None) -> tuple[np.ndarray, str]:
    if x == "Hz":
        return f, "frequency f [Hz]"
    if x == "fr":
        if not f_r:
            raise ValueError("x='fr' needs f_r")
        return f / f_r, "frequency f / f_r [1]"
    if x == "fm":
        if not f_m:
            raise ValueError("x='fm' needs f_m")
        return f / f_m, "frequency f / f_m [1]"
    raise ValueError(f"x={x!r}: use 'Hz', 'fr' or 'fm'")


def spectrum(spec, ax=None, x: str = "Hz", n_labels: int = 8, log: bool = False, f_max: float | None = None,
             rel_height: float = 1e-2):
    """Amplitude spectrum with its largest peaks labelled (f_r, 2f_r, f_m, f_m+f_r, 0.5f_m, ...)."""
    ax = _ax(ax)
    du, k = _disp(spec.unit)
    hi = len(spec.f) if f_max is None else int(np.searchsorted(spec.f, f_max, side="right"))
    fx, flabel = _faxis(spec.f[:hi], x, spec.f_r, spec.f_m)
    ax.plot(fx, spec.amplitude[:hi] * k, lw=0.8)
    if log:
        ax.set_yscale("log")
    scale = fx[1] / spec.f[1] if len(fx) > 1 and spec.f[1] else 1.0
    placed: list[float] = []
    span = fx[-1] - fx[0]
    for pk in spec.peaks(n=n_labels, rel_height=rel_height, f_max=f_max):  # largest first
        xp = pk.f * scale
        if pk.label and all(abs(xp - q) > 0.03 * span for q in placed):  # no overlapping labels
            ax.annotate(pk.label, (xp, pk.amplitude * k), textcoords="offset points", xytext=(0, 3),
                        ha="center", va="bottom", fontsize=8, rotation=90)
            placed.append(xp)
    ax.set_xlabel(flabel)
    ax.set_ylabel(f"amplitude of {spec.name} [{du}]")
    ax.set_xlim(fx[0], fx[-1])
    return ax


def waterfall(wf, ax=None, kind: str = "image", x: str = "Hz", f_max: float | None = None,
              floor: float = 1e-4, log: bool = False, rows: int = 300):
    """Spectra over a control parameter: ``kind='image'`` (parameter × frequency, log colour,
    ``floor`` × max as the lowest colour, frequency bins max-pooled to about ``rows`` rows so that
    narrow lines stay visible) or ``'3d'`` (one line per parameter value; ``log``
    draws log10 of the amplitude, clipped at ``floor`` × max)."""
    du, k = _disp(wf.unit)
    hi = len(wf.f) if f_max is None else int(np.searchsorted(wf.f, f_max, side="right"))
    f = wf.f[:hi]
    A = wf.amplitude[:, :hi] * k
    if x == "fr":
        fr = np.nanmean(wf.f_r) if wf.f_r is not None else None
        if fr is None or not np.allclose(wf.f_r, fr):
            raise ValueError("x='fr' on a waterfall needs one f_r for all spectra (else use Hz)")
    fx, flabel = _faxis(f, x, None if wf.f_r is None else float(np.nanmean(wf.f_r)), None)
    plabel = f"{wf.param_name} [{wf.param_unit}]"
    if kind == "image":
        from matplotlib.colors import LogNorm

        ax = _ax(ax)
        vmax = float(np.max(A)) if np.max(A) > 0 else 1.0
        g = max(1, len(fx) // rows)  # max-pool groups of g bins so that narrow peaks stay visible
        m_ = len(fx) // g * g
        if g > 1:
            fx = fx[:m_].reshape(-1, g).mean(axis=1)
            A = A[:, :m_].reshape(len(A), -1, g).max(axis=2)
        m = ax.pcolormesh(wf.param, fx, np.maximum(A, floor * vmax).T, shading="nearest",
                          norm=LogNorm(vmin=floor * vmax, vmax=vmax), cmap="viridis")
        ax.figure.colorbar(m, ax=ax, label=f"amplitude of {wf.name} [{du}]")
        ax.set_xlabel(plabel)
        ax.set_ylabel(flabel)
        return ax
    if kind == "3d":
        ax = _ax(ax, projection="3d", figsize=(8, 6))
        vmax = float(np.max(A)) if np.max(A) > 0 else 1.0
        Z = np.log10(np.maximum(A, floor * vmax)) if log else A
        for pv, a in zip(wf.param, Z, strict=True):
            ax.plot(fx, np.full_like(fx, pv), a, lw=0.6, color="C0")
        ax.set_xlabel(flabel)
        ax.set_ylabel(plabel)
        zl = f"log10 amplitude of {wf.name} [log10 {du}]" if log else f"amplitude of {wf.name} [{du}]"
        ax.set_zlabel(zl)
        ax.view_init(elev=30, azim=-60)
        return ax
    raise ValueError(f"kind={kind!r}: use 'image' or '3d'")


#: motion-class families of the bifurcation diagrams: (label, colour)
CLASS_COLOURS = {"1T": ("1T-periodic", "#1f4e9c"), "nT": ("nT-periodic, n ≥ 2", "#2ca02c"),
                 "quasi-periodic": ("quasi-periodic", "#ff7f0e"), "chaotic": ("chaotic", "#d62728"),
                 "other": ("undecided", "0.6")}


def _family(c: str) -> str:
    if c == "1T":
        return "1T"
    if c.endswith("T") and c[:-1].isdigit():
        return "nT"
    return c if c in ("quasi-periodic", "chaotic") else "other"


def bifurcation_diagram(bif, ax=None, scale: float | None = None, unit: str | None = None,
                        s: float | None = None, color: str | None = None):
    """Bifurcation diagram: control parameter on x, Poincaré values of one coordinate on y.

    Values are shown in the display unit of ``bif.coord_unit`` (µm for m) unless ``scale`` and
    ``unit`` are given. With ``bif.classes`` (and no ``color``) each point is coloured by its
    motion-class family (:data:`CLASS_COLOURS`, legend below the axes); else in ``color`` (black).
    Marker size ``s``: by default 1 for dense sweeps (≥ 300 values), 4 for coarse ones.
    """
    ax = _ax(ax)
    if s is None:
        s = 1.0 if len(bif.param) >= 300 else 4.0
    du, k = _disp(bif.coord_unit)
    if scale is not None and scale != 1.0:
        k, du = scale, unit or bif.coord_unit
    xs = np.concatenate([np.full(len(v), pv) for pv, v in zip(bif.param, bif.values, strict=True)])
    ys = np.concatenate([np.asarray(v, float).ravel() for v in bif.values]) * k
    if bif.classes and color is None:
        fam = np.concatenate([np.full(len(v), _family(c))
                              for c, v in zip(bif.classes, bif.values, strict=True)])
        for key, (label, col) in CLASS_COLOURS.items():
            m = fam == key
            if np.any(m):
                n_pts = len({pv for pv, c in zip(bif.param, bif.classes, strict=True) if _family(c) == key})
                ax.scatter(xs[m], ys[m], s=s, c=col, marker=".", linewidths=0, label=f"{label} ({n_pts})")
        leg = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=5, fontsize=7, frameon=False,
                        markerscale=8, handletextpad=0.2, columnspacing=1.0)
        leg.set_title("motion class (points)", prop={"size": 7})
    else:
        ax.scatter(xs, ys, s=s, c=color or "k", marker=".", linewidths=0)
    ax.set_xlabel(f"{bif.param_name} [{bif.param_unit}]")
    ax.set_ylabel(f"{bif.coord_name} at Poincaré sections [{du}]")
    return ax


def phase_portrait(t: np.ndarray, x: np.ndarray, v: np.ndarray, ax=None, name: str = "x1", unit: str = "m",
                   v_unit: str = "m/s", T: float | None = None, t_transient: float = 0.0):
    """Phase portrait v against x; with ``T`` the Poincaré points (every T after t_transient) in red."""
    ax = _ax(ax, figsize=(5, 4.5))
    du, k = _disp(unit)
    dv, kv = _disp(v_unit)
    t, x, v = (np.asarray(a, float) for a in (t, x, v))
    ax.plot(x * k, v * kv, lw=0.4)
    if T is not None:
        _, P = poincare_section(t, np.column_stack([x, v]), T, t_transient)
        ax.plot(P[:, 0] * k, P[:, 1] * kv, "r.", ms=3, label="Poincaré section")
        ax.legend(fontsize=8)
    ax.set_xlabel(f"{name} [{du}]")
    ax.set_ylabel(f"d{name}/dt [{dv}]")
    return ax


def delta_band(t: np.ndarray, delta: np.ndarray, b: float, ax=None):
    """Dynamic transmission error δ (eq. 4) against time with the backlash band ±b shaded."""
    ax = _ax(ax)
    du, k = _disp("m")
    t = np.asarray(t, float)
    ax.axhspan(-b * k, b * k, color="0.85", label="|δ| ≤ b (separated)")
    ax.axhline(b * k, color="0.5", lw=0.6)
    ax.axhline(-b * k, color="0.5", lw=0.6)
    ax.plot(t, np.asarray(delta) * k, lw=0.6, label="δ")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"δ [{du}]")
    ax.set_xlim(t[0], t[-1])
    ax.legend(fontsize=8, loc="upper right")
    return ax


def mesh_force(t: np.ndarray, Fm: np.ndarray, ax=None):
    """Dynamic mesh force Fm (eq. 5) against time."""
    ax = _ax(ax)
    du, k = _disp("N")
    t = np.asarray(t, float)
    ax.plot(t, np.asarray(Fm) * k, lw=0.6)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"mesh force F_m [{du}]")
    ax.set_xlim(t[0], t[-1])
    return ax


def lyapunov_convergence(ly, ax=None):
    """Running estimate of the largest Lyapunov exponent against the number of periods."""
    ax = _ax(ax)
    ax.plot(np.arange(1, ly.n_periods + 1), ly.running)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("periods [1]")
    unit = "1/iteration" if ly.period == 1.0 else "1/s"
    ax.set_ylabel(f"largest Lyapunov exponent [{unit}]")
    return ax
