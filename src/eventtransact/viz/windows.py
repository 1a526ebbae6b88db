"""Where the frames of a picture lie in a recording, and rendering events to a frame grid or GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

DEFAULT_FRAMES = 12
DEFAULT_GIF_FRAMES = 40


def frame_windows(
    t_start: int,
    t_end: int,
    n_frames: int,
    *,
    window_ms: float | None = None,
    spacing_ms: float | None = None,
    start_ms: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Frame centres (us) and window (us) for ``show``: ``n_frames`` windows from ``start_ms`` after
    ``t_start``. Without ``window_ms`` they tile the rest of ``[t_start, t_end)``; windows are
    ``spacing_ms`` apart (default: adjacent). Windows past the end are allowed (they are empty)."""
    if n_frames < 1:
        raise ValueError(f"--frames must be >= 1, got {n_frames}")
    if start_ms < 0:
        raise ValueError(f"--start-ms must be >= 0, got {start_ms}")
    for name, v in (("--window-ms", window_ms), ("--spacing-ms", spacing_ms)):
        if v is not None and not v > 0:
            raise ValueError(f"{name} must be > 0 milliseconds, got {v}")
    lo = t_start + start_ms * 1000.0
    if window_ms is None:
        if spacing_ms is not None:
            window_us = spacing_ms * 1000.0
        else:
            rest = t_end - lo
            window_us = rest / n_frames if rest > 0 else 1000.0  # past the end or empty: 1 ms windows
    else:
        window_us = window_ms * 1000.0
    spacing_us = window_us if spacing_ms is None else spacing_ms * 1000.0
    centers = lo + window_us / 2.0 + spacing_us * np.arange(n_frames, dtype=np.float64)
    return centers, float(window_us)


def span_labels(centers: np.ndarray, window_us: float, t0: float) -> list[str]:
    """``"a–b ms"`` under each frame: its window relative to ``t0`` (the recording's start)."""
    from eventtransact.viz.render import format_ms

    return [f"{format_ms(c - window_us / 2 - t0)}–{format_ms(c + window_us / 2 - t0)} ms" for c in centers]


def render_events(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    t_range: tuple[int, int],
    out: Path,
    *,
    title: str,
    frames: int | None = None,
    window_ms: float | None = None,
    spacing_ms: float | None = None,
    start_ms: float = 0.0,
    ncols: int | None = None,
    fps: float = 10.0,
    dpi: int | None = None,
) -> Path:
    """Render ``events`` over ``t_range`` to ``out`` (a frame grid, or a GIF for ``.gif``)."""
    from eventtransact.events import to_frames
    from eventtransact.viz import render

    gif = out.suffix.lower() == ".gif"
    n = frames or (DEFAULT_GIF_FRAMES if gif else DEFAULT_FRAMES)
    t0, t1 = t_range
    centers, window_us = frame_windows(t0, t1, n, window_ms=window_ms, spacing_ms=spacing_ms, start_ms=start_ms)
    counts = to_frames(events, sensor_size, centers, window_us)  # (n, 2, H, W)
    labels = span_labels(centers, window_us, t0)
    if gif:
        vmax = render.auto_vmax(counts)
        images = render.gif_frames(list(render.frames_to_rgb(counts, vmax)), labels)
        return render.write_gif(images, out, fps=fps)
    spacing = window_us if spacing_ms is None else spacing_ms * 1000.0
    every = "" if spacing == window_us else f", every {render.format_ms(spacing)} ms"
    sub = f"{n} frames of {render.format_ms(window_us)} ms{every}; times from the first event"
    fig = render.grid_figure(counts, labels, title=f"{title}\n{sub}", ncols=ncols, dpi=dpi or render.DPI)
    return render.save_figure(fig, out)
