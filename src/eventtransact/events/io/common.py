"""What every format module shares: paths, the header record, limits, header lines, column checks."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np

from eventtransact.events.types import EVENT_DTYPE, EventFormatError

SensorSize = tuple[int, int]
PathLike = str | os.PathLike

#: Events per chunk when a recording is read whole (the chunks are then concatenated).
READ_CHUNK_EVENTS = 1 << 20
#: Default largest sensor a file may state or imply (width, height); the largest real sensors are 1280x720.
MAX_SENSOR_SIZE: SensorSize = (4096, 4096)
#: Default largest number of events a file may declare or hold.
MAX_EVENTS = 1 << 30
#: Environment variables that override the two limits: ``"WxH"`` (or one number for both) and a count.
MAX_SENSOR_ENV = "EVENTTRANSACT_MAX_SENSOR_SIZE"
MAX_EVENTS_ENV = "EVENTTRANSACT_MAX_EVENTS"
#: A compressed container (HDF5, .npz) may declare at most this many bytes per byte it occupies on disk.
MAX_EXPANSION = 256

HEADER_LIMIT = 1 << 20
INT16_MAX = int(np.iinfo(np.int16).max)
INT64_MAX = int(np.iinfo(np.int64).max)
PASS_THROUGH = (KeyboardInterrupt, SystemExit, GeneratorExit)


class Header(NamedTuple):
    """What a file states before its events: the sensor size (None: not stated), where that size came
    from, and other facts for ``EventStream.meta`` (``header_bytes``, the camera, the layout, ...)."""

    sensor_size: SensorSize | None
    size_source: str
    meta: dict


def resolve(path: PathLike) -> Path:
    """``path`` as a :class:`Path`; FileNotFoundError if it does not exist, EventFormatError if it is not a
    regular file or cannot be looked up (a name too long, a loop of links, no permission on a folder)."""
    p = Path(os.fspath(path))
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        raise FileNotFoundError(2, "event recording not found", str(p)) from None
    except OSError as e:
        hint = ""
        if e.errno == errno.ENAMETOOLONG:
            longest = max((len(os.fsencode(part)) for part in p.parts), default=0)
            hint = (f" (a part of the path is {longest} bytes long; file systems allow at most "
                    f"{_name_max(p)} per name and {_path_max()} in all)")
        raise EventFormatError(f"{p}: cannot look up the recording: {e.strerror or e}{hint}") from None
    if not stat.S_ISREG(st.st_mode):
        raise EventFormatError(f"{p}: not a regular file")
    return p


def _name_max(p: Path) -> int:
    for folder in (p.parent, Path.cwd()):
        try:
            return os.pathconf(folder, "PC_NAME_MAX")
        except (OSError, ValueError):
            continue
    return 255


def _path_max() -> int:
    try:
        return os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError):
        return 4096


class Snapshot(NamedTuple):
    """What identifies a file's content cheaply: device, inode, size, modification time (ns)."""

    dev: int
    ino: int
    size: int
    mtime_ns: int

    @classmethod
    def of(cls, path: Path) -> Snapshot:
        st = os.stat(path)
        return cls(st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def check_unchanged(path: Path, before: Snapshot, found: str = "") -> None:
    """Raise if the file at ``path`` is no longer the one ``before`` describes (it changed during a read);
    ``found``: what the decoder had reported on the changed file, added to the message."""
    try:
        now = Snapshot.of(path)
    except OSError as e:
        raise EventFormatError(f"{path}: the file disappeared while it was read ({e.strerror}): the events read "
                               "may be partial") from None
    if now == before:
        return
    if (now.dev, now.ino) != (before.dev, before.ino):
        what = "was replaced by another file"
    elif now.size != before.size:
        what = f"changed size from {before.size:,} to {now.size:,} bytes"
    else:
        what = "was modified (same size, new modification time)"
    found = f" (the decoder then found: {found})" if found else ""
    raise EventFormatError(
        f"{path}: the file {what} while it was read: the events read may be partial or mixed (a recording "
        f"still being written, or truncated by another process); read it again once it is complete{found}"
    )


def read_block(f: BinaryIO, path: Path, dtype, count: int, what: str) -> np.ndarray:
    """``count`` items of ``dtype`` from ``f``; a short read (the file shrank after its size was taken) raises."""
    pos = f.tell()
    block = np.fromfile(f, dtype=dtype, count=count)
    if block.shape[0] != count:
        size = np.dtype(dtype).itemsize
        raise EventFormatError(
            f"{path}: {what} at byte {pos:,}: {count * size:,} bytes expected, only {block.shape[0] * size:,} "
            "could be read: the file shrank while it was read (truncated by another process?)"
        )
    return block


def check_size_arg(sensor_size: SensorSize | None, name: str = "sensor_size") -> SensorSize | None:
    """A caller's (width, height) as two positive ints (ValueError otherwise); None passes."""
    if sensor_size is None:
        return None
    try:
        w, h = (int(v) for v in sensor_size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height), got {sensor_size!r}") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"{name} must be positive (width, height), got {sensor_size!r}")
    return (w, h)


def check_chunk_events(chunk_events: int) -> int:
    if isinstance(chunk_events, bool) or not isinstance(chunk_events, (int, np.integer)) or chunk_events < 1:
        raise ValueError(f"chunk_events must be a positive number of events, got {chunk_events!r}")
    return int(chunk_events)


def max_sensor_size(override: SensorSize | None = None) -> SensorSize:
    """The sensor-size limit: ``override``, else ``$EVENTTRANSACT_MAX_SENSOR_SIZE`` ("WxH" or "N"), else
    :data:`MAX_SENSOR_SIZE`."""
    if override is not None:
        return check_size_arg(override, "max_sensor_size")  # type: ignore[return-value]
    env = os.environ.get(MAX_SENSOR_ENV, "").strip()
    if not env:
        return MAX_SENSOR_SIZE
    parts = env.lower().replace(",", "x").split("x")
    try:
        vals = [int(v) for v in parts]
    except ValueError:
        raise ValueError(f"${MAX_SENSOR_ENV} must be 'WxH' or one number, got {env!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    return check_size_arg(tuple(vals), f"${MAX_SENSOR_ENV}")  # type: ignore[return-value]


def max_events(override: int | None = None) -> int:
    """The event-count limit: ``override``, else ``$EVENTTRANSACT_MAX_EVENTS``, else :data:`MAX_EVENTS`."""
    if override is None:
        env = os.environ.get(MAX_EVENTS_ENV, "").strip()
        if not env:
            return MAX_EVENTS
        try:
            override = int(float(env))
        except ValueError:
            raise ValueError(f"${MAX_EVENTS_ENV} must be a number of events, got {env!r}") from None
    if override < 1:
        raise ValueError(f"max_events must be a positive number of events, got {override!r}")
    return int(override)


def check_sensor_size(size: SensorSize, path: Path, where: str, limit: SensorSize) -> SensorSize:
    """Refuse a sensor larger than ``limit`` (``where``: how the size was found)."""
    if size[0] > limit[0] or size[1] > limit[1]:
        raise EventFormatError(
            f"{path}: sensor size {size[0]}x{size[1]} ({where}) exceeds the limit {limit[0]}x{limit[1]} "
            f"(pass max_sensor_size=(W, H) or set ${MAX_SENSOR_ENV}=WxH for a larger sensor)"
        )
    return size


def check_declared(path: Path, what: str, n_events: int, nbytes: int, limit: int) -> None:
    """Refuse a container that declares more events than ``limit`` or far more bytes than it occupies."""
    if n_events > limit:
        raise EventFormatError(
            f"{path}: {what} declares {n_events:,} events, more than the limit {limit:,} "
            f"(pass max_events= or set ${MAX_EVENTS_ENV} for a larger recording)"
        )
    disk = max(os.path.getsize(path), 1)
    if nbytes > MAX_EXPANSION * disk:
        raise EventFormatError(
            f"{path}: {what} declares {nbytes:,} bytes of events, more than {MAX_EXPANSION} times the "
            f"{disk:,} bytes the file occupies (a corrupt or hostile header)"
        )


def header_lines(f: BinaryIO, path: Path, marker: bytes, *, end: bytes | None = None) -> list[bytes]:
    """Read the lines starting with ``marker`` at the current position (each up to and including b'\\n');
    stop before the first line not starting with it, or after a line starting with ``end``. The file is
    left at the first byte after the header."""
    start = f.tell()
    buf = b""
    pos = 0
    eof = False
    lines: list[bytes] = []

    def more() -> bool:
        nonlocal buf, eof
        if eof:
            return False
        block = f.read(1 << 16)
        eof = len(block) < 1 << 16
        buf += block
        return bool(block)

    while True:
        if pos >= len(buf) and not more():
            break
        if buf[pos : pos + 1] != marker:
            break
        nl = buf.find(b"\n", pos)
        while nl < 0 and len(buf) - pos <= HEADER_LIMIT and more():
            nl = buf.find(b"\n", pos)
        if nl < 0:
            if len(buf) - pos > HEADER_LIMIT:
                raise EventFormatError(f"{path}: header longer than {HEADER_LIMIT} bytes (not an event recording?)")
            raise EventFormatError(
                f"{path}: header line at byte {start + pos} is not terminated by a newline (file cut inside the "
                "header?)"
            )
        line = buf[pos : nl + 1]
        lines.append(line)
        pos = nl + 1
        if end is not None and line.startswith(end):
            break
        if pos > HEADER_LIMIT:
            raise EventFormatError(f"{path}: header longer than {HEADER_LIMIT} bytes (not an event recording?)")
    f.seek(start + pos)
    return lines


def text(line: bytes) -> str:
    return line.decode("latin-1").strip()


def cut_message(path: Path, what: str, start: int, body: int, record: int) -> str:
    n, rem = divmod(body, record)
    return (
        f"{path}: {what} data is {body} bytes (from byte {start}), not a multiple of the {record}-byte record: "
        f"the last record, at byte {start + n * record}, is cut after {rem} byte(s) (file truncated?)"
    )


def first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def unwrap(values: np.ndarray, prev: int | None, period: int, path: Path, what: str,
           where: np.ndarray | None = None) -> np.ndarray:
    """Wrap counts of a counter of ``period`` values: one wrap at each backward step that is a plausible
    wrap (from the upper half of the range to the lower half, i.e. forward by less than half a period).
    Any other backward step raises :class:`EventFormatError` (``where``: positions for the message).
    ``prev``: the value before ``values[0]`` (None: none). Returns the cumulative wraps per value."""
    before = np.empty(values.shape[0], dtype=np.int64)
    if values.shape[0]:
        before[0] = values[0] if prev is None else prev
        before[1:] = values[:-1]
    back = values < before
    if back.any():
        forward = values[back] + period - before[back]
        bad = forward >= period // 2
        if bad.any():
            j = int(np.flatnonzero(back)[first(bad)])
            pos = f" at {where[j]}" if where is not None else ""
            raise EventFormatError(
                f"{path}: {what}{pos} steps back from {int(before[j])} to {int(values[j])}, which is not a "
                f"wrap of the {period}-value counter (a wrap goes from near {period - 1} to near 0): corrupt data"
            )
    return np.cumsum(back, dtype=np.int64)


def events_from(x, y, t, p) -> np.ndarray:
    ev = np.empty(np.shape(x)[0], dtype=EVENT_DTYPE)
    ev["x"] = x
    ev["y"] = y
    ev["t"] = t
    ev["p"] = p
    return ev


def size_from_values(path: Path, where: str, w, h) -> SensorSize:
    try:
        wi, hi = int(np.asarray(w).reshape(-1)[0]), int(np.asarray(h).reshape(-1)[0])
    except (TypeError, ValueError, IndexError, OverflowError) as e:
        raise EventFormatError(f"{path}: {where} states an unreadable sensor size ({w!r}, {h!r})") from e
    if not (0 < wi <= INT16_MAX + 1 and 0 < hi <= INT16_MAX + 1):
        raise EventFormatError(f"{path}: {where} states an invalid sensor size {wi}x{hi}")
    return (wi, hi)
