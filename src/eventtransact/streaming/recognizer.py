"""Online recognition on an event stream: a bounded event buffer, clips on a fixed frame grid, cached
frame embeddings.

Time is the stream's clock in microseconds. Frame ``k`` is the window ``[k * s - rho, k * s)`` (``s`` =
``FrameSpec.spacing_us``, ``rho`` = ``FrameSpec.rho_us``), i.e. centred at ``k * s - rho / 2``: frames lie
on one fixed grid in absolute stream time. Every ``hop_us`` (a multiple of ``s``) a decision is made at
``T = K * s`` on the clip of the last ``n`` frames ``K - n + 1 .. K``, binned with
:func:`~eventtransact.data.transforms.bin_frames` and turned into model input by
:func:`~eventtransact.data.transforms.frames_to_input`, exactly as training clips are. Consecutive clips
share ``n - hop / s`` frames, and the VTN's spatial encoder sees each frame on its own (unless it mixes
neighbouring frames: ``SpatialEncoder.frames_independent`` False, e.g. a temporal shift; such a model, like a
3D CNN, recomputes each clip with ``cache_embeddings=False``), so each frame's embedding is computed once (cached by its grid index ``k``, i.e. its centre time) and a decision costs the
new frames plus the temporal encoder and head.

A decision at ``T`` is made once every event with ``t < T`` has arrived: events arrive sorted, so that is
once an event with ``t >= T`` was seen, or a packet declared ``t_end_us >= T``. A segment's first decision
waits for a full clip: the first ``T`` on the hop grid whose first window starts at or after the segment's
first event (no clip reaches before the stream began).

Memory is bounded: the event buffer (first in, first out; compacted in place, grown and shrunk by halves)
keeps only the events that a frame not yet embedded still needs, so it holds at most the events of one hop
plus one window plus one packet (of one clip plus one packet with ``cache_embeddings=False``); the cache
holds at most ``n`` embeddings and the summary the last ``LATENCY_WINDOW`` latencies.

Order and gaps (``on_gap``): an event earlier than the one before it (or than a declared ``t_end_us``), or
more than ``max_gap_us`` after it, is a fault of the source. ``on_gap="error"`` (default) rejects the
whole packet with an :class:`~eventtransact.events.EventFormatError` naming the timestamps, before any of
it is used (the recogniser is left as before the packet). ``on_gap="reset"`` starts a new *segment* at
that event: buffer, cache and smoothing history are cleared, decisions stop and restart after a full clip
of the new segment (``Decision.segment`` counts segments). No clip ever mixes events from both sides.

Sources: :meth:`StreamingRecognizer.feed` takes one packet (what a camera driver delivers);
:func:`open_recording` reads a recording of any format in chunks with the decoder of
:func:`~eventtransact.events.read_events` (no decoding here), :func:`iter_packets` cuts chunks into time
packets, and :func:`paced` replays them at real speed.
"""

from __future__ import annotations

import math
import numbers
import os
import statistics
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numba
import numpy as np
import torch

from eventtransact.checkpoint import TrainedModel, load_trained
from eventtransact.data.transforms import bin_frames, frames_to_input, window_counts
from eventtransact.events.binning import window_start
from eventtransact.events.filters import BackgroundActivityFilter
from eventtransact.events.io import REGISTRY, iter_chunks, read_header
from eventtransact.events.types import EVENT_DTYPE, EventFormatError, make_events
from eventtransact.streaming.backends import Backend, make_backend, why_no_embedding_cache

__all__ = [
    "GAP_POLICIES",
    "CHUNKED_FORMATS",
    "Decision",
    "EventPacket",
    "Pacer",
    "RecordingSource",
    "RunSummary",
    "StreamingRecognizer",
    "default_hop_us",
    "iter_packets",
    "open_recording",
    "paced",
]

GAP_POLICIES = ("error", "reset")
#: How many decision latencies are kept for the summary's percentiles (the most recent ones).
LATENCY_WINDOW = 100_000
#: The time between decisions aimed at when none is given: the multiple of the frame spacing nearest to it.
DEFAULT_HOP_US = 100_000.0


def default_hop_us(spacing_us: float, target_us: float = DEFAULT_HOP_US) -> float:
    """The multiple of ``spacing_us`` nearest to ``target_us`` (at least one spacing): the default hop."""
    return max(1, round(target_us / spacing_us)) * float(spacing_us)


# ---------------------------------------------------------------------------------------------------------
# packets, decisions, summary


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

    def as_dict(self) -> dict:
        """A JSON-ready dict (a value that is not a number, e.g. the latency of no decision, is None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}

    def __str__(self) -> str:
        skipped = f", {self.skipped} skipped to keep up" if self.skipped else ""
        if self.events_filtered:
            skipped += f", {self.events_filtered:,} events removed by the background-activity filter"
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


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))


def _as_events(events: np.ndarray) -> np.ndarray:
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
def _scan_packet(x, y, t, p, width, height, prev_t, floor, max_gap):  # pragma: no cover - compiled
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


# ---------------------------------------------------------------------------------------------------------
# the recogniser


class StreamingRecognizer:
    """Online recognition with a trained VTN (see the module docstring for the clock, grid and policies).

    Args:
        trained: the model and how its clips were made (:func:`~eventtransact.checkpoint.load_trained`).
        hop_us: time between decisions; a positive multiple of ``trained.frames.spacing_us`` (default: the
            multiple nearest to 100 ms, :func:`default_hop_us`).
        smooth: report the mean of the last ``smooth`` decisions' probabilities (1: no smoothing).
        cache_embeddings: reuse each frame's spatial embedding (False: recompute the whole clip).
        sensor_size: (width, height) of the events (default: the model's training sensor); frames are
            resized to the model's input size as in training.
        max_gap_us: the longest time without events that is not a gap (None: never a gap).
        on_gap: ``"error"`` or ``"reset"`` at an out-of-order event or a gap.
        device: where the model runs (default: where its parameters are).
        backend: ``torch`` (float32, as trained; the default), ``bf16`` (bfloat16 autocast), ``bf16-weights``
            (a bfloat16 copy of the model), ``onnx`` (ONNX Runtime) or ``auto`` (``bf16-weights`` where the device
            has bfloat16 units, else ``torch``; ``eventtransact stream``'s default); see
            :mod:`eventtransact.streaming.backends` (or a backend built for this model, to share one).
        compile: compile a torch backend with ``torch.compile`` (seconds at :meth:`warm_up`, faster decisions).
    """

    def __init__(
        self,
        trained: TrainedModel,
        *,
        hop_us: float | None = None,
        smooth: int = 1,
        cache_embeddings: bool = True,
        sensor_size: tuple[int, int] | None = None,
        max_gap_us: float | None = 1_000_000.0,
        on_gap: str = "error",
        device: str | torch.device | None = None,
        backend: str | Backend = "torch",
        compile: bool = False,
    ) -> None:
        spec = trained.frames
        self.trained = trained
        self.model = trained.model.eval()
        self.spec = spec
        self.classes = tuple(trained.classes)
        self.n = int(spec.n_frames)
        self.spacing = float(spec.spacing_us)
        self.rho = float(spec.rho_us)
        if hop_us is None:
            hop_us = default_hop_us(self.spacing)
        if isinstance(hop_us, bool) or not isinstance(hop_us, numbers.Real) or not (math.isfinite(hop_us) and hop_us > 0):
            raise ValueError(f"hop_us must be a positive number of microseconds, got {hop_us!r}")
        ratio = float(hop_us) / self.spacing
        hop_frames = round(ratio)
        if hop_frames < 1 or abs(ratio - hop_frames) > 1e-9 * max(1.0, ratio):
            near = max(1, hop_frames) * self.spacing
            raise ValueError(
                f"hop_us={hop_us:g} must be a positive multiple of the frame spacing spacing_us={self.spacing:g} "
                f"(the frames lie on a fixed grid and the cache reuses them), e.g. hop_us={near:g}"
            )
        self.hop_frames = int(hop_frames)
        self.hop_us = self.hop_frames * self.spacing
        if isinstance(smooth, bool) or not isinstance(smooth, int) or smooth < 1:
            raise ValueError(f"smooth must be a positive number of decisions, got {smooth!r}")
        self.smooth = smooth
        if on_gap not in GAP_POLICIES:
            raise ValueError(f"on_gap must be one of {GAP_POLICIES}, got {on_gap!r}")
        self.on_gap = on_gap
        if max_gap_us is not None and not (math.isfinite(max_gap_us) and max_gap_us > 0):
            raise ValueError(f"max_gap_us must be a positive number of microseconds or None, got {max_gap_us!r}")
        self.max_gap_us = None if max_gap_us is None else float(max_gap_us)
        size = trained.sensor_size if sensor_size is None else sensor_size
        self.sensor_size = (int(size[0]), int(size[1]))
        if self.sensor_size[0] <= 0 or self.sensor_size[1] <= 0:
            raise ValueError(f"sensor_size must be positive (width, height), got {size}")
        if self.n > self.model.num_frames:
            raise ValueError(
                f"FrameSpec.n_frames={self.n} is longer than the model's num_frames={self.model.num_frames}"
            )
        self.cache_embeddings = bool(cache_embeddings)
        why = why_no_embedding_cache(self.model) if self.cache_embeddings else None
        if why is not None:
            raise ValueError(f"{type(self.model).__name__} {why}: use cache_embeddings=False (stream --no-cache); "
                             "each decision then runs the whole clip")
        self.device = torch.device(device) if device is not None else next(self.model.parameters()).device
        self.engine = backend if isinstance(backend, Backend) else make_backend(
            backend, self.model, self.device, n_frames=self.n, in_chans=int(spec.channels), img_size=int(spec.img_size),
            compile=compile)
        self.backend = self.engine.name
        self._buf = np.empty(1 << 15, dtype=EVENT_DTYPE)
        self._head = 0
        self._tail = 0
        self._latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._decisions = 0
        self._skipped = 0
        self._pending_skip = 0
        self._events = 0
        self._filtered = 0
        self._frames_embedded = 0
        self._processing_s = 0.0
        self._model_s = 0.0
        self._stream_us_done = 0.0
        self._segment = -1
        # the background-activity filter of training (the data module's denoise_us), causal, packet by packet
        self._denoise = (None if trained.denoise_us is None
                         else BackgroundActivityFilter(self.sensor_size, trained.denoise_us))
        self._new_segment()

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, **kwargs) -> StreamingRecognizer:
        """A recogniser for the checkpoint at ``path`` (keyword arguments as for the constructor)."""
        return cls(load_trained(path), **kwargs)

    def warm_up(self) -> None:
        """Run the binning kernel and the model once on a dummy clip (first calls are slow: JIT loading,
        allocator, a compiled backend's compilations), so that the first real decision's latency is a steady one.
        Changes no state."""
        one = make_events([0], [0], [0], [0])  # one event, so that the kernels themselves run
        _scan_packet(one["x"], one["y"], one["t"], one["p"], 1, 1, np.nan, -math.inf, -1.0)
        centers = np.arange(self.n, dtype=np.float64) * self.spacing
        frames = bin_frames(one, self.sensor_size, centers, self.rho, self.spec.time_bins, self.spec.max_events)
        with torch.inference_mode():  # inputs made as in a decision (a compiled backend guards on that)
            x = frames_to_input(frames, self.spec).to(self.device)
            for _ in range(2):  # twice: lazily filled state (the attention-mask cache) settles after one call
                if self.cache_embeddings:  # a segment's first clip embeds all n frames, later ones a hop's
                    emb = self.engine.embed(x)
                    self.engine.embed(x[: self.hop_frames])
                    self.engine.classify(emb.new_zeros(1, self.n, emb.shape[-1]))
                else:
                    self.engine.clip(x[None])

    # -- state -------------------------------------------------------------------------------------
    def _new_segment(self) -> None:
        if self._segment >= 0 and self._origin is not None:
            self._stream_us_done += self._watermark - self._origin
        self._segment += 1
        self._head = self._tail = 0
        if self._denoise is not None:  # a new segment forgets the pixels' last events too
            self._denoise.reset()
        self._cache: dict[int, tuple[torch.Tensor, int]] = {}  # grid index -> (embedding, events)
        self._history: deque[np.ndarray] = deque(maxlen=self.smooth)
        self._origin: float | None = None  # the segment's first event
        self._next_k: int | None = None  # grid index K of the next decision
        self._last_t: int | None = None  # the last event's timestamp
        self._floor: float = -math.inf  # no later event may be earlier than this
        self._watermark: float = -math.inf  # every event with t < watermark has arrived

    def reset(self) -> None:
        """Forget the stream (buffer, cache, smoothing) and start a new segment with the next event."""
        self._new_segment()

    @property
    def buffered_events(self) -> int:
        """Events held in the buffer now."""
        return self._tail - self._head

    @property
    def buffer_capacity(self) -> int:
        """Events the buffer has room for (its allocated size)."""
        return int(self._buf.shape[0])

    @property
    def cached_frames(self) -> int:
        return len(self._cache)

    @property
    def segment(self) -> int:
        return self._segment

    @property
    def clip_span_us(self) -> float:
        """Time covered by one clip: from its first window's start to its last window's end."""
        return (self.n - 1) * self.spacing + self.rho

    # -- feeding -----------------------------------------------------------------------------------
    def feed(self, packet: EventPacket | np.ndarray, t_end_us: float | None = None, *,
             decide: str = "all") -> list[Decision]:
        """Take one packet of events (sorted by ``t``) and return the decisions it made possible.

        ``decide``: ``"all"`` of them; ``"latest"``: only the newest, the older ones skipped (counted in the
        summary and the decision's ``skipped``); ``"none"``: none yet (they wait for the next ``feed``).
        """
        if decide not in ("all", "latest", "none"):
            raise ValueError(f"decide must be 'all', 'latest' or 'none', got {decide!r}")
        self._decide_mode = decide
        t0 = time.perf_counter()
        if isinstance(packet, EventPacket):
            events, t_end = packet.events, packet.t_end_us if t_end_us is None else t_end_us
        else:
            events, t_end = packet, t_end_us
        events = _as_events(events)
        pieces = self._split(events, t_end)  # checks everything before anything is used
        out: list[Decision] = []
        for i, (piece, piece_end) in enumerate(pieces):
            if i > 0:
                self._new_segment()
            self._take(piece, piece_end, out)
        self._processing_s += time.perf_counter() - t0
        return out

    def feed_latest(self, packets: Sequence[EventPacket | np.ndarray]) -> list[Decision]:
        """Take every packet of ``packets`` (all the events, in order) but make only the newest decision they
        complete: what a live stream does when it falls behind (drop to newest; see :class:`Pacer`)."""
        packets = list(packets)
        out: list[Decision] = []
        for i, packet in enumerate(packets):
            out += self.feed(packet, decide="latest" if i == len(packets) - 1 else "none")
        return out

    def finish(self, t_end_us: float | None = None) -> list[Decision]:
        """Declare the stream complete up to ``t_end_us`` (default: one microsecond past the last event) and
        return the decisions that still fit."""
        if t_end_us is None:
            if self._last_t is None:
                return []
            t_end_us = max(self._last_t + 1, self._floor)
        return self.feed(np.empty(0, dtype=EVENT_DTYPE), t_end_us)

    def run(
        self, packets: Iterable[EventPacket | np.ndarray], *, finish: bool = True
    ) -> Iterator[Decision]:
        """Feed every packet and yield the decisions as they come (then :meth:`finish`, if ``finish``)."""
        for packet in packets:
            yield from self.feed(packet)
        if finish:
            yield from self.finish()

    def _check_coordinates(self, events: np.ndarray, bad_x: int, bad_y: int, bad_p: int) -> None:
        """Raise for the first event outside the sensor (x before y) or with a polarity other than 0/1."""
        width, height = self.sensor_size
        for name, i in (("x", bad_x), ("y", bad_y)):
            if i >= 0:
                raise EventFormatError(
                    f"packet event {i} (t={int(events['t'][i])} us) has {name}={int(events[name][i])}, outside the "
                    f"{width}x{height} sensor; pass the recording's sensor_size to the recogniser"
                )
        if bad_p >= 0:
            i = bad_p
            raise EventFormatError(
                f"packet event {i} (t={int(events['t'][i])} us) has polarity p={int(events['p'][i])}, expected 0 or 1")

    def _split(self, events: np.ndarray, t_end: float | None) -> list[tuple[np.ndarray, float | None]]:
        """Check a packet and cut it at out-of-order events and gaps (``on_gap="reset"``) or raise."""
        t = events["t"]
        breaks_at = backward = None
        if t.shape[0]:  # one pass: the sensor bounds, the polarities and where the packet breaks
            width, height = self.sensor_size
            bad_x, bad_y, bad_p, breaks_at, backward = _scan_packet(
                events["x"], events["y"], t, events["p"], width, height,
                np.nan if self._last_t is None else float(self._last_t), float(self._floor),
                -1.0 if self.max_gap_us is None else float(self.max_gap_us))
            self._check_coordinates(events, bad_x, bad_y, bad_p)
        if t_end is not None:
            t_end = float(t_end)
            if not math.isfinite(t_end):
                raise ValueError(f"t_end_us must be finite, got {t_end}")
            if t.shape[0] and t_end <= t[-1]:
                raise EventFormatError(
                    f"packet declares t_end_us={t_end:g} but holds an event at t={int(t[-1])} us (events must "
                    "lie before the packet's end)"
                )
        breaks: list[int] = []
        if breaks_at is not None and breaks_at.shape[0]:
            if self.on_gap == "error":
                raise EventFormatError(self._gap_message(events, int(breaks_at[0]), bool(backward[0])))
            breaks = [int(i) for i in breaks_at]
        if t_end is not None and not t.shape[0] and t_end < self._floor:  # an empty packet from the past
            if self.on_gap == "error":
                raise EventFormatError(
                    f"empty packet declares t_end_us={t_end:g}, before the stream's earlier end {self._floor:g} us "
                    "(packets out of order, or the camera clock restarted); pass on_gap='reset' to start a new segment"
                )
            return [(events, None), (events, t_end)]
        if not breaks:
            return [(events, t_end)]
        # piece 0 continues the current segment (empty when the first event breaks); each later one starts anew
        cuts = [0, *breaks, t.shape[0]]
        pieces: list[tuple[np.ndarray, float | None]] = [
            (events[a:b], None) for a, b in zip(cuts[:-1], cuts[1:], strict=True)
        ]
        pieces[-1] = (pieces[-1][0], t_end)
        return pieces

    def _gap_message(self, events: np.ndarray, i: int, backward: bool) -> str:
        t = events["t"]
        prev_t = int(t[i - 1]) if i > 0 else self._last_t
        where = f"packet event {i} at t={int(t[i])} us"
        if backward:
            if i == 0 and (prev_t is None or self._floor > prev_t):
                before = f"the stream's declared end t_end_us={self._floor:g}"
            else:
                before = f"the previous event at t={prev_t} us"
            return (
                f"{where} is earlier than {before} (out of order, or the camera clock restarted); "
                "the packet was rejected: pass on_gap='reset' to start a new segment there"
            )
        return (
            f"{where} is {(int(t[i]) - prev_t) / 1e6:.3f} s after the previous event at t={prev_t} us, more than "
            f"max_gap_us={self.max_gap_us:g} (a time jump or a dropped stretch); the packet was rejected: pass "
            "on_gap='reset' to start a new segment there, or raise max_gap_us"
        )

    def _take(self, events: np.ndarray, t_end: float | None, out: list[Decision]) -> None:
        """Append a checked, in-order piece and make every decision it completes."""
        n_ev = events.shape[0]
        if n_ev:
            if self._origin is None:
                self._origin = float(events["t"][0])
                first = (self._origin + self.rho) / self.spacing + self.n - 1  # first window >= origin
                self._next_k = self.hop_frames * math.ceil(first / self.hop_frames - 1e-9)
                self._watermark = self._origin
            kept = events if self._denoise is None else self._denoise(events)
            self._filtered += n_ev - kept.shape[0]
            self._append(kept)
            self._last_t = int(events["t"][-1])
            self._floor = max(self._floor, float(self._last_t))
            self._watermark = max(self._watermark, float(self._last_t))
            self._events += n_ev
        if t_end is not None:
            self._floor = max(self._floor, t_end)
            if self._origin is not None:
                self._watermark = max(self._watermark, t_end)
        if self._next_k is None or getattr(self, "_decide_mode", "all") == "none":
            return
        if getattr(self, "_decide_mode", "all") == "latest" and self._next_k * self.spacing <= self._watermark:
            behind = int((self._watermark / self.spacing - self._next_k) // self.hop_frames)
            if behind > 0:
                self._next_k += behind * self.hop_frames
                self._skipped += behind
                self._pending_skip += behind
        while self._next_k * self.spacing <= self._watermark:
            out.append(self._decide(self._next_k))
            self._next_k += self.hop_frames
            self._drop_old()
        self._drop_old()

    # -- buffer ------------------------------------------------------------------------------------
    def _append(self, events: np.ndarray) -> None:
        m = events.shape[0]
        live = self._tail - self._head
        cap = self._buf.shape[0]
        if self._tail + m > cap:
            need = live + m
            new_cap = cap
            while need > new_cap:
                new_cap *= 2
            while new_cap > (1 << 15) and need * 4 < new_cap:  # shrink after a burst
                new_cap //= 2
            if new_cap != cap:
                buf = np.empty(new_cap, dtype=EVENT_DTYPE)
                buf[:live] = self._buf[self._head : self._tail]
                self._buf = buf
            else:
                self._buf[:live] = self._buf[self._head : self._tail]
            self._head, self._tail = 0, live
        self._buf[self._tail : self._tail + m] = events
        self._tail += m

    def _view(self) -> np.ndarray:
        return self._buf[self._head : self._tail]

    def _drop_old(self) -> None:
        """Drop the events that no frame still to be embedded needs."""
        if self._next_k is None or self._tail == self._head:
            return
        k_min = self._next_k - self.n + 1
        if self.cache_embeddings and self._cache:
            k_min = max(k_min, max(self._cache) + 1)
        lo = window_start(k_min * self.spacing - self.rho / 2.0, self.rho)
        t = self._view()["t"]
        self._head += int(np.searchsorted(t, lo, side="left"))

    # -- one decision ------------------------------------------------------------------------------
    def _frames_input(self, ks: list[int]) -> tuple[torch.Tensor, list[int]]:
        """Model input ``(m, C, H, W)`` of grid frames ``ks`` (binned and normalised as in training) and the
        number of events in each frame's window (all of them, also where ``max_events`` counts fewer)."""
        centers = np.asarray(ks, dtype=np.float64) * self.spacing - self.rho / 2.0
        view = self._view()
        frames = bin_frames(view, self.sensor_size, centers, self.rho, self.spec.time_bins,  # (m, 2 * bins, H, W)
                            self.spec.max_events)
        counts = window_counts(view, centers, self.rho).tolist()  # every buffered event is on the sensor
        return frames_to_input(frames, self.spec).to(self.device), counts

    def _embed(self, x: torch.Tensor) -> torch.Tensor:
        """The spatial encoder on ``m`` new frames, one batch. A compiled backend knows the two shapes
        :meth:`warm_up` compiled (``n`` and a hop's frames): other counts (after hops were skipped) run as hop-sized
        chunks, the last padded with empty frames whose embeddings are dropped, so no decision compiles."""
        m, h = x.shape[0], self.hop_frames
        if not getattr(self.engine, "compiled", False) or m in (self.n, h):
            return self._timed(self.engine.embed, x)
        pad = (-m) % h
        if pad:
            x = torch.cat([x, x.new_zeros((pad, *x.shape[1:]))])
        return torch.cat([self._timed(self.engine.embed, chunk) for chunk in x.split(h)])[:m]

    def _timed(self, call, x: torch.Tensor) -> torch.Tensor:
        """``call(x)`` with its time added to the model's share of the processing time."""
        start = time.perf_counter()
        try:
            return call(x)
        finally:
            self._model_s += time.perf_counter() - start

    def _decide(self, k_last: int) -> Decision:
        start = time.perf_counter()
        cap = self.spec.max_events
        k_first = k_last - self.n + 1
        ks = list(range(k_first, k_last + 1))
        with torch.inference_mode():
            if self.cache_embeddings:
                missing = [k for k in ks if k not in self._cache]
                if missing:
                    x, counts = self._frames_input(missing)
                    new_emb = self._embed(x)  # (m, D)
                    self._cache.update((k, (e, c)) for k, e, c in zip(missing, new_emb, counts, strict=True))
                emb = torch.stack([self._cache[k][0] for k in ks])[None]  # (1, n, D)
                logits = self._timed(self.engine.classify, emb)
                counts = [self._cache[k][1] for k in ks]
                for k in [k for k in self._cache if k < k_first + self.hop_frames]:
                    del self._cache[k]  # no later decision uses it
                new = len(missing)
            else:
                x, counts = self._frames_input(ks)
                logits = self._timed(self.engine.clip, x[None])  # the training forward on the whole clip
                new = self.n
            n_events = sum(counts)
            raw = logits.float().softmax(-1)[0].cpu().numpy().astype(np.float64)
        if not np.isfinite(raw).all():
            raise ValueError(
                f"the model gave non-finite outputs (NaN/Inf) at t={k_last * self.spacing:g} us on the stream "
                f"({n_events} events in the clip); the checkpoint {self.trained.path} is not usable"
            )
        self._frames_embedded += new
        self._history.append(raw)
        probs = raw if len(self._history) == 1 else np.mean(np.stack(self._history), axis=0)
        index = int(np.argmax(probs))
        latency = (time.perf_counter() - start) * 1e3
        self._latencies.append(latency)
        self._decisions += 1
        return Decision(
            t_us=k_last * self.spacing,
            label=self.classes[index] if index < len(self.classes) else str(index),
            index=index,
            probs=tuple(float(p) for p in probs),
            raw_probs=tuple(float(p) for p in raw),
            latency_ms=latency,
            new_frames=new,
            events=n_events,
            segment=self._segment,
            wall_time=time.time(),
            skipped=self._take_pending_skip(),
            classes=self.classes,
            counted=None if cap is None else sum(min(c, cap) for c in counts),
        )

    def _take_pending_skip(self) -> int:
        n, self._pending_skip = self._pending_skip, 0
        return n

    # -- summary -----------------------------------------------------------------------------------
    def summary(self) -> RunSummary:
        """Decisions, latency and real-time factor of everything fed so far."""
        stream_us = self._stream_us_done
        if self._origin is not None:
            stream_us += self._watermark - self._origin
        lat = list(self._latencies)
        proc = self._processing_s
        return RunSummary(
            decisions=self._decisions,
            events=self._events,
            segments=self._segment + 1,
            stream_s=stream_us / 1e6,
            processing_s=proc,
            decisions_per_s=self._decisions / proc if proc > 0 else float("nan"),
            latency_median_ms=statistics.median(lat) if lat else float("nan"),
            latency_p95_ms=_percentile(lat, 95),
            latency_max_ms=max(lat) if lat else float("nan"),
            real_time_factor=(stream_us / 1e6) / proc if proc > 0 else float("nan"),
            frames_embedded=self._frames_embedded,
            cache_embeddings=self.cache_embeddings,
            hop_ms=self.hop_us / 1e3,
            skipped=self._skipped,
            backend=self.backend,
            events_filtered=self._filtered,
            model_s=self._model_s,
        )


# ---------------------------------------------------------------------------------------------------------
# sources: recordings in chunks, packets, pacing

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
    chunks: Iterable[np.ndarray], packet_us: float = 10_000.0, *, max_fill_us: float = 1_000_000.0
) -> Iterator[EventPacket]:
    """Cut a stream of event chunks into packets of the time grid ``[j * packet_us, (j + 1) * packet_us)``,
    each declaring its end (``t_end_us``), as a camera driver delivers them.

    Silences up to ``max_fill_us`` are filled with empty packets (the clock keeps moving); a longer one is
    not, so the recogniser sees it as a gap. Unsorted data is passed on as it is, in one packet without a
    declared end, for the recogniser to reject or reset on.
    """
    if not (math.isfinite(packet_us) and packet_us > 0):
        raise ValueError(f"packet_us must be a positive number of microseconds, got {packet_us!r}")
    pending = np.empty(0, dtype=EVENT_DTYPE)
    last_j: int | None = None
    for chunk in chunks:
        chunk = _as_events(chunk)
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
