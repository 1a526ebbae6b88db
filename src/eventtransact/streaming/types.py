"""The values a stream carries: event packets in, decisions out, and the summary of a run."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULT_HOP_US", "DEFAULT_MAX_WINDOW_EVENTS", "GAP_POLICIES", "LATENCY_WINDOW", "Decision", "EventPacket", "RunSummary", "default_hop_us",
           "percentile"]

GAP_POLICIES = ("error", "reset")
#: How many decision latencies are kept for the summary's percentiles (the most recent ones).
LATENCY_WINDOW = 100_000
#: The time between decisions aimed at when none is given: the multiple of the frame spacing nearest to it.
DEFAULT_HOP_US = 100_000.0
#: Most events the recogniser keeps in one frame window (16 Mi, 256 MiB): a denser burst is cut to this many
#: and the rest counted in ``RunSummary.events_dropped``, so memory stays bounded whatever the source sends.
DEFAULT_MAX_WINDOW_EVENTS = 1 << 24


def default_hop_us(spacing_us: float, target_us: float = DEFAULT_HOP_US) -> float:
    """The multiple of ``spacing_us`` nearest to ``target_us`` (at least one spacing): the default hop."""
    return max(1, round(target_us / spacing_us)) * float(spacing_us)




class EventPacket(NamedTuple):
    """Events delivered together (sorted by ``t``). ``t_end_us``: the source declares that every event
    with ``t < t_end_us`` has now arrived (None: only up to the packet's last event)."""

    events: np.ndarray
    t_end_us: float | None = None


@dataclass(frozen=True)
class Decision:
    """One prediction of the streaming recogniser.

    ``t_us``: decision time on the stream clock (end of the clip's last window). ``probs``: class
    probabilities, averaged over the last ``smooth`` decisions of the segment (``raw_probs``: this clip's
    own); ``label``/``index``: their argmax. ``latency_ms``: processing time of this decision (binning of
    the new frames, spatial encoder on them, temporal encoder, head). ``new_frames``: frames embedded for
    it (``n`` without the cache). ``events``: events in the windows of the clip's frames (one in two
    overlapping windows counts twice); ``counted``: those the frames counted where ``frames.max_events`` caps
    each frame (``None`` without a cap, when every event counts). ``segment``: 0, then +1 at each reset.
    ``wall_time``: when it was made (Unix seconds). ``skipped``: decisions left out just before this one to
    catch up with a live stream (:meth:`StreamingRecognizer.feed_latest`). ``classes``: the class names, in the order of ``probs``.
    """

    t_us: float
    label: str
    index: int
    probs: tuple[float, ...]
    raw_probs: tuple[float, ...]
    latency_ms: float
    new_frames: int
    events: int
    segment: int
    wall_time: float = 0.0
    skipped: int = 0
    classes: tuple[str, ...] = ()
    counted: int | None = None  # of ``events``, those counted where ``frames.max_events`` caps the frames

    @property
    def confidence(self) -> float:
        return float(self.probs[self.index])

    def as_dict(self, digits: int = 6, *, min_confidence: float = 0.0, lag_ms: float | None = None) -> dict:
        """A JSON-ready dict: ``probs`` (and ``raw_probs``, only where they differ) by class name, rounded to
        ``digits``; ``label`` is ``"none"`` when the confidence is below ``min_confidence``."""
        names = self.classes if len(self.classes) == len(self.probs) else tuple(map(str, range(len(self.probs))))
        confident = self.confidence >= min_confidence
        d = {
            "t_us": int(self.t_us) if float(self.t_us).is_integer() else self.t_us,
            "wall_time": round(self.wall_time, 6),
            "lag_ms": None if lag_ms is None else round(lag_ms, 3),
            "label": self.label if confident else "none",
            "index": self.index if confident else None,
            "confidence": round(self.confidence, digits),
            "probs": {c: round(p, digits) for c, p in zip(names, self.probs, strict=True)},
            "latency_ms": round(self.latency_ms, 3),
            "new_frames": self.new_frames,
            "events": self.events,
            "segment": self.segment,
            "skipped": self.skipped,
        }
        if self.counted is not None:
            d["counted"] = self.counted
        if self.raw_probs != self.probs:
            d["raw_probs"] = {c: round(p, digits) for c, p in zip(names, self.raw_probs, strict=True)}
        return d


@dataclass(frozen=True)
class RunSummary:
    """Throughput of a stream so far. ``real_time_factor`` = stream time / processing time (> 1: faster
    than real time); ``processing_s`` is the time spent inside :meth:`StreamingRecognizer.feed` (reading
    the source and pacing excluded), ``model_s`` the part of it inside the backend's calls (the spatial encoder,
    the temporal part and head; the rest is packet checks, binning and bookkeeping). Latency percentiles are over
    the last ``LATENCY_WINDOW`` decisions."""

    decisions: int
    events: int
    segments: int
    stream_s: float
    processing_s: float
    decisions_per_s: float
    latency_median_ms: float
    latency_p95_ms: float
    latency_max_ms: float
    real_time_factor: float
    frames_embedded: int
    cache_embeddings: bool
    hop_ms: float
    skipped: int = 0
    backend: str = "torch"
    events_filtered: int = 0  # removed by the background-activity filter of training (denoise_us)
    model_s: float = 0.0
    events_dropped: int = 0  # beyond max_window_events in one frame window: not kept (memory bound)
    max_window_events: int | None = None

    def as_dict(self) -> dict:
        """A JSON-ready dict (a value that is not a number, e.g. the latency of no decision, is None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}

    def __str__(self) -> str:
        skipped = f", {self.skipped} skipped to keep up" if self.skipped else ""
        if self.events_filtered:
            skipped += f", {self.events_filtered:,} events removed by the background-activity filter"
        if self.events_dropped:
            skipped += (f", {self.events_dropped:,} events dropped: more than max_window_events="
                        f"{self.max_window_events:,} in one frame window")
        if not self.decisions:
            return (f"no decision over {self.stream_s:.2f} s of stream ({self.events:,} events, "
                    f"{self.segments} segment(s)){skipped}")
        return (
            f"{self.decisions} decisions{skipped} over {self.stream_s:.2f} s of stream ({self.events:,} events, "
            f"{self.segments} segment(s)) in {self.processing_s:.2f} s ({self.model_s:.2f} s of it in the model): "
            f"{self.decisions_per_s:.1f} decisions/s, "
            f"latency median {self.latency_median_ms:.1f} ms, p95 {self.latency_p95_ms:.1f} ms, "
            f"real-time factor {self.real_time_factor:.2f} (cache {'on' if self.cache_embeddings else 'off'}, "
            f"hop {self.hop_ms:g} ms, backend {self.backend})"
        )


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile of ``values`` (NaN when there are none)."""
    if not values:
        return float("nan")
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))
