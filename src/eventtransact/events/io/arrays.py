"""Event arrays: NumPy ``.npy`` / ``.npz`` (never unpickled) and HDF5 (h5py), read a chunk at a time.

Layouts: a structured array with fields x, y, t (us), p; tonic's DVSGesture sample layout, an (N, 4) array
of x, y, p, t in milliseconds; separate arrays x, y, t, p (``.npz`` keys, HDF5 datasets at the root or in
an ``events`` group) or an HDF5 compound dataset ``events``. Every foreign column is checked (numeric,
integral, in range) before it is cast into :data:`EVENT_DTYPE`. What a container declares is bounded
before anything is read: no unallocated HDF5 datasets, no external storage, no soft or external links, at most
:func:`~eventtransact.events.io.common.max_events` events and at most ``MAX_EXPANSION`` times the file's
size in bytes.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import BinaryIO

import numpy as np

from eventtransact.events.io.common import (
    INT16_MAX,
    INT64_MAX,
    MAX_EVENTS_ENV,
    Header,
    SensorSize,
    check_declared,
    events_from,
    first,
    max_events,
    size_from_values,
)
from eventtransact.events.types import EventFormatError

_ZIP_MAGICS = (b"PK\x03\x04", b"PK\x05\x06")
_TONIC = "tonic DVSGesture (x, y, p, t_ms)"
_STRUCTURED = "structured (x, y, t, p)"


# ---------------------------------------------------------------------------------------------------------
# foreign columns


def check_field(name: str, values, path: Path, n: int | None = None) -> np.ndarray:
    """Check one foreign event column (numeric, integral, in range) before it is cast into EVENT_DTYPE."""
    v = np.asarray(values)
    if v.ndim != 1:
        raise EventFormatError(f"{path}: field {name!r} should be one-dimensional, has shape {v.shape}")
    if n is not None and v.shape[0] != n:
        raise EventFormatError(f"{path}: field {name!r} has {v.shape[0]} values, field 'x' has {n}")
    kind = v.dtype.kind
    if kind == "b" or v.size == 0:
        return v
    if kind not in "iuf":
        raise EventFormatError(f"{path}: field {name!r} has non-numeric dtype {v.dtype}")
    if kind == "f":
        bad = ~np.isfinite(v)
        bad |= ~bad & (v != np.trunc(np.where(bad, 0, v)))
        if bad.any():
            i = first(bad)
            raise EventFormatError(f"{path}: event {i} has a non-integer {name}={v[i].item()!r}")
    if name == "p":
        bad = (v != 0) & (v != 1)
        if bad.any():
            i = first(bad)
            raise EventFormatError(f"{path}: event {i} has polarity p={v[i]}, expected 0 (OFF) or 1 (ON)")
        return v
    hi = INT16_MAX if name in ("x", "y") else INT64_MAX
    if kind == "f" and name == "t":
        bad = (v < 0) | (v >= 2.0**63)  # float(INT64_MAX) rounds up to 2**63, which int64 cannot hold
    else:
        bad = (v < 0) | (v > hi)
    if bad.any():
        i = first(bad)
        if name == "t":
            what = "a negative" if v[i] < 0 else "an out-of-range"
            raise EventFormatError(f"{path}: event {i} has {what} timestamp t={v[i]} us (0 <= t < 2**63)")
        raise EventFormatError(f"{path}: event {i} has {name}={v[i]}, outside any sensor (0 <= {name} <= {hi})")
    return v


def from_columns(x, y, t, p, path: Path) -> np.ndarray:
    """EVENT_DTYPE events from four foreign columns, checked by :func:`check_field`."""
    x = check_field("x", x, path)
    n = x.shape[0]
    y, t, p = (check_field(k, v, path, n) for k, v in (("y", y), ("t", t), ("p", p)))
    return events_from(x, y, t, p)


def _check_structured(dtype: np.dtype, path: Path) -> None:
    names = dtype.names or ()
    missing = [k for k in ("x", "y", "t", "p") if k not in names]
    if missing:
        raise EventFormatError(f"{path}: structured events lack field(s) {missing}; fields are {list(names)}")


def from_structured(arr: np.ndarray, path: Path) -> np.ndarray:
    _check_structured(arr.dtype, path)
    arr = arr.reshape(-1)
    return from_columns(arr["x"], arr["y"], arr["t"], arr["p"], path)


def _tonic_us(tms: np.ndarray, path: Path) -> np.ndarray:
    """tonic.datasets.DVSGesture's ``t * 1000`` (in the array's own dtype) cast to int64, range-checked first."""
    if tms.dtype.kind == "f":
        bad = ~np.isfinite(tms)
        if bad.any():
            i = first(bad)
            raise EventFormatError(f"{path}: event {i} has a non-finite timestamp t={tms[i].item()!r} ms")
        us = tms * tms.dtype.type(1000)
        bad = ~np.isfinite(us) | (np.abs(us) >= 2.0**63)
        if bad.any():
            i = first(bad)
            raise EventFormatError(
                f"{path}: event {i} has an out-of-range timestamp t={tms[i].item()!r} ms (0 <= t < 2**63 us)"
            )
        return us.astype(np.int64)
    big = np.abs(tms.astype(np.float64)) >= 2.0**63 / 1000
    if big.any():
        i = first(big)
        raise EventFormatError(f"{path}: event {i} has an out-of-range timestamp t={tms[i].item()!r} ms")
    return tms.astype(np.int64) * 1000


def from_array(arr: np.ndarray, path: Path) -> np.ndarray:
    """Events from a structured chunk or a chunk of tonic's (N, 4) layout."""
    if arr.dtype.names is not None:
        return from_structured(arr, path)
    return from_columns(arr[:, 0], arr[:, 1], _tonic_us(arr[:, 3], path), arr[:, 2], path)


def _layout(shape: tuple, dtype: np.dtype, path: Path) -> tuple[str, int]:
    """(layout name, event count) of an array's shape and dtype, or EventFormatError."""
    if dtype.hasobject:
        raise EventFormatError(f"{path}: the array holds Python objects (pickles), which are not loaded")
    limit = max_events()
    if any(d > limit for d in shape):
        # e.g. (2**62, 0): no bytes, but 2**62 rows to walk through
        raise EventFormatError(
            f"{path}: the array's shape {shape} has a dimension of {max(shape):,}, more than the event limit "
            f"{limit:,} (a corrupt or hostile header; set ${MAX_EVENTS_ENV} for a larger recording)"
        )
    if dtype.names is not None:
        _check_structured(dtype, path)
        return _STRUCTURED, int(np.prod(shape, dtype=np.int64))
    if len(shape) == 2 and shape[1] == 4 and dtype.kind in "iuf":
        return _TONIC, int(shape[0])
    raise EventFormatError(
        f"{path}: expected a structured array with fields x, y, t, p, or an (N, 4) array in tonic's DVSGesture "
        f"layout (x, y, p, t in ms); got shape {shape}, dtype {dtype}"
    )


# ---------------------------------------------------------------------------------------------------------
# .npy streams (a file on disk or a member of an .npz archive)


def _npy_header(f: BinaryIO, path: Path, what: str) -> tuple[tuple, bool, np.dtype]:
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise EventFormatError(f"{path}: {what} .npy format version {version} is not supported")
    return tuple(int(s) for s in shape), bool(fortran), dtype


def _npy_rows(f: BinaryIO, shape: tuple, fortran: bool, dtype: np.dtype, chunk: int) -> Iterator[np.ndarray]:
    """Successive row blocks of the array whose data starts at the position of ``f`` (none when it holds no
    elements, whatever its shape)."""
    count = int(np.prod(shape, dtype=np.int64))
    if count == 0:
        return
    if fortran and len(shape) > 1:  # columns are contiguous: read whole (already bounded by the caller)
        data = np.frombuffer(_read_exact(f, count * dtype.itemsize), dtype=dtype)
        arr = data.reshape(shape, order="F")
        for i in range(0, shape[0], chunk):
            yield np.ascontiguousarray(arr[i : i + chunk])
        return
    row = int(np.prod(shape[1:], dtype=np.int64)) if len(shape) > 1 else 1
    rows = shape[0] if len(shape) >= 1 else 1
    for i in range(0, rows, chunk):
        m = min(chunk, rows - i)
        block = np.frombuffer(_read_exact(f, m * row * dtype.itemsize), dtype=dtype)
        yield block.reshape((m, *shape[1:])) if len(shape) > 1 else block


def _read_exact(f: BinaryIO, n: int) -> bytes:
    b = f.read(n)
    if len(b) != n:
        raise EOFError(f"the data ends after {len(b)} of {n} bytes")
    return b


def npy_header(path: Path) -> Header:
    """A ``.npy`` file: its header checked (no pickles, exact data size); tonic's layout means 128x128."""
    with open(path, "rb") as f:
        shape, _fortran, dtype = _npy_header(f, path, "the")
        layout, n = _layout(shape, dtype, path)
        need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        start = f.tell()
        have = os.fstat(f.fileno()).st_size - start
    if have != need:
        what = "cut" if have < need else "followed by extra bytes"
        raise EventFormatError(
            f"{path}: .npy data {what}: the header promises {need} bytes for shape {shape} {dtype} from "
            f"byte {start}, the file holds {have}"
        )
    check_declared(path, ".npy header", n, need, max_events())
    if layout == _TONIC:
        return Header((128, 128), "format (tonic DVSGesture 128x128)", {"layout": layout})
    return Header(None, "", {"layout": layout})


def iter_npy(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a ``.npy`` file, ``chunk_events`` rows at a time (tonic's t in ms converted as tonic does:
    ``t * 1000`` in the array's dtype, then cast to int64)."""
    npy_header(path)
    with open(path, "rb") as f:
        shape, fortran, dtype = _npy_header(f, path, "the")
        for block in _npy_rows(f, shape, fortran, dtype, chunk_events):
            yield from_array(block, path)


# ---------------------------------------------------------------------------------------------------------
# .npz


def _npz_members(path: Path) -> tuple[zipfile.ZipFile, dict[str, zipfile.ZipInfo]]:
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(_ZIP_MAGICS):
        raise EventFormatError(f"{path}: not a .npz (zip) archive (starts with {head!r})")
    z = zipfile.ZipFile(path)
    members = {i.filename[:-4]: i for i in z.infolist() if i.filename.endswith(".npy")}
    return z, members


def _npz_small(z: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> np.ndarray:
    if info.file_size > 1 << 16:
        raise EventFormatError(f"{path}: archive member {info.filename!r} is {info.file_size} bytes, too large "
                               "for a sensor-size entry")
    with z.open(info) as f:
        shape, fortran, dtype = _npy_header(f, path, f"member {info.filename!r}:")
        if dtype.hasobject:
            raise EventFormatError(f"{path}: member {info.filename!r} holds Python objects, which are not loaded")
        count = int(np.prod(shape, dtype=np.int64))
        return np.frombuffer(_read_exact(f, count * dtype.itemsize), dtype=dtype).reshape(
            shape, order="F" if fortran else "C")


def _size_from_mapping(path: Path, where: str, get: Callable[[str], object]) -> SensorSize | None:
    ss = get("sensor_size")
    if ss is not None:
        vals = np.asarray(ss).reshape(-1)
        if vals.shape[0] < 2:
            raise EventFormatError(f"{path}: {where} 'sensor_size' should hold (width, height), has {vals!r}")
        return size_from_values(path, f"{where} 'sensor_size'", vals[0], vals[1])
    w, h = get("width"), get("height")
    if w is not None and h is not None:
        return size_from_values(path, f"{where} 'width'/'height'", w, h)
    return None


def _npz_plan(path: Path, z: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo]) -> tuple[list[str], str, Header]:
    """Which members hold the events (['events'] or ['x', 'y', 't', 'p']), the layout, and the header."""
    stated = _size_from_mapping(path, "archive key",
                                lambda k: _npz_small(z, members[k], path) if k in members else None)
    source = "file (npz keys)"
    if "events" in members:
        keys = ["events"]
    elif {"x", "y", "t", "p"} <= set(members):
        keys = ["x", "y", "t", "p"]
    else:
        raise EventFormatError(f"{path}: .npz has neither 'events' nor arrays x, y, t, p; keys: {sorted(members)}")
    declared = 0
    lengths = []
    layout = "arrays x, y, t, p"
    for k in keys:
        with z.open(members[k]) as f:
            shape, _fortran, dtype = _npy_header(f, path, f"member {k!r}:")
        if k == "events":
            layout, n = _layout(shape, dtype, path)
            if layout == _TONIC and stated is None:
                stated, source = (128, 128), "format (tonic DVSGesture 128x128)"
        else:
            if dtype.hasobject:
                raise EventFormatError(f"{path}: member {k!r} holds Python objects (pickles), which are not loaded")
            if len(shape) != 1:
                raise EventFormatError(f"{path}: field {k!r} should be one-dimensional, has shape {shape}")
            n = shape[0]
            lengths.append(n)
        declared += int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        check_declared(path, f"archive member {k!r}", n, declared, max_events())
    if lengths and len(set(lengths)) > 1:
        bad = next(k for k, n in zip(keys, lengths, strict=True) if n != lengths[0])
        raise EventFormatError(f"{path}: field {bad!r} has {lengths[keys.index(bad)]} values, field 'x' has {lengths[0]}")
    return keys, layout, Header(stated, source, {"layout": layout})


def npz_header(path: Path) -> Header:
    """A ``.npz`` archive (key ``events``, or arrays x, y, t, p); sensor size from a ``sensor_size`` array
    or ``width``/``height`` keys if present."""
    z, members = _npz_members(path)
    with z:
        return _npz_plan(path, z, members)[2]


def iter_npz(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a ``.npz`` archive, streamed from its members ``chunk_events`` at a time."""
    z, members = _npz_members(path)
    with z, ExitStack() as stack:
        keys, _layout_name, _header = _npz_plan(path, z, members)
        streams = []
        for k in keys:
            f = stack.enter_context(z.open(members[k]))
            streams.append(_npy_rows(f, *_npy_header(f, path, f"member {k!r}:"), chunk_events))
        if keys == ["events"]:
            for block in streams[0]:
                yield from_array(block, path)
            return
        for x, y, t, p in zip(*streams, strict=True):
            yield from_columns(x, y, t, p, path)


# ---------------------------------------------------------------------------------------------------------
# HDF5


def _hdf5_member(group, name: str, path: Path):
    """``group[name]`` when a hard link names it (None when there is no such link). Soft, external and
    user-defined links are refused without being followed: an external link can name any file (a FIFO
    hangs the open; another recording would be read in this one's place), a soft link any object."""
    import h5py

    key = name.encode()
    where = f"{group.name.rstrip('/')}/{name}"
    if not group.id.links.exists(key):  # H5Lexists: the link itself, not what it points to
        return None
    kind = group.id.links.get_info(key).type
    if kind == h5py.h5l.TYPE_HARD:
        return group[name]
    if kind == h5py.h5l.TYPE_SOFT:
        target = group.id.links.get_val(key).decode("utf-8", "replace")
        raise EventFormatError(f"{path}: {where!r} is a soft link (to {target!r}), which is not followed: the "
                               "events must be datasets of the file itself (hard links)")
    if kind == h5py.h5l.TYPE_EXTERNAL:
        filename, obj = (v.decode("utf-8", "replace") for v in group.id.links.get_val(key))
        raise EventFormatError(f"{path}: {where!r} is an external link (to {obj!r} in {filename!r}), which is not "
                               "followed: the events must be datasets of the file itself")
    raise EventFormatError(f"{path}: {where!r} is a user-defined link (type {kind}), which is not followed")


def _hdf5_datasets(h, path: Path):
    """(compound dataset or None, {x, y, t, p datasets} or None, the group holding them, layout)."""
    import h5py

    node = _hdf5_member(h, "events", path)
    node = h if node is None else node
    if isinstance(node, h5py.Dataset):
        if node.dtype.names is None:
            raise EventFormatError(f"{path}: dataset 'events' is not a compound (x, y, t, p) dataset")
        _check_structured(node.dtype, path)
        return node, None, h, "compound dataset 'events'"
    columns = {k: _hdf5_member(node, k, path) for k in ("x", "y", "t", "p")}
    missing = [k for k, d in columns.items() if not isinstance(d, h5py.Dataset)]
    if missing:
        where = "group 'events'" if node is not h else "the root"
        raise EventFormatError(f"{path}: {where} lacks dataset(s) {missing}; has {sorted(node.keys())}")
    layout = "group 'events'" if node is not h else "root datasets x, y, t, p"
    return None, columns, node, layout


def _check_dataset(d, path: Path) -> tuple[int, int]:
    """(values, bytes) a dataset declares, after refusing external or unwritten storage."""
    import h5py

    name = d.name
    if d.shape is None or len(d.shape) != 1:
        raise EventFormatError(f"{path}: dataset {name!r} should be one-dimensional, has shape {d.shape}")
    n = int(d.shape[0])
    plist = d.id.get_create_plist()
    if plist.get_external_count() or plist.get_layout() == h5py.h5d.VIRTUAL:
        raise EventFormatError(f"{path}: dataset {name!r} stores its data in other files (external or virtual "
                               "storage), which is not read")
    if n and d.id.get_storage_size() == 0:
        raise EventFormatError(
            f"{path}: dataset {name!r} declares {n:,} values but none were ever written (no storage allocated)"
        )
    return n, n * d.dtype.itemsize


def _hdf5_plan(h, path: Path):
    compound, columns, group, layout = _hdf5_datasets(h, path)
    limit = max_events()
    if compound is not None:
        n, nbytes = _check_dataset(compound, path)
    else:
        sizes = {k: _check_dataset(d, path) for k, d in columns.items()}
        n = sizes["x"][0]
        for k in "ytp":
            if sizes[k][0] != n:
                raise EventFormatError(f"{path}: field {k!r} has {sizes[k][0]} values, field 'x' has {n}")
        nbytes = sum(b for _n, b in sizes.values())
    check_declared(path, f"HDF5 {layout}", n, nbytes, limit)
    stated = None
    for g, where in ((group, "attribute of the events group"), (h, "root attribute")):
        stated = _size_from_mapping(path, where, lambda k, g=g: g.attrs.get(k))
        if stated is not None:
            break
    return compound, columns, n, Header(stated, "file (attributes)", {"layout": layout})


def hdf5_header(path: Path) -> Header:
    """An HDF5 file (datasets x, y, t, p at the root or in ``events``, or a compound ``events``); sensor
    size from the attributes ``sensor_size`` or ``width``/``height`` of the events group or the root."""
    import h5py

    with h5py.File(path, "r") as h:
        return _hdf5_plan(h, path)[3]


def iter_hdf5(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of an HDF5 recording, sliced from its datasets ``chunk_events`` at a time."""
    import h5py

    with h5py.File(path, "r") as h:
        compound, columns, n, _header = _hdf5_plan(h, path)
        for i in range(0, n, chunk_events):
            if compound is not None:
                yield from_structured(compound[i : i + chunk_events], path)
            else:
                c = {k: v[i : i + chunk_events] for k, v in columns.items()}
                yield from_columns(c["x"], c["y"], c["t"], c["p"], path)
