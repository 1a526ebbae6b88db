"""A recording's summary, so a user can check a file before training."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from eventtransact.events.filters import background_activity_mask
from eventtransact.events.types import EventStream


@dataclass(frozen=True)
class StreamSummary:
    """Event count, time span, sensor, rate and polarity balance of one recording."""

    source: str
    format: str
    events: int
    sensor_size: tuple[int, int]
    t_start_us: int
    t_end_us: int
    duration_s: float
    rate_ev_per_s: float
    on_fraction: float
    active_pixels: int
    active_pixel_fraction: float

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        w, h = self.sensor_size
        lines = [
            f"file          {self.source}",
            f"format        {self.format}",
            f"events        {self.events:,}",
            f"sensor        {w} x {h} (width x height)",
            f"time          {self.t_start_us:,} .. {self.t_end_us:,} us",
            f"duration      {self.duration_s:.3f} s",
            f"event rate    {self.rate_ev_per_s / 1e3:,.1f} k events/s",
            f"polarity      {100 * self.on_fraction:.1f} % ON, {100 * (1 - self.on_fraction):.1f} % OFF",
            f"active pixels {self.active_pixels:,} ({100 * self.active_pixel_fraction:.1f} % of the sensor)",
        ]
        return "\n".join(lines)


def describe(stream: EventStream) -> StreamSummary:
    """Summarise an :class:`EventStream` (an empty stream gives zeros, not an error)."""
    ev = stream.events
    n = int(ev.shape[0])
    w, h = int(stream.sensor_size[0]), int(stream.sensor_size[1])
    duration = stream.duration_us / 1e6
    if n:
        active = int(np.count_nonzero(np.bincount(ev["y"].astype(np.int64) * w + ev["x"], minlength=w * h)))
        on = float(np.count_nonzero(ev["p"])) / n
    else:
        active, on = 0, 0.0
    return StreamSummary(
        source=str(stream.source),
        format=str(stream.meta.get("format", "array")),
        events=n,
        sensor_size=(w, h),
        t_start_us=stream.t_start,
        t_end_us=stream.t_end,
        duration_s=duration,
        rate_ev_per_s=n / duration if duration > 0 else 0.0,
        on_fraction=on,
        active_pixels=active,
        active_pixel_fraction=active / float(w * h),
    )


@dataclass(frozen=True)
class FilterSummary:
    """What the background-activity filter (``data.denoise_us``) keeps of one recording."""

    filter_us: float
    kept: int
    kept_fraction: float
    rate_ev_per_s: float

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        return (f"denoised      {self.kept:,} events kept by a {self.filter_us / 1e3:g} ms background-activity filter "
                f"({100 * self.kept_fraction:.1f} %), {self.rate_ev_per_s / 1e3:,.1f} k events/s")


def describe_filter(stream: EventStream, filter_us: float) -> FilterSummary:
    """How many events of ``stream`` the background-activity filter of ``filter_us`` keeps
    (:func:`~eventtransact.events.filters.background_activity_mask`), and the rate they make."""
    n = int(stream.events.shape[0])
    kept = int(np.count_nonzero(background_activity_mask(stream.events, stream.sensor_size, filter_us))) if n else 0
    duration = stream.duration_us / 1e6
    return FilterSummary(filter_us=float(filter_us), kept=kept, kept_fraction=kept / n if n else 1.0,
                         rate_ev_per_s=kept / duration if duration > 0 else 0.0)
