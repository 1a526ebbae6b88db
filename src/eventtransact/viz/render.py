"""Pictures of event data: pure functions from frames to RGB images, figures and GIF animations.

Frames are ``(2, H, W)`` arrays with channel 0 = OFF and channel 1 = ON (the layout of
:func:`~eventtransact.events.to_frames` and of the model input; a third, empty channel is ignored).
A pixel's brightness is its event count (log-scaled, shared across a figure so frames compare); its
hue is the share of ON events, from blue (all OFF) to light orange (all ON), on a neutral grey: a
colour-blind-safe pair that also separates in greyscale (ON lighter, OFF darker than the background).

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot, no window, no global
backend change), with sizes fixed in inches so a picture's pixel size is known in advance
(``figsize * dpi``); text is at least 8 pt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Background, ON and OFF colours (RGB in [0, 1]).
BACKGROUND = np.array([0.50, 0.50, 0.50])
ON_COLOR = np.array([1.00, 0.74, 0.25])  # light orange
OFF_COLOR = np.array([0.00, 0.27, 0.70])  # blue
#: Least brightness of a pixel with events, for count frames (0: background, 1: full colour).
FLOOR = 0.4

#: Figure geometry (inches) and the default resolution.
CELL_IN = 1.3  # width of one frame in a grid
LABEL_IN = 0.24  # strip under a frame for its time
GAP_IN = 0.08  # between frames
MARGIN_IN = 0.15
TITLE_IN = 0.5  # title (two lines) above a grid
FOOTER_IN = 0.3  # legend and brightness scale below it
DPI = 150
FONT_PT = 8  # smallest text
TITLE_PT = 10

__all__ = [
    "BACKGROUND",
    "ON_COLOR",
    "OFF_COLOR",
    "DPI",
    "ErrorExample",
    "GridLayout",
    "auto_vmax",
    "frame_to_rgb",
    "frames_to_rgb",
    "polarity_frames",
    "grid_layout",
    "grid_figure",
    "twin_layout",
    "twin_figure",
    "errors_figure",
    "errors_figsize",
    "draw_confusion",
    "gif_frames",
    "write_gif",
    "save_figure",
    "figure_pixels",
    "format_ms",
]


# -- frames to colours ---------------------------------------------------------------------------
def _polarities(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(OFF, ON) planes of a ``(C, H, W)`` frame, C >= 2, as float arrays >= 0."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[0] < 2:
        raise ValueError(f"expected a frame of shape (2, H, W) (OFF, ON), got {frame.shape}")
    off = np.clip(np.asarray(frame[0], dtype=np.float64), 0.0, None)
    on = np.clip(np.asarray(frame[1], dtype=np.float64), 0.0, None)
    return off, on


def auto_vmax(frames: np.ndarray, percentile: float = 99.0) -> float:
    """A shared full-brightness level for ``(..., C, H, W)`` frames: a high percentile of the non-empty
    pixels' totals (OFF + ON), at least the smallest non-zero total; 1 when every frame is empty."""
    frames = np.asarray(frames)
    if frames.size == 0 or frames.ndim < 3 or frames.shape[-3] < 2:
        return 1.0
    total = np.clip(frames[..., 0, :, :], 0, None) + np.clip(frames[..., 1, :, :], 0, None)
    nz = total[total > 0]
    if nz.size == 0:
        return 1.0
    return float(max(np.percentile(nz, percentile), nz.min()))


def frame_to_rgb(
    frame: np.ndarray, vmax: float | None = None, *, log: bool = True, floor: float | None = None
) -> np.ndarray:
    """One ``(2, H, W)`` frame -> ``(H, W, 3)`` uint8 RGB.

    A pixel with ``total`` = OFF + ON > 0 gets brightness ``a = floor + (1 - floor) * s``, with
    ``s = log1p(total) / log1p(vmax)`` (``log=False``: ``sqrt(total / vmax)``, for model inputs, which
    are normalised already and fractional where resized) clipped to 1; ``floor``
    (default :data:`FLOOR` for counts, 0 with ``log=False``) keeps a single event visible. Colour =
    ``(1 - a) * background + a * mix``, ``mix`` the ON/OFF colours weighted by the pixel's share of
    each. An empty pixel (and an empty frame) is plain background.
    """
    off, on = _polarities(frame)
    if vmax is None:
        vmax = auto_vmax(np.stack([off, on]))
    vmax = float(vmax)
    if not vmax > 0:
        raise ValueError(f"vmax must be > 0, got {vmax}")
    if floor is None:
        floor = FLOOR if log else 0.0
    if not 0.0 <= floor < 1.0:
        raise ValueError(f"floor must be in [0, 1), got {floor}")
    total = off + on
    if log:
        a = np.log1p(total) / math.log1p(vmax)
    else:
        a = np.sqrt(total / vmax)
    a = np.where(total > 0, floor + (1.0 - floor) * np.clip(a, 0.0, 1.0), 0.0)[..., None]  # (H, W, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        share_on = np.where(total > 0, on / np.where(total > 0, total, 1.0), 0.0)[..., None]
    mix = share_on * ON_COLOR + (1.0 - share_on) * OFF_COLOR  # (H, W, 3)
    rgb = (1.0 - a) * BACKGROUND + a * mix
    return np.round(rgb * 255.0).astype(np.uint8)


def polarity_frames(frames: np.ndarray) -> np.ndarray:
    """Model-input frames ``(T, C, H, W)`` -> ``(T, 2, H, W)`` OFF/ON for a picture: 2 channels as they are, the
    ``2 * time_bins`` channels of time-binned frames summed over their parts, 3 (an empty third channel, or N-EPIC's
    voxel bins) the first two."""
    frames = np.asarray(frames)
    c = frames.shape[1]
    if c > 3 and c % 2 == 0:
        return frames.reshape(frames.shape[0], c // 2, 2, *frames.shape[2:]).sum(1)
    return frames[:, :2]


def frames_to_rgb(frames: np.ndarray, vmax: float | None = None, *, log: bool = True,
                  floor: float | None = None) -> np.ndarray:
    """``(T, 2, H, W)`` frames -> ``(T, H, W, 3)`` uint8, with one shared ``vmax`` (default :func:`auto_vmax`)."""
    frames = np.asarray(frames)
    if frames.ndim != 4:
        raise ValueError(f"expected frames of shape (T, 2, H, W), got {frames.shape}")
    if vmax is None:
        vmax = auto_vmax(frames)
    if frames.shape[0] == 0:
        return np.zeros((0, frames.shape[2], frames.shape[3], 3), dtype=np.uint8)
    return np.stack([frame_to_rgb(f, vmax, log=log, floor=floor) for f in frames])


def format_ms(t_us: float) -> str:
    """Microseconds as a short millisecond string: ``1250000`` -> ``"1250"``, ``2500`` -> ``"2.5"``."""
    ms = float(t_us) / 1000.0
    if abs(ms - round(ms)) < 1e-6:
        return f"{round(ms):d}"
    if abs(ms) >= 100:
        return f"{ms:.0f}"
    if abs(ms) >= 10:
        return f"{ms:.1f}".rstrip("0").rstrip(".")
    return f"{ms:.2f}".rstrip("0").rstrip(".")


# -- figure helpers --------------------------------------------------------------------------------
def _figure(width_in: float, height_in: float, dpi: int):
    """A figure of ``round(size * dpi)`` whole pixels (a hair more, so no renderer rounds it down)."""
    from matplotlib.figure import Figure

    w, h = (round(width_in * dpi) + 1e-3) / dpi, (round(height_in * dpi) + 1e-3) / dpi
    return Figure(figsize=(w, h), dpi=dpi, facecolor="white")


def figure_pixels(fig) -> tuple[int, int]:
    """(width, height) in pixels of ``fig`` saved by :func:`save_figure` at its own dpi."""
    w, h = fig.get_size_inches()
    return int(w * fig.dpi), int(h * fig.dpi)


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) at the figure's dpi, exactly its size."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi, facecolor=fig.get_facecolor())
    return path


def _frame_axes(fig, left: float, bottom: float, width: float, height: float):
    """An axes for one image, positioned in inches from the figure's bottom-left."""
    fw, fh = fig.get_size_inches()
    ax = fig.add_axes((left / fw, bottom / fh, width / fw, height / fh))
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_linewidth(0.5)
        s.set_color("0.3")
    return ax


def _show(ax, rgb: np.ndarray) -> None:
    """Pixels as squares when the axes has room for them; filtered (no dropped events) when it has not."""
    fig = ax.get_figure()
    width_px = ax.get_position().width * fig.get_size_inches()[0] * fig.dpi
    sharp = width_px >= rgb.shape[1]
    ax.imshow(rgb, interpolation="nearest" if sharp else "antialiased", aspect="auto")


def _legend(fig, vmax: float | None, log: bool, what: str = "events per pixel") -> None:
    """ON/OFF swatches bottom left and the brightness scale bottom right, in the footer strip."""
    from matplotlib.patches import Patch

    fw, fh = fig.get_size_inches()
    handles = [
        Patch(facecolor=ON_COLOR, edgecolor="0.3", label="ON"),
        Patch(facecolor=OFF_COLOR, edgecolor="0.3", label="OFF"),
        Patch(facecolor=BACKGROUND, edgecolor="0.3", label="no event"),
    ]
    y = (FOOTER_IN / 2) / fh
    fig.legend(
        handles=handles, loc="center left", bbox_to_anchor=(MARGIN_IN / fw, y), ncol=3,
        fontsize=FONT_PT, frameon=False, handlelength=1.0, handleheight=0.9, columnspacing=0.8,
        borderaxespad=0.0, borderpad=0.0, handletextpad=0.4,
    )
    if vmax is None:
        return
    scale = f"full colour at {vmax:.3g} {what}" + (", log scale" if log else ", square-root scale")
    fig.text(1.0 - MARGIN_IN / fw, y, scale, ha="right", va="center", fontsize=FONT_PT, color="0.25")


# -- a grid of frames ------------------------------------------------------------------------------
def _balanced_cols(n: int, most: int) -> int:
    """Columns for ``n`` frames, at most ``most``, with rows as full as possible (8 -> 4 + 4, not 6 + 2)."""
    rows = math.ceil(n / most)
    return math.ceil(n / rows)


@dataclass(frozen=True)
class GridLayout:
    """Geometry of a frame grid, in inches."""

    rows: int
    cols: int
    cell_w: float
    cell_h: float
    width: float
    height: float


def grid_layout(n: int, frame_hw: tuple[int, int], ncols: int | None = None, cell_in: float = CELL_IN) -> GridLayout:
    """Rows, columns and size (inches) of a grid of ``n`` frames of ``frame_hw`` = (H, W) pixels.

    Columns default to at most 6, balanced over the rows, so a grid fits a printed page's width.
    """
    if n < 1:
        raise ValueError(f"a grid needs at least one frame, got {n}")
    cols = max(1, min(n, ncols if ncols else _balanced_cols(n, 6)))
    rows = math.ceil(n / cols)
    H, W = frame_hw
    cell_w = float(cell_in)
    cell_h = cell_w * H / W
    width = 2 * MARGIN_IN + cols * cell_w + (cols - 1) * GAP_IN
    height = TITLE_IN + rows * (cell_h + LABEL_IN) + (rows - 1) * GAP_IN + FOOTER_IN
    return GridLayout(rows, cols, cell_w, cell_h, round(width, 4), round(height, 4))


def grid_figure(
    frames: np.ndarray,
    labels: Sequence[str],
    *,
    title: str = "",
    ncols: int | None = None,
    vmax: float | None = None,
    log: bool = True,
    dpi: int = DPI,
    cell_in: float = CELL_IN,
):
    """A grid of ``(T, 2, H, W)`` count frames, ``labels[k]`` (e.g. the frame's time) under frame ``k``.

    All frames share one brightness scale (``vmax``, default :func:`auto_vmax`); empty frames are
    plain background with their label. Returns a matplotlib Figure (save with :func:`save_figure`).
    """
    frames = np.asarray(frames)
    if frames.ndim != 4:
        raise ValueError(f"expected frames of shape (T, 2, H, W), got {frames.shape}")
    if len(labels) != frames.shape[0]:
        raise ValueError(f"{len(labels)} labels for {frames.shape[0]} frames")
    lay = grid_layout(frames.shape[0], frames.shape[2:], ncols, cell_in)
    vmax = auto_vmax(frames) if vmax is None else float(vmax)
    rgb = frames_to_rgb(frames, vmax, log=log)
    fig = _figure(lay.width, lay.height, dpi)
    fw, fh = fig.get_size_inches()
    for k in range(frames.shape[0]):
        r, c = divmod(k, lay.cols)
        left = MARGIN_IN + c * (lay.cell_w + GAP_IN)
        top = TITLE_IN + r * (lay.cell_h + LABEL_IN + GAP_IN)
        bottom = fh - top - lay.cell_h
        ax = _frame_axes(fig, left, bottom, lay.cell_w, lay.cell_h)
        _show(ax, rgb[k])
        ax.set_xlabel(labels[k], fontsize=FONT_PT, labelpad=2)
    if title:
        fig.text(MARGIN_IN / fw, 1.0 - 0.08 / fh, title, ha="left", va="top", fontsize=TITLE_PT)
    _legend(fig, vmax, log)
    return fig


# -- the twin view (the paper's Fig. 3) ------------------------------------------------------------
ROW_LABEL_IN = 1.6  # left column of the twin figure for the view's settings


def twin_layout(n: int, frame_hw: tuple[int, int], ncols: int | None = None, cell_in: float = 1.0,
                views: int = 2) -> GridLayout:
    """Geometry of :func:`twin_figure`: blocks of ``views`` rows (view, twin), ``cols`` frames wide."""
    if n < 1:
        raise ValueError(f"a clip needs at least one frame, got {n}")
    cols = max(1, min(n, ncols if ncols else _balanced_cols(n, 8)))
    blocks = math.ceil(n / cols)
    H, W = frame_hw
    cell_w = float(cell_in)
    cell_h = cell_w * H / W
    block_h = views * cell_h + (views - 1) * GAP_IN + LABEL_IN
    width = ROW_LABEL_IN + MARGIN_IN + cols * cell_w + (cols - 1) * GAP_IN
    height = TITLE_IN + blocks * block_h + (blocks - 1) * 2 * GAP_IN + FOOTER_IN
    return GridLayout(blocks * views, cols, cell_w, cell_h, round(width, 4), round(height, 4))


def twin_figure(
    views: Sequence[np.ndarray],
    view_labels: Sequence[str],
    frame_labels: Sequence[str],
    *,
    title: str = "",
    ncols: int | None = None,
    vmax: float | None = None,
    log: bool = False,
    dpi: int = DPI,
    cell_in: float = 1.0,
):
    """Views of one clip frame by frame: one row per view (``(n, C, H, W)`` each, same frame times),
    ``view_labels[i]`` left of view ``i`` (e.g. its ``rho`` and the fraction of events dropped),
    ``frame_labels[k]`` under frame ``k``. Long clips wrap into blocks of ``ncols`` frames.

    The views share one brightness scale, so a coarser window shows as denser frames. Model inputs
    are already normalised (``log1p`` by default), hence ``log=False`` (a square-root scale).
    """
    views = [np.asarray(v) for v in views]
    if not views:
        raise ValueError("twin_figure needs at least one view")
    n = views[0].shape[0]
    for v in views:
        if v.ndim != 4 or v.shape[0] != n or v.shape[2:] != views[0].shape[2:]:
            raise ValueError(f"every view must be (n, C, H, W) with the same n, H, W; got {[x.shape for x in views]}")
    if len(view_labels) != len(views) or len(frame_labels) != n:
        raise ValueError(f"{len(view_labels)} view labels for {len(views)} views, {len(frame_labels)} frame labels for {n} frames")
    H, W = views[0].shape[2:]
    lay = twin_layout(n, (H, W), ncols, cell_in, views=len(views))
    views = [polarity_frames(v) for v in views]
    vmax = auto_vmax(np.stack(views)) if vmax is None else float(vmax)
    rgbs = [frames_to_rgb(v, vmax, log=log) for v in views]
    fig = _figure(lay.width, lay.height, dpi)
    fw, fh = fig.get_size_inches()
    nv = len(views)
    block_h = nv * lay.cell_h + (nv - 1) * GAP_IN + LABEL_IN
    for k in range(n):
        b, c = divmod(k, lay.cols)
        left = ROW_LABEL_IN + c * (lay.cell_w + GAP_IN)
        block_top = TITLE_IN + b * (block_h + 2 * GAP_IN)
        for i in range(nv):
            top = block_top + i * (lay.cell_h + GAP_IN)
            ax = _frame_axes(fig, left, fh - top - lay.cell_h, lay.cell_w, lay.cell_h)
            _show(ax, rgbs[i][k])
            if i == nv - 1:
                ax.set_xlabel(frame_labels[k], fontsize=FONT_PT, labelpad=2)
            if c == 0:
                fig.text((ROW_LABEL_IN - 0.1) / fw, 1.0 - (top + lay.cell_h / 2) / fh, view_labels[i],
                         ha="right", va="center", fontsize=FONT_PT, linespacing=1.3)
    if title:
        fig.text(MARGIN_IN / fw, 1.0 - 0.08 / fh, title, ha="left", va="top", fontsize=TITLE_PT)
    _legend(fig, vmax, log, what="(model input value)")
    return fig


# -- a trained model's errors ----------------------------------------------------------------------
CM_CELL_IN = 0.42  # per class of the confusion matrix
CM_NAMES_IN = 1.25  # class names left of it (and, rotated, under it)
ERR_CELL_IN = 0.62  # height of a misclassified clip's frame
ERR_LABEL_IN = 0.36  # two lines above each clip
ERR_TEXT_IN = 3.6  # the least width of the clips column (for its labels)


def errors_figsize(n_classes: int, n_clips: int, frames_shown: int, aspect: float = 1.0) -> tuple[float, float, float]:
    """(width, height, confusion-matrix side) in inches of :func:`errors_figure` for ``n_clips`` clips
    of ``frames_shown`` frames each, of width/height ``aspect``."""
    cm_side = max(2.2, CM_CELL_IN * n_classes)
    cm_w = CM_NAMES_IN + cm_side
    cell_w = ERR_CELL_IN * aspect
    clips_w = max(ERR_TEXT_IN, frames_shown * cell_w + (frames_shown - 1) * GAP_IN) if n_clips else ERR_TEXT_IN
    width = MARGIN_IN + cm_w + 0.45 + clips_w + MARGIN_IN
    clips_h = n_clips * (ERR_CELL_IN + ERR_LABEL_IN + GAP_IN)
    height = TITLE_IN + max(cm_side + CM_NAMES_IN + 0.2, clips_h + 0.1) + FOOTER_IN
    return round(width, 4), round(height, 4), cm_side


def draw_confusion(ax, cm: np.ndarray, class_names: Sequence[str]) -> None:
    """Row-normalised confusion matrix (rows = true class) with the counts written in the cells."""
    cm = np.asarray(cm)
    n = len(class_names)
    norm = cm / np.clip(cm.sum(1, keepdims=True), 1, None)
    ax.imshow(norm, cmap="Blues", vmin=0, vmax=1, interpolation="nearest", aspect="auto")
    for i in range(n):
        for j in range(n):
            v = int(cm[i, j])
            if v:
                ax.text(j, i, str(v), ha="center", va="center", fontsize=FONT_PT,
                        color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(n), class_names, rotation=45, ha="right", rotation_mode="anchor", fontsize=FONT_PT)
    ax.set_yticks(range(n), class_names, fontsize=FONT_PT)
    ax.set_xlabel("predicted", fontsize=FONT_PT + 1)
    ax.set_ylabel("true", fontsize=FONT_PT + 1)
    ax.tick_params(length=2)


@dataclass(frozen=True)
class ErrorExample:
    """One misclassified recording: frames of one of its clips ``(n, C, H, W)`` and what was said about it."""

    frames: np.ndarray
    true: str
    pred: str
    prob: float
    name: str = ""


def _spread(n: int, k: int) -> np.ndarray:
    """``min(n, k)`` evenly spaced indices into ``n`` frames, first and last included."""
    return np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))


def errors_figure(
    cm: np.ndarray,
    class_names: Sequence[str],
    examples: Sequence[ErrorExample],
    *,
    title: str = "",
    frames_per_clip: int = 6,
    n_errors: int | None = None,
    unit: str = "recordings",
    dpi: int = DPI,
):
    """The confusion matrix beside a few misclassified clips, each with its true and predicted class.

    Each example shows up to ``frames_per_clip`` evenly spaced frames of its clip (model input, one
    brightness scale per clip). ``n_errors``: misclassified samples in all (default: off the
    diagonal of ``cm``), for the caption; ``unit``: what ``cm`` counts (``recordings`` or ``windows``).
    """
    cm = np.asarray(cm)
    n = len(class_names)
    if cm.shape != (n, n):
        raise ValueError(f"confusion matrix of shape {cm.shape} for {n} classes")
    if frames_per_clip < 1:
        raise ValueError(f"frames_per_clip must be >= 1, got {frames_per_clip}")
    n_clips = len(examples)
    shapes = {np.asarray(ex.frames).shape[1:] for ex in examples}
    if len(shapes) > 1:
        raise ValueError(f"the examples' frames differ in shape: {sorted(shapes)}")
    n_frames = min(np.asarray(ex.frames).shape[0] for ex in examples) if examples else 1
    shown = len(_spread(n_frames, frames_per_clip))
    H, W = next(iter(shapes))[1:] if shapes else (1, 1)
    width, height, cm_side = errors_figsize(n, n_clips, shown, W / H)
    fig = _figure(width, height, dpi)
    width, height = fig.get_size_inches()
    cm_left, cm_top = MARGIN_IN + CM_NAMES_IN, TITLE_IN + 0.1
    ax = fig.add_axes((cm_left / width, 1.0 - (cm_top + cm_side) / height, cm_side / width, cm_side / height))
    draw_confusion(ax, cm, class_names)
    total = int(cm.sum())
    acc = float(np.trace(cm)) / max(total, 1)
    n_errors = total - int(np.trace(cm)) if n_errors is None else int(n_errors)
    shown_note = f"; the {n_clips} most confident at right" if n_clips else ""
    head = (title + "\n" if title else "") + \
        f"test accuracy {100 * acc:.1f} % ({total} {unit}, {n_errors} misclassified{shown_note})"
    # the caption of the right column is in the title's second line: nothing is drawn beside the title
    fig.text(MARGIN_IN / width, 1.0 - 0.06 / height, head, ha="left", va="top", fontsize=TITLE_PT)
    x0 = MARGIN_IN + CM_NAMES_IN + cm_side + 0.45
    if not n_clips:
        what = f"no misclassified {unit}" if not n_errors else f"{n_errors} misclassified (none drawn)"
        fig.text(x0 / width, 1.0 - (TITLE_IN + 0.2) / height, what, ha="left", va="top", fontsize=TITLE_PT)
        return fig
    cell_w, cell_h = ERR_CELL_IN * W / H, ERR_CELL_IN
    for r, ex in enumerate(examples):
        fr = np.asarray(ex.frames)
        idx = _spread(fr.shape[0], frames_per_clip)
        rgb = frames_to_rgb(polarity_frames(fr[idx]), log=False)
        top = TITLE_IN + 0.1 + r * (cell_h + ERR_LABEL_IN + GAP_IN) + ERR_LABEL_IN
        text = (f"{ex.name}\n" if ex.name else "") + f"true {ex.true}, predicted {ex.pred} (p = {ex.prob:.2f})"
        fig.text(x0 / width, 1.0 - (top - 0.03) / height, text, ha="left", va="bottom", fontsize=FONT_PT,
                 linespacing=1.2)
        for c in range(len(idx)):
            a = _frame_axes(fig, x0 + c * (cell_w + GAP_IN), height - top - cell_h, cell_w, cell_h)
            _show(a, rgb[c])
    _legend(fig, None, False)
    return fig


# -- animations ------------------------------------------------------------------------------------
def _font(size: int):
    from PIL import ImageFont

    try:
        from matplotlib import font_manager

        return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)
    except Exception:  # pragma: no cover - matplotlib ships DejaVu Sans; this is a fallback
        return ImageFont.load_default()


def gif_frames(
    images: Sequence[np.ndarray],
    labels: Sequence[str],
    *,
    min_side: int = 256,
    legend: bool = True,
) -> list:
    """RGB images ``(H, W, 3)`` -> PIL images enlarged (nearest) to at least ``min_side`` pixels on
    their long side, with ``labels[k]`` in a strip under image ``k`` (and an ON/OFF key)."""
    from PIL import Image, ImageDraw

    if len(images) != len(labels):
        raise ValueError(f"{len(labels)} labels for {len(images)} images")
    out = []
    for img, text in zip(images, labels, strict=True):
        img = np.asarray(img, dtype=np.uint8)
        H, W = img.shape[:2]
        up = max(1, math.ceil(min_side / max(H, W)))
        big = np.repeat(np.repeat(img, up, axis=0), up, axis=1)
        strip = gif_strip_px(big.shape[1])
        canvas = Image.new("RGB", (big.shape[1], big.shape[0] + strip), "white")
        canvas.paste(Image.fromarray(big), (0, 0))
        draw = ImageDraw.Draw(canvas)
        font = _font(strip - 8)
        draw.text((4, big.shape[0] + 3), text, fill=(0, 0, 0), font=font)
        if legend:
            x = big.shape[1] - 4
            for word, color in (("OFF", OFF_COLOR), ("ON", ON_COLOR)):
                w = draw.textlength(word, font=font)
                x -= w
                draw.rectangle((x - 2, big.shape[0] + 2, x + w + 2, big.shape[0] + strip - 2),
                               fill=tuple(int(round(255 * v)) for v in BACKGROUND))
                draw.text((x, big.shape[0] + 3), word, fill=tuple(int(round(255 * v)) for v in color), font=font)
                x -= 8
        out.append(canvas)
    return out


def gif_strip_px(width: int) -> int:
    """Height of the label strip under a GIF frame ``width`` pixels wide."""
    return 22 if width >= 200 else 16


def write_gif(images: Sequence, path: str | Path, *, fps: float = 10.0) -> Path:
    """Write PIL images (see :func:`gif_frames`) as a looping GIF at ``fps`` frames per second,
    with one palette for all frames (no flicker)."""
    from PIL import Image

    if not images:
        raise ValueError("a GIF needs at least one frame")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = images[0].size
    # one palette from a sample of every frame, plus the fixed colours
    sample = Image.new("RGB", (w, h * min(len(images), 16)))
    step = max(1, len(images) // 16)
    for i, im in enumerate(images[::step][:16]):
        sample.paste(im, (0, i * h))
    palette = sample.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    duration = max(20, int(round(1000.0 / fps)))
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=duration, loop=0,
                   disposal=1, optimize=False)
    return path
