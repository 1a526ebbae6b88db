"""Events to frames: the one binning primitive used by training, augmentation and streaming.

``to_frames`` counts, per polarity and pixel, the events in a half-open window
``[center - window/2, center + window/2)`` around each frame centre (microseconds). Windows may
overlap, be finer or coarser than the spacing of the centres, and reach past the recording.

The kernels are numba functions. Each window's edges are found by binary search on the (sorted)
timestamps; the events inside a window are then counted in one pass that reads the structured
array's records in place (no per-field copies), checks each event on the way and adds one to a
flat float32 index ``frame * 2HW + p * HW + y * W + x``. The record stream is prefetched a few
kilobytes ahead: without it, reading 13-byte records while scattering into the frames runs at
half the speed of reading contiguous per-field arrays. The multi-threaded kernel splits the
total work (the concatenation of all windows' events) into one equal range per thread, so that
one frame, a few frames and many frames all split evenly; a thread whose range starts inside a
frame that an earlier thread began counts that piece into a private frame, added afterwards.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from eventtransact.events.types import EventFormatError

__all__ = ["to_frames", "to_frames_reference", "window_edges", "uniform_centers", "frames_over_range"]

#: Records prefetched ahead of the one being counted (~6.5 KB of 13-byte events; 160 to 2560 measured alike).
_PREFETCH_AHEAD = 512

#: Window edges are clipped to what an int64 holds (beyond any timestamp).
_EDGE_MIN = -(2.0**63)
_EDGE_MAX = 2.0**63 - 1024.0  # the largest float64 below 2**63

#: Kernel return codes besides an event index (>= 0).
_OK = -1
_BAD_ARGS = -2


@intrinsic
def _prefetch(typingctx, arr, index):
    """Prefetch the cache line holding ``arr[index]`` (1-D, any layout). A prefetch never faults, so
    ``index`` may lie past the end of the array."""
    sig = types.void(arr, index)

    def codegen(context, builder, signature, args):
        a = context.make_array(signature.args[0])(context, builder, args[0])
        offset = builder.mul(args[1], builder.extract_value(a.strides, 0))
        i8p = ir.IntType(8).as_pointer()
        ptr = builder.gep(builder.bitcast(a.data, i8p), [offset])
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p], fnty)
        # (address, read, high temporal locality, data cache)
        builder.call(fn, [ptr, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _lower_bound(ev, value):
    """First index i with ev[i].t >= value (t sorted ascending)."""
    one = np.uint64(1)
    lo = np.uint64(0)
    hi = np.uint64(ev.shape[0])
    while lo < hi:
        mid = (lo + hi) >> one
        if ev[mid].t < value:
            lo = mid + one
        else:
            hi = mid
    return np.int64(lo)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _edges(centers, windows, lo, hi):
    """Fill the integer edges of every window (as :func:`window_edges`); False if a centre or window is
    not finite or a window is not positive."""
    one_window = windows.shape[0] == 1
    for k in range(centers.shape[0]):
        c = centers[k]
        w = windows[0] if one_window else windows[k]
        if not (math.isfinite(c) and math.isfinite(w) and w > 0.0):
            return False
        half = w / 2.0
        lo[k] = np.int64(min(max(np.ceil(c - half), _EDGE_MIN), _EDGE_MAX))
        hi[k] = np.int64(min(max(np.ceil(c + half), _EDGE_MIN), _EDGE_MAX))
    return True


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _count(ev, start, stop, prev, flat, base, width, height):
    """Add events ``start..stop-1`` into ``flat[base:base + 2HW]``; the index of the first invalid
    event, or -1.

    Event ``i`` adds one at ``base + p * HW + y * W + x``. Checks, fused into the loop: coordinates
    inside the sensor and polarity 0/1 (one unsigned comparison each: a negative value wraps to a
    huge one), and timestamps non-decreasing from ``prev`` on (the binary search relies on sorted
    ``t``). Unsigned indices: no wrap-around code. Events go in groups of four with one prefetch
    each (two for records over 16 bytes), so that every cache line of the record stream is
    requested ``_PREFETCH_AHEAD`` records ahead. (The loop body is written twice, for the groups
    and for the last events: a helper taking the arrays would cost two reference counts per event.)
    """
    w = np.uint64(width)
    h = np.uint64(height)
    hw = w * h
    b = np.uint64(base)
    one = np.uint64(1)
    group = np.uint64(4)
    ahead = np.uint64(_PREFETCH_AHEAD)
    wide = ev.strides[0] > 16
    i = np.uint64(start)
    end = np.uint64(stop)
    while i + group <= end:
        _prefetch(ev, i + ahead)
        if wide:
            _prefetch(ev, i + ahead + np.uint64(2))
        for j in range(4):
            q = i + np.uint64(j)
            xi = np.uint64(ev[q].x)
            yi = np.uint64(ev[q].y)
            pi = np.uint64(ev[q].p)
            ti = ev[q].t
            if xi >= w or yi >= h or pi > one or ti < prev:
                return np.int64(q)
            prev = ti
            flat[b + pi * hw + yi * w + xi] += np.float32(1.0)
        i += group
    while i < end:
        xi = np.uint64(ev[i].x)
        yi = np.uint64(ev[i].y)
        pi = np.uint64(ev[i].p)
        ti = ev[i].t
        if xi >= w or yi >= h or pi > one or ti < prev:
            return np.int64(i)
        prev = ti
        flat[b + pi * hw + yi * w + xi] += np.float32(1.0)
        i += one
    return np.int64(-1)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _bin_serial(ev, centers, windows, flat, width, height):
    """Count every window in turn; -2 for a bad centre/window, else as :func:`_count`."""
    n = centers.shape[0]
    lo = np.empty(n, np.int64)
    hi = np.empty(n, np.int64)
    if not _edges(centers, windows, lo, hi):
        return np.int64(_BAD_ARGS)
    fs = 2 * width * height
    for k in range(n):
        start = _lower_bound(ev, lo[k])
        stop = _lower_bound(ev, hi[k])
        bad = _count(ev, start, stop, lo[k], flat, k * fs, width, height)
        if bad >= 0:
            return bad
    return np.int64(_OK)


@numba.njit(cache=True, nogil=True, boundscheck=False, parallel=True)
def _bin_threads(ev, centers, windows, flat, width, height, threads):
    """As :func:`_bin_serial`, the work split by event ranges into one part per thread.

    The work is the windows' events one after the other (frame order, then event order), cut into
    equal parts; the bad event reported is the first in that order, as in the serial kernel.
    """
    n = centers.shape[0]
    lo = np.empty(n, np.int64)
    hi = np.empty(n, np.int64)
    if not _edges(centers, windows, lo, hi):
        return np.int64(_BAD_ARGS)
    first = np.empty(n, np.int64)  # each window's first event
    cum = np.zeros(n + 1, np.int64)  # work before each window
    for k in range(n):
        first[k] = _lower_bound(ev, lo[k])
        cum[k + 1] = cum[k] + max(_lower_bound(ev, hi[k]) - first[k], 0)
    total = cum[n]
    parts = min(threads, total)
    if parts == 0:
        return np.int64(_OK)
    fs = 2 * width * height
    scratch = np.empty((parts, fs), np.float32)
    scratch_frame = np.full(parts, -1, np.int64)
    bad = np.full(parts, -1, np.int64)
    for j in numba.prange(parts):
        w0 = total * j // parts
        w1 = total * (j + 1) // parts
        # the window holding work item w0: the last k with cum[k] <= w0 (cum[k + 1] > w0)
        a = 0
        b = n
        while a < b:
            mid = (a + b) >> 1
            if cum[mid + 1] <= w0:
                a = mid + 1
            else:
                b = mid
        k = a
        while w0 < w1:
            while cum[k + 1] <= w0:  # skip empty windows
                k += 1
            start = first[k] + (w0 - cum[k])
            stop = first[k] + (min(w1, cum[k + 1]) - cum[k])
            if w0 > cum[k]:  # the rest of a window an earlier part began: into a private frame
                scratch[j, :] = 0.0
                scratch_frame[j] = k
                found = _count(ev, start, stop, ev[start - 1].t, scratch[j], 0, width, height)
            else:
                found = _count(ev, start, stop, lo[k], flat, k * fs, width, height)
            if found >= 0:
                bad[j] = found
                break
            w0 = cum[k] + (stop - first[k])
            k += 1
    for j in range(parts):
        if bad[j] >= 0:
            return bad[j]
    for j in range(parts):
        k = scratch_frame[j]
        if k >= 0:
            base = k * fs
            for q in range(fs):
                flat[base + q] += scratch[j, q]
    return np.int64(_OK)


#: Below this many events the serial kernel is used (threads cost more than they
#: save, and data-loader worker processes should not each spawn a thread pool).
PARALLEL_MIN_EVENTS = 1_000_000


def window_edges(centers: np.ndarray, window: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integer edges ``[lo, hi)`` such that ``lo <= t < hi`` iff ``c - w/2 <= t < c + w/2`` for integer ``t``."""
    centers = np.asarray(centers, dtype=np.float64)
    half = np.asarray(window, dtype=np.float64) / 2.0
    lo = np.clip(np.ceil(centers - half), _EDGE_MIN, _EDGE_MAX).astype(np.int64)
    hi = np.clip(np.ceil(centers + half), _EDGE_MIN, _EDGE_MAX).astype(np.int64)
    return lo, hi


def window_start(center: float, window: float) -> int:
    """The ``lo`` of :func:`window_edges` for one window (plain Python, no arrays)."""
    return int(min(max(math.ceil(center - window / 2.0), _EDGE_MIN), _EDGE_MAX))


def _check_structure(events) -> None:
    if not isinstance(events, np.ndarray) or events.dtype.names is None or not {"x", "y", "t", "p"} <= set(
        events.dtype.names
    ):
        raise EventFormatError(f"to_frames: expected a structured event array with fields x, y, t, p; got {events!r:.80}")


def _check_args(events: np.ndarray, sensor_size, centers, window) -> tuple[int, int, np.ndarray, np.ndarray]:
    _check_structure(events)
    width, height = int(sensor_size[0]), int(sensor_size[1])
    if width <= 0 or height <= 0:
        raise ValueError(f"to_frames: sensor_size must be positive (width, height), got {sensor_size}")
    centers = np.atleast_1d(np.asarray(centers, dtype=np.float64))
    if centers.ndim != 1:
        raise ValueError(f"to_frames: centers must be 1-D, got shape {centers.shape}")
    window = np.broadcast_to(np.asarray(window, dtype=np.float64), centers.shape)
    if not np.all(np.isfinite(centers)):
        raise ValueError("to_frames: centers must be finite")
    if np.any(~np.isfinite(window)) or np.any(window <= 0):
        raise ValueError(f"to_frames: window must be positive microseconds, got {np.unique(window)[:5]}")
    return width, height, centers, window


#: Per event dtype: whether the kernels read the array as it is (True) or a native copy of x, y, t, p (False).
_DIRECT: dict[np.dtype, bool] = {}


def _kernel_events(events) -> np.ndarray:
    """The structured array the kernels read: ``events`` itself, or for a dtype numba cannot read
    (an object field, non-native byte order) a copy of its four fields with their dtypes."""
    direct = _DIRECT.get(events.dtype) if isinstance(events, np.ndarray) else None
    if direct is None:
        _check_structure(events)
        dt = events.dtype
        kinds = {f: dt[f].kind for f in ("x", "y", "t", "p")}
        if any(kinds[f] not in "iub" for f in ("x", "y", "p")) or kinds["t"] not in "iuf":
            raise EventFormatError(
                f"to_frames: fields x, y, p must be integers (or bool) and t a number; got dtype {dt}"
            )
        try:
            numba.typeof(events[:0])
            direct = all(dt[f].isnative for f in ("x", "y", "t", "p"))
        except (ValueError, NotImplementedError, numba.core.errors.NumbaError):
            direct = False
        _DIRECT[dt] = direct
    if direct:
        return events
    fields = [(f, events.dtype[f].newbyteorder("=")) for f in ("x", "y", "t", "p")]
    copy = np.empty(events.shape, dtype=fields)
    for f in ("x", "y", "t", "p"):
        copy[f] = events[f]
    return copy


def to_frames(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    centers: np.ndarray,
    window: float | np.ndarray,
    *,
    out: np.ndarray | None = None,
    parallel: bool | None = None,
) -> np.ndarray:
    """Count events into frames of shape ``(len(centers), 2, H, W)``, float32, channel = polarity.

    Frame ``k`` counts the events with ``centers[k] - window/2 <= t < centers[k] + window/2``
    (microseconds; ``window`` a scalar or one value per frame). ``events`` must be sorted by ``t``
    (an :class:`EventStream` is). Every counted event is checked on the way, at no extra pass:
    a coordinate outside the sensor, a polarity other than 0/1 or a backward timestamp raises
    :class:`EventFormatError` naming the event (the first one met, frames in the order given).
    ``out`` may be given to reuse a buffer. ``parallel`` picks the multi-threaded kernel (default:
    only for a million events or more); its counts are the serial kernel's exactly (up to 2**24
    events per pixel and frame, where float32 counting stops being exact anyway).
    """
    ev = _kernel_events(events)
    width, height = int(sensor_size[0]), int(sensor_size[1])
    centers_arr = np.asarray(centers, dtype=np.float64)
    windows = np.asarray(window, dtype=np.float64)
    if width <= 0 or height <= 0 or centers_arr.ndim > 1:
        _check_args(events, sensor_size, centers, window)  # raises
    centers_arr = np.ascontiguousarray(centers_arr.reshape(-1))
    if windows.ndim == 0:
        windows = windows.reshape(1)
    elif windows.shape != centers_arr.shape:  # numpy's broadcasting error where it does not fit, as always
        windows = np.ascontiguousarray(np.broadcast_to(windows, centers_arr.shape))
    else:
        windows = np.ascontiguousarray(windows)
    shape = (centers_arr.shape[0], 2, height, width)
    if out is None:
        out = np.zeros(shape, dtype=np.float32)
    else:
        if out.shape != shape or out.dtype != np.float32 or not out.flags.c_contiguous:
            _check_args(events, sensor_size, centers, window)  # argument errors first, as they always were
            raise ValueError(f"to_frames: out must be a C-contiguous float32 array of shape {shape}")
        out.fill(0.0)
    if centers_arr.shape[0] == 0:
        return out
    if parallel is None:
        parallel = ev.shape[0] >= PARALLEL_MIN_EVENTS
    threads = numba.get_num_threads() if parallel else 1
    if threads > 1:
        bad = _bin_threads(ev, centers_arr, windows, out.reshape(-1), width, height, threads)
    else:
        bad = _bin_serial(ev, centers_arr, windows, out.reshape(-1), width, height)
    if bad == _BAD_ARGS:
        _check_args(events, sensor_size, centers, window)  # raises the argument's error
        raise ValueError("to_frames: centers and window must be finite, windows positive")
    if bad >= 0:
        x, y, t, p = events["x"], events["y"], events["t"], events["p"]
        raise EventFormatError(f"to_frames: {_describe_bad(x, y, t, p, int(bad), width, height)}")
    return out


def _describe_bad(x, y, t, p, i: int, width: int, height: int) -> str:
    if not 0 <= x[i] < width:
        what = f"x={int(x[i])} outside 0..{width - 1}"
    elif not 0 <= y[i] < height:
        what = f"y={int(y[i])} outside 0..{height - 1}"
    elif p[i] not in (0, 1):
        what = f"polarity p={int(p[i])}, expected 0 or 1"
    else:
        what = f"t={int(t[i])} us before the previous event's t={int(t[i - 1])} us (events must be sorted by t)"
    return f"event {i} has {what} (sensor {width}x{height})"


def to_frames_reference(
    events: np.ndarray, sensor_size: tuple[int, int], centers: np.ndarray, window: float | np.ndarray
) -> np.ndarray:
    """Slow reference for :func:`to_frames` (float comparisons and ``np.add.at``), for tests."""
    width, height, centers, window = _check_args(events, sensor_size, centers, window)
    out = np.zeros((centers.shape[0], 2, height, width), dtype=np.float32)
    t = events["t"].astype(np.float64)
    for k, (c, w) in enumerate(zip(centers, window, strict=True)):
        sel = (t >= c - w / 2.0) & (t < c + w / 2.0)
        np.add.at(out[k], (events["p"][sel].astype(np.intp), events["y"][sel], events["x"][sel]), 1.0)
    return out


def uniform_centers(t_start: float, t_end: float, n: int) -> tuple[np.ndarray, float]:
    """Centres and window of ``n`` equal, adjacent frames that tile ``[t_start, t_end)``."""
    if n <= 0:
        raise ValueError(f"n must be a positive number of frames, got {n}")
    if not t_end > t_start:
        raise ValueError(f"t_end ({t_end}) must be after t_start ({t_start})")
    window = (t_end - t_start) / n
    centers = t_start + window * (np.arange(n, dtype=np.float64) + 0.5)
    return centers, window


def frames_over_range(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    n: int,
    t_start: float | None = None,
    t_end: float | None = None,
    **kwargs,
) -> np.ndarray:
    """``n`` equal frames over ``[t_start, t_end)`` (default: the whole recording)."""
    if t_start is None:
        t_start = float(events["t"][0]) if events.shape[0] else 0.0
    if t_end is None:
        t_end = float(events["t"][-1]) + 1.0 if events.shape[0] else t_start + 1.0
    centers, window = uniform_centers(t_start, t_end, n)
    return to_frames(events, sensor_size, centers, window, **kwargs)


def n_windows_for(duration_us: float, spacing_us: float) -> int:
    """How many frame centres with ``spacing_us`` fit in ``duration_us`` (at least one)."""
    return max(1, int(math.floor(duration_us / spacing_us)))
