"""Sources for the recogniser: a recording read in chunks by its own decoder, cut into time packets as a
camera driver delivers them, optionally paced at real speed."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from eventtransact.events.io import REGISTRY, iter_chunks, read_header
from eventtransact.events.types import EVENT_DTYPE
from eventtransact.streaming.checks import as_events
from eventtransact.streaming.types import EventPacket

__all__ = ["CHUNKED_FORMATS", "DEFAULT_CHUNK_EVENTS", "Pacer", "RecordingSource", "iter_packets", "open_recording", "paced"]

DEFAULT_CHUNK_EVENTS = 1 << 20
#: Every readable format streams: the source only paces and packets what the reader's decoder yields.
CHUNKED_FORMATS = tuple(REGISTRY)


@dataclass(frozen=True)
class RecordingSource:
    """A recording to replay: its format, the sensor size its header states (None: it states none) and
    how many events are read at a time. Its :meth:`chunks` are those of
    :func:`~eventtransact.events.io.iter_chunks`, the decoder :func:`~eventtransact.events.read_events`
    uses, so a recording streams in bounded memory exactly as it reads."""

    path: str
    format: str
    sensor_size: tuple[int, int] | None
    chunked: bool = True
    chunk_events: int = DEFAULT_CHUNK_EVENTS

    def chunks(self) -> Iterator[np.ndarray]:
        """The recording's events in file order, about ``chunk_events`` at a time (an empty recording, or
        any fault in the file, raises :class:`~eventtransact.events.EventFormatError`)."""
        return iter_chunks(self.path, format=self.format, chunk_events=self.chunk_events, allow_empty=False)


def open_recording(
    path: str | os.PathLike,
    *,
    format: str | None = None,
    sensor_size: tuple[int, int] | None = None,
    chunk_events: int = DEFAULT_CHUNK_EVENTS,
    max_sensor_size: tuple[int, int] | None = None,
) -> RecordingSource:
    """Open a recording for replay in chunks of ``chunk_events``: its header is read and checked now (an
    oversized sensor is refused as :func:`~eventtransact.events.read_events` refuses it), its events as
    they are consumed. ``sensor_size`` overrides the size the file or format states."""
    if isinstance(chunk_events, bool) or not isinstance(chunk_events, (int, np.integer)) or chunk_events < 1:
        raise ValueError(f"chunk_events must be a positive number of events, got {chunk_events!r}")
    fmt, header = read_header(path, format=format, max_sensor_size=max_sensor_size)
    size = header.sensor_size if sensor_size is None else (int(sensor_size[0]), int(sensor_size[1]))
    return RecordingSource(os.fspath(path), fmt, size, True, int(chunk_events))


def iter_packets(
    chunks: Iterable[np.ndarray], packet_us: float = 10_000.0, *, max_fill_us: float = 1_000_000.0,
    max_packet_events: int = DEFAULT_CHUNK_EVENTS,
) -> Iterator[EventPacket]:
    """Cut a stream of event chunks into packets of the time grid ``[j * packet_us, (j + 1) * packet_us)``,
    each declaring its end (``t_end_us``), as a camera driver delivers them.

    Silences up to ``max_fill_us`` are filled with empty packets (the clock keeps moving); a longer one is
    not, so the recogniser sees it as a gap. Unsorted data is passed on as it is, in one packet without a
    declared end, for the recogniser to reject or reset on. A packet still open with ``max_packet_events``
    events (a burst within one ``packet_us``) is passed on as it stands, without a declared end, so that
    memory stays bounded (nothing is dropped: the recogniser bounds each frame window itself).
    """
    if not (math.isfinite(packet_us) and packet_us > 0):
        raise ValueError(f"packet_us must be a positive number of microseconds, got {packet_us!r}")
    pending = np.empty(0, dtype=EVENT_DTYPE)
    last_j: int | None = None
    for chunk in chunks:
        chunk = as_events(chunk)
        if chunk.shape[0] == 0:
            continue
        ev = chunk if pending.shape[0] == 0 else np.concatenate([pending, chunk])
        t = ev["t"]
        if t.shape[0] > 1 and bool(np.any(t[1:] < t[:-1])):
            yield EventPacket(ev, None)
            pending, last_j = np.empty(0, dtype=EVENT_DTYPE), None
            continue
        j = np.floor_divide(t, packet_us).astype(np.int64)
        done = j < j[-1]  # packets before the last event's are complete
        n_done = int(np.count_nonzero(done))
        if n_done:
            last_j = yield from _emit(ev[:n_done], j[:n_done], packet_us, max_fill_us, last_j)
        pending = ev[n_done:].copy()
        if pending.shape[0] >= max_packet_events:  # a burst in one packet: pass it on before it grows
            yield EventPacket(pending, None)
            last_j = int(j[-1])
            pending = np.empty(0, dtype=EVENT_DTYPE)
    if pending.shape[0]:  # the last packet ends with the recording: one microsecond past its last event
        j = np.floor_divide(pending["t"], packet_us).astype(np.int64)
        yield from _emit(pending, j, packet_us, max_fill_us, last_j, final_end=float(pending["t"][-1]) + 1)


def _emit(
    ev: np.ndarray, j: np.ndarray, packet_us: float, max_fill_us: float, last_j: int | None,
    final_end: float | None = None,
) -> Iterator[EventPacket]:
    """Packets of sorted events ``ev`` with packet indices ``j``; returns the last packet index."""
    starts = np.flatnonzero(np.r_[True, j[1:] != j[:-1]])
    stops = np.r_[starts[1:], j.shape[0]]
    for a, b in zip(starts, stops, strict=True):
        jj = int(j[a])
        if last_j is not None and jj - last_j - 1 > 0 and (jj - last_j - 1) * packet_us <= max_fill_us:
            for e in range(last_j + 1, jj):
                yield EventPacket(ev[:0], (e + 1) * packet_us)
        end = (jj + 1) * packet_us if final_end is None or b < j.shape[0] else final_end
        yield EventPacket(ev[a:b], end)
        last_j = jj
    return last_j


def paced(
    packets: Iterable[EventPacket], speed: float = 1.0, *, clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> Iterator[EventPacket]:
    """Yield packets no faster than real time times ``speed``: a packet is released once the wall clock has
    advanced as far as its end (``t_end_us``, else its last event) since the first packet."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive factor, got {speed!r}")
    wall0 = t0 = None
    for packet in packets:
        ref = packet.t_end_us
        if ref is None and packet.events.shape[0]:
            ref = float(packet.events["t"][-1])
        if ref is not None:
            if t0 is None:
                wall0, t0 = clock(), ref
            wait = wall0 + (ref - t0) / 1e6 / speed - clock()
            if wait > 0:
                sleep(wait)
        yield packet


class Pacer:
    """Real-time replay that never queues: packets are released when the wall clock reaches them (times
    ``speed``), and those that came due while the caller was busy are released together, for
    :meth:`StreamingRecognizer.feed_latest` to decide on the newest only (drop to newest). ``lag_ms`` says
    how far the wall clock is past the moment a stream time was due."""

    def __init__(self, speed: float = 1.0, *, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a positive factor, got {speed!r}")
        self.speed, self.clock, self.sleep = float(speed), clock, sleep
        self._wall0: float | None = None
        self._t0: float | None = None

    def due(self, t_us: float) -> float:
        """The wall-clock time at which stream time ``t_us`` is due (the first packet's is its arrival)."""
        if self._wall0 is None:
            self._wall0, self._t0 = self.clock(), float(t_us)
        return self._wall0 + (float(t_us) - self._t0) / 1e6 / self.speed

    def lag_ms(self, t_us: float) -> float | None:
        """How long after stream time ``t_us`` was due the wall clock is now (None before the first packet)."""
        return None if self._wall0 is None else (self.clock() - self.due(t_us)) * 1e3

    def batches(self, packets: Iterable[EventPacket]) -> Iterator[list[EventPacket]]:
        """Lists of packets: each packet once it is due; every packet already due is added to the list."""
        batch: list[EventPacket] = []
        for packet in packets:
            ref = packet.t_end_us
            if ref is None and packet.events.shape[0]:
                ref = float(packet.events["t"][-1])
            if ref is not None:
                due = self.due(ref)
                if batch and due > self.clock():
                    yield batch
                    batch = []
                wait = due - self.clock()
                if wait > 0:
                    self.sleep(wait)
            batch.append(packet)
        if batch:
            yield batch
