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
from collections.abc import Iterable, Iterator, Sequence

import numpy as np
import torch

from eventtransact.data.transforms import bin_frames, frames_to_input, window_counts
from eventtransact.events.binning import window_start
from eventtransact.events.filters import BackgroundActivityFilter
from eventtransact.events.types import (
    EVENT_DTYPE,
    MAX_TIME_US,
    EventFormatError,
    EventResourceError,
    make_events,
)
from eventtransact.streaming.backends import Backend, make_backend, why_no_embedding_cache
from eventtransact.streaming.checks import as_events, cap_window, scan_packet
from eventtransact.streaming.types import (
    DEFAULT_MAX_WINDOW_EVENTS,
    GAP_POLICIES,
    LATENCY_WINDOW,
    Decision,
    EventPacket,
    RunSummary,
    default_hop_us,
    percentile,
)
from eventtransact.training.checkpoint import TrainedModel, load_trained

__all__ = ["StreamingRecognizer"]


class StreamingRecognizer:
    """Online recognition with a trained VTN (see the module docstring for the clock, grid and policies).

    Args:
        trained: the model and how its clips were made (:func:`~eventtransact.training.checkpoint.load_trained`).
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
        max_window_events: most events kept in any frame window (a span of ``rho_us``); a denser burst keeps
            its first ones and counts the rest in ``RunSummary.events_dropped`` (None: no bound; memory then
            grows with the densest window).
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
        max_window_events: int | None = DEFAULT_MAX_WINDOW_EVENTS,
    ) -> None:
        spec = trained.frames
        if max_window_events is not None and (isinstance(max_window_events, bool) or not isinstance(
                max_window_events, numbers.Integral) or max_window_events < 1):
            raise ValueError(f"max_window_events must be a positive number of events or None, got {max_window_events!r}")
        self.max_window_events = None if max_window_events is None else int(max_window_events)
        self._dropped = 0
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
        scan_packet(one["x"], one["y"], one["t"], one["p"], 1, 1, np.nan, -math.inf, -1.0)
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
        events = as_events(events)
        pieces = self._split(events, t_end)  # checks everything before anything is used
        out: list[Decision] = []
        try:
            for i, (piece, piece_end) in enumerate(pieces):
                if i > 0:
                    self._new_segment()
                self._take(piece, piece_end, out)
        except MemoryError as e:
            if isinstance(e, EventResourceError):
                raise
            raise EventResourceError(
                f"the streaming recogniser ran out of memory with {self.buffered_events:,} events buffered and a "
                f"packet of {events.shape[0]:,} (max_window_events={self.max_window_events}): a memory limit of this "
                "process or machine, not a fault of the stream; lower max_window_events or allow more memory"
            ) from e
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
            bad_x, bad_y, bad_p, breaks_at, backward = scan_packet(
                events["x"], events["y"], t, events["p"], width, height,
                np.nan if self._last_t is None else float(self._last_t), float(self._floor),
                -1.0 if self.max_gap_us is None else float(self.max_gap_us))
            self._check_coordinates(events, bad_x, bad_y, bad_p)
            late = int(t.max())
            if late >= MAX_TIME_US:
                i = int(np.argmax(t >= MAX_TIME_US))
                raise EventFormatError(
                    f"packet event {i} has t={int(t[i])} us, at or beyond 2**53 us (285 years), past which the "
                    "stream clock (float64) cannot tell neighbouring microseconds apart (the readers refuse such "
                    "times too)"
                )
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
            kept = self._cap(kept)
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
    def _cap(self, events: np.ndarray) -> np.ndarray:
        """``events`` without those beyond ``max_window_events`` in a frame window (counted as dropped)."""
        cap = self.max_window_events
        if cap is None or self._tail - self._head + events.shape[0] <= cap:
            return events  # no window can hold more than the buffer and the piece together
        keep = cap_window(self._view()["t"], events["t"], self.rho, cap)
        n_keep = int(np.count_nonzero(keep))
        self._dropped += events.shape[0] - n_keep
        return events if n_keep == events.shape[0] else events[keep]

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
        x = frames_to_input(frames, self.spec).to(self.device)
        hook = getattr(self, "frame_hook", None)  # set by the live view: sees every frame the model is given
        if hook is not None:
            hook(ks, x)
        return x, counts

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
            latency_p95_ms=percentile(lat, 95),
            latency_max_ms=max(lat) if lat else float("nan"),
            real_time_factor=(stream_us / 1e6) / proc if proc > 0 else float("nan"),
            frames_embedded=self._frames_embedded,
            cache_embeddings=self.cache_embeddings,
            hop_ms=self.hop_us / 1e3,
            skipped=self._skipped,
            backend=self.backend,
            events_filtered=self._filtered,
            model_s=self._model_s,
            events_dropped=self._dropped,
            max_window_events=self.max_window_events,
        )

