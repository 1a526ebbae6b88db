"""Clip averaging, the one way a recording is predicted: ``n_clips`` clips uniformly spaced over it (or over
a time window of it), each binned as at test time, softmax probabilities averaged. Shared by the
LightningModule's test/predict steps, ``eventtransact predict``, ``show-errors`` and exported models."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from eventtransact.data.transforms import FrameSpec

__all__ = ["average_clip_probabilities", "check_shifts", "predict_recording", "recording_clips", "shifted_views"]


def average_clip_probabilities(logits: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Logits ``(..., k, classes)`` of ``k`` clips -> class probabilities averaged over the clips ``(..., classes)``.

    A torch tensor gives a tensor (same dtype and device), anything else a float64 NumPy array.
    """
    if hasattr(logits, "softmax"):
        return logits.softmax(-1).mean(-2)
    z = np.asarray(logits, dtype=np.float64)
    z = np.exp(z - z.max(-1, keepdims=True))
    return (z / z.sum(-1, keepdims=True)).mean(-2)


def check_shifts(shifts: Any, name: str = "test_shifts") -> list[tuple[int, int]]:
    """``shifts`` as a list of whole-pixel ``(dx, dy)`` pairs; anything else is refused, naming ``name``."""
    if isinstance(shifts, (str, bytes)) or not hasattr(shifts, "__iter__"):
        raise ValueError(f"{name} must be a list of [dx, dy] pixel offsets, got {shifts!r}")
    out = []
    for s in shifts:
        pair = list(s) if hasattr(s, "__iter__") and not isinstance(s, (str, bytes)) else None
        if pair is None or len(pair) != 2 or any(
                isinstance(v, bool) or not isinstance(v, (int, float, np.integer)) or int(v) != v for v in pair):
            raise ValueError(f"{name} must be a list of [dx, dy] whole-pixel offsets, got the entry {s!r}")
        out.append((int(pair[0]), int(pair[1])))
    if not out:
        raise ValueError(f"{name} is empty: give at least one [dx, dy] offset ([0, 0] is the clip as it is)")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} repeats an offset: {out}")
    return out


def shifted_views(clips: torch.Tensor, shifts: Sequence[tuple[int, int]]) -> torch.Tensor:
    """Clips ``(B, k, n, C, H, W)`` -> ``(B, k * len(shifts), n, C, H, W)``: every clip moved by each whole-pixel
    ``(dx, dy)`` (x to the right, y down), the pixels moved in from outside the frame empty. Empty is 0 in every
    frame normalisation (no events), so a shift of the frames is a shift of the events at the frame's scale."""
    import torch
    import torch.nn.functional as F

    H, W = int(clips.shape[-2]), int(clips.shape[-1])
    views = []
    for dx, dy in shifts:
        if abs(dx) >= W or abs(dy) >= H:
            raise ValueError(f"shift ({dx}, {dy}) moves a {H}x{W} frame out of view: offsets must be below its sides")
        padded = F.pad(clips, (max(dx, 0), max(-dx, 0), max(dy, 0), max(-dy, 0)))
        views.append(padded[..., max(-dy, 0):max(-dy, 0) + H, max(-dx, 0):max(-dx, 0) + W])
    return torch.stack(views, dim=2).flatten(1, 2)


def recording_clips(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    frames: FrameSpec,
    n_clips: int = 5,
    t_range: tuple[float, float] | None = None,
    denoise_us: float | None = None,
) -> torch.Tensor:
    """The ``n_clips`` test-time clips ``(n_clips, n, C, H, W)`` of ``events`` over ``t_range`` (default:
    first event to one microsecond past the last), as :class:`~eventtransact.data.dataset.ClipDataset` makes them;
    ``denoise_us``: the background-activity filter of training (the data module's ``denoise_us``) runs first,
    the clips stay where the unfiltered recording puts them."""
    from eventtransact.data.clips import uniform_clip_centers
    from eventtransact.data.transforms import make_clip

    if n_clips < 1:
        raise ValueError(f"n_clips must be >= 1, got {n_clips}")
    if t_range is None:
        t = events["t"]
        t_range = (float(t[0]), float(t[-1]) + 1.0) if t.shape[0] else (0.0, 1.0)
    if denoise_us is not None:
        from eventtransact.events.filters import background_activity_filter

        events = background_activity_filter(events, sensor_size, denoise_us)
    centers = uniform_clip_centers(t_range[0], t_range[1], frames.n_frames, frames.spacing_us, frames.rho_us, n_clips)
    lo, hi = centers.min() - frames.rho_us / 2, centers.max() + frames.rho_us / 2
    t = events["t"]
    ev = events[int(np.searchsorted(t, lo - 1, "left")) : int(np.searchsorted(t, hi + 1, "left"))]  # wider than the windows
    clip = make_clip(ev, sensor_size, centers.reshape(-1), frames)  # (n_clips * n, C, H, W)
    return clip.reshape(n_clips, frames.n_frames, *clip.shape[1:])


def _logits(model: Callable[[Any], Any], clips: torch.Tensor) -> np.ndarray:
    out = model(clips)
    out = getattr(out, "logits", out)  # a VTN's output, or plain logits
    if hasattr(out, "detach"):
        out = out.detach().float().cpu().numpy()
    return np.asarray(out, dtype=np.float64)


def predict_recording(
    model: Callable[[Any], Any],
    events: np.ndarray,
    sensor_size: tuple[int, int],
    frames: FrameSpec,
    n_clips: int = 5,
    t_range: tuple[float, float] | None = None,
    denoise_us: float | None = None,
) -> np.ndarray:
    """Class probabilities ``(classes,)`` of a recording (or its ``t_range``): :func:`recording_clips` through
    ``model`` (a VTN, a LightningModule or an exported model: clips -> logits), averaged over the clips.
    Non-finite logits are an error."""
    import torch

    with torch.inference_mode():
        logits = _logits(model, recording_clips(events, sensor_size, frames, n_clips, t_range, denoise_us))
    if not np.isfinite(logits).all():
        raise FloatingPointError("the model gave non-finite logits (NaN/Inf) for this recording")
    return average_clip_probabilities(logits)
