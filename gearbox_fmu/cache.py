"""A lasting, private home for this package's files (so numba's compiled code outlives temp dirs).

The FMU imports the library from this folder, so only its user may write there: the folder is
created 0700 and used only when it, and every folder above it, passes :func:`check_private`.
There is no shared fallback: without a private folder :func:`cache_root` raises
:class:`CacheUnavailable` (the FMU then runs from its own unzip folder and says so).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

#: numba's cache files (index, data) and the build's record of them, in a ``__pycache__`` folder
NUMBA_SUFFIXES = (".nbi", ".nbc")
MANIFEST = "precompiled.json"
#: modification time given to every source of a lasting copy (and of the build's staging copy):
#: numba < 0.68 keys its cache on the source's (mtime, size), and unzipping does not keep mtimes
SOURCE_MTIME_NS = 315_532_800 * 10**9  # 1980-01-01, the zip epoch


class CacheUnavailable(OSError):
    """No private cache folder; the message names the folder and the reason."""


def cache_root() -> Path:
    """``$GEARBOX_FMU_CACHE``, else ``$XDG_CACHE_HOME/gearbox_fmu``, else ``~/.cache/gearbox_fmu``.

    Created (mode 0700, as are the folders made above it) if missing; raises
    :class:`CacheUnavailable` when it cannot be made or is not private (:func:`check_private`).
    A set ``GEARBOX_FMU_CACHE`` is the only candidate.
    """
    chosen = os.environ.get("GEARBOX_FMU_CACHE")
    if chosen:
        path = Path(chosen).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME")
        try:
            base = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
        except (KeyError, RuntimeError) as exc:  # no home folder
            raise CacheUnavailable(f"no cache folder for gearbox_fmu: no home folder ({exc})") from None
        path = base / "gearbox_fmu"
    path = Path(os.path.abspath(path))
    try:
        for folder in [*reversed(path.parents), path]:  # each missing one made 0700
            try:
                os.mkdir(folder, 0o700)
                os.chmod(folder, 0o700)  # exactly 0700, whatever the umask
            except FileExistsError:
                pass
    except OSError as exc:
        raise CacheUnavailable(f"cannot create the cache folder {path}: {exc.strerror or exc}") from None
    check_private(path)
    return path


def check_private(path: str | os.PathLike) -> None:
    """Raise :class:`CacheUnavailable` unless only this user can change what ``path`` holds.

    The folder (symbolic links resolved) must be a directory owned by this user and not writable
    by group or others; each folder above it must be owned by this user or root and be either
    not writable by group or others or sticky (like /tmp: others cannot rename what is ours).
    """
    if os.name == "nt":  # a per-user profile folder: private by its access control list
        return
    real = Path(os.path.realpath(path))
    uid = os.geteuid()
    st = os.stat(real)
    mode = stat.S_IMODE(st.st_mode)
    hint = "set GEARBOX_FMU_CACHE to a folder only you can write"
    if not stat.S_ISDIR(st.st_mode):
        raise CacheUnavailable(f"the cache folder {real} is not a folder; {hint}")
    if st.st_uid != uid:
        raise CacheUnavailable(f"the cache folder {real} belongs to user id {st.st_uid}, not to you "
                               f"({uid}); {hint}")
    if mode & 0o022:
        raise CacheUnavailable(f"the cache folder {real} is writable by others (mode {mode:04o}); "
                               f"make it 0700 (chmod 700) or {hint}")
    for parent in real.parents:
        pst = os.stat(parent)
        if pst.st_uid not in (uid, 0):
            raise CacheUnavailable(f"the cache folder {real} lies in {parent}, which belongs to user id "
                                   f"{pst.st_uid}; {hint}")
        if pst.st_mode & 0o022 and not pst.st_mode & stat.S_ISVTX:
            raise CacheUnavailable(f"the cache folder {real} lies in {parent}, which others can write "
                                   f"(mode {stat.S_IMODE(pst.st_mode):04o}, not sticky); {hint}")


def shipped_files(package_dir: str | os.PathLike) -> list[Path]:
    """The files a copy of the package carries: its sources and numba's cache files (with the
    build's manifest) in its ``__pycache__`` folders; never bytecode."""
    src = Path(package_dir)
    files = [p for p in src.rglob("*.py") if "__pycache__" not in p.parts]
    for cache in src.rglob("__pycache__"):
        files += [p for p in cache.iterdir() if p.suffix in NUMBA_SUFFIXES or p.name == MANIFEST]
    return sorted(files)


def digest(package_dir: str | os.PathLike, files: Iterable[Path]) -> str:
    """Content hash (hex) of ``files`` with their paths relative to ``package_dir``."""
    src = Path(package_dir)
    h = hashlib.sha256()
    for p in files:
        h.update(str(p.relative_to(src)).encode() + b"\0")
        h.update(p.read_bytes())
    return h.hexdigest()


#: in a source tree's ``__pycache__``: the digest of the kernel sources its numba files belong to
KERNEL_STAMP = "kernels.sha256"


def kernel_sources(package_dir: str | os.PathLike) -> list[Path]:
    """The package's modules that import numba (its kernels)."""
    src = Path(package_dir)
    return [p for p in sorted(src.glob("*.py"))
            if re.search(r"^from numba import", p.read_text(encoding="utf-8", errors="replace"), re.M)]


def numba_cache_folder(package_dir: str | os.PathLike, cache_dir: str | None = None) -> Path:
    """Where numba keeps the compiled kernels of the package's modules: ``package_dir/__pycache__``,
    or with ``cache_dir`` (``NUMBA_CACHE_DIR``) numba's folder for that source folder there."""
    if not cache_dir:
        return Path(package_dir) / "__pycache__"
    from numba.core.caching import _CacheLocator  # numba's own rule (a hashed path)

    return Path(cache_dir) / _CacheLocator.get_suitable_cache_subpath(str(Path(package_dir) / "model.py"))


def drop_stale_kernels(package_dir: str | os.PathLike, cache_dir: str | None = None) -> int:
    """Remove numba's cache files of ``package_dir`` (:func:`numba_cache_folder`: beside the
    sources, or under ``cache_dir``, the ``NUMBA_CACHE_DIR``) unless they belong to the kernel
    sources as they are now, and stamp the folder with those sources' digest.

    numba keys each function's cache on its own source file only, but a kernel compiles in the
    kernels it calls from the package's other modules (``runs`` calls ``integrate``, which calls
    ``model``): after an edit of ``model.py`` alone, the cached ``runs.sample`` would still run
    the old equations. A shipped copy (with the build's manifest) was compiled from its very
    sources and is left alone. Returns the number of files removed."""
    if (Path(package_dir) / "__pycache__" / MANIFEST).is_file():
        return 0
    cache = numba_cache_folder(package_dir, cache_dir)
    want = digest(package_dir, kernel_sources(package_dir))
    stamp = cache / KERNEL_STAMP
    try:
        if stamp.read_text().strip() == want:
            return 0
    except OSError:
        pass
    removed = 0
    try:
        cache.mkdir(parents=True, exist_ok=True)
        for p in cache.iterdir():
            if p.suffix in NUMBA_SUFFIXES:
                p.unlink(missing_ok=True)
                removed += 1
        tmp = cache / f".{KERNEL_STAMP}.{os.getpid()}.tmp"
        tmp.write_text(want)
        os.replace(tmp, stamp)
    except OSError:  # a read-only install: numba will not write there either
        pass
    return removed


def copy_package(package_dir: str | os.PathLike, dest: str | os.PathLike, sources_only: bool = False) -> None:
    """Copy :func:`shipped_files` (or only the sources) to ``dest`` (a new folder), the sources
    stamped :data:`SOURCE_MTIME_NS`."""
    src, dest = Path(package_dir), Path(dest)
    for p in shipped_files(src):
        if sources_only and p.suffix != ".py":
            continue
        target = dest / p.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, target)
        if p.suffix == ".py":
            os.utime(target, ns=(SOURCE_MTIME_NS, SOURCE_MTIME_NS))


def lasting_copy(package_dir: str | os.PathLike) -> str:
    """Copy a package folder to ``cache_root()/lib-<content hash>/`` once; return that folder.

    The copy is made in a private temporary folder beside it and renamed into place, so a
    concurrent process sees either no copy or a whole one. Raises :class:`CacheUnavailable`
    (an OSError) without a private cache folder.
    """
    src = Path(package_dir)
    root = cache_root()
    home = root / f"lib-{digest(src, shipped_files(src))[:16]}"
    if not home.is_dir():
        tmp = Path(tempfile.mkdtemp(dir=root, prefix=".partial-"))  # 0700
        try:
            copy_package(src, tmp / src.name)
            os.replace(tmp, home)  # atomic; fails if another process was first (home not empty)
        except OSError:
            if not home.is_dir():
                raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return str(home)
