"""The library's cache folder: private to its user (created 0700, owner checked) or not used.

Real folders, real modes and owners; the owner cases use a folder owned by another user
(chown when the tests run as root, else a root-owned system folder).
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

import pytest

from gearbox_fmu import cache
from gearbox_fmu.cache import CacheUnavailable, cache_root, check_private, lasting_copy

PACKAGE = Path(cache.__file__).resolve().parent


def mode(path: Path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def no_temp_fallback(tmp_path, monkeypatch):
    """The temporary folder the old code fell back to, redirected to watch it stay empty."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


def foreign_folder(tmp_path: Path) -> Path:
    """A folder owned by another user."""
    if os.geteuid() == 0:
        other = tmp_path / "theirs"
        other.mkdir(mode=0o700)
        os.chown(other, 65534, 65534)
        return other
    return Path("/")  # root's


def test_created_with_mode_0700_whatever_the_umask(tmp_path, monkeypatch):
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(tmp_path / "a" / "cache"))
    old = os.umask(0)
    try:
        root = cache_root()
    finally:
        os.umask(old)
    assert root == tmp_path / "a" / "cache"
    assert mode(root) == 0o700 and os.stat(root).st_uid == os.geteuid()


def test_default_folder_under_the_users_cache_home(tmp_path, monkeypatch, no_temp_fallback):
    monkeypatch.delenv("GEARBOX_FMU_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "gearbox_fmu"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "gearbox_fmu"
    assert mode(tmp_path / "home" / ".cache" / "gearbox_fmu") == 0o700


@pytest.mark.parametrize("bits", [0o777, 0o770, 0o702, 0o720])
def test_refuses_a_folder_others_can_write(tmp_path, monkeypatch, bits, no_temp_fallback):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(bits)
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(shared))
    with pytest.raises(CacheUnavailable, match=f"writable by others \\(mode {bits:04o}\\)"):
        cache_root()
    assert mode(shared) == bits  # left as it was
    assert list(no_temp_fallback.iterdir()) == []  # and no fallback elsewhere


def test_accepts_an_existing_private_folder_readable_by_others(tmp_path, monkeypatch):
    own = tmp_path / "own"
    own.mkdir()
    own.chmod(0o755)
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(own))
    assert cache_root() == own


def test_refuses_a_folder_owned_by_someone_else(tmp_path, monkeypatch, no_temp_fallback):
    other = foreign_folder(tmp_path)
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(other))
    with pytest.raises(CacheUnavailable, match="belongs to user id"):
        cache_root()
    assert list(no_temp_fallback.iterdir()) == []


def test_refuses_a_link_to_a_folder_owned_by_someone_else(tmp_path, monkeypatch):
    link = tmp_path / "link"
    link.symlink_to(foreign_folder(tmp_path))
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(link))
    with pytest.raises(CacheUnavailable, match="belongs to user id"):
        cache_root()


def test_refuses_a_private_folder_inside_one_others_can_write(tmp_path):
    """Others could rename the private folder away and put theirs in its place."""
    parent = tmp_path / "open"
    parent.mkdir()
    (parent / "cache").mkdir(mode=0o700)
    parent.chmod(0o777)
    with pytest.raises(CacheUnavailable, match="which others can write"):
        check_private(parent / "cache")
    parent.chmod(0o777 | stat.S_ISVTX)  # sticky, like /tmp: others cannot rename it
    check_private(parent / "cache")


def test_refuses_a_file_where_the_folder_should_be(tmp_path, monkeypatch):
    f = tmp_path / "file"
    f.write_text("")
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(f))
    with pytest.raises(CacheUnavailable):
        cache_root()


def test_no_home_and_no_setting_means_no_cache(tmp_path, monkeypatch, no_temp_fallback):
    """The old code fell back to a world-writable folder in the temp folder; now: none."""
    monkeypatch.delenv("GEARBOX_FMU_CACHE", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    home = tmp_path / "home"
    home.mkdir()
    home.chmod(0o500)  # not writable: ~/.cache cannot be made
    monkeypatch.setenv("HOME", str(home))
    try:
        if os.geteuid() == 0:  # root writes anyway: make ~/.cache a file instead
            home.chmod(0o700)
            (home / ".cache").write_text("")
        with pytest.raises(CacheUnavailable, match="cannot create the cache folder"):
            cache_root()
    finally:
        home.chmod(0o700)
    assert list(no_temp_fallback.iterdir()) == []
    with pytest.raises(OSError):  # the FMU's glue catches it and runs from its unzip folder
        lasting_copy(PACKAGE)


def test_lasting_copy_is_private_whole_and_stamped(tmp_path, monkeypatch):
    """The copy holds the sources (stamped with the fixed mtime numba < 0.68 keys on) and
    numba's files, never bytecode; made once per content."""
    src = tmp_path / "src" / "pkg"
    (src / "__pycache__").mkdir(parents=True)
    (src / "a.py").write_text("x = 1\n")
    (src / "__pycache__" / "a.f-1.py311.nbi").write_bytes(b"index")
    (src / "__pycache__" / "a.f-1.py311.1.nbc").write_bytes(b"data")
    (src / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"bytecode")
    monkeypatch.setenv("GEARBOX_FMU_CACHE", str(tmp_path / "cache"))
    home = Path(lasting_copy(src))
    assert home.parent == tmp_path / "cache" and mode(home) == 0o700
    copied = sorted(p.relative_to(home / "pkg").as_posix() for p in (home / "pkg").rglob("*") if p.is_file())
    assert copied == ["__pycache__/a.f-1.py311.1.nbc", "__pycache__/a.f-1.py311.nbi", "a.py"]
    assert os.stat(home / "pkg" / "a.py").st_mtime_ns == cache.SOURCE_MTIME_NS
    assert lasting_copy(src) == str(home)
    (src / "a.py").write_text("x = 2\n")
    assert lasting_copy(src) != str(home)  # new content, new copy
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith(".partial")]


@pytest.mark.parametrize("user_folder", [False, True], ids=["beside-sources", "NUMBA_CACHE_DIR"])
def test_numba_files_of_older_kernel_sources_are_dropped(tmp_path, user_folder):
    """numba checks a function's own source only; a kernel that calls another module's kernel
    would keep running its old code after an edit there. The stamp over all kernel sources
    drops the numba files when any of them changes, and only then; a shipped copy is trusted.
    With NUMBA_CACHE_DIR the files are in numba's folder for the sources there."""
    from gearbox_fmu.cache import KERNEL_STAMP, MANIFEST, kernel_sources, numba_cache_folder
    from gearbox_fmu.cache import drop_stale_kernels as drop

    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    user = str(tmp_path / "numba-cache") if user_folder else None
    cache = numba_cache_folder(pkg, user)
    if user_folder:  # numba itself, compiling a cached kernel of pkg/model.py, writes there
        import subprocess
        import sys

        kernel = "from numba import njit\n\n\n@njit(cache=True)\ndef f():\n    return 1\n"
        (pkg / "model.py").write_text(kernel)
        env = {**os.environ, "NUMBA_CACHE_DIR": user, "PYTHONPATH": str(tmp_path)}
        env.pop("NUMBA_DISABLE_JIT", None)
        subprocess.run([sys.executable, "-c", "from pkg.model import f; f()"], env=env, check=True)
        assert any(p.suffix == ".nbi" for p in cache.iterdir())
        for p in cache.iterdir():
            p.unlink()

    def drop_stale_kernels(package_dir) -> int:
        return drop(package_dir, user)

    (pkg / "model.py").write_text("from numba import njit\n\n\ndef f():\n    return 1\n")
    (pkg / "runs.py").write_text("from numba import njit\n\nfrom .model import f\n")
    (pkg / "parameters.py").write_text("X = 1\n")  # not a kernel: its edits keep the cache
    assert [p.name for p in kernel_sources(pkg)] == ["model.py", "runs.py"]

    def numba_files() -> list[str]:
        return sorted(p.name for p in cache.iterdir() if p.suffix in (".nbi", ".nbc"))

    def compiled() -> None:  # what numba leaves after compiling runs.g
        for name in ("runs.g-3.py311.nbi", "runs.g-3.py311.1.nbc"):
            (cache / name).write_bytes(b"x")

    compiled()
    assert drop_stale_kernels(pkg) == 2 and numba_files() == []  # no stamp: not known to be current
    assert (cache / KERNEL_STAMP).is_file()
    compiled()
    assert drop_stale_kernels(pkg) == 0 and len(numba_files()) == 2  # the same sources
    (pkg / "parameters.py").write_text("X = 2\n")
    assert drop_stale_kernels(pkg) == 0 and len(numba_files()) == 2
    (pkg / "model.py").write_text("from numba import njit\n\n\ndef f():\n    return 2\n")
    assert drop_stale_kernels(pkg) == 2 and numba_files() == []  # the callee changed
    compiled()
    (pkg / "model.py").write_text("from numba import njit\n\n\ndef f():\n    return 3\n")
    (pkg / "__pycache__" / MANIFEST).write_text("{}")  # a shipped copy: compiled from its sources
    assert drop_stale_kernels(pkg) == 0 and len(numba_files()) == 2
