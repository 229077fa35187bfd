"""The file of one stored sweep point: its record (JSON text) and its arrays, as bytes and back.

Points are written as NumPy ``.npz`` (a zip of ``.npy`` arrays: ``record``, a 0-d string holding
the record's JSON, and one array per array field). Stores written before hold HDF5 point files
(``.h5``: the JSON in the attribute ``record``, one dataset per array), which are still read, so an
older store opens, resumes and consolidates as before. Building an ``.npz`` in memory costs about a
tenth of an HDF5 file's (0.13 against 0.9-2 ms a point), and the process that runs a sweep writes
every point: on two cores its time is taken from the workers.
"""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np

#: the suffix of the point files written now, then the older ones still read
SUFFIX = ".npz"
SUFFIXES = (SUFFIX, ".h5")
#: a point file's name: its flat grid index (8 digits) and a suffix of SUFFIXES
NAME = re.compile(r"^(\d{8})(\.npz|\.h5)$")


def encode(text: str, arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of a point file (:data:`SUFFIX`) holding the record's JSON ``text`` and ``arrays``."""
    if "record" in arrays:
        raise ValueError("'record' is the name of the point file's JSON entry, not an array field")
    buf = io.BytesIO()
    np.savez(buf, record=np.array(text), **{k: np.asarray(v, float) for k, v in arrays.items()})
    return buf.getvalue()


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
