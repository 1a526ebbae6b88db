"""Videos as input of the simulator: decode (OpenCV), crop and resize to a sensor, cut into recordings.

The simulator core (:func:`~eventtransact.events.simulate.video_to_events`) turns frames into events; this
module supplies the frames of a video file and cuts the simulated stream of a long video into recordings
of fixed length (the "video to events" route to more training data, Gehrig et al., CVPR 2020). OpenCV is
the optional ``video`` extra and is imported only here, when a video is read.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eventtransact.events.simulate import DEFAULT_CONFIG, SimulatorConfig, video_to_events
from eventtransact.events.types import EventStream

__all__ = ["Crop", "VideoFrames", "read_video", "segment_starts", "cut_segments", "simulate_video"]


@dataclass(frozen=True)
class Crop:
    """A rectangle of the video, in pixels: left ``x``, top ``y``, width ``w``, height ``h``."""

    x: int
    y: int
    w: int
    h: int

    def check(self, width: int, height: int, source: str) -> None:
        """The crop lies inside a ``width`` x ``height`` frame and is not empty."""
        if self.w < 1 or self.h < 1 or self.x < 0 or self.y < 0:
            raise ValueError(f"{source}: crop {self} must have x, y >= 0 and w, h >= 1")
        if self.x + self.w > width or self.y + self.h > height:
            raise ValueError(f"{source}: crop {self} reaches ({self.x + self.w}, {self.y + self.h}), outside the "
                             f"{width}x{height} frames")


@dataclass(frozen=True)
class VideoFrames:
    """Grey frames of one crop of a video: ``frames`` (T, H, W) uint8 at ``fps``; ``frame_size`` is the
    video's (width, height) before cropping."""

    frames: np.ndarray
    fps: float
    crop: Crop
    frame_size: tuple[int, int]


def _cv2():
    try:
        import cv2
    except ImportError as err:
        raise ImportError("reading a video needs OpenCV: pip install 'eventtransact[video]' "
                          "(opencv-python-headless)") from err
    return cv2


#: The most bytes of decoded (cropped, resized) frames :func:`read_video` keeps by default.
MAX_FRAME_BYTES = 4 << 30


def read_video(path: str | Path, crops: Sequence[Crop] | None = None, size: tuple[int, int] | None = None,
               *, fps: float | None = None, max_frames: int | None = None,
               max_bytes: int = MAX_FRAME_BYTES) -> list[VideoFrames]:
    """The grey frames of ``path``, one :class:`VideoFrames` per crop (``None``: the whole frame), each
    resized to ``size`` (width, height; area averaging) when given.

    ``fps`` overrides the rate the file states (required when it states none). Frames are converted one
    at a time, so memory holds only the cropped, resized frames; more than ``max_bytes`` of them is an
    error naming the file (a smaller ``size`` or ``max_frames`` reads it).
    """
    cv2 = _cv2()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"video not found: {path}")
    if size is not None and (size[0] < 1 or size[1] < 1):
        raise ValueError(f"{path}: size must be (width, height) >= 1, got {size}")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ValueError(f"{path}: OpenCV cannot open this file as a video")
        stated = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        rate = stated if fps is None else float(fps)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{path}: the file states no frame rate ({stated!r}); pass fps")
        width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        boxes = list(crops) if crops else [Crop(0, 0, width, height)]
        for box in boxes:
            box.check(width, height, str(path))
        out: list[list[np.ndarray]] = [[] for _ in boxes]
        per_frame = sum((size[0] * size[1]) if size is not None else b.w * b.h for b in boxes)
        while max_frames is None or len(out[0]) < max_frames:
            if (len(out[0]) + 1) * per_frame > max_bytes:
                raise ValueError(
                    f"{path}: more than {max_bytes / 2**30:.1f} GiB of frames after {len(out[0])} frames "
                    f"({per_frame:,} bytes each over {len(boxes)} crop(s)); resize to a smaller size, read fewer "
                    "frames (max_frames) or fewer crops")
            ok, frame = cap.read()
            if not ok:
                break
            if frame.shape[1] != width or frame.shape[0] != height:
                raise ValueError(f"{path}: frame {len(out[0])} is {frame.shape[1]}x{frame.shape[0]}, the file "
                                 f"states {width}x{height}")
            grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            for box, frames in zip(boxes, out, strict=True):
                part = grey[box.y:box.y + box.h, box.x:box.x + box.w]
                frames.append(part if size is None else cv2.resize(part, size, interpolation=cv2.INTER_AREA))
    finally:
        cap.release()
    if len(out[0]) < 2:
        raise ValueError(f"{path}: {len(out[0])} frame(s) decoded; a video needs at least 2")
    return [VideoFrames(np.stack(frames), rate, box, (width, height)) for box, frames in zip(boxes, out, strict=True)]


def segment_starts(t_first: int, t_last: int, length_us: int, stride_us: int) -> list[int]:
    """Starts of the whole segments ``[t0, t0 + length)`` every ``stride`` from ``t_first`` that end by
    ``t_last`` (1 us of slack for the rounding of frame times)."""
    if length_us <= 0 or stride_us <= 0:
        raise ValueError(f"segment length and stride must be >= 1 us, got {length_us} and {stride_us}")
    return list(range(int(t_first), int(t_last) + 2 - length_us, stride_us))


def cut_segments(stream: EventStream, length_us: int, stride_us: int) -> Iterator[tuple[int, EventStream]]:
    """``stream`` cut into recordings ``[t0, t0 + length)`` every ``stride``, each with its times starting at
    0: ``(t0, recording)`` pairs, one at a time. Segments start at the first frame time of a simulated
    stream (``meta["frame_t_us"]``), else at the first event; only whole segments are kept."""
    t = stream.events["t"]
    if "frame_t_us" in stream.meta:
        t_first, t_last = stream.meta["frame_t_us"]
    elif len(t):
        t_first, t_last = int(t[0]), int(t[-1])
    else:
        return
    for t0 in segment_starts(int(t_first), int(t_last), length_us, stride_us):
        lo, hi = np.searchsorted(t, [t0, t0 + length_us], side="left")
        part = stream.events[lo:hi].copy()
        part["t"] -= t0
        meta = {**stream.meta, "frame_t_us": (0.0, float(length_us)), "segment_us": (t0, t0 + length_us)}
        yield t0, EventStream(part, stream.sensor_size, f"{stream.source}@{t0 / 1e6:g}s", meta)


def simulate_video(video: VideoFrames, *, seed: int = 0, config: SimulatorConfig = DEFAULT_CONFIG,
                   source: str = "<video>") -> EventStream:
    """The events a sensor of the crop's (resized) size would see watching ``video`` (one continuous
    stream: the pixels' reference levels carry over from frame to frame)."""
    return video_to_events(video.frames, video.fps, config=config, seed=seed, source=source)
