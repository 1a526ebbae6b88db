"""The one event representation: a structured NumPy array plus the sensor it came from."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Structured event dtype. Field names match tonic's (``x``, ``y``, ``t``, ``p``) so tonic's
#: transforms apply. ``t`` is in microseconds; ``p`` is 0 for OFF and 1 for ON.
EVENT_DTYPE = np.dtype([("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i1")])


#: Timestamps must lie below 2**53 us (285 years): the streaming clock is float64, which holds every integer
#: microsecond only up to there. Readers and the streaming recogniser refuse later times alike.
MAX_TIME_US = 1 << 53


class EventFormatError(ValueError):
    """A recording or event array is unreadable or invalid. The message names the source and the fault."""


class EventResourceError(MemoryError):
    """Reading a recording ran out of a resource of this process or machine (memory): not a fault of the
    file. The message names the file, what was being done and what to change."""


def empty_events(n: int = 0) -> np.ndarray:
    """An uninitialised (or empty) event array of ``n`` events."""
    return np.empty(n, dtype=EVENT_DTYPE)


def make_events(x, y, t, p) -> np.ndarray:
    """Build an event array from four equal-length sequences (no validation; see :func:`validate_events`)."""
    x = np.asarray(x)
    n = x.shape[0]
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["x"] = x
    ev["y"] = y
    ev["t"] = t
    ev["p"] = p
    return ev


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def validate_events(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    source: str | Path = "<array>",
    *,
    sort: bool = False,
    allow_empty: bool = True,
) -> np.ndarray:
    """Check an event array against ``sensor_size`` = (width, height); return it (sorted if ``sort``).

    Raises :class:`EventFormatError` naming ``source`` and the first offending event for: a wrong dtype,
    an empty stream (unless ``allow_empty``), coordinates outside the sensor, polarity other than 0/1,
    negative timestamps, and unsorted timestamps (unless ``sort=True``, which sorts stably).
    """
    if not isinstance(events, np.ndarray) or events.dtype.names is None:
        raise EventFormatError(f"{source}: expected a structured event array, got {type(events).__name__}")
    missing = {"x", "y", "t", "p"} - set(events.dtype.names)
    if missing:
        raise EventFormatError(f"{source}: event array lacks field(s) {sorted(missing)}; has {events.dtype.names}")
    if events.dtype != EVENT_DTYPE:
        events = make_events(events["x"], events["y"], events["t"], events["p"])
    width, height = int(sensor_size[0]), int(sensor_size[1])
    if width <= 0 or height <= 0:
        raise EventFormatError(f"{source}: sensor size must be positive (width, height), got {sensor_size}")
    n = events.shape[0]
    if n == 0:
        if not allow_empty:
            raise EventFormatError(f"{source}: the recording holds no events")
        return events
    for name, limit in (("x", width), ("y", height)):
        v = events[name]
        bad = (v < 0) | (v >= limit)
        if bad.any():
            i = _first_bad(bad)
            raise EventFormatError(
                f"{source}: event {i} has {name}={int(v[i])}, outside the sensor "
                f"(0 <= {name} < {limit}, sensor {width}x{height}); {int(bad.sum())} event(s) out of range"
            )
    p = events["p"]
    bad = (p != 0) & (p != 1)
    if bad.any():
        i = _first_bad(bad)
        raise EventFormatError(f"{source}: event {i} has polarity p={int(p[i])}, expected 0 (OFF) or 1 (ON)")
    t = events["t"]
    if t[0] < 0 or (n > 1 and t.min() < 0):
        i = _first_bad(t < 0)
        raise EventFormatError(f"{source}: event {i} has a negative timestamp t={int(t[i])} us")
    if n > 1:
        back = t[1:] < t[:-1]
        if back.any():
            if not sort:
                i = _first_bad(back) + 1
                raise EventFormatError(
                    f"{source}: timestamps are not sorted: event {i} has t={int(t[i])} us after "
                    f"t={int(t[i - 1])} us ({int(back.sum())} backward step(s)); pass sort=True to sort them"
                )
            events = events[np.argsort(t, kind="stable")]
    return events


@dataclass(frozen=True)
class EventStream:
    """A validated recording: ``events`` (structured, sorted by ``t``) and ``sensor_size`` = (width, height)."""

    events: np.ndarray
    sensor_size: tuple[int, int]
    source: str = "<array>"
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        """Events of another layout (tonic's: any field order, integer widths, a bool ``p``) are converted
        once, here, to :data:`EVENT_DTYPE`."""
        ev = self.events
        if isinstance(ev, np.ndarray) and ev.dtype.names is not None and ev.dtype != EVENT_DTYPE:
            missing = {"x", "y", "t", "p"} - set(ev.dtype.names)
            if missing:
                raise EventFormatError(f"{self.source}: event array lacks field(s) {sorted(missing)}; has {ev.dtype.names}")
            object.__setattr__(self, "events", make_events(ev["x"], ev["y"], ev["t"], ev["p"]))

    def __len__(self) -> int:
        return int(self.events.shape[0])

    @property
    def width(self) -> int:
        return int(self.sensor_size[0])

    @property
    def height(self) -> int:
        return int(self.sensor_size[1])

    @property
    def t_start(self) -> int:
        return int(self.events["t"][0]) if len(self) else 0

    @property
    def t_end(self) -> int:
        """One microsecond past the last event (so ``[t_start, t_end)`` covers every event)."""
        return int(self.events["t"][-1]) + 1 if len(self) else 0

    @property
    def duration_us(self) -> int:
        return self.t_end - self.t_start if len(self) else 0
