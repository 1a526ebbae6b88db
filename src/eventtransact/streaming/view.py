"""The live view of ``eventtransact stream``: for every decision, the newest frame the model was given, with the
label, confidence and stream time, shown in an OpenCV window (``--view``) and/or written to a video file
(``--video out.mp4``, headless), one picture per decision.

The picture is :func:`render_decision` of the frame exactly as the model saw it (the recogniser's
``frame_hook`` hands over every frame it bins), scaled up by whole pixels (nearest neighbour) above a banner
with the text. OpenCV comes with the ``video`` extra (``opencv-python-headless``: videos only); a window needs
the GUI build (``pip install opencv-python``) and a display.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from eventtransact.streaming.types import Decision

__all__ = ["BANNER_PX", "FrameView", "ViewError", "check_view", "picture_region", "render_decision", "render_frame"]

#: Height of the banner above the frame (label, confidence, time).
BANNER_PX = 28


class ViewError(RuntimeError):
    """The view cannot run here (no OpenCV, no window support, no display, an unwritable video)."""


def _cv2():
    try:
        import cv2
    except ImportError:
        raise ViewError("--view and --video need OpenCV: pip install 'eventtransact[video]' (videos) or "
                        "pip install opencv-python (a window)") from None
    return cv2


def check_view(window: bool) -> None:
    """Raise :class:`ViewError` when the view cannot run here: no OpenCV, or (``window``) no window support or no
    display. Opens nothing."""
    cv2 = _cv2()
    if window:
        if re.search(r"GUI:\s+NONE", cv2.getBuildInformation()):
            raise ViewError("--view: this OpenCV has no window support (opencv-python-headless, the video extra); "
                            "pip install opencv-python for a window, or write the pictures with --video out.mp4")
        if os.name != "nt" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewError("--view: no display (DISPLAY is not set); run it on a desktop, under a virtual display "
                            "(xvfb-run), or write the pictures with --video out.mp4")


def render_frame(frame, scale: int) -> np.ndarray:
    """A model-input frame ``(C, H, W)`` -> ``(H * scale, W * scale, 3)`` uint8 RGB (OFF blue, ON orange, as the
    project's pictures; see :mod:`eventtransact.viz.render`)."""
    from eventtransact.viz.render import frame_to_rgb, polarity_frames

    x = np.asarray(frame.detach().float().cpu().numpy() if hasattr(frame, "detach") else frame, dtype=np.float64)
    rgb = frame_to_rgb(polarity_frames(x[None])[0], log=False) if x.shape[0] >= 2 else np.repeat(
        (np.clip(x[0] / max(float(x.max()), 1e-12), 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2)
    return np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)


def render_decision(frame, decision: Decision, *, scale: int, min_confidence: float = 0.0) -> np.ndarray:
    """The picture of one decision: a banner (label, confidence, stream time) above :func:`render_frame` of the
    newest frame of its clip; ``(BANNER_PX + H * scale, W * scale, 3)`` uint8 **BGR** (OpenCV's order)."""
    cv2 = _cv2()
    body = render_frame(frame, scale)[..., ::-1]  # RGB -> BGR
    h, w = body.shape[:2]
    banner = np.zeros((BANNER_PX, w, 3), dtype=np.uint8)
    label = decision.label if decision.confidence >= min_confidence else "none"
    text = f"{label} {decision.confidence:.2f}  t={decision.t_us / 1e6:.2f}s"
    font_scale = max(0.3, min(0.6, w / 420))
    cv2.putText(banner, text, (4, BANNER_PX - 9), cv2.FONT_HERSHEY_SIMPLEX, font_scale, (255, 255, 255), 1, cv2.LINE_AA)
    return np.ascontiguousarray(np.concatenate([banner, body], axis=0))


def picture_region(picture: np.ndarray) -> np.ndarray:
    """The frame part of a picture (below the banner)."""
    return picture[BANNER_PX:]


class FrameView:
    """Show and/or write one picture per decision of recogniser ``rec``.

    Args:
        rec: the :class:`~eventtransact.streaming.StreamingRecognizer` (its ``frame_hook`` is set).
        window: show a window (``--view``); needs OpenCV with GUI support and a display.
        video: write the pictures to this file (``--video``; ``.mp4``: mp4v, ``.avi``: MJPG), at one picture per
            hop of stream time, so the video plays at the stream's speed.
        scale: whole-pixel magnification of the model's frame (default: up to about 384 pixels wide).
    """

    def __init__(self, rec, *, window: bool = False, video: str | os.PathLike | None = None, scale: int | None = None,
                 min_confidence: float = 0.0, title: str = "eventtransact stream") -> None:
        self.cv2 = _cv2()
        self.rec = rec
        self.window = bool(window)
        self.title = title
        self.min_confidence = float(min_confidence)
        size = int(rec.spec.img_size)
        self.scale = int(scale) if scale else max(1, 384 // size)
        self._frames: dict[int, object] = {}
        self.pictures = 0
        self.closed_by_user = False
        self._writer = None
        self.video = None if video is None else Path(video)
        if self.window:
            self._check_window()
        rec.frame_hook = self._on_frames

    def _check_window(self) -> None:
        cv2 = self.cv2
        check_view(window=True)
        try:
            cv2.namedWindow(self.title, cv2.WINDOW_AUTOSIZE)
        except cv2.error as err:
            raise ViewError(f"--view: OpenCV could not open a window ({str(err).strip().splitlines()[-1]})") from None

    def _on_frames(self, ks: list[int], x) -> None:
        """Keep the frames of the grid indices ``ks`` just binned (``x``: ``(m, C, H, W)``), the newest few only."""
        for k, frame in zip(ks, x, strict=True):
            self._frames[int(k)] = frame
        if len(self._frames) > 2 * int(self.rec.n):
            for k in sorted(self._frames)[: len(self._frames) - int(self.rec.n)]:
                del self._frames[k]

    def frame_of(self, decision: Decision):
        """The newest frame of ``decision``'s clip, as the model saw it."""
        k = round(decision.t_us / self.rec.spacing)
        frame = self._frames.get(k)
        if frame is None:  # pragma: no cover - every decision bins its newest frame
            raise ViewError(f"no frame kept for the decision at t={decision.t_us:g} us")
        return frame

    def show(self, decisions: list[Decision]) -> None:
        for d in decisions:
            picture = render_decision(self.frame_of(d), d, scale=self.scale, min_confidence=self.min_confidence)
            if self.video is not None:
                self._write(picture)
            if self.window:
                self.cv2.imshow(self.title, picture)
                if self.cv2.waitKey(1) & 0xFF in (ord("q"), 27):  # q or Esc closes the view (and ends the stream)
                    self.closed_by_user = True
            self.pictures += 1

    def _write(self, picture: np.ndarray) -> None:
        cv2 = self.cv2
        if self._writer is None:
            fps = 1e6 / float(self.rec.hop_us)
            codec = "MJPG" if self.video.suffix.lower() == ".avi" else "mp4v"
            self._writer = cv2.VideoWriter(str(self.video), cv2.VideoWriter_fourcc(*codec), fps,
                                           (picture.shape[1], picture.shape[0]))
            if not self._writer.isOpened():
                self._writer = None
                raise ViewError(f"--video {self.video}: OpenCV cannot write this file (use .mp4 or .avi)")
        self._writer.write(picture)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self.window:
            try:
                self.cv2.destroyWindow(self.title)
            except self.cv2.error:  # pragma: no cover - already gone
                pass
        self.rec.frame_hook = None
