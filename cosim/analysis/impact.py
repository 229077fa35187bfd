"""Impact classes from the dynamic transmission error δ (eq. 4) over a sampled window,
both readings of the spec ("Motion and impact classes").

- Paper (section 2.1, Fig. 2): I no impact (δmax < b and δmin > −b), II single-sided (exactly one
  of δmax > b, δmin < −b), III double-sided (δmax > b and δmin < −b).
- Contact, as an engineer reads it: "permanent contact" (δ > b throughout: no separation, no
  impact), "drive-side impacts" (δ ≤ b occurs, δ > b occurs, δ stays ≥ −b), "back-side impacts"
  (δ < −b occurs); and "no contact" when |δ| ≤ b throughout (the teeth never touch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Impact", "impact_class", "PAPER_CLASSES", "CONTACT_CLASSES"]

PAPER_CLASSES = ("I", "II", "III")
CONTACT_CLASSES = ("permanent contact", "drive-side impacts", "back-side impacts", "no contact")


@dataclass(frozen=True)
class Impact:
    """Impact indicators of one window of δ."""

    paper: str  # "I", "II", "III"
    contact: str  # one of CONTACT_CLASSES
    delta_max: float  # [m]
    delta_min: float  # [m]
    b: float  # half backlash [m]
    separated: float  # fraction of samples with |δ| ≤ b
    back_side: float  # fraction of samples with δ < −b


def impact_class(delta: np.ndarray, b: float, extremes: tuple[float, float] | None = None) -> Impact:
    """Paper's I/II/III and the contact reading from samples of δ [m] and half backlash b [m].

    ``extremes`` (δmax, δmin) [m], when known over a longer span or between the samples (the
    gearbox FMU's ``delta_max``/``delta_min`` outputs), widen the samples' extremes; the
    fractions ``separated`` and ``back_side`` stay those of the samples.
    """
    d = np.asarray(delta, float).ravel()
    if d.size == 0 or not np.all(np.isfinite(d)):
        raise ValueError("delta must be a non-empty finite series [m]")
    if not b >= 0:
        raise ValueError(f"b={b!r} must be a half backlash ≥ 0 [m]")
    dmax, dmin = float(d.max()), float(d.min())
    if extremes is not None:
        hi, lo = (float(v) for v in extremes)
        if not (np.isfinite(hi) and np.isfinite(lo) and hi >= lo):
            raise ValueError(f"extremes={extremes!r} must be finite (δmax, δmin) with δmax >= δmin [m]")
        dmax, dmin = max(dmax, hi), min(dmin, lo)
    up, down = dmax > b, dmin < -b
    paper = "III" if (up and down) else ("II" if (up or down) else "I")
    if down:
        contact = "back-side impacts"
    elif dmin > b:
        contact = "permanent contact"
    elif up:
        contact = "drive-side impacts"
    else:
        contact = "no contact"
    return Impact(paper, contact, dmax, dmin, float(b), float(np.mean(np.abs(d) <= b)),
                  float(np.mean(d < -b)))
