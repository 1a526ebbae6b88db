"""The one format registry: name, description, suffixes, magic bytes, aliases, default sensor size, and the
two functions of each format (``header`` and ``iter_chunks``); :func:`detect_format` picks one."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eventtransact.events.io import aedat, arrays, atis, prophesee
from eventtransact.events.io.common import Header, PathLike, SensorSize, resolve
from eventtransact.events.types import EventFormatError


@dataclass(frozen=True)
class Format:
    """One readable format. ``header(path)`` states the sensor; ``iter_chunks(path, chunk_events, stats)``
    yields its events in file order (``stats`` receives counts found while decoding)."""

    name: str
    description: str
    suffixes: tuple[str, ...]
    magic: tuple[bytes, ...]
    magic_label: str
    reader: str
    header: Callable[[Path], Header]
    iter_chunks: Callable[[Path, int, dict], Iterator[np.ndarray]]
    sensor_size: SensorSize | None = None
    aliases: tuple[str, ...] = ()


_HDF5_MAGIC = (b"\x89HDF\r\n\x1a\n",)
_FORMATS = (
    Format("aedat2", "jAER AEDAT 2.0 (.aedat, '#!AER-DAT2.0')", (".aedat",), (b"#!AER-DAT2.0",),
           "'#!AER-DAT'", "eventtransact", aedat.aedat2_header, aedat.iter_aedat2, (128, 128), ("aedat",)),
    Format("aedat3", "AEDAT 3.1 polarity events (.aedat, '#!AER-DAT3.1')", (".aedat",), (b"#!AER-DAT3.1",),
           "'#!AER-DAT'", "eventtransact", aedat.aedat3_header, aedat.iter_aedat3),
    Format("aedat4", "AEDAT 4.0 (.aedat4, '#!AER-DAT4.0')", (".aedat4",), (b"#!AER-DAT4.0",),
           "'#!AER-DAT4.0'", "aedat", aedat.aedat4_header, aedat.iter_aedat4),
    Format("nmnist", "N-MNIST / ATIS 40-bit events (.bin, .bs2)", (".bin", ".bs2"), (), "", "eventtransact",
           atis.nmnist_header, atis.iter_nmnist, (34, 34), ("bs2", "atis")),
    Format("evt2", "Prophesee EVT 2.0 (.raw, '% evt 2.0')", (".raw",), (b"%",), "a '%' header", "eventtransact",
           prophesee.evt2_header, prophesee.iter_evt2),
    Format("evt3", "Prophesee EVT 3.0 (.raw, '% evt 3.0')", (".raw",), (b"%",), "a '%' header", "eventtransact",
           prophesee.evt3_header, prophesee.iter_evt3),
    Format("dat", "Prophesee DAT (.dat, '%' header)", (".dat",), (b"%",), "a '%' header", "eventtransact",
           prophesee.dat_header, prophesee.iter_dat),
    Format("npy", "NumPy .npy (structured x, y, t, p or tonic DVSGesture (N, 4))", (".npy",), (b"\x93NUMPY",),
           "'\\x93NUMPY'", "numpy", arrays.npy_header, arrays.iter_npy),
    Format("npz", "NumPy .npz (key 'events' or arrays x, y, t, p)", (".npz",), (b"PK\x03\x04", b"PK\x05\x06"),
           "'PK\\x03\\x04' (a zip archive)", "numpy", arrays.npz_header, arrays.iter_npz),
    Format("hdf5", "HDF5 (.h5, .hdf5: x, y, t, p)", (".h5", ".hdf5"), _HDF5_MAGIC, "'\\x89HDF\\r\\n\\x1a\\n'",
           "h5py", arrays.hdf5_header, arrays.iter_hdf5, None, ("h5",)),
)

#: Format name -> :class:`Format`.
REGISTRY: dict[str, Format] = {f.name: f for f in _FORMATS}
#: Format name -> short description (suffixes, magic bytes), as listed in error messages.
FORMATS: dict[str, str] = {f.name: f.description for f in _FORMATS}
#: Other names accepted for a format.
ALIASES: dict[str, str] = {a: f.name for f in _FORMATS for a in f.aliases}
#: Every suffix a reader reads (lower case, with the dot).
SUFFIXES: tuple[str, ...] = tuple(dict.fromkeys(s for f in _FORMATS for s in f.suffixes))
#: The format a suffix suggests where the magic bytes do not tell (.raw: EVT 3.0 unless the header says).
_SUFFIX_FORMAT = {".aedat": "aedat2", ".aedat4": "aedat4", ".bin": "nmnist", ".bs2": "nmnist", ".raw": "evt3",
                  ".dat": "dat", ".npy": "npy", ".npz": "npz", ".h5": "hdf5", ".hdf5": "hdf5"}


def get_format(name: str) -> Format:
    """The :class:`Format` called ``name`` (or one of its aliases); ValueError if unknown."""
    key = name.lower()
    key = ALIASES.get(key, key)
    if key not in REGISTRY:
        raise ValueError(f"unknown event format {name!r}; supported: {', '.join(REGISTRY)}")
    return REGISTRY[key]


def detect_format(path: PathLike) -> str:
    """The format name of the file at ``path``: by magic bytes, then suffix.

    Raises :class:`EventFormatError` (naming the file, its suffix and first bytes, and listing the supported
    formats) when neither tells, or when the suffix names a format whose magic bytes are missing.
    """
    p = resolve(path)
    with open(p, "rb") as f:
        head = f.read(8192)
    suffix = p.suffix.lower()
    supported = "; ".join(f"{k}: {v}" for k, v in FORMATS.items())

    def unsupported(what: str) -> EventFormatError:
        return EventFormatError(f"{p}: {what}. Supported formats: {supported}")

    if head.startswith(b"#!AER-DAT"):
        for f in _FORMATS:
            if f.name.startswith("aedat") and head.startswith(f.magic):
                return f.name
        first_line = head.split(b"\n", 1)[0][:40]
        version = head[9:12].decode("latin-1")
        raise unsupported(f"AEDAT version {version!r} is not supported (first line {first_line!r})")
    for f in _FORMATS:
        if f.name in ("npy", "npz", "hdf5") and head.startswith(f.magic):
            return f.name
    if head.startswith(b"%"):
        kind = prophesee.percent_header_kind(head)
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
    name = _SUFFIX_FORMAT.get(suffix)
    if name is None:
        raise unsupported(f"unknown event format (suffix {suffix or '(none)'!r}, first bytes {head[:16]!r})")
    fmt = REGISTRY[name]
    if not fmt.magic:
        return name
    label = "jAER / iniVation AEDAT 2.0 or 3.1" if suffix == ".aedat" else fmt.description.split(" (")[0]
    if suffix == ".raw":
        label = "Prophesee RAW (EVT 2.0 / EVT 3.0)"
    raise unsupported(
        f"the suffix {suffix!r} suggests {label}, but the file does not start with {fmt.magic_label}; "
        f"first bytes: {head[:16]!r}"
    )
