"""The README figure: δ with the ±b band and the mesh force Fm at 500 r/min, through the FMU.

Runs build/GearRotorBearing.fmu with fmpy's ``simulate_fmu``, the paper's harmonic torques (eq. 7)
given through the torque inputs' harmonic parts (start values: exact within every step); writes
docs/delta_Fm_500rpm.png. ``python docs/readme_figure.py``
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
from fmpy import simulate_fmu

from gearbox_fmu import RPM, Parameters

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main() -> Path:
    p = Parameters(omega1=500 * RPM)
    t_end, h = 3.0 + 2 * p.T, 5e-5
    harmonic = {"Td": p.Tdm, "Td_amp": p.Tdr, "Td_omega": p.omega1, "Td_phase": p.phid,
                "Tg": p.Tgm, "Tg_amp": p.Tgr, "Tg_omega": p.omega2, "Tg_phase": p.phig}
    r = simulate_fmu(ROOT / "build" / "GearRotorBearing.fmu", stop_time=t_end, step_size=h,
                     output_interval=h, start_values={"omega1": p.omega1, **harmonic},
                     output=["delta", "Fm"])
    keep = r["time"] >= t_end - 2 * p.T
    tt = r["time"][keep] - r["time"][keep][0]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    a1.axhspan(-p.b * 1e6, p.b * 1e6, color="0.88", label="backlash band |δ| ≤ b")
    a1.plot(tt * 1e3, r["delta"][keep] * 1e6, lw=0.8, color="C0", label="δ")
    a1.axhline(p.b * 1e6, color="0.4", lw=0.8, ls="--")
    a1.axhline(-p.b * 1e6, color="0.4", lw=0.8, ls="--")
    a1.set_ylabel("δ [µm]")
    a1.legend(loc="lower right", fontsize=8)
    a1.set_title("SGRBS at 500 r/min (Table 1), two forcing periods T after 3 s, through the FMU")
    a2.plot(tt * 1e3, r["Fm"][keep] * 1e-3, lw=0.8, color="C3")
    a2.set_ylabel("mesh force Fm [kN]")
    a2.set_xlabel("time [ms]")
    out = ROOT / "docs" / "delta_Fm_500rpm.png"
    fig.savefig(out, dpi=130)
    return out


if __name__ == "__main__":
    print(main())
