"""Checks of an incoming packet: its layout, and one compiled pass for coordinates, polarity and time order."""

from __future__ import annotations

import numba
import numpy as np

from eventtransact.events.types import EVENT_DTYPE, EventFormatError, make_events

__all__ = ["as_events", "cap_window", "scan_packet"]


def as_events(events: np.ndarray) -> np.ndarray:
    if not isinstance(events, np.ndarray) or events.dtype.names is None:
        raise EventFormatError(f"expected a structured event array (x, y, t, p), got {type(events).__name__}")
    missing = {"x", "y", "t", "p"} - set(events.dtype.names)
    if missing:
        raise EventFormatError(f"event packet lacks field(s) {sorted(missing)}; has {events.dtype.names}")
    if events.ndim != 1:
        raise EventFormatError(f"event packet must be one-dimensional, has shape {events.shape}")
    if events.dtype != EVENT_DTYPE:
        events = make_events(events["x"], events["y"], events["t"], events["p"])
    return events


@numba.njit(cache=True, nogil=True)
def scan_packet(x, y, t, p, width, height, prev_t, floor, max_gap):  # pragma: no cover - compiled
    """One pass over a packet: the first event with x (then y) outside ``width`` x ``height`` and with a polarity
    other than 0/1 (-1: none), and the events where it breaks, with whether each is backward: earlier than the
    previous event (the first: than ``floor``) rather than more than ``max_gap`` after it (``max_gap < 0``: no
    limit; ``prev_t`` NaN: no previous event)."""
    n = t.shape[0]
    bad_x, bad_y, bad_p = -1, -1, -1
    breaks = np.empty(n, dtype=np.int64)
    backward = np.empty(n, dtype=np.bool_)
    nb = 0
    for i in range(n):
        if bad_x < 0 and (x[i] < 0 or x[i] >= width):
            bad_x = i
        if bad_y < 0 and (y[i] < 0 or y[i] >= height):
            bad_y = i
        if bad_p < 0 and p[i] != 0 and p[i] != 1:
            bad_p = i
        ti = np.float64(t[i])
        back = ti < floor
        if back or (max_gap >= 0.0 and ti - prev_t > max_gap):
            breaks[nb] = i
            backward[nb] = back
            nb += 1
        prev_t = ti
        floor = ti
    return bad_x, bad_y, bad_p, breaks[:nb], backward[:nb]


@numba.njit(cache=True, nogil=True)
def cap_window(old_t, new_t, span, cap):  # pragma: no cover - compiled
    """Which events of ``new_t`` (sorted, after the kept events ``old_t``, sorted) to keep so that no interval
    ``[t - span, t]`` holds more than ``cap`` kept events: an event is kept while fewer than ``cap`` kept
    ones lie within ``span`` before it, so every frame window of length ``span`` holds at most ``cap``."""
    n_old = old_t.shape[0]
    n = new_t.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    kept = np.empty(n, dtype=np.int64)
    lo_old = 0
    lo_new = 0
    m = 0
    for i in range(n):
        a = np.float64(new_t[i]) - span
        while lo_old < n_old and np.float64(old_t[lo_old]) < a:
            lo_old += 1
        while lo_new < m and np.float64(kept[lo_new]) < a:
            lo_new += 1
        if (n_old - lo_old) + (m - lo_new) < cap:
            keep[i] = True
            kept[m] = new_t[i]
            m += 1
        else:
            keep[i] = False
    return keep
