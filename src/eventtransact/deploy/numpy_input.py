"""The model input of an exported model, rebuilt from its ``FILE.json`` with NumPy alone (no torch, no
eventtransact needed: this file can be copied beside a deployment).

``clips(events, meta)`` gives ``(n_clips, n, C, H, W)`` float32, equal to what
:class:`~eventtransact.deploy.export.ExportedModel` (and ``eventtransact test``) feeds the model: test-time clip
centres, half-open windows counted per pixel and polarity, the normalisation, an antialiased bilinear
resize (PIL's and torch's ``interpolate(..., antialias=True)`` triangle filter) and the channel layout; where the
model was trained with the background-activity filter (``meta["denoise_us"]``), that filter first.
``events`` is a structured array with fields ``x``, ``y``, ``t`` (microseconds, sorted) and ``p`` (0/1).
"""

from __future__ import annotations

import numpy as np


def clip_centers(t_start: float, t_end: float, binning: dict, n_clips: int) -> np.ndarray:
    """``(n_clips, n)`` frame centres uniformly spaced over ``[t_start, t_end)`` (the test protocol)."""
    n, spacing, rho = int(binning["n_frames"]), float(binning["spacing_us"]), float(binning["rho_us"])
    span = (n - 1) * spacing
    lo, hi = t_start + rho / 2.0, t_end - rho / 2.0 - span
    if hi < lo:  # shorter than a clip: one position, centred
        lo = hi = (t_start + t_end) / 2.0 - span / 2.0
    starts = np.array([(lo + hi) / 2.0]) if n_clips == 1 else np.linspace(lo, hi, n_clips)
    return starts[:, None] + spacing * np.arange(n, dtype=np.float64)[None, :]


def count_frames(events: np.ndarray, sensor_size: tuple[int, int], centers: np.ndarray, rho_us: float,
                 time_bins: int = 1, max_events: int | None = None) -> np.ndarray:
    """Events counted into ``(len(centers), 2 * time_bins, H, W)`` float32 frames: window ``[c - rho/2, c + rho/2)``,
    channel = polarity (0 OFF, 1 ON); with ``time_bins`` > 1 the window's integer microseconds are cut into that
    many consecutive parts (their edges ``lo + round(j * (hi - lo) / time_bins)``), OFF and ON of each in turn.
    ``max_events``: a window of ``n`` more events counts those at indices ``floor(i * n / max_events)`` only."""
    width, height = int(sensor_size[0]), int(sensor_size[1])
    out = np.zeros((len(centers), time_bins, 2, height, width), np.float32)
    t = events["t"]
    lo = np.ceil(np.asarray(centers, np.float64) - rho_us / 2.0).astype(np.int64)
    hi = np.ceil(np.asarray(centers, np.float64) + rho_us / 2.0).astype(np.int64)
    for k in range(len(centers)):
        frame_events = events
        if max_events is not None:
            a, b = np.searchsorted(t, lo[k], "left"), np.searchsorted(t, hi[k], "left")
            n = int(b - a)
            if n <= max_events:
                frame_events = events[a:b]
            else:  # every (n / max_events)-th, as eventtransact.data.transforms.capped_window
                frame_events = events[a + (np.arange(max_events, dtype=np.int64) * n) // max_events]
        ft = frame_events["t"]
        edges = lo[k] + np.round(np.arange(time_bins + 1) * ((hi[k] - lo[k]) / time_bins)).astype(np.int64)
        for j in range(time_bins):
            a, b = np.searchsorted(ft, edges[j], "left"), np.searchsorted(ft, edges[j + 1], "left")
            e = frame_events[a:b]
            np.add.at(out[k, j], (e["p"].astype(np.intp), e["y"].astype(np.intp), e["x"].astype(np.intp)), 1.0)
    return out.reshape(len(centers), 2 * time_bins, height, width)


def normalize(frames: np.ndarray, normalization: dict) -> np.ndarray:
    """``log1p`` / ``clip`` (min(count, clip_max) / clip_max) / ``binary`` / ``active_mean`` (log(1 + count / m),
    ``m`` the mean of the frame's non-zero counts) / ``none``; ``frames`` is ``(n, C, H, W)``."""
    how, clip_max = normalization["method"], float(normalization["clip_max"])
    if how == "log1p":
        return np.log1p(frames)
    if how == "active_mean":
        flat = frames.reshape(frames.shape[0], -1)
        active = np.count_nonzero(flat, axis=1)
        mean = np.where(active > 0, flat.sum(axis=1) / np.maximum(active, 1), 1.0)
        return np.log1p(frames * (1.0 / mean).astype(frames.dtype).reshape(-1, 1, 1, 1))
    if how == "clip":
        return np.minimum(frames, clip_max) / clip_max
    if how == "binary":
        return np.minimum(frames, 1.0)
    if how == "none":
        return frames
    raise ValueError(f"unknown normalisation {how!r}")


def _aa_weights(n_in: int, n_out: int) -> np.ndarray:
    """``(n_out, n_in)`` weights of an antialiased bilinear (triangle) resize, align_corners=False."""
    scale = n_in / n_out
    support = scale if scale > 1 else 1.0
    inv = 1.0 / scale if scale > 1 else 1.0
    w = np.zeros((n_out, n_in), np.float64)
    for i in range(n_out):
        center = scale * (i + 0.5)
        lo, hi = max(int(center - support + 0.5), 0), min(int(center + support + 0.5), n_in)
        j = np.arange(lo, hi)
        f = np.clip(1.0 - np.abs((j - center + 0.5) * inv), 0.0, None)
        w[i, lo:hi] = f / f.sum()
    return w


def resize(frames: np.ndarray, size: int) -> np.ndarray:
    """``(..., H, W)`` -> ``(..., size, size)``, antialiased bilinear."""
    h, w = frames.shape[-2:]
    if (h, w) == (size, size):
        return frames
    wy, wx = _aa_weights(h, size), _aa_weights(w, size)
    return np.einsum("yh,...hw,xw->...yx", wy, frames.astype(np.float64), wx)


def background_activity_mask(events: np.ndarray, sensor_size, filter_us: float) -> np.ndarray:
    """The events one of whose 8 neighbouring pixels fired at most ``filter_us`` microseconds before (in array
    order): the background-activity filter of training, vectorised (each event looks up the latest earlier
    event of each neighbour by a sorted search)."""
    width, height = int(sensor_size[0]), int(sensor_size[1])
    n = len(events)
    keep = np.zeros(n, dtype=bool)
    if n == 0:
        return keep
    x, y, t = events["x"].astype(np.int64), events["y"].astype(np.int64), events["t"].astype(np.int64)
    pixel = y * width + x
    index = np.arange(n, dtype=np.int64)
    order = np.lexsort((index, pixel))  # by pixel, then time order
    keys = pixel[order] * n + index[order]
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            qx, qy = x + dx, y + dy
            inside = (qx >= 0) & (qx < width) & (qy >= 0) & (qy < height)
            q = qy * width + qx
            pos = np.searchsorted(keys, q * n + index) - 1  # the last event of pixel q before this one
            ok = inside & (pos >= 0)
            j = order[np.maximum(pos, 0)]
            ok &= pixel[j] == q
            keep |= ok & (t - t[j] <= int(round(filter_us)))
    return keep


def clips(events: np.ndarray, meta: dict, n_clips: int | None = None,
          t_range: tuple[float, float] | None = None) -> np.ndarray:
    """The model input ``(n_clips, n, C, H, W)`` float32 of ``events`` as the exported model's ``meta``
    (its ``FILE.json``) describes it."""
    binning, layout = meta["binning"], meta["input"]
    n_clips = int(binning["test_clips"] if n_clips is None else n_clips)
    if t_range is None:
        t_range = (float(events["t"][0]), float(events["t"][-1]) + 1.0) if len(events) else (0.0, 1.0)
    if meta.get("denoise_us") is not None:
        events = events[background_activity_mask(events, meta["sensor_size"], float(meta["denoise_us"]))]
    centers = clip_centers(t_range[0], t_range[1], binning, n_clips)
    x = count_frames(events, meta["sensor_size"], centers.reshape(-1), float(binning["rho_us"]),
                     int(binning.get("time_bins", 1)), binning.get("max_events"))
    x = resize(normalize(x, meta["normalization"]), int(meta["resize"]["size"]))
    if int(layout["channels"]) == 3:
        x = np.concatenate([x, np.zeros_like(x[:, :1])], axis=1)
    return x.reshape(n_clips, int(binning["n_frames"]), *x.shape[1:]).astype(np.float32)
