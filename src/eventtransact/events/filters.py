"""Event filters: the background-activity (nearest-neighbour) filter that DVS pipelines run first.

A DVS emits background-activity noise: isolated events with no event of the scene around them. The
filter keeps an event when one of its 8 neighbouring pixels fired within the last ``filter_us``
microseconds (Delbruck's background-activity filter as in jAER; tonic's ``Denoise`` is a variant that looks at
4 neighbours with a strict ``<`` and lets every event of the first ``filter_time`` through). It is
causal, so a live stream can run it packet by packet with :class:`BackgroundActivityFilter`, keeping
the last timestamp of every pixel between packets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

_NEVER = np.iinfo(np.int64).min // 2


@numba.njit(cache=True, nogil=True)
def _keep(x, y, t, last, filter_us):  # pragma: no cover - compiled
    n = x.shape[0]
    height, width = last.shape[0] - 2, last.shape[1] - 2
    keep = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        xi = np.int64(x[i]) + 1
        yi = np.int64(y[i]) + 1
        if xi < 1 or yi < 1 or xi > width or yi > height:
            continue  # outside the sensor: validated by the caller
        ti = np.int64(t[i])
        lo = ti - filter_us
        ok = False
        for dy in range(-1, 2):
            row = last[yi + dy]
            for dx in range(-1, 2):
                if (dx != 0 or dy != 0) and row[xi + dx] >= lo:
                    ok = True
        keep[i] = ok
        last[yi, xi] = ti
    return keep


def check_filter_us(filter_us: float, name: str = "filter_us") -> int:
    """``filter_us`` as whole microseconds; a bool, a non-finite value or one below 1 us is a ValueError."""
    if isinstance(filter_us, bool) or not isinstance(filter_us, (int, float, np.integer, np.floating)) \
            or not (np.isfinite(filter_us) and round(filter_us) >= 1):
        raise ValueError(f"{name} must be a number of microseconds >= 1, got {filter_us!r}")
    return int(round(filter_us))


def _fresh_state(sensor_size: tuple[int, int]) -> np.ndarray:
    width, height = int(sensor_size[0]), int(sensor_size[1])
    if width < 1 or height < 1:
        raise ValueError(f"sensor_size must be (width, height) >= 1, got {sensor_size}")
    return np.full((height + 2, width + 2), _NEVER, dtype=np.int64)


def _check_inside(events: np.ndarray, sensor_size: tuple[int, int]) -> None:
    if events.shape[0] == 0:
        return
    width, height = sensor_size
    x, y = events["x"], events["y"]
    bad = (x < 0) | (x >= width) | (y < 0) | (y >= height)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"background-activity filter: event {i} at (x={int(x[i])}, y={int(y[i])}) lies outside the "
            f"{width}x{height} sensor ({int(bad.sum())} events outside)"
        )


def background_activity_mask(events: np.ndarray, sensor_size: tuple[int, int], filter_us: float) -> np.ndarray:
    """A boolean mask of the events that a neighbour supports: one of the 8 pixels around an event fired
    in the ``filter_us`` microseconds before it (``events`` sorted by time, inside ``sensor_size`` =
    (width, height))."""
    dt = check_filter_us(filter_us)
    _check_inside(events, sensor_size)
    return _keep(events["x"], events["y"], events["t"], _fresh_state(sensor_size), dt)


def background_activity_filter(events: np.ndarray, sensor_size: tuple[int, int], filter_us: float) -> np.ndarray:
    """The events that a neighbour supports (see :func:`background_activity_mask`)."""
    return events[background_activity_mask(events, sensor_size, filter_us)]


@dataclass(eq=False)
class BackgroundActivityFilter:
    """The background-activity filter of a live stream: call it on each packet in time order; the last
    timestamp of every pixel is carried from packet to packet, so the packets' union is filtered exactly
    as the whole recording would be. ``kept`` and ``seen`` count events."""

    sensor_size: tuple[int, int]
    filter_us: float = 10_000.0
    kept: int = field(init=False, default=0)
    seen: int = field(init=False, default=0)
    _last: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.sensor_size = (int(self.sensor_size[0]), int(self.sensor_size[1]))
        self._dt = check_filter_us(self.filter_us)
        self._last = _fresh_state(self.sensor_size)

    def reset(self) -> None:
        self._last = _fresh_state(self.sensor_size)
        self.kept = self.seen = 0

    def __call__(self, events: np.ndarray) -> np.ndarray:
        _check_inside(events, self.sensor_size)
        keep = _keep(events["x"], events["y"], events["t"], self._last, self._dt)
        self.seen += int(events.shape[0])
        self.kept += int(keep.sum())
        return events[keep]


@dataclass(frozen=True)
class Denoise:
    """The background-activity filter of whole recordings as an event transform (``events -> events``); the
    data modules' ``denoise_us`` option makes one."""

    sensor_size: tuple[int, int]
    filter_us: float = 10_000.0

    def __post_init__(self) -> None:
        _fresh_state(self.sensor_size)  # validates the size
        check_filter_us(self.filter_us)

    def __call__(self, events: np.ndarray) -> np.ndarray:
        return background_activity_filter(events, tuple(self.sensor_size), self.filter_us)


@dataclass(frozen=True)
class Chain:
    """Event transforms applied in order (``None`` entries skipped); picklable for DataLoader workers."""

    first: Callable[[np.ndarray], np.ndarray] | None
    then: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        for fn in (self.first, self.then):
            if fn is not None and not callable(fn):
                raise TypeError(f"Chain takes event transforms (callables) or None, got {fn!r}")

    def __call__(self, events: np.ndarray) -> np.ndarray:
        for fn in (self.first, self.then):
            if fn is not None:
                events = fn(events)
        return events
