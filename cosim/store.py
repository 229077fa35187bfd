"""Resumable result store of a sweep: one small file per point plus a manifest.

Layout of a store folder::

    manifest.json        the sweep definition (axes, base parameters, settings) and its SHA-256
    points.sha256        the manifest's checksum log: the SHA-256 of every point file (sha256sum format)
    points/00000042.npz  one operating point (flat C-order index 42 of the grid; cosim.point_file:
                         NumPy .npz, or HDF5 .h5 in stores written before)
    consolidated.nc      all points on the grid (a cache of Store.load)
    .lock                held (flock) by the process running the sweep

Why files per point rather than one netCDF file: netCDF/HDF5 files cannot be appended safely
by a process that may be killed at any moment (a SIGKILL in the middle of a write can leave
the whole file unreadable), and zarr is not a project dependency. A point file is written to
a temporary name in the same folder, then renamed with :func:`os.replace` (atomic on POSIX):
a point file either exists complete or does not exist, so a killed sweep loses at
most the points in flight and a restart skips every stored point. Only the process that
runs the sweep writes (workers return results to it), so a Dask cluster needs no shared
store. :meth:`Store.load` consolidates the points into one :class:`xarray.Dataset` on the
grid (missing points: ``status = "missing"``); :data:`SCHEMA` declares its fields once.

Integrity: a point file's checksum is logged (appended) before the file is renamed into
place (no fsync per point: a file a power cut leaves incomplete fails its checksum);
:meth:`Store.verify` (run when a sweep resumes and when a store is loaded) checks every file,
moves a truncated, zeroed, corrupted or altered one aside (``*.bad``), names it, and the point
counts as missing, so the resumed sweep recomputes it.

A store written by another sweep definition (different hash) is refused with
:class:`StoreMismatchError`, naming what differs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import time
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from . import point_file
from .point_file import NAME as _POINT

FORMAT = "gearbox-cosim sweep store 2"
CHECKSUMS = "points.sha256"


@dataclass(frozen=True)
class Field:
    """One field of a point record: kind ('float', 'int', 'str' or 'array'), extra dims, unit, meaning."""

    kind: str
    description: str
    unit: str | None = None
    dims: tuple[str, ...] = ()


#: The schema of a sweep point, declared once: what a task's record holds, what a point file and
#: the consolidated Dataset store (float NaN, int -1, str "" when failed or not computed).
SCHEMA: dict[str, Field] = {
    "status": Field("str", "ok, failed (error holds the message) or missing (not computed yet)"),
    "error": Field("str", "error message of a failed point"),
    "motion": Field("str", "motion class: nT, quasi-periodic, chaotic, undecided or failed"),
    "impact": Field("str", "paper's impact class (section 2.1): I none, II single-sided, III double-sided"),
    "contact": Field("str", "contact reading of delta over the window"),
    "reason": Field("str", "why that motion class"),
    "worker": Field("str", "host:pid of the process that computed the point"),
    "library": Field("str", "folder of the gearbox_fmu package the worker imported"),
    "n": Field("int", "Poincaré period n of an nT motion (-1: none <= 32)"),
    "n_clusters": Field("int", "distinct Poincaré points (capped at 33)"),
    "chunk_id": Field("int", "continuation chunk of the branch (-1: independent point)"),
    "position": Field("int", "position in its chunk (0: started from the equilibrium)"),
    "n_transient": Field("int", "transient periods run (settling transients, cosim.settle; -1: fixed)"),
    "n_periods": Field("int", "Poincaré periods recorded (settling transients; -1: n_poincare)"),
    "settled": Field("int", "period the transient settled to (-1: did not settle or fixed transient)"),
    "jumps": Field("int", "jumps to a fitted fixed point in the transient (cosim.settle; -1: none)"),
    "k01": Field("float", "0-1 test K on delta at the Poincaré sections"),
    "d2": Field("float", "correlation dimension of the Poincaré section"),
    "lle": Field("float", "largest Lyapunov exponent (library period map; NaN: not computed)", "1/s"),
    "delta_max": Field("float", "max of delta (eq. 4) from the first to the last Poincaré instant", "m"),
    "delta_min": Field("float", "min of delta (eq. 4) from the first to the last Poincaré instant", "m"),
    "T": Field("float", "forcing period 2 pi / omega1", "s"),
    "wall": Field("float", "wall time of the point (simulation and analysis)", "s"),
    "t_start": Field("float", "start time of the point (POSIX time, the worker's clock)", "s"),
    "poincare": Field("array", "state and delta at t = kT after the transient (SI)", None, ("k", "var")),
    "y0": Field("array", "initial state of the point (read back from the FMU at t = 0)", None, ("state",)),
    "y_end": Field("array", "state at the point's last multiple of T", None, ("state",)),
}
#: a kept spectrum: field "A_<signal>" on the dim "order"
SPECTRUM = Field(
    "array",
    "amplitude spectrum of {name} over the window (Hann, amplitude-corrected), frequency = order x f_r",
    None,
    ("order",),
)
_FILL = {"float": np.nan, "int": -1, "str": ""}


def fields(spectra: list[str] | tuple[str, ...] = ()) -> dict[str, Field]:
    """The schema of a sweep that keeps the spectra of ``spectra``."""
    from .studies import UNITS

    out = dict(SCHEMA)
    for n in spectra:
        out["A_" + n] = dataclasses.replace(
            SPECTRUM, description=SPECTRUM.description.format(name=n), unit=UNITS.get(n, "1")
        )
    return out


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` as netCDF-4 (h5netcdf) to ``path``, atomically (temporary file, fsync, rename).

    Boolean attributes (e.g. settings flags), which netCDF cannot hold, are written as 0 / 1."""
    ds = ds.copy()
    for attrs in [ds.attrs] + [ds[v].attrs for v in ds.variables]:
        for k, v in attrs.items():
            if isinstance(v, (bool, np.bool_)):
                attrs[k] = int(v)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    ds.to_netcdf(tmp, engine="h5netcdf")
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


class StoreMismatchError(ValueError):
    """The store folder holds a sweep of another definition."""


class StoreBusyError(RuntimeError):
    """Another process is running a sweep on this store."""


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Keys whose values differ between two JSON-like trees."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}." if prefix or k else "")
        return out
    return [] if a == b else [prefix.rstrip(".") or "(root)"]


@dataclass
class Store:
    """A sweep's result folder (see the module docstring)."""

    path: Path
    spec: dict  # the sweep definition (JSON-able), see cosim.sweep.SweepSpec.definition
    digest: str  # SHA-256 of the definition
    shape: tuple[int, ...]
    #: the points this object wrote, as :meth:`read_point` reads them (consolidation takes these)
    written: dict[int, dict] = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ open
    @classmethod
    def open(cls, path: str | Path, spec: dict, digest: str, shape: tuple[int, ...]) -> Store:
        """Create the store, or open it if it holds the same definition; refuse another one."""
        path = Path(path)
        man = path / "manifest.json"
        if man.exists():
            old = json.loads(man.read_text())
            if old.get("format") != FORMAT:
                raise StoreMismatchError(f"{path}: not a sweep store of format {FORMAT!r}")
            if old["hash"] != digest:
                what = ", ".join(_diff(old.get("spec", {}), spec)) or "?"
                raise StoreMismatchError(
                    f"store {path} was written by another sweep definition (hash {old['hash'][:12]}... "
                    f"!= {digest[:12]}...; differs in: {what}); use another store folder or delete this one"
                )
        else:
            if path.exists() and any(path.iterdir()):
                raise StoreMismatchError(f"{path} exists, is not empty and has no manifest.json: not a store")
            (path / "points").mkdir(parents=True, exist_ok=True)
            doc = {
                "format": FORMAT,
                "hash": digest,
                "shape": list(shape),
                "n_points": int(np.prod(shape)),
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "spec": spec,
            }
            _atomic_write_bytes(man, json.dumps(doc, indent=1, sort_keys=True).encode())
        (path / "points").mkdir(exist_ok=True)
        return cls(path, spec, digest, tuple(int(s) for s in shape))

    @classmethod
    def read(cls, path: str | Path) -> Store:
        """Open an existing store for reading (definition from its manifest)."""
        path = Path(path)
        man = path / "manifest.json"
        if not man.exists():
            raise FileNotFoundError(f"{path}: no manifest.json, not a sweep store")
        doc = json.loads(man.read_text())
        if doc.get("format") != FORMAT:
            raise StoreMismatchError(f"{path}: not a sweep store of format {FORMAT!r}")
        return cls(path, doc["spec"], doc["hash"], tuple(doc["shape"]))

    @contextlib.contextmanager
    def lock(self):
        """Exclusive use of the store by this process (released by the kernel if it dies)."""
        fd = os.open(self.path / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise StoreBusyError(f"store {self.path} is in use by another sweep process") from None
            self.clean()
            yield self
        finally:
            os.close(fd)

    # ------------------------------------------------------------------ points
    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def point_path(self, index: int) -> Path:
        """The file of point ``index``: the stored one (an older store's may be ``.h5``), else the
        name a new one gets (:data:`cosim.point_file.SUFFIX`)."""
        stem = self.path / "points" / f"{index:08d}"
        for suffix in point_file.SUFFIXES[1:]:
            old = stem.with_suffix(suffix)
            if old.exists():
                return old
        return stem.with_suffix(point_file.SUFFIX)

    def done(self) -> set[int]:
        """Indices of the stored points (complete files only: they appear by an atomic rename)."""
        out = set()
        for e in os.scandir(self.path / "points"):
            m = _POINT.match(e.name)
            if m:
                out.add(int(m.group(1)))
        return out

    def clean(self) -> int:
        """Remove temporary files left by a killed writer; their count."""
        n = 0
        for e in os.scandir(self.path / "points"):
            if e.name.startswith(".") and e.name.endswith(".tmp"):
                os.unlink(e.path)
                n += 1
        return n

    # ------------------------------------------------------------------ checksums
    def checksums(self) -> dict[str, str]:
        """{point file name: SHA-256} from the manifest's checksum log (the last entry of a name wins).

        The log (``points.sha256``, the format of ``sha256sum``) is appended and fsync'ed before a
        point file is renamed into place; a torn last line (a kill in the middle) is ignored.
        """
        out: dict[str, str] = {}
        path = self.path / CHECKSUMS
        if not path.exists():
            return out
        for line in path.read_text(errors="replace").splitlines():
            parts = line.split()
            if len(parts) == 2 and len(parts[0]) == 64 and parts[1].startswith("points/"):
                out[parts[1][7:]] = parts[0]
        return out

    def _log_checksum(self, name: str, digest: str) -> None:
        fd = os.open(self.path / CHECKSUMS, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{digest}  points/{name}\n".encode())  # one write: a kill leaves a line or none
        finally:
            os.close(fd)

    def verify(self, skip: AbstractSet[str] = frozenset()) -> list[tuple[str, str]]:
        """Check every point file (but those named in ``skip``) against its checksum; move the
        bad ones aside (``*.bad``).

        Returns (file name, what is wrong) of each bad file: missing checksum, checksum mismatch
        (truncated, zeroed, corrupted or altered), unreadable. Its point is then missing, so a
        sweep on this store recomputes it.
        """
        sums = self.checksums()
        bad = []
        for e in sorted(os.scandir(self.path / "points"), key=lambda e: e.name):
            if not _POINT.match(e.name) or e.name in skip:
                continue
            want = sums.get(e.name)
            if want is None:
                why = "no checksum in the manifest"
            else:
                got = _sha256(Path(e.path))
                why = "" if got == want else (
                    f"checksum mismatch ({e.stat().st_size} bytes): truncated, corrupted or altered"
                )
            if why:
                os.replace(e.path, e.path + ".bad")
                bad.append((e.name, why))
        return bad

    # ------------------------------------------------------------------ points
    def write_point(self, rec: dict) -> Path:
        """Write one point record (:data:`SCHEMA` fields, ``index``, ``params``) atomically.

        The point file (:mod:`cosim.point_file`) is built in memory, its SHA-256 appended to the
        checksum log, then it is written under a temporary name and renamed into place: a kill at
        any moment leaves the point complete or absent. No fsync per point (a file lost to a power
        cut fails its checksum and is recomputed); :meth:`sync` flushes at the end of a sweep.
        """
        i = int(rec["index"])
        if not 0 <= i < self.n_points:
            raise IndexError(f"point index {i} outside the grid of {self.n_points} points")
        scalars: dict[str, Any] = {"index": i, "hash": self.digest}
        schema = fields(self.spec.get("spectra", ()))
        arrays = {}
        for k, fl in schema.items():
            if fl.kind == "array":
                if rec.get(k) is not None:
                    arrays[k] = np.array(rec[k], float)  # a copy: the cache below keeps it
            elif fl.kind == "str":
                scalars[k] = str(rec.get(k, ""))
            else:
                v = (float if fl.kind == "float" else int)(rec.get(k, _FILL[fl.kind]))
                scalars[k] = v if fl.kind == "int" or math.isfinite(v) else None  # JSON: NaN -> null
        for k, v in rec["params"].items():
            scalars["param." + k] = v
        text = json.dumps(scalars)
        data = point_file.encode(text, arrays)
        dest = self.path / "points" / f"{i:08d}{point_file.SUFFIX}"
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        self._log_checksum(dest.name, hashlib.sha256(data).hexdigest())
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, dest)
        back = {k: (np.nan if v is None else v) for k, v in json.loads(text).items()}  # as read_point
        for k, fl in schema.items():
            if fl.kind == "array":
                back[k] = arrays.get(k)
        self.written[i] = back
        return dest

    def sync(self) -> None:
        """Flush the checksum log and the points folder to disk (the end of a sweep)."""
        log = self.path / CHECKSUMS
        if log.exists():
            with open(log, "rb+") as f:
                os.fsync(f.fileno())
        _fsync_dir(self.path / "points")

    def read_point(self, index: int) -> dict:
        """One stored point: its attributes, and its arrays (None where absent, e.g. failed)."""
        rec, arrays = point_file.decode(self.point_path(index))
        rec = {k: (np.nan if v is None else v) for k, v in rec.items()}
        for k, fl in fields(self.spec.get("spectra", ())).items():
            if fl.kind == "array":
                rec[k] = arrays.get(k)
        return rec

    def end_state(self, index: int):
        """The stored end state of a point (None if it failed)."""
        return self.read_point(index)["y_end"]

    # ------------------------------------------------------------------ consolidate
    def load(self, cache: bool = True) -> xr.Dataset:
        """All stored points as one Dataset on the grid (dims: the sweep's; missing points marked).

        Point files that fail their checksum are left out (and moved aside, see :meth:`verify`),
        with a warning naming them. With ``cache``, the Dataset is also kept in ``consolidated.nc``
        and reused while the checksum log is unchanged.
        """
        import warnings

        for name, why in self.verify(skip={self.point_path(i).name for i in self.written}):
            warnings.warn(f"{self.path / 'points' / name}: {why}; left out (recomputed by a resumed sweep)",
                          stacklevel=2)
        done = self.done()
        log = self.path / CHECKSUMS
        key = _sha256(log) if log.exists() else ""
        cpath = self.path / "consolidated.nc"
        if cache and cpath.exists():
            ds = xr.load_dataset(cpath, engine="h5netcdf")
            if ds.attrs.get("sweep_hash") == self.digest and ds.attrs.get("checksums") == key and int(
                ds.attrs.get("n_stored", -1)
            ) == len(done):
                return ds
        ds = self._consolidate(done)
        ds.attrs["checksums"] = key
        if cache:
            write_netcdf(ds, cpath)
        return ds

    def _consolidate(self, done: set[int]) -> xr.Dataset:
        from gearbox_fmu.model import STATE_NAMES

        from .studies import POINCARE_VARS

        spec = self.spec
        axes = spec["axes"]
        dims = tuple(spec.get("dims") or [a["name"] for a in axes])
        shape = self.shape
        schema = fields(spec.get("spectra", ()))
        sizes = {"k": int(spec["settings"]["n_poincare"]), "var": len(POINCARE_VARS),
                 "state": len(STATE_NAMES)}
        recs = {i: self.written[i] if i in self.written else self.read_point(i) for i in sorted(done)}
        spectra = [k for k, f in schema.items() if "order" in f.dims]
        sizes["order"] = max(
            [len(r[k]) for r in recs.values() for k in spectra if r.get(k) is not None], default=0
        )
        data: dict[str, np.ndarray] = {}
        for k, f in schema.items():
            if f.kind == "array":
                data[k] = np.full(shape + tuple(sizes[d] for d in f.dims), np.nan)
            else:
                dtype = {"float": float, "int": np.int64, "str": object}[f.kind]
                data[k] = np.full(shape, _FILL[f.kind], dtype=dtype)
        data["status"][...] = "missing"
        data["motion"][...] = "missing"
        for i, rec in recs.items():
            if rec.get("hash") != self.digest:
                raise StoreMismatchError(f"{self.point_path(i)} belongs to another sweep definition")
            ix = np.unravel_index(i, shape)
            for k, f in schema.items():
                v = rec.get(k)
                if f.kind != "array":
                    data[k][ix] = _FILL[f.kind] if v is None else v
                elif v is not None:
                    data[k][ix][tuple(slice(0, n) for n in np.shape(v))] = v
        dv: dict[str, Any] = {}
        for k, f in schema.items():
            a = {"description": f.description, **({"units": f.unit} if f.unit else {})}
            dv[k] = (dims + f.dims, data[k].astype(str) if f.kind == "str" else data[k], a)
        coords: dict[str, Any] = {
            a["name"]: (a["name"], np.asarray(a["values"], float),
                        {"units": a["unit"], "long_name": a["name"]})
            for a in axes
        }
        if "branch" in dims:
            coords["branch"] = list(spec["branches"])
        coords.update(k=np.arange(sizes["k"]), var=list(POINCARE_VARS), state=list(STATE_NAMES))
        if spectra:
            n_window = int(spec["settings"]["n_window"])
            coords["order"] = ("order", np.arange(sizes["order"]) / n_window, {"description": "f / f_r"})
        method = (
            f"up/down continuation along {spec['continuation']} in {spec['n_chunks']} chunk(s) per row and "
            "branch; each chunk's first point starts at the spec's equilibrium"
            if spec.get("continuation")
            else "independent points, each from the spec's equilibrium initial state (init_mode 0)"
        )
        names = [a["name"] for a in axes]
        gattrs = {
            "sweep_hash": self.digest,
            "n_stored": len(done),
            "store": str(self.path),
            "method": method,
            "continuation": spec.get("continuation") or "",
            "display_units": json.dumps(spec.get("display_units", {})),
            **{f"settings.{k}": (int(v) if isinstance(v, bool) else v) for k, v in spec["settings"].items()},
            **{f"param.{k}": v for k, v in spec["base"].items() if k not in names},
        }
        return xr.Dataset(dv, coords=coords, attrs=gattrs)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
