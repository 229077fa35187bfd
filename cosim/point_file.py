"""The file of one stored sweep point: its record (JSON text) and its arrays, as bytes and back.

Points are written as NumPy ``.npz`` (a zip of ``.npy`` arrays: ``record``, a 0-d string holding
the record's JSON, and one array per array field). Stores written before hold HDF5 point files
(``.h5``: the JSON in the attribute ``record``, one dataset per array), which are still read, so an
older store opens, resumes and consolidates as before. Building an ``.npz`` in memory costs about a
tenth of an HDF5 file's (0.13 against 0.9-2 ms a point), and the process that runs a sweep writes
every point: on two cores its time is taken from the workers.
"""

from __future__ import annotations

import json
import re
import struct
import zlib
from pathlib import Path

import numpy as np

#: the suffix of the point files written now, then the older ones still read
SUFFIX = ".npz"
SUFFIXES = (SUFFIX, ".h5")
#: a point file's name: its flat grid index (8 digits) and a suffix of SUFFIXES
NAME = re.compile(r"^(\d{8})(\.npz|\.h5)$")


def encode(text: str, arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of a point file (:data:`SUFFIX`) holding the record's JSON ``text`` and ``arrays``.

    The same ``.npz`` as ``np.savez`` (a stored zip of ``.npy`` version 1.0 entries), written
    directly: the sweep's own process writes every point, and ``np.savez`` through ``zipfile``
    costs it five times as much (about 100 µs a point)."""
    if "record" in arrays:
        raise ValueError("'record' is the name of the point file's JSON entry, not an array field")
    entries = [("record.npy", _npy(np.array(text)))]
    entries += [(k + ".npy", _npy(np.asarray(v, float))) for k, v in arrays.items()]
    return _zip(entries)


def _npy(a: np.ndarray) -> bytes:
    """``a`` as a ``.npy`` version 1.0 file (the header ``np.save`` writes, padded to 64 bytes)."""
    a = a if a.flags.c_contiguous else a.copy(order="C")  # (ascontiguousarray would make a 0-d array 1-d)
    descr = np.lib.format.dtype_to_descr(a.dtype)
    head = f"{{'descr': {descr!r}, 'fortran_order': False, 'shape': {a.shape!r}, }}"
    pad = -(len(head) + 11) % 64  # magic (6), version (2), length (2), the header, '\n'
    head = head + " " * pad + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(head)) + head.encode("latin1") + a.tobytes()


def _zip(entries: list[tuple[str, bytes]]) -> bytes:
    """A zip archive of ``entries`` (name, data), stored (no compression), as ``zipfile`` reads it."""
    local, central = [], []
    offset = 0
    for name, data in entries:
        n = name.encode()
        crc = zlib.crc32(data)
        # version 2.0, no flags, stored, the DOS date 1980-01-01 00:00, CRC, sizes, name, no extra
        fixed = struct.pack("<HHHHHIIIHH", 20, 0, 0, 0, 0x21, crc, len(data), len(data), len(n), 0)
        local += [b"PK\x03\x04", fixed, n, data]
        central += [b"PK\x01\x02", struct.pack("<H", 20), fixed, struct.pack("<HHHII", 0, 0, 0, 0, offset), n]
        offset += 30 + len(n) + len(data)
    cd = b"".join(central)
    end = b"PK\x05\x06" + struct.pack("<HHHHIIH", 0, 0, len(entries), len(entries), len(cd), offset, 0)
    return b"".join(local) + cd + end


def decode(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The record (JSON-decoded) and the arrays of the point file ``path`` (``.npz`` or ``.h5``)."""
    if path.suffix == ".h5":
        import h5py

        with h5py.File(path, "r") as f:
            text = f.attrs["record"]
            arrays = {k: f[k][...] for k in f}
        return json.loads(text.decode() if isinstance(text, bytes) else str(text)), arrays
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(str(arrays.pop("record"))), arrays
