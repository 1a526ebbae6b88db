"""Readers for real event-camera recordings, all returning a validated :class:`EventStream`.

One function per format, ``read_<format>(path, *, sensor_size=None, sort=False, allow_empty=False)``;
:data:`READERS` maps each format name to its reader and :func:`read_events` picks one with
:func:`detect_format` (magic bytes first, file suffix second).

=========  =====================================================  ==================================
format     file                                                   decoded by
=========  =====================================================  ==================================
aedat2     jAER AEDAT 2.0 ``.aedat`` (DVS128)                     own code (NumPy, vectorised)
aedat3     iniVation AEDAT 3.1 ``.aedat`` (polarity events)       own code (NumPy, vectorised)
aedat4     iniVation AEDAT 4.0 ``.aedat4``                        ``aedat`` (PyPI, Rust)
nmnist     N-MNIST / ATIS 40-bit ``.bin`` / ``.bs2``              own code (NumPy, vectorised)
evt2       Prophesee EVT 2.0 ``.raw``                             ``expelliarmus`` (C), input checked first
evt3       Prophesee EVT 3.0 ``.raw``                             own code (NumPy; expelliarmus mis-times it)
dat        Prophesee DAT ``.dat`` (e.g. N-CARS)                   ``expelliarmus`` (C), input checked first
npy        ``.npy``: structured (x, y, t, p) or tonic DVSGesture  own header check + NumPy
npz        ``.npz``: key ``events`` or arrays x, y, t, p          NumPy
hdf5       ``.h5`` / ``.hdf5``: x, y, t, p at the root or         h5py
           under ``events``
=========  =====================================================  ==================================

Every reader returns events in :data:`EVENT_DTYPE` (``t`` in microseconds, ``p`` 0 = OFF, 1 = ON), checked
by :func:`validate_events`: coordinates inside the sensor, ``p`` in {0, 1}, ``t >= 0`` and sorted (unless
``sort=True`` sorts them); an empty recording is an error unless ``allow_empty=True``. Timestamps are kept as
the file stores them (not shifted to start at 0).

Sensor size: ``sensor_size=(width, height)`` overrides whatever the file or format states (the events must
then fit the given size; a differing stated size is kept in ``meta['file_sensor_size']``). Otherwise the size
comes from the file or the format (``meta['sensor_size_source']``), and where neither states one it is
inferred as ``(max x + 1, max y + 1)`` with ``meta['sensor_size_inferred'] = True``.

Any fault in a file, including exceptions raised inside NumPy, h5py or the Rust/C decoders, becomes an
:class:`EventFormatError` that names the file (the original exception is chained); a missing file raises
:class:`FileNotFoundError`.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import shutil
import struct
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO, TypeVar

import numpy as np

from eventtransact.events.types import EVENT_DTYPE, EventFormatError, EventStream, validate_events

__all__ = [
    "FORMATS",
    "READERS",
    "detect_format",
    "read_aedat2",
    "read_aedat3",
    "read_aedat4",
    "read_dat",
    "read_events",
    "read_evt2",
    "read_evt3",
    "read_hdf5",
    "read_nmnist",
    "read_npy",
    "read_npz",
]

SensorSize = tuple[int, int]
PathLike = str | os.PathLike
_R = TypeVar("_R", bound=Callable[..., EventStream])

#: Format name -> short description (suffixes, magic bytes), as listed in error messages.
FORMATS: dict[str, str] = {
    "aedat2": "jAER AEDAT 2.0 (.aedat, '#!AER-DAT2.0')",
    "aedat3": "AEDAT 3.1 polarity events (.aedat, '#!AER-DAT3.1')",
    "aedat4": "AEDAT 4.0 (.aedat4, '#!AER-DAT4.0')",
    "nmnist": "N-MNIST / ATIS 40-bit events (.bin, .bs2)",
    "evt2": "Prophesee EVT 2.0 (.raw, '% evt 2.0')",
    "evt3": "Prophesee EVT 3.0 (.raw, '% evt 3.0')",
    "dat": "Prophesee DAT (.dat, '%' header)",
    "npy": "NumPy .npy (structured x, y, t, p or tonic DVSGesture (N, 4))",
    "npz": "NumPy .npz (key 'events' or arrays x, y, t, p)",
    "hdf5": "HDF5 (.h5, .hdf5: x, y, t, p)",
}

_ALIASES = {"h5": "hdf5", "bs2": "nmnist", "atis": "nmnist", "aedat": "aedat2"}

_SUFFIX_FORMAT = {
    ".aedat": "aedat2",
    ".aedat4": "aedat4",
    ".bin": "nmnist",
    ".bs2": "nmnist",
    ".raw": "evt3",
    ".dat": "dat",
    ".npy": "npy",
    ".npz": "npz",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
}
#: Suffixes of formats whose files start with fixed magic bytes (what the suffix suggests, and the magic):
#: a file with such a suffix but without the magic is rejected.
_SUFFIX_MAGIC = {
    ".aedat": ("jAER / iniVation AEDAT 2.0 or 3.1", "'#!AER-DAT'"),
    ".aedat4": ("AEDAT 4.0", "'#!AER-DAT4.0'"),
    ".raw": ("Prophesee RAW (EVT 2.0 / EVT 3.0)", "a '%' header"),
    ".dat": ("Prophesee DAT", "a '%' header"),
    ".npy": ("NumPy .npy", "'\\x93NUMPY'"),
    ".npz": ("NumPy .npz", "'PK\\x03\\x04' (a zip archive)"),
    ".h5": ("HDF5", "'\\x89HDF\\r\\n\\x1a\\n'"),
    ".hdf5": ("HDF5", "'\\x89HDF\\r\\n\\x1a\\n'"),
}

_NPY_MAGIC = b"\x93NUMPY"
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_ZIP_MAGICS = (b"PK\x03\x04", b"PK\x05\x06")
#: Keys that mark a '%' line as a real Prophesee header line (a lone '%' byte is too weak a magic).
_PERCENT_KEYS = re.compile(
    rb"^%\s*(evt|format|geometry|version|date|data file|\w*plugin_name|\w*integrator_name|serial_number|"
    rb"system_id|firmware_version|\w*generation|height|width|end)\b",
    re.IGNORECASE,
)
_HEADER_LIMIT = 1 << 20
_INT16_MAX = int(np.iinfo(np.int16).max)
_INT64_MAX = int(np.iinfo(np.int64).max)
_PASS_THROUGH = (KeyboardInterrupt, SystemExit, GeneratorExit)


# ---------------------------------------------------------------------------------------------------------
# shared helpers


def _resolve(path: PathLike) -> Path:
    p = Path(os.fspath(path))
    if not p.exists():
        raise FileNotFoundError(2, "event recording not found", str(p))
    if not p.is_file():
        raise EventFormatError(f"{p}: not a regular file")
    return p


def _check_size_arg(sensor_size: SensorSize | None) -> SensorSize | None:
    if sensor_size is None:
        return None
    try:
        w, h = (int(v) for v in sensor_size)
    except (TypeError, ValueError):
        raise ValueError(f"sensor_size must be (width, height), got {sensor_size!r}") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"sensor_size must be positive (width, height), got {sensor_size!r}")
    return (w, h)


def _reader(fmt: str) -> Callable[[_R], _R]:
    """Decorate a reader: resolve the path, check ``sensor_size``, turn any unexpected exception into an
    :class:`EventFormatError` that names the file (the original chained)."""

    def deco(fn: _R) -> _R:
        @functools.wraps(fn)
        def wrapper(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
                    allow_empty: bool = False) -> EventStream:
            p = _resolve(path)
            size = _check_size_arg(sensor_size)
            try:
                return fn(p, sensor_size=size, sort=sort, allow_empty=allow_empty)
            except EventFormatError:
                raise
            except _PASS_THROUGH:
                raise
            except BaseException as e:  # includes pyo3's PanicException (a BaseException) from `aedat`
                raise EventFormatError(
                    f"{p}: cannot read it as {FORMATS[fmt]}: {type(e).__name__}: {e}"
                ) from e

        return wrapper  # type: ignore[return-value]

    return deco


def _finish(
    events: np.ndarray,
    path: Path,
    fmt: str,
    reader: str,
    *,
    sensor_size: SensorSize | None,
    stated: SensorSize | None,
    stated_source: str,
    sort: bool,
    allow_empty: bool,
    **meta,
) -> EventStream:
    """Choose the sensor size, validate the events and wrap them in an :class:`EventStream`."""
    if sensor_size is not None:
        size, source = sensor_size, "argument"
        if stated is not None and tuple(stated) != tuple(sensor_size):
            meta["file_sensor_size"] = tuple(stated)
    elif stated is not None:
        size, source = (int(stated[0]), int(stated[1])), stated_source
    else:
        if events.shape[0] == 0:
            if not allow_empty:
                raise EventFormatError(f"{path}: the recording holds no events")
            raise EventFormatError(
                f"{path}: the recording holds no events and states no sensor size; pass sensor_size="
            )
        size = (max(int(events["x"].max()) + 1, 1), max(int(events["y"].max()) + 1, 1))
        source = "inferred (max x + 1, max y + 1)"
    events = validate_events(events, size, str(path), sort=sort, allow_empty=allow_empty)
    info = {
        "format": fmt,
        "reader": reader,
        "sensor_size_source": source,
        "sensor_size_inferred": source.startswith("inferred"),
    }
    info.update(meta)
    return EventStream(events=events, sensor_size=size, source=str(path), meta=info)


def _header_lines(f: BinaryIO, path: Path, marker: bytes, *, end: bytes | None = None) -> list[bytes]:
    """Read the lines starting with ``marker`` at the current position (each up to and including b'\\n');
    stop before the first line not starting with it, or after a line starting with ``end``."""
    lines: list[bytes] = []
    start = f.tell()
    while True:
        pos = f.tell()
        c = f.read(1)
        if c != marker:
            f.seek(pos)
            return lines
        line = c + f.readline(_HEADER_LIMIT)
        if not line.endswith(b"\n"):
            raise EventFormatError(
                f"{path}: header line at byte {pos} is not terminated by a newline (file cut inside the header?)"
            )
        lines.append(line)
        if end is not None and line.startswith(end):
            return lines
        if f.tell() - start > _HEADER_LIMIT:
            raise EventFormatError(f"{path}: header longer than {_HEADER_LIMIT} bytes (not an event recording?)")


def _text(line: bytes) -> str:
    return line.decode("latin-1").strip()


def _cut_message(path: Path, what: str, start: int, body: int, record: int) -> str:
    n, rem = divmod(body, record)
    return (
        f"{path}: {what} data is {body} bytes (from byte {start}), not a multiple of the {record}-byte record: "
        f"the last record, at byte {start + n * record}, is cut after {rem} byte(s) (file truncated?)"
    )


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _field(name: str, values, path: Path, n: int | None = None) -> np.ndarray:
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
            i = _first(bad)
            raise EventFormatError(f"{path}: event {i} has a non-integer {name}={v[i].item()!r}")
    if name == "p":
        bad = (v != 0) & (v != 1)
        if bad.any():
            i = _first(bad)
            raise EventFormatError(f"{path}: event {i} has polarity p={v[i]}, expected 0 (OFF) or 1 (ON)")
        return v
    lo, hi = (0, _INT16_MAX) if name in ("x", "y") else (0, _INT64_MAX)
    bad = (v < lo) | (v > hi)
    if bad.any():
        i = _first(bad)
        if name == "t":
            what = "a negative" if v[i] < 0 else "an out-of-range"
            raise EventFormatError(f"{path}: event {i} has {what} timestamp t={v[i]} us")
        raise EventFormatError(f"{path}: event {i} has {name}={v[i]}, outside any sensor (0 <= {name} <= {hi})")
    return v


def _from_columns(x, y, t, p, path: Path) -> np.ndarray:
    """Build EVENT_DTYPE events from four foreign columns, checked by :func:`_field`."""
    x = _field("x", x, path)
    n = x.shape[0]
    y, t, p = (_field(k, v, path, n) for k, v in (("y", y), ("t", t), ("p", p)))
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["x"] = x
    ev["y"] = y
    ev["t"] = t
    ev["p"] = p
    return ev


def _from_structured(arr: np.ndarray, path: Path) -> np.ndarray:
    names = arr.dtype.names or ()
    missing = [k for k in ("x", "y", "t", "p") if k not in names]
    if missing:
        raise EventFormatError(f"{path}: structured events lack field(s) {missing}; fields are {list(names)}")
    arr = arr.reshape(-1)
    return _from_columns(arr["x"], arr["y"], arr["t"], arr["p"], path)


def _size_from_values(path: Path, where: str, w, h) -> SensorSize:
    try:
        wi, hi = int(np.asarray(w).reshape(-1)[0]), int(np.asarray(h).reshape(-1)[0])
    except (TypeError, ValueError, IndexError) as e:
        raise EventFormatError(f"{path}: {where} states an unreadable sensor size ({w!r}, {h!r})") from e
    if not (0 < wi <= _INT16_MAX + 1 and 0 < hi <= _INT16_MAX + 1):
        raise EventFormatError(f"{path}: {where} states an invalid sensor size {wi}x{hi}")
    return (wi, hi)


# ---------------------------------------------------------------------------------------------------------
# format detection


def _percent_header_kind(head: bytes) -> str | None:
    """'evt2' / 'evt3' / 'evt21' / ... / 'dat' / 'percent' (a Prophesee '%' header of unknown kind), or
    None when no '%' line at the start of ``head`` is a known Prophesee header key."""
    known = False
    dat = False
    for line in head.split(b"\n"):
        if not line.startswith(b"%"):
            break
        kind = _evt_version(_text(line))
        if kind is not None:
            return kind
        dat = dat or re.match(rb"^%\s*(data file|version)\b", line, re.IGNORECASE) is not None
        known = known or _PERCENT_KEYS.match(line) is not None
    if dat:
        return "dat"
    return "percent" if known else None


def _evt_version(s: str) -> str | None:
    m = re.match(r"%\s*evt\s+(\S+)", s, re.IGNORECASE)
    if m:
        v = m.group(1).strip()
        return {"2.0": "evt2", "2": "evt2", "3.0": "evt3", "3": "evt3", "2.1": "evt21"}.get(v, f"evt {v}")
    m = re.match(r"%\s*format\s+([^;\s]+)", s, re.IGNORECASE)
    if m:
        v = m.group(1).upper()
        return {"EVT2": "evt2", "EVT3": "evt3", "EVT21": "evt21"}.get(v, f"format {v}")
    return None


def detect_format(path: PathLike) -> str:
    """The format name (a key of :data:`READERS`) of the file at ``path``: by magic bytes, then suffix.

    Raises :class:`EventFormatError` (naming the file, its suffix and first bytes, and listing the supported
    formats) when neither tells, or when the suffix names a format whose magic bytes are missing.
    """
    p = _resolve(path)
    with open(p, "rb") as f:
        head = f.read(8192)
    suffix = p.suffix.lower()
    supported = "; ".join(f"{k}: {v}" for k, v in FORMATS.items())

    def unsupported(what: str) -> EventFormatError:
        return EventFormatError(f"{p}: {what}. Supported formats: {supported}")

    if head.startswith(b"#!AER-DAT"):
        version = head[9:12]
        if version == b"2.0":
            return "aedat2"
        if version == b"3.1":
            return "aedat3"
        if version == b"4.0":
            return "aedat4"
        first_line = head.split(b"\n", 1)[0][:40]
        raise unsupported(f"AEDAT version {version.decode('latin-1')!r} is not supported (first line {first_line!r})")
    if head.startswith(_NPY_MAGIC):
        return "npy"
    if head.startswith(_ZIP_MAGICS):
        return "npz"
    if head.startswith(_HDF5_MAGIC):
        return "hdf5"
    if head.startswith(b"%"):
        kind = _percent_header_kind(head)
        if kind in ("evt2", "evt3"):
            return kind
        if kind == "dat" or (kind == "percent" and suffix == ".dat"):
            return "dat"
        if kind is not None and suffix in (".raw", ".dat"):
            if kind == "percent":
                raise unsupported(
                    "the '%' header states no EVT version ('% evt 2.0' / '% evt 3.0' / '% format EVT3'): "
                    "pass format='evt2' or format='evt3'"
                )
            raise unsupported(f"the '%' header names the encoding {kind!r}, which is not supported")
    fmt = _SUFFIX_FORMAT.get(suffix)
    if fmt is not None and suffix not in _SUFFIX_MAGIC:
        return fmt
    if fmt is not None:
        label, magic = _SUFFIX_MAGIC[suffix]
        raise unsupported(
            f"the suffix {suffix!r} suggests {label}, but the file does not start with {magic}; "
            f"first bytes: {head[:16]!r}"
        )
    raise unsupported(f"unknown event format (suffix {suffix or '(none)'!r}, first bytes {head[:16]!r})")


# ---------------------------------------------------------------------------------------------------------
# AEDAT 2.0 (jAER, DVS128) — own code


_DVS128_HW = re.compile(r"davis|dvs240|dvs346|dvxplorer|cochlea", re.IGNORECASE)


def aedat2_header(path: Path) -> tuple[int, str, str]:
    """Check a jAER AEDAT 2.0 file's header and body length; its body offset, chip and hardware interface."""
    with open(path, "rb") as f:
        lines = _header_lines(f, path, b"#")
        if not lines or not lines[0].startswith(b"#!AER-DAT2.0"):
            first = lines[0][:40] if lines else f.read(16)
            raise EventFormatError(f"{path}: not a jAER AEDAT 2.0 file (starts with {first!r}, "
                                   "expected '#!AER-DAT2.0')")
        start = f.tell()
        texts = [_text(line) for line in lines]
        chip = next((t.split(":", 1)[1].strip() for t in texts if t.lower().startswith("# aechip:")), "")
        hw = next((t.split(":", 1)[1].strip() for t in texts if t.lower().startswith("# hardwareinterface:")), "")
        if chip and _DVS128_HW.search(chip.rsplit(".", 1)[-1]):
            raise EventFormatError(f"{path}: AEDAT 2.0 from chip {chip!r}: only DVS128 addresses are supported")
        body = os.fstat(f.fileno()).st_size - start
    if body % 8:
        raise EventFormatError(_cut_message(path, "AEDAT 2.0", start, body, 8))
    return start, chip, hw


def decode_aedat2(raw: np.ndarray, path: Path, start: int, first_record: int = 0) -> tuple[np.ndarray, int]:
    """DVS128 records (big-endian uint32 address, timestamp pairs; record ``first_record`` of the body at
    byte ``start``) -> upright events and the number of external events dropped."""
    addr, ts = raw[0::2], raw[1::2]
    high = addr > 0xFFFF
    if high.any():
        j = _first(high)
        i = first_record + j
        raise EventFormatError(
            f"{path}: record {i} (byte {start + 8 * i}) has address 0x{int(addr[j]):08X}, "
            "which sets bits above the 16-bit DVS128 address (corrupt file, or not a DVS128 recording)"
        )
    ext = (addr & 0x8000) != 0
    n_ext = int(np.count_nonzero(ext))
    if n_ext:
        addr, ts = addr[~ext], ts[~ext]
    ev = np.empty(addr.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = 127 - ((addr >> 1) & 0x7F)
    ev["y"] = 127 - ((addr >> 8) & 0x7F)
    ev["p"] = addr & 1
    ev["t"] = ts
    return ev, n_ext


@_reader("aedat2")
def read_aedat2(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
                allow_empty: bool = False) -> EventStream:
    """Read a jAER AEDAT 2.0 DVS128 recording (own NumPy decoder; tonic's ``read_dvs_128`` swaps x/y).

    Layout: ASCII header lines starting with '#' (first '#!AER-DAT2.0'), then big-endian
    (uint32 address, uint32 timestamp in us) pairs. DVS128 address: ``x = (addr >> 1) & 0x7F``,
    ``y = (addr >> 8) & 0x7F``, ``p = addr & 1`` (1 = ON); bit 15 marks external (sync) events, which are
    dropped and counted in ``meta['external_events_dropped']``; higher bits are an error. The DVS128's
    address origin is the bottom right of the image, so both axes are flipped for an upright image:
    ``x -> 127 - x``, ``y -> 127 - y`` (origin top left, y down). Sensor 128x128. Timestamps are 32-bit and
    wrap after ~71.6 min; a wrapped recording is reported as unsorted.
    """
    path = Path(path)
    start, chip, hw = aedat2_header(path)
    with open(path, "rb") as f:
        f.seek(start)
        raw = np.fromfile(f, dtype=">u4")
    ev, n_ext = decode_aedat2(raw, path, start)
    return _finish(
        ev, path, "aedat2", "eventtransact", sensor_size=sensor_size, stated=(128, 128),
        stated_source="format (DVS128)", sort=sort, allow_empty=allow_empty,
        orientation="upright: x = 127 - addr_x, y = 127 - addr_y", header_bytes=start,
        chip=chip, hardware_interface=hw, external_events_dropped=n_ext,
    )


# ---------------------------------------------------------------------------------------------------------
# AEDAT 3.1 (cAER / DVS Gesture) — own code

_AEDAT3_SOURCES = (
    (re.compile(r"DVS128|DAVIS128", re.IGNORECASE), (128, 128)),
    (re.compile(r"DAVIS240|DVS240", re.IGNORECASE), (240, 180)),
    (re.compile(r"DAVIS346|DVS346", re.IGNORECASE), (346, 260)),
    (re.compile(r"DAVIS640", re.IGNORECASE), (640, 480)),
)
_AEDAT3_HEADER = struct.Struct("<hhiiiiii")


@_reader("aedat3")
def read_aedat3(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
                allow_empty: bool = False) -> EventStream:
    """Read the polarity events of an AEDAT 3.1 recording (e.g. IBM DVS Gesture; own NumPy decoder).

    Layout: '#' header lines up to '#!END-HEADER', then packets of a 28-byte little-endian header
    (eventType, eventSource int16; eventSize, eventTSOffset, eventTSOverflow, eventCapacity, eventNumber,
    eventValid int32) and ``eventNumber * eventSize`` bytes of events (as tonic reads them). Polarity events
    (type 1, 8 bytes): uint32 data with ``valid = data & 1``, ``p = (data >> 1) & 1``,
    ``y = (data >> 2) & 0x7FFF``, ``x = (data >> 17) & 0x7FFF``, and an int32 timestamp;
    ``t = (eventTSOverflow << 31) | timestamp`` (us). Invalid events and other packet types are skipped.
    No axis flip (cAER's origin is already top left). The sensor size comes from the header's
    '#Source N: <camera>' line (DVS128, DAVIS240, DAVIS346, DAVIS640), else as in the module docstring.
    """
    path = Path(path)
    with open(path, "rb") as f:
        lines = _header_lines(f, path, b"#", end=b"#!END-HEADER")
        if not lines or not lines[0].startswith(b"#!AER-DAT3.1"):
            first = lines[0][:40] if lines else f.read(16)
            raise EventFormatError(f"{path}: not an AEDAT 3.1 file (starts with {first!r}, expected '#!AER-DAT3.1')")
        if not lines[-1].startswith(b"#!END-HEADER"):
            raise EventFormatError(f"{path}: AEDAT 3.1 header has no '#!END-HEADER' line")
        start = f.tell()
        data = np.fromfile(f, dtype=np.uint8)
    texts = [_text(line) for line in lines]
    source = next((t.split(":", 1)[1].strip() for t in texts if re.match(r"#-?Source\s+\d+:", t)), "")
    stated = next((size for rx, size in _AEDAT3_SOURCES if rx.search(source)), None)
    size = data.shape[0]
    buf = memoryview(data)
    chunks: list[np.ndarray] = []
    overflows: list[int] = []
    counts: list[int] = []
    off = 0
    packets = 0
    while off < size:
        if off + 28 > size:
            raise EventFormatError(
                f"{path}: AEDAT 3.1 packet header at byte {start + off} is cut after {size - off} of 28 bytes"
            )
        etype, _src, esize, ets_off, ovf, _cap, enum, _valid = _AEDAT3_HEADER.unpack_from(buf, off)
        if esize <= 0 or enum < 0 or ovf < 0:
            raise EventFormatError(
                f"{path}: AEDAT 3.1 packet at byte {start + off} has an invalid header "
                f"(eventSize={esize}, eventNumber={enum}, eventTSOverflow={ovf})"
            )
        nbytes = esize * enum
        body = off + 28
        if body + nbytes > size:
            raise EventFormatError(
                f"{path}: AEDAT 3.1 packet at byte {start + off} promises {nbytes} bytes of events, only "
                f"{size - body} remain (file truncated?)"
            )
        if etype == 1 and enum:
            if esize != 8 or ets_off != 4:
                raise EventFormatError(
                    f"{path}: AEDAT 3.1 polarity packet at byte {start + off} has eventSize={esize}, "
                    f"eventTSOffset={ets_off} (expected 8 and 4)"
                )
            chunks.append(data[body:body + nbytes])
            overflows.append(ovf)
            counts.append(enum)
        off = body + nbytes
        packets += 1
    if chunks:
        words = np.concatenate(chunks).view("<u4")
        word, ts = words[0::2], words[1::2]
        neg = ts > 0x7FFFFFFF
        if neg.any():
            i = _first(neg)
            raise EventFormatError(f"{path}: polarity event {i} has a negative timestamp {int(ts[i]) - 2**32}")
        ovf = np.repeat(np.asarray(overflows, dtype=np.int64), counts)
        valid = (word & 1).astype(bool)
        if not valid.all():
            word, ts, ovf = word[valid], ts[valid], ovf[valid]
        ev = np.empty(word.shape[0], dtype=EVENT_DTYPE)
        ev["x"] = (word >> 17) & 0x7FFF
        ev["y"] = (word >> 2) & 0x7FFF
        ev["p"] = (word >> 1) & 1
        ev["t"] = (ovf << 31) | ts
    else:
        ev = np.empty(0, dtype=EVENT_DTYPE)
    return _finish(
        ev, path, "aedat3", "eventtransact", sensor_size=sensor_size, stated=stated,
        stated_source=f"header (source {source!r})", sort=sort, allow_empty=allow_empty,
        source_camera=source, packets=packets, header_bytes=start,
    )


# ---------------------------------------------------------------------------------------------------------
# AEDAT 4.0 — PyPI `aedat` (Rust)


def _aedat4_description(path: Path, f: BinaryIO) -> str:
    """Check the AEDAT 4.0 IOHeader and return its XML stream description.

    The header is a size-prefixed flatbuffer (file identifier 'IOHE'; fields compression, dataTablePosition,
    infoNode). The ``aedat`` decoder assumes the description is valid UTF-8 and, when it is not, panics or
    aborts the whole interpreter (a "panic in a destructor during cleanup"), so it is checked here first.
    """
    magic = f.read(14)
    if not magic.startswith(b"#!AER-DAT4.0"):
        raise EventFormatError(f"{path}: not an AEDAT 4.0 file (starts with {magic!r}, expected '#!AER-DAT4.0')")
    offset = f.tell()
    prefix = f.read(4)
    if len(prefix) < 4:
        raise EventFormatError(f"{path}: AEDAT 4.0 file ends inside its header")
    (size,) = struct.unpack("<I", prefix)
    buf = f.read(size) if size <= _HEADER_LIMIT else b""
    if len(buf) != size or size < 12:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 header at byte {offset} claims {size} bytes, file holds {len(buf)} of them"
        )

    def u32(pos: int, fmt: str = "<I") -> int:
        if pos < 0 or pos + struct.calcsize(fmt) > size:
            raise EventFormatError(f"{path}: AEDAT 4.0 header is malformed (offset {pos} outside its {size} bytes)")
        return struct.unpack_from(fmt, buf, pos)[0]

    if buf[4:8] != b"IOHE":
        raise EventFormatError(f"{path}: AEDAT 4.0 header lacks the 'IOHE' identifier (has {buf[4:8]!r})")
    root = u32(0)
    vtable = root - u32(root, "<i")
    vsize = u32(vtable, "<H")
    field = u32(vtable + 8, "<H") if vsize >= 10 else 0  # field 2: infoNode
    if field == 0:
        raise EventFormatError(f"{path}: AEDAT 4.0 header has no stream description")
    string = root + field + u32(root + field)
    length = u32(string)
    if string + 4 + length > size:
        raise EventFormatError(f"{path}: AEDAT 4.0 header's stream description runs past the header")
    raw = buf[string + 4:string + 4 + length]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 stream description is not valid UTF-8 (byte {offset + 4 + string + 4 + e.start}); "
            "not handed to the decoder, which would abort on it"
        ) from e


@_reader("aedat4")
def read_aedat4(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
                allow_empty: bool = False) -> EventStream:
    """Read the events of an AEDAT 4.0 recording, decoded by the PyPI ``aedat`` package (Rust).

    Uses the events stream with the lowest id (``aedat.Decoder.id_to_stream()``; its width/height give the
    sensor size); frames, IMU samples and triggers are skipped. Packets' fields t (uint64 us), x, y (uint16)
    and on (bool) are copied once into :data:`EVENT_DTYPE`. The file header is checked here first (the
    decoder aborts the interpreter on a description that is not UTF-8); decoder failures, including Rust
    panics (``pyo3_runtime.PanicException``), become :class:`EventFormatError`.
    """
    import aedat

    path = Path(path)
    with open(path, "rb") as f:
        _aedat4_description(path, f)
    try:
        decoder = aedat.Decoder(str(path))
        streams = decoder.id_to_stream()
    except _PASS_THROUGH:
        raise
    except BaseException as e:  # RuntimeError or pyo3_runtime.PanicException
        raise EventFormatError(
            f"{path}: the aedat decoder cannot read this file at all ({type(e).__name__}: {e})"
        ) from e
    ids = sorted(i for i, s in streams.items() if s.get("type") == "events")
    others = sorted({str(s.get("type")) for s in streams.values()} - {"events"})
    chunks: list[np.ndarray] = []
    stated = None
    if ids:
        sid = ids[0]
        info = streams[sid]
        if info.get("width") and info.get("height"):
            stated = _size_from_values(path, "the events stream", info["width"], info["height"])
        k = -1
        try:
            for k, packet in enumerate(decoder):  # noqa: B007 (k is used in the message below)
                if packet.get("stream_id") == sid and "events" in packet:
                    chunks.append(packet["events"])
        except _PASS_THROUGH:
            raise
        except BaseException as e:
            raise EventFormatError(
                f"{path}: the aedat decoder failed after {k + 1} packet(s) ({type(e).__name__}: {e})"
            ) from e
    n = sum(int(c.shape[0]) for c in chunks)
    ev = np.empty(n, dtype=EVENT_DTYPE)
    o = 0
    for c in chunks:
        m = int(c.shape[0])
        if m == 0:
            continue
        for name in ("x", "y"):
            if int(c[name].max()) > _INT16_MAX:
                j = _first(c[name] > _INT16_MAX)
                raise EventFormatError(f"{path}: event {o + j} has {name}={int(c[name][j])}, outside any sensor")
        if int(c["t"].max()) > _INT64_MAX:
            raise EventFormatError(f"{path}: event timestamps beyond the int64 range near event {o}")
        seg = ev[o:o + m]
        seg["x"] = c["x"]
        seg["y"] = c["y"]
        seg["t"] = c["t"]
        seg["p"] = c["on"]
        o += m
    return _finish(
        ev, path, "aedat4", "aedat", sensor_size=sensor_size, stated=stated,
        stated_source="file (events stream)", sort=sort, allow_empty=allow_empty,
        event_stream_id=ids[0] if ids else None, other_streams=others, packets=len(chunks),
    )


# ---------------------------------------------------------------------------------------------------------
# N-MNIST / ATIS 40-bit — own code


@_reader("nmnist")
def read_nmnist(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
                allow_empty: bool = False) -> EventStream:
    """Read an N-MNIST / N-Caltech101 ATIS recording (``.bin``, slayer's ``.bs2``; own NumPy decoder).

    5 bytes per event: ``x = byte0``, ``y = byte1``, ``p = byte2 >> 7``,
    ``t = ((byte2 & 0x7F) << 16) | (byte3 << 8) | byte4`` (us). As in tonic's ``read_mnist_file``, a record
    with ``y == 240`` is a timestamp-overflow marker (adds 2**13 us to all later events) and is dropped.
    Sensor 34x34 (N-MNIST); pass ``sensor_size`` for other ATIS datasets (N-Caltech101: (240, 180)).
    """
    # Own decoder rather than tonic.io.read_mnist_file (same bit layout): on a cut file tonic's strided slices
    # differ in length, so it either drops the partial record silently or fails with a bare NumPy broadcasting
    # error; it also loops in Python over overflow markers and imports torch. This decodes the same bits in
    # one vectorised pass and names the byte offset of a cut record.
    path = Path(path)
    raw = np.fromfile(path, dtype=np.uint8)
    if raw.shape[0] % 5:
        raise EventFormatError(_cut_message(path, "N-MNIST", 0, raw.shape[0], 5))
    if raw.shape[0] and not raw.any():
        raise EventFormatError(f"{path}: the file holds only zero bytes (not an N-MNIST recording)")
    r = raw.reshape(-1, 5)
    t = ((r[:, 2].astype(np.int64) & 0x7F) << 16) | (r[:, 3].astype(np.int64) << 8) | r[:, 4]
    x, y, p = r[:, 0], r[:, 1], r[:, 2] >> 7
    overflow = y == 240
    n_ovf = int(np.count_nonzero(overflow))
    if n_ovf:
        t = t + (np.cumsum(overflow) << 13)
        keep = ~overflow
        x, y, p, t = x[keep], y[keep], p[keep], t[keep]
    ev = np.empty(x.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = x
    ev["y"] = y
    ev["p"] = p
    ev["t"] = t
    return _finish(
        ev, path, "nmnist", "eventtransact", sensor_size=sensor_size, stated=(34, 34),
        stated_source="format (N-MNIST 34x34)", sort=sort, allow_empty=allow_empty, overflow_markers=n_ovf,
    )


# ---------------------------------------------------------------------------------------------------------
# Prophesee EVT 2.0 and DAT — expelliarmus (C), after checking the input here; EVT 3.0 — own code

#: Sensor sizes by Prophesee HAL plugin name (the sample headers state no geometry, only the plugin).
_PLUGIN_SIZES = (
    (re.compile(r"genx320", re.IGNORECASE), (320, 320)),
    (re.compile(r"gen3|gen31", re.IGNORECASE), (640, 480)),
    (re.compile(r"gen4|gen41|imx636|imx646", re.IGNORECASE), (1280, 720)),
)
#: EVT 2.0 word types (bits 28-31) that expelliarmus 1.1 handles: CD_OFF, CD_ON, TIME_HIGH, EXT_TRIGGER,
#: OTHERS, CONTINUED. At any other type it prints an error and returns nothing, so such files are rejected
#: here first.
_EVT2_TYPES = np.array([0x0, 0x1, 0x8, 0xA, 0xE, 0xF], dtype=np.uint32)
#: EVT 3.0 word types (bits 12-15): ADDR_Y, ADDR_X, VECT_BASE_X, VECT_12, VECT_8, TIME_LOW, CONTINUED_4,
#: TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED_12. The others (0x1, 0x9, 0xB, 0xC, 0xD) are reserved.
_EVT3_TYPES = np.array([0x0, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8, 0xA, 0xE, 0xF], dtype=np.uint16)


def _prophesee_header(lines: list[bytes], path: Path) -> tuple[str | None, SensorSize | None, str, dict]:
    """(encoding, stated size, where the size came from, extra meta) from a '%' header."""
    enc: str | None = None
    width = height = None
    geometry: SensorSize | None = None
    plugin = ""
    for line in lines:
        s = _text(line)
        v = _evt_version(s)
        if v is not None and enc is None:
            enc = v
        m = re.match(r"%\s*format\s+(\S+)", s, re.IGNORECASE)
        if m:
            kv = dict(part.split("=", 1) for part in m.group(1).split(";")[1:] if "=" in part)
            if "width" in kv and "height" in kv:
                geometry = _size_from_values(path, "the '% format' header line", kv["width"], kv["height"])
        m = re.match(r"%\s*geometry\s+(\d+)\s*x\s*(\d+)", s, re.IGNORECASE)
        if m:
            geometry = _size_from_values(path, "the '% geometry' header line", m.group(1), m.group(2))
        m = re.match(r"%\s*(width|height)\s*[:=]?\s*(\d+)\s*$", s, re.IGNORECASE)
        if m:
            if m.group(1).lower() == "width":
                width = m.group(2)
            else:
                height = m.group(2)
        m = re.match(r"%\s*plugin_name\s+(\S+)", s, re.IGNORECASE)
        if m:
            plugin = m.group(1)
    meta = {"plugin_name": plugin} if plugin else {}
    if geometry is not None:
        return enc, geometry, "header (geometry)", meta
    if width is not None and height is not None:
        return enc, _size_from_values(path, "the header", width, height), "header (Width/Height)", meta
    for rx, size in _PLUGIN_SIZES:
        if plugin and rx.search(plugin):
            return enc, size, f"header (plugin_name {plugin})", meta
    return enc, None, "", meta


@contextlib.contextmanager
def _with_suffix(path: Path, suffix: str) -> Iterator[Path]:
    """``path`` itself, or a temporary hard link to it (a copy across file systems) named ``*suffix``:
    expelliarmus insists on the suffix and resolves symbolic links."""
    if path.suffix.lower() == suffix:
        yield path
        return
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / ("events" + suffix)
        try:
            os.link(path, link)
        except OSError:
            shutil.copyfile(path, link)
        yield link


def _expelliarmus(path: Path, encoding: str, suffix: str) -> np.ndarray:
    """Decode with expelliarmus (only called on a body already checked to hold events)."""
    from expelliarmus import Wizard

    with _with_suffix(path, suffix) as p:
        arr = Wizard(encoding=encoding).read(str(p))
    if arr is None:  # it returns None after printing an error on stderr
        raise EventFormatError(f"{path}: expelliarmus could not decode the {encoding} data (see its message on stderr)")
    ev = np.empty(arr.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = arr["x"]
    ev["y"] = arr["y"]
    ev["t"] = arr["t"]
    ev["p"] = arr["p"]
    return ev


_RAW_CHUNK = 1 << 21  # words per step when scanning / decoding a RAW body (bounds the temporary memory)


def _raw_layout(path: Path, want: str) -> tuple[int, SensorSize | None, str, dict]:
    """Check a Prophesee RAW file's header and body length: (body start, stated size, its source, meta)."""
    word_bytes, label = (4, "EVT 2.0") if want == "evt2" else (2, "EVT 3.0")
    with open(path, "rb") as f:
        lines = _header_lines(f, path, b"%")
        if not lines:
            raise EventFormatError(f"{path}: not a Prophesee RAW file (no '%' header; starts with {f.read(16)!r})")
        start = f.tell()
        body = os.fstat(f.fileno()).st_size - start
    enc, stated, source, meta = _prophesee_header(lines, path)
    if enc is not None and enc != want:
        raise EventFormatError(f"{path}: the header says the encoding is {enc!r}, not {want!r}")
    if body % word_bytes:
        raise EventFormatError(_cut_message(path, label, start, body, word_bytes))
    meta["header_bytes"] = start
    return start, stated, source, meta


def _raw_chunks(path: Path, want: str, start: int) -> Iterator[tuple[int, np.ndarray]]:
    """(index of the first word, words) for successive chunks of a RAW body, each checked for valid types."""
    dtype, shift, types, word_bytes = ("<u4", 28, _EVT2_TYPES, 4) if want == "evt2" else ("<u2", 12, _EVT3_TYPES, 2)
    label = "EVT 2.0" if want == "evt2" else "EVT 3.0"
    first = 0
    with open(path, "rb") as f:
        f.seek(start)
        while True:
            words = np.fromfile(f, dtype=dtype, count=_RAW_CHUNK)
            if words.shape[0] == 0:
                return
            kinds = words >> shift
            bad = ~np.isin(kinds, types)
            if bad.any():
                i = first + _first(bad)
                raise EventFormatError(
                    f"{path}: {label} word {i} (byte {start + word_bytes * i}) has event type "
                    f"0x{int(kinds[i - first]):X}, which is not a valid type (corrupt file?)"
                )
            yield first, words
            first += words.shape[0]


def _last_before(marks: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """For each position in ``pos``, the index into the sorted ``marks`` of the last mark before it (-1: none)."""
    return np.searchsorted(marks, pos, side="right") - 1


def _decode_evt3(words: np.ndarray, state: dict) -> tuple[np.ndarray, int]:
    """Vectorised EVT 3.0 decoder for one chunk of words; ``state`` carries the decoder state from the previous
    chunk and is updated. Returns (events in stream order, events dropped for lack of a time base).

    State words: ADDR_Y (y), TIME_HIGH / TIME_LOW (12 + 12 bits of a 24-bit us counter; a TIME_HIGH smaller
    than the previous one counts a wrap of 2**24 us), VECT_BASE_X (x base and polarity). Events: ADDR_X (one
    event at x with polarity bit 11) and VECT_12 / VECT_8 (one event per set bit i at base + i; the base then
    advances by 12 / 8). Events before the first TIME_HIGH, ADDR_Y (or VECT_BASE_X, for vectors) are dropped,
    as the reference decoder does. Trigger, OTHERS and CONTINUED words are skipped.
    """
    kind = words >> 12
    is_v12 = kind == 0x4
    hi_pos = np.flatnonzero(kind == 0x8)
    lo_pos = np.flatnonzero(kind == 0x6)
    y_pos = np.flatnonzero(kind == 0x0)
    b_pos = np.flatnonzero(kind == 0x3)
    sx = np.flatnonzero(kind == 0x2)
    vec = np.flatnonzero(is_v12 | (kind == 0x5))
    # TIME_HIGH values with wraps counted across the chunk boundary
    highs = (words[hi_pos] & 0xFFF).astype(np.int64)
    full = highs
    if highs.shape[0]:
        prev = np.empty_like(highs)
        prev[0] = -1 if state["high"] is None else state["high"]
        prev[1:] = highs[:-1]
        wraps = state["wraps"] + np.cumsum(highs < prev)
        full = (wraps << 12) | highs
    # vector words: x bases, bit masks
    steps = np.where(is_v12[vec], 12, 8)
    done = np.concatenate(([0], np.cumsum(steps)))  # steps of the vector words before each one
    masks = (words[vec] & 0xFFF).astype(np.int64) & np.where(is_v12[vec], 0xFFF, 0xFF)
    kb = _last_before(b_pos, vec)
    b_done = done[np.searchsorted(vec, b_pos)]
    has_base = kb >= 0
    base = np.where(has_base, (words[b_pos[np.maximum(kb, 0)]] & 0x7FF).astype(np.int64)
                    - b_done[np.maximum(kb, 0)] if b_pos.shape[0] else 0,
                    state["base"] if state["base"] is not None else 0) + done[:-1]
    vpol = np.where(has_base, (words[b_pos[np.maximum(kb, 0)]] >> 11) & 1 if b_pos.shape[0] else 0,
                    state["pol"])
    vok = has_base | (state["base"] is not None)
    bits = ((masks[:, None] >> np.arange(12)) & 1).astype(bool)
    rows, cols = np.nonzero(bits)
    # every event: word position, x, polarity
    pos = np.concatenate((sx, vec[rows]))
    x = np.concatenate(((words[sx] & 0x7FF).astype(np.int64), base[rows] + cols))
    pol = np.concatenate(((words[sx] >> 11) & 1, vpol[rows]))
    ok = np.concatenate((np.ones(sx.shape[0], dtype=bool), vok[rows]))
    kh, kl, ky = _last_before(hi_pos, pos), _last_before(lo_pos, pos), _last_before(y_pos, pos)
    ok &= (kh >= 0) | (state["high"] is not None)
    ok &= (ky >= 0) | (state["y"] is not None)
    high = np.where(kh >= 0, full[np.maximum(kh, 0)] if full.shape[0] else 0, state["full"])
    low = np.where(kl >= 0, (words[lo_pos[np.maximum(kl, 0)]] & 0xFFF) if lo_pos.shape[0] else 0, state["low"])
    y = np.where(ky >= 0, (words[y_pos[np.maximum(ky, 0)]] & 0x7FF) if y_pos.shape[0] else 0,
                 state["y"] if state["y"] is not None else 0)
    order = np.argsort(pos, kind="stable")
    order = order[ok[order]]
    ev = np.empty(order.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = x[order]
    ev["y"] = y[order]
    ev["t"] = (high[order] << 12) | low[order]
    ev["p"] = pol[order]
    # carry the state over to the next chunk
    if hi_pos.shape[0]:
        state["high"], state["full"] = int(highs[-1]), int(full[-1])
        state["wraps"] = int(full[-1]) >> 12
    if lo_pos.shape[0]:
        state["low"] = int(words[lo_pos[-1]] & 0xFFF)
    if y_pos.shape[0]:
        state["y"] = int(words[y_pos[-1]] & 0x7FF)
    if b_pos.shape[0]:
        last = int(b_pos[-1])
        state["base"] = int(words[last] & 0x7FF) + int(done[-1] - done[np.searchsorted(vec, last)])
        state["pol"] = int((words[last] >> 11) & 1)
    elif state["base"] is not None:
        state["base"] += int(done[-1])
    return ev, int(ok.shape[0] - order.shape[0])


def _evt3_state() -> dict:
    return {"high": None, "full": 0, "wraps": 0, "low": 0, "y": None, "base": None, "pol": 0}


@_reader("evt2")
def read_evt2(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
              allow_empty: bool = False) -> EventStream:
    """Read a Prophesee EVT 2.0 ``.raw`` recording, decoded by ``expelliarmus`` (C).

    Before decoding, the body is checked here: its length must be a whole number of 32-bit words and
    every word type one of CD_OFF, CD_ON, TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED (at any other type
    expelliarmus prints an error and returns nothing). Sensor size from the header ('% geometry WxH',
    '% format ...;width=;height=', or the HAL plugin name: gen3* -> 640x480, gen4*/imx636 -> 1280x720),
    else as in the module docstring.
    """
    path = Path(path)
    start, stated, source, meta = _raw_layout(path, "evt2")
    has_events = False
    for _first_word, words in _raw_chunks(path, "evt2", start):
        has_events = has_events or bool(np.any((words >> 28) <= 1))
    ev = _expelliarmus(path, "evt2", ".raw") if has_events else np.empty(0, dtype=EVENT_DTYPE)
    return _finish(
        ev, path, "evt2", "expelliarmus", sensor_size=sensor_size, stated=stated, stated_source=source,
        sort=sort, allow_empty=allow_empty, **meta,
    )


@_reader("evt3")
def read_evt3(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
              allow_empty: bool = False) -> EventStream:
    """Read a Prophesee EVT 3.0 ``.raw`` recording (own vectorised NumPy decoder, in chunks of 2**21 words).

    Not expelliarmus: its EVT 3.0 decoder (1.1.12) counts a wrap of the 12-bit TIME_LOW on top of the
    TIME_HIGH step that accompanies it, adding 4096 us at every wrap (the 5000-event sample spans 90 ms
    instead of 45 ms, with 4.1 ms gaps every 4 ms), and it rejects EXT_TRIGGER words. The body must be a
    whole number of 16-bit words of valid types; a file cut at a word boundary cannot be told from a shorter
    recording. Sensor size as for :func:`read_evt2`.
    """
    path = Path(path)
    start, stated, source, meta = _raw_layout(path, "evt3")
    state = _evt3_state()
    parts: list[np.ndarray] = []
    dropped = 0
    for _first_word, words in _raw_chunks(path, "evt3", start):
        ev, d = _decode_evt3(words, state)
        parts.append(ev)
        dropped += d
    ev = parts[0] if len(parts) == 1 else np.concatenate(parts) if parts else np.empty(0, dtype=EVENT_DTYPE)
    return _finish(
        ev, path, "evt3", "eventtransact", sensor_size=sensor_size, stated=stated, stated_source=source,
        sort=sort, allow_empty=allow_empty, events_before_time_base_dropped=dropped, **meta,
    )


@_reader("dat")
def read_dat(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
             allow_empty: bool = False) -> EventStream:
    """Read a Prophesee DAT recording (e.g. N-CARS ``*_td.dat``), decoded by ``expelliarmus`` (C).

    Layout, checked here first: '%' header lines, one byte event type (0x00 TD, 0x0C CD) and one byte event
    size (8), then 8-byte records (uint32 t, uint32 with x in bits 0-13, y in 14-27, p in 28-31), little
    endian. The body must be a whole number of records. expelliarmus treats a backward step in the 32-bit
    timestamps as a wrap (adds 2**32 us). Sensor size from '% Width'/'% Height' or '% geometry' header
    lines if present; N-CARS samples are crops of a 304x240 ATIS and state none, so their size is
    ``sensor_size`` if given, else inferred as (max x + 1, max y + 1) (``meta['sensor_size_inferred']``).
    """
    path = Path(path)
    with open(path, "rb") as f:
        lines = _header_lines(f, path, b"%")
        if not lines:
            raise EventFormatError(f"{path}: not a Prophesee DAT file (no '%' header; starts with {f.read(16)!r})")
        enc, stated, source, meta = _prophesee_header(lines, path)
        if enc is not None:
            raise EventFormatError(f"{path}: the header says the encoding is {enc!r} (a RAW file), not DAT")
        type_size = f.read(2)
        start = f.tell()
        body = os.fstat(f.fileno()).st_size - start
    if len(type_size) < 2:
        raise EventFormatError(f"{path}: DAT file ends right after its header (no event type/size bytes)")
    ev_type, ev_size = type_size[0], type_size[1]
    if ev_size != 8 or ev_type not in (0x00, 0x0C):
        raise EventFormatError(
            f"{path}: DAT event type 0x{ev_type:02X} with {ev_size}-byte events at byte {start - 2} is not "
            "supported (expected type 0x00 or 0x0C with 8-byte events)"
        )
    if body % 8:
        raise EventFormatError(_cut_message(path, "DAT", start, body, 8))
    ev = _expelliarmus(path, "dat", ".dat") if body else np.empty(0, dtype=EVENT_DTYPE)
    return _finish(
        ev, path, "dat", "expelliarmus", sensor_size=sensor_size, stated=stated, stated_source=source,
        sort=sort, allow_empty=allow_empty, header_bytes=start, dat_event_type=ev_type, **meta,
    )


# ---------------------------------------------------------------------------------------------------------
# NumPy .npy / .npz and HDF5


def _from_array(arr: np.ndarray, path: Path) -> tuple[np.ndarray, SensorSize | None, str, str]:
    """Events from a structured array, or from tonic's DVSGesture (N, 4) layout: (events, size, source, layout)."""
    if arr.dtype.names is not None:
        return _from_structured(arr, path), None, "", "structured (x, y, t, p)"
    if arr.ndim == 2 and arr.shape[1] == 4 and arr.dtype.kind in "iuf":
        # tonic.datasets.DVSGesture: columns x, y, p, t with t in ms; tonic does `events[:, 3] *= 1000`
        # (in the array's own dtype) and casts to int64. Done the same way, so float32 files round alike.
        tms = arr[:, 3]
        if arr.dtype.kind == "f":
            bad = ~np.isfinite(tms)
            if bad.any():
                i = _first(bad)
                raise EventFormatError(f"{path}: event {i} has a non-finite timestamp t={tms[i].item()!r} ms")
            t_us = (tms * arr.dtype.type(1000)).astype(np.int64)
        else:
            t_us = tms.astype(np.int64) * 1000
        ev = _from_columns(arr[:, 0], arr[:, 1], t_us, arr[:, 2], path)
        return ev, (128, 128), "format (tonic DVSGesture 128x128)", "tonic DVSGesture (x, y, p, t_ms)"
    raise EventFormatError(
        f"{path}: expected a structured array with fields x, y, t, p, or an (N, 4) array in tonic's DVSGesture "
        f"layout (x, y, p, t in ms); got shape {arr.shape}, dtype {arr.dtype}"
    )


@_reader("npy")
def read_npy(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
             allow_empty: bool = False) -> EventStream:
    """Read a ``.npy`` event array (header checked here, data read with NumPy; pickles are never loaded).

    Either a structured array with fields x, y, t (us), p, whose sensor size is ``sensor_size`` or inferred,
    or tonic's DVSGesture sample layout: an (N, 4) array of x, y, p, t in milliseconds, converted to us as
    tonic does (``t * 1000`` in the array's dtype, then cast to int64); sensor 128x128.
    """
    path = Path(path)
    with open(path, "rb") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise EventFormatError(f"{path}: .npy format version {version} is not supported")
        if dtype.hasobject:
            raise EventFormatError(f"{path}: the array holds Python objects (pickles), which are not loaded")
        count = int(np.prod(shape, dtype=np.int64))
        need = count * dtype.itemsize
        start = f.tell()
        have = os.fstat(f.fileno()).st_size - start
        if have != need:
            what = "cut" if have < need else "followed by extra bytes"
            raise EventFormatError(
                f"{path}: .npy data {what}: the header promises {need} bytes for shape {shape} {dtype} from "
                f"byte {start}, the file holds {have}"
            )
        arr = np.fromfile(f, dtype=dtype, count=count).reshape(shape, order="F" if fortran else "C")
    ev, stated, source, layout = _from_array(arr, path)
    return _finish(
        ev, path, "npy", "numpy", sensor_size=sensor_size, stated=stated, stated_source=source,
        sort=sort, allow_empty=allow_empty, layout=layout,
    )


def _size_from_mapping(path: Path, where: str, get: Callable[[str], object]) -> SensorSize | None:
    ss = get("sensor_size")
    if ss is not None:
        vals = np.asarray(ss).reshape(-1)
        if vals.shape[0] < 2:
            raise EventFormatError(f"{path}: {where} 'sensor_size' should hold (width, height), has {vals!r}")
        return _size_from_values(path, f"{where} 'sensor_size'", vals[0], vals[1])
    w, h = get("width"), get("height")
    if w is not None and h is not None:
        return _size_from_values(path, f"{where} 'width'/'height'", w, h)
    return None


@_reader("npz")
def read_npz(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
             allow_empty: bool = False) -> EventStream:
    """Read a ``.npz`` archive with NumPy (no pickles): key ``events`` (as in :func:`read_npy`) or separate
    arrays x, y, t (us), p; sensor size from a ``sensor_size`` array or ``width``/``height`` keys if present."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(_ZIP_MAGICS):
        raise EventFormatError(f"{path}: not a .npz (zip) archive (starts with {head!r})")
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)

        def get(k: str):
            return z[k] if k in keys else None

        stated = _size_from_mapping(path, "archive key", get)
        source = "file (npz keys)"
        if "events" in keys:
            ev, fmt_size, fmt_source, layout = _from_array(z["events"], path)
            if stated is None and fmt_size is not None:
                stated, source = fmt_size, fmt_source
        elif {"x", "y", "t", "p"} <= keys:
            ev = _from_columns(z["x"], z["y"], z["t"], z["p"], path)
            layout = "arrays x, y, t, p"
        else:
            raise EventFormatError(f"{path}: .npz has neither 'events' nor arrays x, y, t, p; keys: {sorted(keys)}")
    return _finish(
        ev, path, "npz", "numpy", sensor_size=sensor_size, stated=stated, stated_source=source,
        sort=sort, allow_empty=allow_empty, layout=layout,
    )


@_reader("hdf5")
def read_hdf5(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
              allow_empty: bool = False) -> EventStream:
    """Read events from HDF5 with h5py: datasets x, y, t (us), p at the root or in an ``events`` group, or a
    compound dataset ``events`` with those fields. Sensor size from the attributes ``sensor_size`` or
    ``width``/``height`` of the events group or the root, if present."""
    import h5py

    path = Path(path)
    with h5py.File(path, "r") as h:
        node = h["events"] if "events" in h else h
        if isinstance(node, h5py.Dataset):
            arr = node[()]
            if not isinstance(arr, np.ndarray) or arr.dtype.names is None:
                raise EventFormatError(f"{path}: dataset 'events' is not a compound (x, y, t, p) dataset")
            ev = _from_structured(arr, path)
            group, layout = h, "compound dataset 'events'"
        else:
            missing = [k for k in ("x", "y", "t", "p") if not isinstance(node.get(k), h5py.Dataset)]
            if missing:
                where = "group 'events'" if node is not h else "the root"
                raise EventFormatError(f"{path}: {where} lacks dataset(s) {missing}; has {sorted(node.keys())}")
            ev = _from_columns(node["x"][()], node["y"][()], node["t"][()], node["p"][()], path)
            group, layout = node, ("group 'events'" if node is not h else "root datasets x, y, t, p")
        stated = None
        for g, where in ((group, "attribute of the events group"), (h, "root attribute")):
            stated = _size_from_mapping(path, where, lambda k, g=g: g.attrs.get(k))
            if stated is not None:
                break
    return _finish(
        ev, path, "hdf5", "h5py", sensor_size=sensor_size, stated=stated, stated_source="file (attributes)",
        sort=sort, allow_empty=allow_empty, layout=layout,
    )


# ---------------------------------------------------------------------------------------------------------
# registry and entry point

#: Format name -> reader. Every reader takes ``(path, *, sensor_size=None, sort=False, allow_empty=False)``.
READERS: dict[str, Callable[..., EventStream]] = {
    "aedat2": read_aedat2,
    "aedat3": read_aedat3,
    "aedat4": read_aedat4,
    "nmnist": read_nmnist,
    "evt2": read_evt2,
    "evt3": read_evt3,
    "dat": read_dat,
    "npy": read_npy,
    "npz": read_npz,
    "hdf5": read_hdf5,
}


def read_events(
    path: PathLike,
    *,
    format: str | None = None,
    sensor_size: SensorSize | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> EventStream:
    """Read the recording at ``path`` with the reader for ``format`` (default: :func:`detect_format`).

    ``sensor_size=(width, height)`` sets or overrides the sensor size; ``sort=True`` sorts unsorted
    timestamps instead of raising; ``allow_empty=True`` accepts a recording without events. Raises
    :class:`FileNotFoundError` for a missing file and :class:`EventFormatError` for anything wrong with it.
    ``meta`` records ``format`` and ``reader`` (the decoding library).
    """
    p = _resolve(path)
    if format is None:
        name = detect_format(p)
    else:
        name = _ALIASES.get(format.lower(), format.lower())
        if name not in READERS:
            raise ValueError(f"unknown event format {format!r}; supported: {', '.join(READERS)}")
    return READERS[name](p, sensor_size=sensor_size, sort=sort, allow_empty=allow_empty)
