"""An on-disk cache of decoded event recordings, shared by processes and DataLoader workers.

Decoding a recording (AEDAT, ATIS ``.bin``, EVT3, ...) is done once: the validated events are written
as a ``.npy`` file that later loads memory-map. An entry is keyed by the source's absolute path, size
and modification time, the reader options and :data:`READER_VERSION`, so a changed file or reader
gets a new entry (the stale one is removed; a rewrite that keeps both the size and the modification
time, e.g. a copy with preserved times, is not noticed: delete the cache folder then). A small ``.json`` beside each entry holds the sensor size
and time range, so a data module can plan samples without touching the events, and what the ``.npy``
must be: the source it was made from (path, size, modification time), its byte count, event count and a
CRC-32 of the whole file. An entry that does not match (a 0-byte file left by a crash, another recording's
entry copied over it, a byte changed anywhere) is decoded again with a :class:`CacheWarning` naming the entry
and its source.

Loading reads the entry into memory and checks the CRC of exactly the bytes it returns (no memory map: a file
truncated while mapped would kill the process with SIGBUS, and a check before mapping could not see a change
made after it); the cost, measured side by side, is in :func:`read_entry`'s docstring.

Writers put every file under a temporary name in the cache folder, ``fsync`` it and ``os.replace`` it
into place, so two processes filling the cache at once never leave a half-written entry (the last writer
wins; both wrote the same bytes), and a crash leaves either the old entry or the complete new one.

The default cache (``cache_dir: auto``) is the user's cache folder (:func:`user_cache_dir`), never a
folder inside a data set (which may be shared or read-only); entries are keyed by the source's absolute
path, so one folder serves every data set.

Generated recordings (the synthetic data set) use the same entries, keyed by their generator's arguments
instead of a file (:class:`GeneratedSource`). Loaders are small frozen dataclasses (:class:`CachedSource`,
:class:`GeneratedSource`), picklable for DataLoader workers. What the cache did (files decoded) and
whether its progress bars show is scoped to a :func:`cache_activity` block, not kept per process.

``eventtransact cache --config CFG [--data.root PATH]`` fills the cache of a configured data set ahead
of training (:mod:`eventtransact.commands.cache`, through :func:`fill_cache`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import sys
import threading
import uuid
import warnings
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from eventtransact.events import EventStream, read_events

#: Bump when any reader's output changes (decoding, validation, sensor size), so old entries are not reused.
READER_VERSION = 1
#: Version of the entry layout (the ``.json`` facts that check the ``.npy``); part of the key.
ENTRY_VERSION = 3
#: The folder name an older version put inside a data set's root (data set scanners still skip it).
CACHE_DIRNAME = ".eventtransact_cache"
#: Bytes read at a time when an entry's checksum is computed from the file.
CHECK_BYTES = 1 << 20
#: ``cache_dir`` value that picks the default location (see :func:`resolve_cache_dir`).
AUTO = "auto"

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass
class CacheActivity:
    """What the cache did inside one :func:`cache_activity` block: entries written (``decoded``), and
    whether progress bars show (``progress``)."""

    progress: bool = True
    decoded: int = 0


_ACTIVITY: ContextVar[CacheActivity | None] = ContextVar("eventtransact_cache_activity", default=None)


@contextmanager
def cache_activity(progress: bool = True) -> Iterator[CacheActivity]:
    """Count the entries written in this block (this thread or task) and switch its progress bars."""
    activity = CacheActivity(progress=progress)
    token = _ACTIVITY.set(activity)
    try:
        yield activity
    finally:
        _ACTIVITY.reset(token)


def _count_written() -> None:
    activity = _ACTIVITY.get()
    if activity is not None:
        activity.decoded += 1


def _progress_on() -> bool:
    """Progress bars show unless a :func:`cache_activity` block switched them off."""
    activity = _ACTIVITY.get()
    return True if activity is None else activity.progress


class CacheWarning(UserWarning):
    """A cache entry was damaged or did not match its source and is decoded again."""


def user_cache_dir() -> Path:
    """The user's event cache: ``$XDG_CACHE_HOME/eventtransact/events``, else ``~/.cache/eventtransact/events``
    (the platform's cache folder through ``platformdirs`` where that package is installed)."""
    if not os.environ.get("XDG_CACHE_HOME"):
        try:
            import platformdirs
        except ImportError:
            pass
        else:
            return Path(platformdirs.user_cache_dir("eventtransact", appauthor=False)) / "events"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "eventtransact" / "events"


def resolve_cache_dir(cache_dir: str | os.PathLike | None, root: str | os.PathLike) -> Path | None:
    """Where a data set rooted at ``root`` caches decoded events.

    ``None``: no cache (every load decodes the file). ``"auto"``: :func:`user_cache_dir`, whatever
    ``root`` is (nothing is written into a data set). Anything else: that folder.
    """
    if cache_dir is None:
        return None
    if str(cache_dir) != AUTO:
        return Path(cache_dir).expanduser().absolute()
    return user_cache_dir()


# -- keys and entries --------------------------------------------------------------------------


def _digest(obj, n: int) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:n]


def _options(format: str | None, sensor_size: Sequence[int] | None, sort: bool, allow_empty: bool) -> dict:
    return {
        "format": format,
        "sensor_size": None if sensor_size is None else [int(sensor_size[0]), int(sensor_size[1])],
        "sort": bool(sort),
        "allow_empty": bool(allow_empty),
        "reader_version": READER_VERSION,
        "entry_version": ENTRY_VERSION,
    }


def _entry_stem(src: Path, st: os.stat_result, options: dict) -> tuple[str, str]:
    """(file stem of the entry, prefix shared by every entry of this source path)."""
    name = _SAFE.sub("_", src.name)[:60]
    prefix = f"{name}-{_digest(str(src), 10)}-"
    state = _digest([st.st_size, st.st_mtime_ns], 8)
    return f"{prefix}{state}-{_digest(options, 8)}", prefix


def _write_temp(path: Path, write) -> Path:
    """Write a temporary file beside ``path`` with ``write(f)`` and fsync it; return its path."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _commit(tmp: Path, path: Path) -> None:
    """Rename ``tmp`` into place and fsync the folder (best effort), so the rename survives a crash."""
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:  # e.g. a platform without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write(path: Path, write) -> None:
    """Write ``path`` through a temporary file in the same folder, fsynced, then rename it into place."""
    _commit(_write_temp(path, write), path)


def _crc(data, crc: int = 0) -> int:
    return zlib.crc32(data, crc)


def _checksum_text(crc: int) -> str:
    return f"crc32:{crc:08x}"


def _fingerprint(npy: Path) -> tuple[int, str]:
    """(byte count, CRC-32 of every byte) of a file, read :data:`CHECK_BYTES` at a time."""
    crc, size = 0, 0
    with open(npy, "rb") as f:
        for block in iter(lambda: f.read(CHECK_BYTES), b""):
            crc = _crc(block, crc)
            size += len(block)
    return size, _checksum_text(crc)


def _npy_shape(npy: Path) -> tuple[int, ...]:
    """The array shape in a ``.npy`` header (``ValueError`` for a file that is not one)."""
    fmt = np.lib.format
    with open(npy, "rb") as f:
        version = fmt.read_magic(f)
        read = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(version)
        if read is None:
            raise ValueError(f"unsupported .npy version {version}")
        return tuple(read(f)[0])


def _source_problem(info: dict, expect: dict) -> str | None:
    """Why an entry's ``.json`` is not that of the source asked for (``expect``: its path, size, mtime)."""
    for key, want in expect.items():
        if info.get(key) != want:
            what = "made from" if key == "source" else f"recorded {key}"
            return f"its .json says it was {what} {info.get(key)!r}, not {want!r} (another entry copied here?)"
    return None


#: Entries whose CRC-32 this process has checked: (path, checksum) -> the file's state when it matched
#: (device, inode, size, mtime, ctime; a write anywhere changes the ctime, and the entry is checked again).
_CHECKED_STATE: dict[tuple[str, str], tuple[int, ...]] = {}
_CHECKED_MAX = 1 << 16


def _state(st: os.stat_result) -> tuple[int, ...]:
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def _remember(npy: Path, checksum: str, state: tuple[int, ...]) -> None:
    if len(_CHECKED_STATE) >= _CHECKED_MAX:
        _CHECKED_STATE.clear()
    _CHECKED_STATE[(str(npy), checksum)] = state


def _known_good(npy: Path, checksum: str, state: tuple[int, ...]) -> bool:
    return _CHECKED_STATE.get((str(npy), checksum)) == state


def entry_problem(npy: Path, info: dict) -> str | None:
    """Why the ``.npy`` entry does not match its ``.json`` facts (``None``: it does): missing, a byte count,
    an event count in its header or a CRC-32 of its bytes other than what was written. The CRC is computed once
    per process and state of the file (a write anywhere changes its ctime: checked again)."""
    want = info.get("npy_checksum")
    try:
        st = os.stat(npy)
    except FileNotFoundError:
        return "the file is missing"
    except OSError as err:
        return f"unreadable ({err})"
    if st.st_size != info.get("npy_bytes"):
        return f"{st.st_size} bytes, expected {info.get('npy_bytes')}"
    try:
        shape = _npy_shape(npy)
    except (OSError, ValueError, EOFError) as err:
        return f"not a .npy file ({err})"
    want_n = int(info.get("n_events", -1))
    if shape != (want_n,):
        return f"holds {shape[0] if shape else 0} events, expected {want_n}"
    if isinstance(want, str) and _known_good(npy, want, _state(st)):
        return None
    try:
        size, digest = _fingerprint(npy)
        after = os.stat(npy)
    except OSError as err:
        return f"unreadable ({err})"
    if digest != want or size != st.st_size:
        return "its checksum differs from the one written (another recording's events, or changed since)"
    if _state(after) == _state(st):
        _remember(npy, want, _state(st))
    return None


def _write_bytes(data: bytes, f) -> None:
    f.write(data)


def _write_npy(array: np.ndarray, f) -> None:
    np.save(f, array, allow_pickle=False)


def _remove_stale(folder: Path, prefix: str, state_prefix: str) -> None:
    """Best effort: drop entries of the same source made from an older version of the file."""
    for old in folder.glob(f"{glob_escape(prefix)}*"):
        if not old.name.startswith(state_prefix) and old.suffix in (".npy", ".json"):
            try:
                old.unlink()
            except OSError:
                pass


def glob_escape(text: str) -> str:
    """Escape glob metacharacters in ``text``."""
    return re.sub(r"([*?\[\]])", r"[\1]", text)


@dataclass(frozen=True)
class CacheEntry:
    """A cached recording: the ``.npy`` of its events and what the ``.json`` beside it says."""

    events_path: Path
    info: dict
    decoded: bool  # True when this call decoded the source (a miss)

    @property
    def sensor_size(self) -> tuple[int, int]:
        w, h = self.info["sensor_size"]
        return int(w), int(h)


def _read_info(meta: Path) -> dict | None:
    try:
        with open(meta, encoding="utf-8") as f:
            info = json.load(f)
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and "sensor_size" in info else None


def _info_of(stream: EventStream, src: Path, st: os.stat_result) -> dict:
    return {
        "source": str(src),
        "size": st.st_size,
        "mtime_ns": st.st_mtime_ns,
        "reader_version": READER_VERSION,
        "format": stream.meta.get("format"),
        "sensor_size": [int(stream.sensor_size[0]), int(stream.sensor_size[1])],
        "sensor_size_inferred": bool(stream.meta.get("sensor_size_inferred", False)),
        "n_events": len(stream),
        "t_start": stream.t_start,
        "t_end": stream.t_end,
    }


def _lookup(npy: Path, of: str, expect: dict) -> CacheEntry | None:
    """The valid entry at ``npy`` of the source ``expect`` describes (its ``source`` and, for a file, ``size``
    and ``mtime_ns``), else ``None`` (a damaged or foreign one is a :class:`CacheWarning` naming ``of``)."""
    if not npy.exists():
        return None
    info = _read_info(npy.with_suffix(".json"))
    problem = "its .json is missing or unreadable" if info is None else (
        _source_problem(info, expect) or entry_problem(npy, info))
    if problem is None:
        return CacheEntry(npy, info, decoded=False)
    warnings.warn(CacheWarning(f"damaged cache entry {npy} of {of}: {problem}; decoding {of} again"), stacklevel=3)
    return None


def _store(npy: Path, stream: EventStream, info: dict) -> CacheEntry:
    """Write the events of ``stream`` as the entry ``npy`` with its ``.json`` facts ``info`` (both atomic)."""
    npy.parent.mkdir(parents=True, exist_ok=True)
    tmp = _write_temp(npy, partial(_write_npy, np.ascontiguousarray(stream.events)))
    try:
        info["npy_bytes"], info["npy_checksum"] = _fingerprint(tmp)
        # the .json first: whoever sees the .npy finds its .json
        _atomic_write(npy.with_suffix(".json"), partial(_write_bytes, json.dumps(info, indent=1).encode()))
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _commit(tmp, npy)
    _count_written()
    return CacheEntry(npy, info, decoded=True)


def ensure_cached(
    path: str | os.PathLike,
    cache_dir: str | os.PathLike,
    *,
    format: str | None = None,
    sensor_size: Sequence[int] | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> CacheEntry:
    """Decode ``path`` into ``cache_dir`` unless a valid entry exists; return the entry.

    Reader errors (:class:`~eventtransact.events.EventFormatError`, ``FileNotFoundError``) pass through
    and name the source file.
    """
    src = Path(path).expanduser().absolute()
    folder = Path(cache_dir)
    options = _options(format, sensor_size, sort, allow_empty)
    for _attempt in range(3):
        st = src.stat()
        stem, prefix = _entry_stem(src, st, options)
        npy = folder / f"{stem}.npy"
        entry = _lookup(npy, str(src), _file_facts(src, st))
        if entry is not None:
            return entry
        stream = read_events(src, format=format, sensor_size=sensor_size, sort=sort, allow_empty=allow_empty)
        st2 = src.stat()
        if (st2.st_size, st2.st_mtime_ns) != (st.st_size, st.st_mtime_ns):
            continue  # the file changed while it was read: decode it again
        entry = _store(npy, stream, _info_of(stream, src, st))
        _remove_stale(folder, prefix, prefix + stem[len(prefix):].split("-")[0])
        return entry
    raise OSError(f"{src}: the file kept changing while it was decoded; not cached")


def _file_facts(src: Path, st: os.stat_result) -> dict:
    """What an entry's ``.json`` must say of the file ``src`` it was decoded from."""
    return {"source": str(src), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _generated_npy(key: str, name: str, cache_dir: str | os.PathLike) -> Path:
    return Path(cache_dir) / f"{_SAFE.sub('_', name)[:60]}-{_digest([key, ENTRY_VERSION], 16)}.npy"


def ensure_generated(make: Callable[[], EventStream], key: str, name: str, cache_dir: str | os.PathLike) -> CacheEntry:
    """The entry of a generated recording: ``make()`` is called once, on a miss; ``key`` (a string naming
    the generator's version and arguments) and ``name`` (for the file name) identify it."""
    npy = _generated_npy(key, name, cache_dir)
    entry = _lookup(npy, name, {"source": name, "generator": key})
    if entry is not None:
        return entry
    stream = make()
    info = {"source": name, "generator": key, "format": None,
            "sensor_size": [int(stream.sensor_size[0]), int(stream.sensor_size[1])],
            "n_events": len(stream), "t_start": stream.t_start, "t_end": stream.t_end}
    return _store(npy, stream, info)


def is_cached(
    path: str | os.PathLike,
    cache_dir: str | os.PathLike,
    *,
    format: str | None = None,
    sensor_size: Sequence[int] | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> bool:
    """Whether a valid entry for the current version of ``path`` exists and matches its facts (no decoding)."""
    src = Path(path).expanduser().absolute()
    st = src.stat()
    stem, _ = _entry_stem(src, st, _options(format, sensor_size, sort, allow_empty))
    npy = Path(cache_dir) / f"{stem}.npy"
    info = _read_info(npy.with_suffix(".json")) if npy.exists() else None
    return info is not None and _source_problem(info, _file_facts(src, st)) is None and entry_problem(npy, info) is None


class EntryChanged(OSError):
    """An entry's bytes changed between its check and its read (truncated, rewritten)."""


def read_entry(entry: CacheEntry) -> np.ndarray:
    """The events of ``entry``, read into memory (a read-only array) and checked against its ``.json``: the byte
    count, and the CRC-32 of the bytes read unless this process checked the file in the same state (device,
    inode, size, mtime, ctime; a write anywhere changes the ctime) before. A change made at any time before
    the read (a truncation, a rewritten middle) is an :class:`EntryChanged`, never a wrong read or a SIGBUS (a
    memory map of a file truncated after the check would kill the process).

    Cost per load, measured side by side on this machine (2 shared cores, page cache warm, medians of 7, a
    window of 50 ms sliced out; the former scheme memory-mapped the entry after a check of its first and last
    8 KiB): 0.1 MiB 0.25 ms read against 0.46 ms mapped; 5 MiB (about 400k events, DVS Gesture's larger
    recordings) 1.3 ms against 1.0 ms, and 9.8 ms the first time, when the CRC is computed; 50 MiB 141 ms against
    23 ms (the read of the whole entry dominates: recordings that long are better cut into shorter files)."""
    path = entry.events_path
    want, checksum = entry.info.get("npy_bytes"), entry.info.get("npy_checksum")
    with open(path, "rb", buffering=0) as f:
        before = _state(os.fstat(f.fileno()))
        if before[2] != want or not isinstance(want, int):
            raise EntryChanged(f"{before[2]} bytes, expected {want}")
        data = np.empty(want, dtype=np.uint8)
        got = f.readinto(memoryview(data))
        while got is not None and got < want:  # a short read: the rest, or the end of a truncated file
            more = f.readinto(memoryview(data)[got:])
            if not more:
                break
            got += more
        after = _state(os.fstat(f.fileno()))
    if got != want:
        raise EntryChanged(f"{got} bytes read, expected {want} (truncated while read)")
    if before != after or not _known_good(path, str(checksum), after):
        if _checksum_text(_crc(data)) != checksum:
            raise EntryChanged("its checksum differs from the one written (changed after it was checked?)")
        if before == after:
            _remember(path, str(checksum), after)
    buf = io.BytesIO(data[: min(want, 1 << 16)].tobytes())
    fmt = np.lib.format
    version = fmt.read_magic(buf)
    read = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(version)
    if read is None:
        raise EntryChanged(f"unsupported .npy version {version}")
    shape, fortran, dtype = read(buf)
    if fortran or len(shape) != 1 or dtype.hasobject or buf.tell() + shape[0] * dtype.itemsize != want:
        raise EntryChanged(f"not an event array of {want} bytes (shape {shape}, dtype {dtype})")
    events = data[buf.tell():].view(dtype)
    events.flags.writeable = False
    return events


def load_source(
    path: str,
    cache_dir: str | None,
    format: str | None = None,
    sensor_size: tuple[int, int] | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> EventStream:
    """The events of ``path``: memory-mapped from the cache (decoded there on a miss), or decoded
    directly when ``cache_dir`` is ``None``. Picklable through :func:`cached_loader`."""
    if cache_dir is None:
        return read_events(path, format=format, sensor_size=sensor_size, sort=sort, allow_empty=allow_empty)
    kw = {"format": format, "sensor_size": sensor_size, "sort": sort, "allow_empty": allow_empty}
    entry = ensure_cached(path, cache_dir, **kw)
    try:
        events = read_entry(entry)
    except (OSError, ValueError, EOFError) as err:  # damaged after the check: drop it and decode again
        warnings.warn(CacheWarning(f"damaged cache entry {entry.events_path} of {path}: {err}; decoding {path} again"),
                      stacklevel=2)
        entry.events_path.unlink(missing_ok=True)
        entry = ensure_cached(path, cache_dir, **kw)
        events = read_entry(entry)
    return EventStream(events=events, sensor_size=entry.sensor_size, source=str(path), meta=dict(entry.info))


def source_info(
    path: str,
    cache_dir: str | None,
    format: str | None = None,
    sensor_size: tuple[int, int] | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> dict:
    """The ``.json`` facts of ``path`` (sensor size, time range, event count), decoding it if needed."""
    kw = {"format": format, "sensor_size": sensor_size, "sort": sort, "allow_empty": allow_empty}
    if cache_dir is not None:
        return dict(ensure_cached(path, cache_dir, **kw).info)
    src = Path(path).expanduser().absolute()
    return _info_of(read_events(src, **kw), src, src.stat())


@dataclass(frozen=True)
class CachedSource:
    """A picklable zero-argument loader of a recording file through the cache (:func:`load_source`)."""

    path: str
    cache_dir: str | None
    format: str | None = None
    sensor_size: tuple[int, int] | None = None
    sort: bool = False
    allow_empty: bool = False

    def __call__(self) -> EventStream:
        return load_source(self.path, self.cache_dir, self.format, self.sensor_size, self.sort, self.allow_empty)

    def ensure(self) -> CacheEntry | None:
        """The valid cache entry, decoding the file on a miss (``None`` when the cache is off)."""
        if self.cache_dir is None:
            return None
        kw = {"format": self.format, "sensor_size": self.sensor_size, "sort": self.sort, "allow_empty": self.allow_empty}
        return ensure_cached(self.path, self.cache_dir, **kw)


@dataclass(frozen=True)
class GeneratedSource:
    """A picklable zero-argument loader of a generated recording through the cache
    (:func:`ensure_generated`): ``make`` must be picklable too (e.g. a ``functools.partial``)."""

    make: Callable[[], EventStream]
    key: str
    name: str
    cache_dir: str

    def __call__(self) -> EventStream:
        entry = self.ensure()
        try:
            events = read_entry(entry)
        except (OSError, ValueError, EOFError) as err:  # damaged after the check: drop it and make it again
            warnings.warn(CacheWarning(f"damaged cache entry {entry.events_path} of {self.name}: {err}"), stacklevel=2)
            entry.events_path.unlink(missing_ok=True)
            entry = self.ensure()
            events = read_entry(entry)
        return EventStream(events=events, sensor_size=entry.sensor_size, source=str(entry.events_path),
                           meta=dict(entry.info))

    def ensure(self) -> CacheEntry:
        """The valid cache entry, generating the recording on a miss."""
        return ensure_generated(self.make, self.key, self.name, self.cache_dir)


def cached_loader(
    path: str | os.PathLike,
    cache_dir: str | os.PathLike | None,
    *,
    format: str | None = None,
    sensor_size: Sequence[int] | None = None,
    sort: bool = False,
    allow_empty: bool = False,
) -> CachedSource:
    """A picklable zero-argument loader of ``path`` through the cache (for :class:`Recording`)."""
    size = None if sensor_size is None else (int(sensor_size[0]), int(sensor_size[1]))
    return CachedSource(str(Path(path).expanduser().absolute()), None if cache_dir is None else str(cache_dir),
                        format, size, bool(sort), bool(allow_empty))


# -- filling -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class FillReport:
    """What :func:`fill_cache` did: sources decoded now, found cached, and samples not cache-backed."""

    decoded: int
    cached: int
    not_cacheable: int
    events: int

    @property
    def sources(self) -> int:
        return self.decoded + self.cached


def cache_source(load) -> CachedSource | GeneratedSource | None:
    """The cache-backed source of a recording's loader, else ``None``; a wrapper ``partial(f, inner_loader,
    ...)`` (e.g. a crop) is looked through. A file source with the cache off is not cache-backed."""
    while isinstance(load, partial):
        load = load.args[0] if load.args and callable(load.args[0]) else None
    if isinstance(load, GeneratedSource) or (isinstance(load, CachedSource) and load.cache_dir is not None):
        return load
    return None


def _source_key(source: CachedSource | GeneratedSource) -> tuple:
    if isinstance(source, GeneratedSource):
        return ("generated", source.key, source.name, source.cache_dir)
    return ("file", source.path, source.cache_dir, source.format, source.sensor_size, source.sort, source.allow_empty)


def _is_cached(source: CachedSource | GeneratedSource) -> bool:
    if isinstance(source, GeneratedSource):
        npy = _generated_npy(source.key, source.name, source.cache_dir)
        info = _read_info(npy.with_suffix(".json")) if npy.exists() else None
        return info is not None and _source_problem(info, {"source": source.name, "generator": source.key}) is None \
            and entry_problem(npy, info) is None
    kw = {"format": source.format, "sensor_size": source.sensor_size, "sort": source.sort,
          "allow_empty": source.allow_empty}
    return is_cached(source.path, source.cache_dir, **kw)


def fill_cache(recordings: Iterable, *, progress: bool = True, desc: str = "decoding into the cache") -> FillReport:
    """Write the cache entry of every cache-backed source of ``recordings`` (each once, however many samples
    share it): files are decoded, generated recordings generated.

    ``recordings``: :class:`~eventtransact.data.dataset.Recording` s (or anything with a ``load``);
    loaders that are not cache-backed (:func:`cache_source`) are counted, not called. Shows a tqdm
    progress bar (off with ``progress=False`` or in a ``cache_activity(progress=False)`` block).
    """
    sources: dict[tuple, CachedSource | GeneratedSource] = {}
    other = 0
    for rec in recordings:
        source = cache_source(getattr(rec, "load", None))
        if source is None:
            other += 1
        else:
            sources.setdefault(_source_key(source), source)
    from tqdm.auto import tqdm

    decoded = cached = events = 0
    todo = []
    for source in sources.values():
        if _is_cached(source):
            cached += 1
            events += int(source.ensure().info.get("n_events", 0))
        else:
            todo.append(source)
    for source in tqdm(todo, desc=desc, unit="file", disable=not (progress and _progress_on()) or not todo,
                       file=sys.stderr):
        entry = source.ensure()
        decoded += entry.decoded
        cached += not entry.decoded
        events += int(entry.info.get("n_events", 0))
    return FillReport(decoded=decoded, cached=cached, not_cacheable=other, events=events)
