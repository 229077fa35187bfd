"""Co-simulation harness for the SGRBS gearbox FMU: sources, master, recorder, analysis, studies.

The package's one side-effect import lives here. pythonfmu 0.7.0 FMUs whose Python code is the
first in the process to load scipy's compiled libraries (libgfortran, which numba-compiled code
pulls in) corrupt the heap when an instance is freed, and the process aborts at exit. A host that
has loaded ``scipy.linalg`` before its first FMU is safe; importing this package does it, so every
process of the harness (command line, workers, tests, the fmpy.ssp and libcosim runners) has it
before it instantiates any FMU. Modules of the package need no import of their own for it.
"""

import scipy.linalg  # noqa: F401  (the side effect above: before any pythonfmu FMU)
