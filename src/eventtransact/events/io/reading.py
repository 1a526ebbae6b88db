"""The two entry points every caller uses: :func:`iter_chunks` (a recording as checked event chunks, for
streaming) and :func:`read_events` (``finish(concat(iter_chunks(...)))``, a validated
:class:`EventStream`). Both go through one decoder per format and share the error handling below: any
fault in a file, including exceptions raised inside NumPy, h5py or the Rust decoder, becomes an
:class:`EventFormatError` that names the file (the original chained); a missing file raises
:class:`FileNotFoundError`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from eventtransact.events.io.common import (
    PASS_THROUGH,
    READ_CHUNK_EVENTS,
    Header,
    PathLike,
    SensorSize,
    Snapshot,
    check_chunk_events,
    check_sensor_size,
    check_size_arg,
    check_unchanged,
    max_events,
    resolve,
)
from eventtransact.events.io.common import (
    max_sensor_size as _sensor_limit,
)
from eventtransact.events.io.registry import REGISTRY, Format, detect_format, get_format
from eventtransact.events.types import (
    EVENT_DTYPE,
    MAX_TIME_US,
    EventFormatError,
    EventResourceError,
    EventStream,
    validate_events,
)


def _format(path: Path, format: str | None) -> Format:
    return REGISTRY[detect_format(path)] if format is None else get_format(format)


def _wrapped(path: Path, fmt: Format, what: str, call: Callable):
    """``call()``, with any unexpected exception turned into an EventFormatError naming the file, and
    running out of memory into an :class:`EventResourceError` (a limit of the process, not of the file)."""
    try:
        return call()
    except (EventFormatError, EventResourceError):
        raise
    except PASS_THROUGH:
        raise
    except MemoryError as e:
        detail = f" ({e})" if str(e) else ""
        raise EventResourceError(
            f"{path}: ran out of memory while reading it as {fmt.description}{detail}: a memory limit of this "
            "process or machine, not a fault found in the file; read it in smaller chunks (iter_chunks "
            "chunk_events=, the stream command's source) or allow the process more memory"
        ) from e
    except BaseException as e:  # includes pyo3's PanicException (a BaseException) from `aedat`
        raise EventFormatError(f"{path}: cannot {what} it as {fmt.description}: {type(e).__name__}: {e}") from e


def read_header(
    path: PathLike, *, format: str | None = None, max_sensor_size: SensorSize | None = None
) -> tuple[str, Header]:
    """(format name, :class:`Header`) of the recording at ``path``; a stated sensor larger than the limit
    (:func:`~eventtransact.events.io.common.max_sensor_size`) is refused."""
    p = resolve(path)
    limit = _sensor_limit(max_sensor_size)
    fmt = _format(p, format)
    header = _wrapped(p, fmt, "read", lambda: fmt.header(p))
    if header.sensor_size is not None:
        check_sensor_size(header.sensor_size, p, header.size_source or "stated by the file", limit)
    return fmt.name, header


def _leading_zeros(ev: np.ndarray) -> int:
    """How many events at the start of ``ev`` are all zero (x = y = t = p = 0)."""
    k = 0
    step = 64
    while k < ev.shape[0]:
        block = ev[k : k + step]
        nz = (block["x"] != 0) | (block["y"] != 0) | (block["t"] != 0) | (block["p"] != 0)
        if nz.any():
            return k + int(np.argmax(nz))
        k += block.shape[0]
        step *= 4
    return k


def _checked(path: Path, fmt: Format, chunks: Iterator[np.ndarray], allow_empty: bool,
             before: Snapshot) -> Iterator[np.ndarray]:
    """The decoder's chunks, with the checks both paths share: exceptions become EventFormatErrors naming the
    file; a recording may not start with a block of all-zero events (zero bytes where events should be: an
    unwritten or zero-filled file), hold more than the event limit, hold a time at or beyond
    :data:`~eventtransact.events.types.MAX_TIME_US`, change while it is read (``before``: the file when
    reading began, compared once the decoder is done) or (unless ``allow_empty``) be empty."""
    limit = max_events()
    total = 0
    leading = True
    while True:
        try:
            chunk = _wrapped(path, fmt, "read", lambda: next(chunks, None))
        except EventFormatError as e:  # a file changed under the decoder: say so, rather than "corrupt"
            check_unchanged(path, before, str(e).removeprefix(f"{path}: "))
            raise
        if chunk is None:
            break
        n = int(chunk.shape[0])
        if n == 0:
            continue
        if leading:
            z = _leading_zeros(chunk)
            if total + z >= 2:
                raise EventFormatError(
                    f"{path}: the recording starts with {total + z} event(s) that are all zero (x = y = t = p = 0): "
                    "zero bytes where events should be (an unwritten or zero-filled file), not a recording"
                )
            leading = z == n
        late = chunk["t"] >= MAX_TIME_US
        if late.any():
            j = int(np.flatnonzero(late)[0])
            raise EventFormatError(
                f"{path}: event {total + j:,} has t={int(chunk['t'][j]):,} us, at or beyond 2**53 us (285 years), "
                "past which float64 (the streaming clock) cannot tell neighbouring microseconds apart: corrupt "
                "timestamps"
            )
        total += n
        if total > limit:
            raise EventFormatError(
                f"{path}: the recording holds more than {limit:,} events (set $EVENTTRANSACT_MAX_EVENTS for more)"
            )
        yield chunk
    check_unchanged(path, before)
    if total == 0 and not allow_empty:
        raise EventFormatError(f"{path}: the recording holds no events")


def iter_chunks(
    path: PathLike,
    *,
    format: str | None = None,
    chunk_events: int = READ_CHUNK_EVENTS,
    allow_empty: bool = True,
    max_sensor_size: SensorSize | None = None,
    stats: dict | None = None,
) -> Iterator[np.ndarray]:
    """The events of the recording at ``path`` in file order, about ``chunk_events`` at a time
    (:data:`EVENT_DTYPE`; packet-based formats round to whole packets). Memory stays bounded however large
    the file. The header is checked first (as :func:`read_header` checks it); chunks are not validated
    against the sensor or for order (:func:`read_events` does that). ``stats`` (a dict) receives counts
    found while decoding (e.g. dropped external events)."""
    n = check_chunk_events(chunk_events)
    p = resolve(path)
    before = Snapshot.of(p)
    name, _header = read_header(p, format=format, max_sensor_size=max_sensor_size)
    return _chunks(p, REGISTRY[name], n, {} if stats is None else stats, allow_empty, before)


def _chunks(p: Path, fmt: Format, n: int, stats: dict, allow_empty: bool, before: Snapshot) -> Iterator[np.ndarray]:
    raw = _wrapped(p, fmt, "read", lambda: iter(fmt.iter_chunks(p, n, stats)))
    return _checked(p, fmt, raw, allow_empty, before)


def finish(
    events: np.ndarray,
    path: Path,
    fmt: Format,
    header: Header,
    *,
    sensor_size: SensorSize | None,
    limit: SensorSize,
    sort: bool,
    allow_empty: bool,
    meta: dict,
) -> EventStream:
    """Choose the sensor size (argument, file, else inferred), validate the events, wrap them."""
    info = {"format": fmt.name, "reader": fmt.reader}
    stated = header.sensor_size
    if sensor_size is not None:
        size, source = sensor_size, "argument"
        if stated is not None and tuple(stated) != tuple(sensor_size):
            info["file_sensor_size"] = tuple(stated)
    elif stated is not None:
        size, source = (int(stated[0]), int(stated[1])), header.size_source
    else:
        if events.shape[0] == 0:
            if not allow_empty:
                raise EventFormatError(f"{path}: the recording holds no events")
            raise EventFormatError(
                f"{path}: the recording holds no events and states no sensor size; pass sensor_size="
            )
        size = (max(int(events["x"].max()) + 1, 1), max(int(events["y"].max()) + 1, 1))
        source = "inferred (max x + 1, max y + 1)"
        check_sensor_size(size, path, source, limit)
    events = validate_events(events, size, str(path), sort=sort, allow_empty=allow_empty)
    info.update(sensor_size_source=source, sensor_size_inferred=source.startswith("inferred"))
    info.update(header.meta)
    info.update(meta)
    return EventStream(events=events, sensor_size=size, source=str(path), meta=info)


def _concat(parts: list[np.ndarray]) -> np.ndarray:
    if not parts:
        return np.empty(0, dtype=EVENT_DTYPE)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def read_events(
    path: PathLike,
    *,
    format: str | None = None,
    sensor_size: SensorSize | None = None,
    sort: bool = False,
    allow_empty: bool = False,
    max_sensor_size: SensorSize | None = None,
) -> EventStream:
    """Read the recording at ``path`` with the reader for ``format`` (default: :func:`detect_format`).

    ``sensor_size=(width, height)`` sets or overrides the sensor size (the events must fit it); otherwise
    it comes from the file or the format (``meta['sensor_size_source']``), or is inferred as
    ``(max x + 1, max y + 1)`` (``meta['sensor_size_inferred']``). A stated or inferred size beyond
    ``max_sensor_size`` (default 4096x4096, or ``$EVENTTRANSACT_MAX_SENSOR_SIZE``) is refused.
    ``sort=True`` sorts unsorted timestamps instead of raising; ``allow_empty=True`` accepts a recording
    without events. Timestamps are kept as the file stores them. Raises :class:`FileNotFoundError` for a
    missing file and :class:`EventFormatError` for anything wrong with it.
    """
    p = resolve(path)
    before = Snapshot.of(p)
    size = check_size_arg(sensor_size)
    limit = _sensor_limit(max_sensor_size)
    fmt = _format(p, format)
    name, header = read_header(p, format=fmt.name, max_sensor_size=limit)
    stats: dict = {}
    parts = list(_chunks(p, fmt, READ_CHUNK_EVENTS, stats, True, before))
    return finish(_concat(parts), p, fmt, header, sensor_size=size, limit=limit, sort=sort,
                  allow_empty=allow_empty, meta=stats)


def _reader(name: str) -> Callable[..., EventStream]:
    fmt = REGISTRY[name]

    @functools.wraps(read_events)
    def read(path: PathLike, *, sensor_size: SensorSize | None = None, sort: bool = False,
             allow_empty: bool = False, max_sensor_size: SensorSize | None = None) -> EventStream:
        return read_events(path, format=name, sensor_size=sensor_size, sort=sort, allow_empty=allow_empty,
                           max_sensor_size=max_sensor_size)

    read.__name__ = read.__qualname__ = f"read_{name}"
    read.__doc__ = f"Read a {fmt.description} recording (see :func:`read_events`)."
    return read


#: Format name -> reader ``(path, *, sensor_size=None, sort=False, allow_empty=False, max_sensor_size=None)``.
READERS: dict[str, Callable[..., EventStream]] = {name: _reader(name) for name in REGISTRY}
