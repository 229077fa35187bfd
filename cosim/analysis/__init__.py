"""Analysis of responses: spectra, Poincaré sections, chaos indicators, motion and impact classes.

Plain functions on numpy arrays, SI units. Modules: :mod:`.spectra` (amplitude spectra, peak
labels, waterfalls), :mod:`.section` (sampling at t = kT), :mod:`.poincare` (period by
clustering, bifurcation data),
:mod:`.chaos` (largest Lyapunov exponent, 0-1 test), :mod:`.motion` (the class decision),
:mod:`.impact` (impact classes from δ), :mod:`.gearbox` (adapters to the gearbox library; not
imported here, so the rest needs no model).
"""

from .chaos import Lyapunov, ZeroOne, largest_lyapunov, zero_one_test
from .impact import CONTACT_CLASSES, PAPER_CLASSES, Impact, impact_class
from .motion import MotionIndicators, classify_motion, measure_motion
from .poincare import (
                       Bifurcation,
                       PoincarePeriod,
                       attractor_size,
                       correlation_dimension,
                       poincare_period,
                       poincare_section,
)
from .spectra import Peak, Spectrum, Waterfall, amplitude_spectrum, label_frequency, waterfall_spectra

__all__ = ["Lyapunov", "ZeroOne", "largest_lyapunov", "zero_one_test", "CONTACT_CLASSES", "PAPER_CLASSES",
           "Impact", "impact_class", "MotionIndicators", "classify_motion", "measure_motion", "Bifurcation",
           "PoincarePeriod", "attractor_size", "correlation_dimension", "poincare_period", "poincare_section",
           "Peak", "Spectrum", "Waterfall", "amplitude_spectrum", "label_frequency", "waterfall_spectra"]
