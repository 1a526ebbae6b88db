"""An ESIM-style DVS simulator core (Rebecq et al., CoRL 2018): log-intensity frames to events, and video to events.

Frames become per-pixel log intensity ``L = log(I + log_eps)`` (I in [0, 1]); each pixel keeps a reference
level and emits an event each time ``L`` has moved one contrast threshold away from it (ON up, OFF down),
several when it crossed several. Between two frames ``L`` changes linearly, so each crossing gets its own
timestamp, interpolated between the two frame times (not the frame times themselves). Thresholds differ
per pixel, ``C * (1 + threshold_mismatch * N(0, 1))``, and are shared by both polarities, so a pixel's
reference stays on the lattice ``L0 + m * C_pixel`` and its update is a clamp; that makes the core a
handful of NumPy calls per rendered frame. A crossing less than ``refractory_us`` after the pixel's last
emitted event is dropped (the reference still moves). Background-activity noise (Poisson, random
polarity) and a few hot pixels (high-rate Poisson, ~90 % one polarity) are added afterwards and are
*exempt* from the refractory period.

:func:`log_frames_to_events` is the core's entry point for any renderer that yields :data:`Chunk` s (only
the window that changed); :func:`video_to_events` feeds it whole video frames. Scene content (the
synthetic gestures of the embedded data set) lives with that data set:
:mod:`eventtransact.data.synthetic_scenes`.

Determinism: every random draw comes from ``numpy.random.default_rng`` (PCG64, the same on every
platform), sorts give platform-independent orders and the arithmetic is elementwise NumPy with no
order-dependent reductions, so a seed gives the same events on every machine with the same NumPy release
(NumPy does not promise identical Generator streams across releases).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass

import numpy as np

from eventtransact.events.types import EventStream, make_events, validate_events


@dataclass(frozen=True)
class SimulatorConfig:
    """Sensor parameters of the ESIM core (shared by every scene and :func:`video_to_events`).

    ``contrast_threshold``: nominal log-intensity step ``C`` per event. ``threshold_mismatch``: relative
    standard deviation of the per-pixel thresholds (one per pixel for both polarities; at least ``0.25 C``).
    ``refractory_us``: minimum time between two signal events of one pixel. ``noise_rate_hz``:
    background-activity rate per pixel. ``hot_pixel_fraction`` of the pixels (at least one when > 0)
    fire at about ``hot_pixel_rate_hz``. ``log_eps``: offset in ``log(I + log_eps)``, intensity in [0, 1].
    """

    contrast_threshold: float = 0.2
    threshold_mismatch: float = 0.03
    refractory_us: int = 200
    noise_rate_hz: float = 0.3
    hot_pixel_fraction: float = 5e-4
    hot_pixel_rate_hz: float = 200.0
    log_eps: float = 0.01

    def __post_init__(self) -> None:
        def bad(name: str, value, rule: str) -> ValueError:
            return ValueError(f"SimulatorConfig.{name} must be {rule}, got {value!r}")

        checks = (
            ("contrast_threshold", lambda v: 0.0 < v <= 5.0, "in (0, 5]"),
            ("threshold_mismatch", lambda v: 0.0 <= v <= 0.5, "in [0, 0.5]"),
            ("noise_rate_hz", lambda v: 0.0 <= v <= 1e4, "in [0, 1e4]"),
            ("hot_pixel_fraction", lambda v: 0.0 <= v < 1.0, "in [0, 1)"),
            ("hot_pixel_rate_hz", lambda v: 0.0 <= v <= 1e5, "in [0, 1e5]"),
            ("log_eps", lambda v: 0.0 < v <= 1.0, "in (0, 1]"),
        )
        for name, ok, rule in checks:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise bad(name, value, "a finite number")
            if not ok(value):
                raise bad(name, value, rule)
        r = self.refractory_us
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not 0 <= r <= 1_000_000:
            raise bad("refractory_us", r, "an integer in [0, 1e6] (microseconds)")


DEFAULT_CONFIG = SimulatorConfig()


# --------------------------------------------------------------------------------------------------
# The ESIM core
# --------------------------------------------------------------------------------------------------

#: One chunk for the core: frame times (K,) in us, log intensity (K, h, w) of the window whose top-left
#: pixel is (y0, x0). Pixels outside the window must be unchanged since the previous frame.
Chunk = tuple[np.ndarray, np.ndarray, int, int]


@dataclass(frozen=True)
class _Signal:
    pixel: np.ndarray  # (n,) int64 flat index y * W + x
    t: np.ndarray  # (n,) int64 us
    p: np.ndarray  # (n,) int8
    suppressed: int  # crossings dropped by the refractory period


def _crossings(
    seq: np.ndarray,
    before: np.ndarray,
    m0: np.ndarray,
    origin: np.ndarray,
    c: np.ndarray,
    t_chunk: np.ndarray,
    t_prev: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Threshold crossings of candidate pixels over one chunk.

    ``seq`` (K, M) log intensity, ``before`` (M,) the frame before it, ``m0`` (M,) the reference index
    (reference level ``origin + m * c``). Returns column, time (float us), polarity and the final index.
    """
    k_steps, n = seq.shape
    q = seq - origin  # (K, M)
    q /= c
    lo, hi = np.floor(q), np.ceil(q)
    states = np.empty((k_steps + 1, n), dtype=np.float32)
    states[0] = m0
    for k in range(k_steps):  # m_k = clip(m_{k-1}, floor(q_k), ceil(q_k)): the hysteresis of the pixel
        np.maximum(states[k], lo[k], out=states[k + 1])
        np.minimum(states[k + 1], hi[k], out=states[k + 1])
    dm = np.diff(states, axis=0)  # (K, M) signed event count per frame
    nz = np.flatnonzero(dm)
    step, col = np.divmod(nz, n)
    d = dm.ravel()[nz]
    count = np.abs(d).astype(np.int64)
    sign = np.sign(d)
    owner = np.repeat(np.arange(nz.size), count)
    j = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count) + 1  # 1..count per frame
    st, cl, sg = step[owner], col[owner], sign[owner]
    level = origin[cl].astype(np.float64) + (states[st, cl] + sg * j) * c[cl].astype(np.float64)
    l1 = seq[st, cl].astype(np.float64)
    l0 = np.where(st > 0, seq[np.maximum(st - 1, 0), cl], before[cl]).astype(np.float64)
    frac = np.clip((level - l0) / (l1 - l0), 0.0, 1.0)
    t_all = np.concatenate([[t_prev], t_chunk])
    t = t_all[st] + frac * (t_all[st + 1] - t_all[st])
    return cl, t, (sg > 0).astype(np.int8), states[-1]


def _stable_order(key: np.ndarray) -> np.ndarray:
    """``argsort(key, kind="stable")`` for integer keys, faster: sorts the unique keys ``key * n + index``
    (any sort algorithm gives the same order for unique keys, so the result is platform independent)."""
    n = key.size
    if n == 0:
        return np.empty(0, dtype=np.int64)
    lo, hi = int(key.min()), int(key.max())
    if (hi - lo + 1) * n >= 1 << 62:
        return np.argsort(key, kind="stable")
    packed = (key.astype(np.int64) - lo) * n + np.arange(n, dtype=np.int64)
    packed.sort()
    return packed % n


def _refractory(pixel: np.ndarray, t: np.ndarray, refractory_us: int) -> np.ndarray:
    """Mask of the events kept when each pixel ignores crossings within ``refractory_us`` of its last event.

    The events of each pixel must already be in time order (the core emits them so); a stable sort by
    pixel then orders them by (pixel, time).
    """
    n = t.size
    keep = np.ones(n, dtype=bool)
    if n < 2 or refractory_us <= 0:
        return keep
    order = _stable_order(pixel)
    ps, ts = pixel[order], t[order]
    close = np.zeros(n, dtype=bool)
    close[1:] = (ps[1:] == ps[:-1]) & (ts[1:] - ts[:-1] < refractory_us)
    if not close.any():
        return keep
    # An event far from its predecessor is kept; runs of close events are resolved greedily, one
    # position in the run at a time, against the last kept event of the run.
    starts = np.flatnonzero(~close)
    run = np.cumsum(~close) - 1
    pos = np.arange(n) - starts[run]
    last = ts[starts].copy()
    kept = ~close
    idx = np.flatnonzero(close)
    idx = idx[np.argsort(pos[idx], kind="stable")]
    bounds = np.searchsorted(pos[idx], np.arange(1, int(pos[idx[-1]]) + 2))
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        sel = idx[a:b]
        r = run[sel]
        ok = ts[sel] - last[r] >= refractory_us
        kept[sel[ok]] = True
        last[r[ok]] = ts[sel[ok]]
    keep[order] = kept
    return keep


def _esim(
    first: np.ndarray,
    t_first: float,
    chunks: Iterable[Chunk],
    cfg: SimulatorConfig,
    rng: np.random.Generator,
) -> _Signal:
    """Signal events of a log-intensity video: its first frame (H, W) at ``t_first`` us, then the chunks.

    Each pixel has one threshold ``c`` (mismatch per pixel, shared by both polarities), so its reference
    level stays on the lattice ``origin + m * c`` and the state update is a clamp of the integer ``m``.
    """
    height, width = first.shape
    n_pix = height * width
    mism = cfg.threshold_mismatch * rng.standard_normal(n_pix)
    c = np.maximum(cfg.contrast_threshold * (1.0 + mism), 0.25 * cfg.contrast_threshold).astype(np.float32)
    origin = first.astype(np.float32).ravel().copy()  # reference level at t_first
    m = np.zeros(n_pix, dtype=np.float32)  # reference index per pixel (integer valued)
    prev = origin.copy()  # log intensity at the last processed frame
    t_prev = float(t_first)
    out_pix: list[np.ndarray] = []
    out_t: list[np.ndarray] = []
    out_p: list[np.ndarray] = []
    for t_chunk, log_chunk, y0, x0 in chunks:
        k_steps, h, w = log_chunk.shape
        if k_steps == 0:
            continue
        if h and w:
            win = (
                np.arange(y0, y0 + h, dtype=np.int64)[:, None] * width + np.arange(x0, x0 + w)[None, :]
            ).ravel()
            flat = log_chunk.reshape(k_steps, h * w)
            o_w, c_w, m_w = origin[win], c[win], m[win]
            # A pixel can fire in the chunk only if its extreme values leave the band (m - 1, m + 1).
            q_max = (flat.max(axis=0) - o_w) / c_w
            q_min = (flat.min(axis=0) - o_w) / c_w
            cand = np.flatnonzero((np.floor(q_max) > m_w) | (np.ceil(q_min) < m_w))
            if cand.size:
                pix = win[cand]
                col, t, p, m_end = _crossings(
                    flat[:, cand], prev[pix], m_w[cand], o_w[cand], c_w[cand], t_chunk, t_prev
                )
                out_pix.append(pix[col])
                out_t.append(np.floor(t).astype(np.int64))
                out_p.append(p)
                m[pix] = m_end
            prev[win] = flat[-1]
        t_prev = float(t_chunk[-1])
    if not out_pix:
        return _Signal(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int8), 0)
    pixel, t, p = np.concatenate(out_pix), np.concatenate(out_t), np.concatenate(out_p)
    keep = _refractory(pixel, t, int(cfg.refractory_us))
    return _Signal(pixel[keep], t[keep], p[keep], int(keep.size - np.count_nonzero(keep)))


@dataclass(frozen=True)
class _Noise:
    pixel: np.ndarray
    t: np.ndarray
    p: np.ndarray
    n_background: int
    n_hot: int
    hot_pixels: np.ndarray  # (n_hot_pixels,) flat indices


def _noise(n_pix: int, t0: float, t1: float, cfg: SimulatorConfig, rng: np.random.Generator) -> _Noise:
    """Background activity (uniform pixel, time, polarity) and hot pixels (mostly one polarity each)."""
    span_s = max(t1 - t0, 0.0) * 1e-6
    n_ba = int(rng.poisson(cfg.noise_rate_hz * n_pix * span_s))
    ba_pix = rng.integers(0, n_pix, size=n_ba)
    ba_t = rng.uniform(t0, t1, size=n_ba)
    ba_p = rng.integers(0, 2, size=n_ba)
    n_hot_pix = 0 if cfg.hot_pixel_fraction == 0 else max(1, round(cfg.hot_pixel_fraction * n_pix))
    hot = rng.choice(n_pix, size=n_hot_pix, replace=False) if n_hot_pix else np.empty(0, np.int64)
    rates = cfg.hot_pixel_rate_hz * rng.uniform(0.5, 1.5, size=n_hot_pix)
    counts = rng.poisson(rates * span_s)
    on_prob = np.where(rng.uniform(size=n_hot_pix) < 0.5, 0.9, 0.1)
    hot_pix = np.repeat(hot, counts)
    hot_t = rng.uniform(t0, t1, size=hot_pix.size)
    hot_p = rng.uniform(size=hot_pix.size) < np.repeat(on_prob, counts)
    return _Noise(
        pixel=np.concatenate([ba_pix, hot_pix]).astype(np.int64),
        t=np.floor(np.concatenate([ba_t, hot_t])).astype(np.int64),
        p=np.concatenate([ba_p, hot_p]).astype(np.int8),
        n_background=n_ba,
        n_hot=int(hot_pix.size),
        hot_pixels=np.sort(hot).astype(np.int64),
    )


def _assemble(
    signal: _Signal,
    first_t: float,
    last_t: float,
    sensor_size: tuple[int, int],
    cfg: SimulatorConfig,
    rng: np.random.Generator,
    source: str,
    meta: dict,
) -> EventStream:
    width, height = sensor_size
    noise = _noise(width * height, first_t, last_t, cfg, rng)
    pix = np.concatenate([signal.pixel, noise.pixel])
    t = np.concatenate([signal.t, noise.t])
    order = _stable_order(t)
    pix = pix[order]
    events = make_events(pix % width, pix // width, t[order], np.concatenate([signal.p, noise.p])[order])
    events = validate_events(events, (width, height), source)
    meta = dict(meta)
    meta.update(
        n_signal=int(signal.t.size),
        n_noise=noise.n_background,
        n_hot_pixel=noise.n_hot,
        n_refractory_suppressed=int(signal.suppressed),
        hot_pixels=[(int(i % width), int(i // width)) for i in noise.hot_pixels],
        config=asdict(cfg),
    )
    return EventStream(events=events, sensor_size=(width, height), source=source, meta=meta)


def log_frames_to_events(
    first: np.ndarray,
    t_first: float,
    t_last: float,
    chunks: Iterable[Chunk],
    sensor_size: tuple[int, int],
    config: SimulatorConfig,
    sensor_rng: np.random.Generator,
    noise_rng: np.random.Generator,
    *,
    source: str,
    meta: dict,
) -> EventStream:
    """The events of a log-intensity video: its first frame (H, W) at ``t_first`` us, then ``chunks``, with
    background and hot-pixel noise over ``[t_first, t_last)``. ``sensor_rng`` draws the threshold mismatch,
    ``noise_rng`` the noise; ``meta`` is extended with the event counts and the config."""
    with np.errstate(divide="ignore", invalid="ignore"):
        signal = _esim(first, t_first, chunks, config, sensor_rng)
    return _assemble(signal, t_first, t_last, sensor_size, config, noise_rng, source, meta)


def split_rng(seed: int | np.random.Generator, n: int) -> list[np.random.Generator]:
    """``n`` independent generators derived from ``seed`` (an integer, a sequence of them, or a generator)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63, size=n)]


def check_seed(seed) -> None:
    """A seed must be a non-negative integer or a numpy ``Generator`` (``ValueError`` otherwise)."""
    if isinstance(seed, np.random.Generator):
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or a numpy Generator, got {seed!r}")


# --------------------------------------------------------------------------------------------------
# Video to events
# --------------------------------------------------------------------------------------------------


def _luminance(frames: np.ndarray, color_order: str) -> np.ndarray:
    """(K, H, W[, 3]) uint8/uint16/float frames -> (K, H, W) float32 intensity in [0, 1] (BT.601 luma)."""
    if np.issubdtype(frames.dtype, np.integer):
        scale = 1.0 / float(np.iinfo(frames.dtype).max)
    else:
        scale = 1.0
    f = frames.astype(np.float32) * np.float32(scale)
    if f.ndim == 4:
        r, g, b = (
            (f[..., 0], f[..., 1], f[..., 2]) if color_order == "rgb" else (f[..., 2], f[..., 1], f[..., 0])
        )
        f = np.float32(0.299) * r + np.float32(0.587) * g + np.float32(0.114) * b
    return f


def video_to_events(
    frames: np.ndarray,
    fps: float | None = None,
    *,
    timestamps_us: np.ndarray | None = None,
    config: SimulatorConfig = DEFAULT_CONFIG,
    seed: int | np.random.Generator = 0,
    color_order: str = "rgb",
    source: str = "<video>",
) -> EventStream:
    """Events an event camera would see watching ``frames`` (T, H, W) or (T, H, W, 3).

    Give either ``fps`` (frame ``i`` at ``i / fps`` s) or ``timestamps_us`` (T,) increasing. Integer
    frames are scaled by their dtype's maximum, float frames are taken as intensity in [0, 1];
    ``color_order`` is "rgb" or "bgr" (OpenCV). The sensor size is (W, H) of the frames.
    """
    frames = np.asarray(frames)
    if frames.ndim not in (3, 4) or (frames.ndim == 4 and frames.shape[-1] != 3):
        raise ValueError(f"frames must have shape (T, H, W) or (T, H, W, 3), got {frames.shape}")
    if frames.shape[0] < 2 or frames.shape[1] < 1 or frames.shape[2] < 1:
        raise ValueError(f"frames must hold at least 2 non-empty frames, got shape {frames.shape}")
    if not (np.issubdtype(frames.dtype, np.integer) or np.issubdtype(frames.dtype, np.floating)):
        raise ValueError(f"frames must be integer or float, got dtype {frames.dtype}")
    if np.issubdtype(frames.dtype, np.floating) and not (np.isfinite(frames).all() and frames.min() >= 0):
        raise ValueError(
            f"float frames must be finite intensities >= 0, got values in [{frames.min()}, {frames.max()}]"
        )
    if color_order not in ("rgb", "bgr"):
        raise ValueError(f"color_order must be 'rgb' or 'bgr', got {color_order!r}")
    check_seed(seed)
    n_frames, height, width = frames.shape[:3]
    if (fps is None) == (timestamps_us is None):
        raise ValueError(
            f"give exactly one of fps and timestamps_us, got fps={fps!r} and timestamps_us={timestamps_us!r}"
        )
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive finite number, got {fps!r}")
        t_us = np.arange(n_frames, dtype=np.float64) * (1e6 / float(fps))
    else:
        t_us = np.asarray(timestamps_us, dtype=np.float64)
        if t_us.shape != (n_frames,):
            raise ValueError(f"timestamps_us must have shape ({n_frames},), got {t_us.shape}")
        if not np.all(np.isfinite(t_us)) or t_us[0] < 0 or np.any(np.diff(t_us) <= 0):
            raise ValueError(f"timestamps_us must be finite, >= 0 and strictly increasing, got {t_us[:5]}...")
    sensor_rng, noise_rng = split_rng(seed, 2)
    eps = np.float32(config.log_eps)

    def log_frames(lo: int, hi: int) -> np.ndarray:
        return np.log(_luminance(frames[lo:hi], color_order) + eps)

    def chunks() -> Iterator[Chunk]:
        step = max(1, 2_000_000 // (height * width))
        for lo in range(1, n_frames, step):
            hi = min(lo + step, n_frames)
            yield t_us[lo:hi], log_frames(lo, hi), 0, 0

    meta = {
        "kind": "video",
        "n_frames": int(n_frames),
        "frame_t_us": (float(t_us[0]), float(t_us[-1])),
        "seed": None if isinstance(seed, np.random.Generator) else int(seed),
    }
    with np.errstate(divide="ignore", invalid="ignore"):
        first = log_frames(0, 1)[0]
    return log_frames_to_events(first, float(t_us[0]), float(t_us[-1]), chunks(), (width, height), config,
                                sensor_rng, noise_rng, source=source, meta=meta)
