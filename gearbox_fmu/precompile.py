"""numba's compiled kernels ahead of first use: built with the FMU, shipped in it, and told about.

numba (``cache=True``) keeps compiled code in the ``__pycache__`` folder beside each source: an
index (``*.nbi``) whose entries hold for the same source (content hash; (mtime, size) before
numba 0.68), numba and Python versions and CPU (name and features), and data (``*.nbc``). The
build compiles the kernels once per version of their sources in a staging copy (:func:`stage`),
ships the files in the FMU (:func:`ship`; the FMU's lasting copy, :mod:`gearbox_fmu.cache`,
carries them) and seeds the source tree with them (:func:`seed`). A host whose CPU, numba and
Python match loads them in well under a second; anywhere else numba compiles on first use,
which :func:`prepare_kernels` says beforehand. The equations stay in :mod:`~gearbox_fmu.model`.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path

from .cache import MANIFEST, NUMBA_SUFFIXES, copy_package, digest, drop_stale_kernels, kernel_sources

PACKAGE = Path(__file__).resolve().parent
#: the C step the FMU's front end calls (a numba cfunc, :func:`gearbox_fmu.native.c_step`)
NATIVE = ("native", "_step")
#: the kernels the FMU calls (module, function); their callees are compiled into them
FMU_ENTRY_POINTS = (("runs", "advance_outputs"), ("model", "output_vector"), NATIVE)
#: the library's other entry points (solve, sampling, the right-hand side, a bare Stepper)
LIBRARY_ENTRY_POINTS = (("runs", "sample"), ("runs", "advance"), ("model", "mesh"),
                        ("model", "rhs"))


def warm() -> None:
    """Call every entry point once with the argument types the FMU and the library use, so
    that numba compiles them into its cache (or loads them from it)."""
    from .integrate import grid_step
    from .interface import INPUTS, PARAMETERS, TORQUE_INPUTS, start
    from .model import derivative, harmonic_torques, initial_state, pack
    from .native import c_step
    from .parameters import Parameters
    from .solution import solve
    from .stepper import Stepper

    session = start({name: v[0] for name, v in PARAMETERS.items()}, 0.0)  # model.output_vector
    session.step(0.0, 1e-4, [INPUTS[name][0] for name in TORQUE_INPUTS])  # advance_outputs
    p = Parameters()
    y0 = initial_state(p)
    solve(p, p.Tm).mesh()  # sample, mesh
    derivative(p, 0.0, y0)  # rhs
    Stepper(pack(p), grid_step(p.Tm), 0.0, y0).advance(1e-4, harmonic_torques(p))  # advance
    c_step()  # the front end's C step


def _dispatcher(module: str, name: str):  # a numba dispatcher of this package
    return getattr(importlib.import_module(f"{__package__}.{module}"), name)


def cache_stats() -> dict[str, int]:
    """numba's cache hits and misses (a miss is a compile) over every kernel of this package
    loaded in the process so far: {"hits": n, "misses": m}."""
    from numba.core.registry import CPUDispatcher

    hits = misses = 0
    for name, module in list(sys.modules.items()):
        if module is None or not (name == __package__ or name.startswith(__package__ + ".")):
            continue
        for f in vars(module).values():
            if isinstance(f, CPUDispatcher) and f.__module__ == name:  # each kernel once, where defined
                hits += sum(f.stats.cache_hits.values())
                misses += sum(f.stats.cache_misses.values())
    native = sys.modules.get(f"{__package__}.{NATIVE[0]}")
    if native is not None and native._compiled is not None:  # the cfunc: loaded once, or compiled
        hits += native._compiled.cache_hits
        misses += 1 - native._compiled.cache_hits
    return {"hits": hits, "misses": misses}


def missing_kernels(entry_points: Sequence[tuple[str, str]] = FMU_ENTRY_POINTS,
                    loaded_counts: bool = True) -> list[str]:
    """The entry points numba will compile on their first call here: not in its cache for this
    CPU, numba and Python, nor (``loaded_counts``) compiled or loaded in this process already
    (empty under NUMBA_DISABLE_JIT)."""
    from numba import config

    if config.DISABLE_JIT:
        return []
    from numba.core.registry import cpu_target

    magic = cpu_target.target_context.codegen().magic_tuple()  # (triple, CPU name, features)
    missing = []
    for module, name in entry_points:
        disp = _dispatcher(module, name)
        if (module, name) == NATIVE:  # a cfunc, made on first use: its cache, without compiling it
            from numba.core.caching import FunctionCache

            if loaded_counts and sys.modules[disp.__module__]._compiled is not None:
                continue
            cache = FunctionCache(disp)
        else:
            if loaded_counts and disp.overloads:
                continue
            cache = disp._cache
        try:  # numba's own index: {} when stale (source, numba version)
            index = cache._cache_file._load_index()
        except Exception:
            index = {}
        if not any(key[1] == magic for key in index):
            missing.append(f"{module}.{name}")
    return missing


def manifest(package_dir: str | os.PathLike = PACKAGE) -> dict:
    """What the build recorded beside the shipped kernels ({} if there are none)."""
    try:
        return json.loads((Path(package_dir) / "__pycache__" / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}


_prepared = False


def prepare_kernels() -> str | None:
    """Once per process, before the first kernel call: put the shipped kernels where numba looks
    for them (:func:`place_shipped`), and return one line for the FMI logger if numba must still
    compile them here (else None; later calls return None)."""
    global _prepared
    if _prepared:
        return None
    _prepared = True
    place_shipped()
    missing = missing_kernels()
    if not missing:
        return None
    import numba
    from numba.core.registry import cpu_target

    cpu = cpu_target.target_context.codegen().magic_tuple()[1]
    here = f"CPU {cpu}, numba {numba.__version__}, Python {sys.version_info[0]}.{sys.version_info[1]}"
    built = manifest()
    if built:
        shipped = (f"the FMU ships them compiled for CPU {built['cpu']}, numba {built['numba']}, "
                   f"Python {built['python']}")
        took = f"about {built['compile_seconds']:.0f} s (CPU time on the build machine)"
    else:
        shipped, took = "no compiled code shipped with this library", "typically 30-60 s"
    where = _dispatcher(*FMU_ENTRY_POINTS[0]).stats.cache_path
    return (f"gearbox_fmu: compiling the numba kernels {', '.join(missing)} for this machine ({here}; "
            f"{shipped}): {took}, once, before the first step; numba keeps them in {where}")


# ----------------------------------------------------------------------------- the build's side
def _numba_version() -> str:
    from importlib.metadata import version

    return version("numba")


def stage(root: str | os.PathLike) -> Path:
    """A copy of this package whose numba cache holds every entry point compiled on this machine:
    ``root/lib-<key>/gearbox_fmu``, made once per content of the kernels' sources (the modules
    that import numba) and of :func:`warm`, Python and numba version; other stages in ``root``
    are removed. The compile runs in a fresh interpreter. (numba checks each function's own
    source file; a kernel inlines functions of the other kernel module, hence one key over all.)"""
    root = Path(root).resolve()
    kernels = kernel_sources(PACKAGE)
    what = hashlib.sha256(inspect.getsource(warm).encode()).hexdigest()[:6]  # what gets compiled
    py = f"{sys.version_info[0]}{sys.version_info[1]}"
    key = f"{digest(PACKAGE, kernels)[:12]}{what}-py{py}-nb{_numba_version()}"
    done = root / f"lib-{key}"
    if (done / PACKAGE.name / "__pycache__" / MANIFEST).is_file():
        return done / PACKAGE.name
    root.mkdir(parents=True, exist_ok=True)
    for old in root.glob("lib-*"):
        shutil.rmtree(old, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=".partial-"))
    try:
        copy_package(PACKAGE, tmp / PACKAGE.name, sources_only=True)
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
        env["PYTHONPATH"] = str(tmp)  # before the installed (editable) copy
        print(f"gearbox_fmu: compiling the numba kernels to ship in the FMU (about a minute, once per "
              f"version of their sources) in {done}", file=sys.stderr, flush=True)
        code = f"from {__package__}.precompile import _compile_here; _compile_here()"
        subprocess.run([sys.executable, "-c", code], cwd=tmp, env=env, check=True)
        try:
            os.replace(tmp, done)
        except OSError:  # another build was first
            if not (done / PACKAGE.name / "__pycache__" / MANIFEST).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return done / PACKAGE.name


def _compile_here() -> None:
    """(In the staging interpreter.) Compile every entry point, record the manifest."""
    if PACKAGE.parent != Path.cwd().resolve():
        raise RuntimeError(f"staging imported {PACKAGE}, not the copy in {Path.cwd()}")
    import numba
    from numba.core.registry import cpu_target

    t0 = time.process_time()  # numba compiles on one core: CPU time, not the (shared) wall clock
    warm()
    seconds = time.process_time() - t0
    triple, cpu, _features = cpu_target.target_context.codegen().magic_tuple()
    still = missing_kernels(FMU_ENTRY_POINTS + LIBRARY_ENTRY_POINTS, loaded_counts=False)
    if still:
        raise RuntimeError(f"not cached after compiling: {still}")
    record = {"cpu": cpu, "triple": triple, "numba": numba.__version__,
              "python": f"{sys.version_info[0]}.{sys.version_info[1]}", "compile_seconds": round(seconds, 1)}
    (PACKAGE / "__pycache__" / MANIFEST).write_text(json.dumps(record, indent=1))


def numba_files(package_dir: str | os.PathLike) -> list[Path]:
    """numba's cache files and the manifest in ``package_dir/__pycache__``."""
    cache = Path(package_dir) / "__pycache__"
    return sorted(p for p in cache.iterdir() if p.suffix in NUMBA_SUFFIXES or p.name == MANIFEST)


def ship(fmu: str | os.PathLike, staged: str | os.PathLike) -> None:
    """Add the staged numba files to ``fmu`` as ``resources/<package>/__pycache__/*``."""
    fmu = Path(fmu)
    tmp = fmu.with_suffix(".ship.tmp")
    shutil.copyfile(fmu, tmp)
    try:
        with zipfile.ZipFile(tmp, "a", zipfile.ZIP_DEFLATED) as z:
            for p in numba_files(staged):
                z.write(p, f"resources/{PACKAGE.name}/__pycache__/{p.name}")
        os.replace(tmp, fmu)
    finally:
        tmp.unlink(missing_ok=True)


def seed(staged: str | os.PathLike, package_dir: str | os.PathLike = PACKAGE) -> int:
    """Copy the staged kernels into ``package_dir/__pycache__`` (:func:`copy_kernels`), after
    dropping the ones there that older sources made (:func:`~gearbox_fmu.cache.drop_stale_kernels`):
    a fresh clone's tests, or an edited tree's, then load instead of compiling. Returns the
    number of functions seeded."""
    drop_stale_kernels(package_dir)
    return copy_kernels(Path(staged) / "__pycache__", Path(package_dir) / "__pycache__")


def place_shipped(package_dir: str | os.PathLike = PACKAGE) -> int:
    """Where numba keeps its cache away from the sources (``NUMBA_CACHE_DIR``), copy the shipped
    kernels there (:func:`copy_kernels`). Returns the number of functions placed."""
    from numba import config

    if config.DISABLE_JIT:
        return 0
    shipped = Path(package_dir) / "__pycache__"
    used = Path(_dispatcher(*FMU_ENTRY_POINTS[0]).stats.cache_path)
    return 0 if used == shipped or not shipped.is_dir() else copy_kernels(shipped, used)


def copy_kernels(src: Path, dst: Path) -> int:
    """Copy each function's numba cache (index and data) from ``src`` to ``dst`` where that
    function has no index yet (nothing is overwritten), each file written whole then renamed.
    Returns the number of functions copied; an unwritable ``dst`` is left alone."""
    count = 0
    try:
        dst.mkdir(parents=True, exist_ok=True)
        for index in sorted(src.glob("*.nbi")):
            if (dst / index.name).exists():
                continue
            stem = index.name[: -len(".nbi")]
            for p in sorted(src.glob(f"{stem}.*.nbc")) + [index]:  # the index last: it names the data
                tmp = dst / f".{p.name}.{os.getpid()}.tmp"
                shutil.copyfile(p, tmp)
                os.replace(tmp, dst / p.name)
            count += 1
    except OSError:
        pass
    return count
