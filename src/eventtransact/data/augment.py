"""Event-specific augmentations as pure functions: event drop (random, by time span, by area), added
background-activity noise, the spatial warp, and the mix of two recordings' events.

Each takes the events and an explicit ``numpy.random.Generator`` and returns a new array; none
touches global random state.
"""

from __future__ import annotations

import numpy as np

from eventtransact.events.binning import window_edges


def drop_random(events: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Drop each event independently with probability ``fraction``."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"drop fraction must be in [0, 1], got {fraction}")
    if fraction == 0.0 or events.shape[0] == 0:
        return events
    return events[rng.random(events.shape[0]) >= fraction]


def drop_time_span(
    events: np.ndarray, fraction: float, rng: np.random.Generator, t_range: tuple[float, float] | None = None
) -> np.ndarray:
    """Drop every event inside one random interval covering ``fraction`` of ``t_range``."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"time-drop fraction must be in [0, 1], got {fraction}")
    if fraction == 0.0 or events.shape[0] == 0:
        return events
    t = events["t"]
    t0, t1 = (float(t[0]), float(t[-1]) + 1.0) if t_range is None else t_range
    length = (t1 - t0) * fraction
    start = rng.uniform(t0, max(t0, t1 - length))
    lo, hi = np.searchsorted(t, [np.ceil(start), np.ceil(start + length)])
    return np.concatenate([events[:lo], events[hi:]])


def drop_area(
    events: np.ndarray, fraction: float, sensor_size: tuple[int, int], rng: np.random.Generator
) -> np.ndarray:
    """Drop every event inside one random box covering ``fraction`` of the sensor's area."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"area-drop fraction must be in [0, 1], got {fraction}")
    if fraction == 0.0 or events.shape[0] == 0:
        return events
    width, height = sensor_size
    side = np.sqrt(fraction)
    bw, bh = max(1, int(round(width * side))), max(1, int(round(height * side)))
    x0 = int(rng.integers(0, width - bw + 1))
    y0 = int(rng.integers(0, height - bh + 1))
    x, y = events["x"], events["y"]
    inside = (x >= x0) & (x < x0 + bw) & (y >= y0) & (y < y0 + bh)
    return events[~inside]


def add_noise(
    events: np.ndarray, rate_hz: float, sensor_size: tuple[int, int], t_range: tuple[float, float],
    rng: np.random.Generator,
) -> np.ndarray:
    """Add background-activity noise: ``rate_hz`` events per pixel per second on average, each at a
    uniform pixel, time in ``t_range`` = [t0, t1) microseconds and polarity; the result stays sorted by
    time (a recording's noise level then says nothing about its class)."""
    if not rate_hz >= 0.0:
        raise ValueError(f"noise rate must be >= 0 events per pixel per second, got {rate_hz}")
    width, height = sensor_size
    t0, t1 = float(t_range[0]), float(t_range[1])
    n = int(rng.poisson(rate_hz * width * height * max(0.0, t1 - t0) * 1e-6)) if rate_hz > 0 else 0
    if n == 0:
        return events
    noise = np.empty(n, dtype=events.dtype)
    noise["x"] = rng.integers(0, width, n)
    noise["y"] = rng.integers(0, height, n)
    noise["t"] = np.sort(rng.integers(int(np.ceil(t0)), max(int(np.ceil(t0)) + 1, int(np.ceil(t1))), n))
    noise["p"] = rng.integers(0, 2, n)
    merged = np.concatenate([events, noise])
    return merged[np.argsort(merged["t"], kind="stable")]


def flip_polarity(events: np.ndarray) -> np.ndarray:
    """A copy with ON and OFF swapped (polarities 0 and 1)."""
    out = events.copy()
    out["p"] = 1 - out["p"]
    return out


def warp_events(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    box: tuple[int, int, int, int],
    angle_deg: float = 0.0,
    flip: bool = False,
) -> tuple[np.ndarray, int]:
    """Map the sensor box ``(x0, y0, w, h)`` onto the whole sensor (a crop, zoom and shift), rotate by
    ``angle_deg`` about the sensor's centre and optionally mirror left-right, on the event coordinates
    themselves (pixel centres, rounded). Returns the new events and how many fell outside the sensor
    (left out). Frames binned from them stay exact counts: no interpolation, unlike resizing frames."""
    if events.shape[0] == 0:
        return events, 0
    xi, yi, keep = _warped(events, sensor_size, box, angle_deg, flip)
    out = events[keep].copy()
    out["x"] = xi[keep]
    out["y"] = yi[keep]
    return out, int(events.shape[0] - out.shape[0])


def _warped(events: np.ndarray, sensor_size: tuple[int, int], box: tuple[int, int, int, int], angle_deg: float,
            flip: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The new pixel of every event under :func:`warp_events`, and whether it lands on the sensor."""
    width, height = sensor_size
    x0, y0, w, h = box
    u = (events["x"].astype(np.float32) + 0.5 - x0) * (width / w)  # box -> sensor
    v = (events["y"].astype(np.float32) + 0.5 - y0) * (height / h)
    if angle_deg:
        a = np.deg2rad(angle_deg)
        cx, cy = width / 2.0, height / 2.0
        du, dv = u - cx, v - cy
        u, v = cx + np.cos(a) * du - np.sin(a) * dv, cy + np.sin(a) * du + np.cos(a) * dv
    xi = np.floor(u).astype(np.int64)
    yi = np.floor(v).astype(np.int64)
    if flip:
        xi = width - 1 - xi
    return xi, yi, (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)


def in_box(events: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Whether each event lies in ``box`` = (x0, y0, w, h)."""
    x0, y0, w, h = box
    x, y = events["x"], events["y"]
    return (x >= x0) & (x < x0 + w) & (y >= y0) & (y < y0 + h)


def mix_events(events: np.ndarray, other: np.ndarray, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``events`` outside ``box`` and ``other``'s inside it (both sorted by time), merged in time order (equal
    timestamps keep ``events``' first); returns the events and a mask of those that came from ``other``."""
    mine, theirs = events[~in_box(events, box)], other[in_box(other, box)]
    at = np.searchsorted(mine["t"], theirs["t"], side="right") + np.arange(theirs.shape[0])
    from_other = np.zeros(mine.shape[0] + theirs.shape[0], dtype=bool)
    from_other[at] = True
    merged = np.empty(from_other.shape[0], dtype=events.dtype)
    merged[at], merged[~from_other] = theirs, mine
    return merged, from_other


def source_share(events: np.ndarray, from_other: np.ndarray, centers: np.ndarray, rho: float,
                 spatial: dict | None = None, domain: str = "frames", sensor_size: tuple[int, int] = (0, 0)) -> float:
    """The share of a clip's frame counts that come from the other recording (``from_other``): each event counted
    as often as the windows ``[c - rho/2, c + rho/2)`` around ``centers`` hold it, and only where the spatial
    augmentation keeps it (inside its crop box for ``domain: frames``, on the sensor after the warp for
    ``events``); before event drop and added noise. 0 when the clip counts no event."""
    lo, hi = window_edges(centers, rho)  # sorted: the centres increase and the windows are equal
    t = events["t"]
    times = np.searchsorted(lo, t, side="right") - np.searchsorted(hi, t, side="right")
    if spatial is not None:
        if domain == "events":
            keep = _warped(events, sensor_size, spatial["box"], spatial.get("angle", 0.0), spatial["flip"])[2]
        else:
            keep = in_box(events, spatial["box"])
        times = times * keep
    total = int(times.sum())
    return float(times[from_other].sum() / total) if total else 0.0

