"""Videos as input of the simulator: decode (OpenCV), crop and resize to a sensor, cut into recordings.

The simulator core (:func:`~eventtransact.events.simulate.video_to_events`) turns frames into events; this
module supplies the frames of a video file and cuts the simulated stream of a long video into recordings
of fixed length (the "video to events" route to more training data, Gehrig et al., CVPR 2020). OpenCV is
the optional ``video`` extra and is imported only here, when a video is read.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from eventtransact.events.simulate import DEFAULT_CONFIG, SimulatorConfig, video_to_events
from eventtransact.events.types import EventStream

__all__ = ["Calibration", "Crop", "VideoFrames", "calibrate_threshold", "cut_segments", "median_segment_rate", "read_video",
           "segment_starts", "simulate_video"]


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


@dataclass(frozen=True)
class Calibration:
    """The contrast threshold :func:`calibrate_threshold` chose and the median event rate it gives."""

    contrast_threshold: float
    median_rate_hz: float
    target_rate_hz: float
    steps: int
    converged: bool


def median_segment_rate(parts: Sequence[VideoFrames], config: SimulatorConfig, *, seed: int, length_us: int,
                        stride_us: int) -> float:
    """Median event rate (events per second of the recording's length) over the recordings every crop of
    ``parts`` would be cut into, leaving out those without events (``simulate`` writes none of them); crop ``i``
    is simulated with ``seed + i``, as the ``simulate`` command does."""
    rates = [len(seg) * 1e6 / length_us
             for i, part in enumerate(parts)
             for _, seg in cut_segments(simulate_video(part, seed=seed + i, config=config), length_us, stride_us)
             if len(seg)]
    if not rates:
        return 0.0
    return float(np.median(rates))


def calibrate_threshold(parts: Sequence[VideoFrames], target_rate_hz: float, *, seed: int = 0,
                        config: SimulatorConfig = DEFAULT_CONFIG, length_us: int, stride_us: int,
                        bounds: tuple[float, float] = (0.02, 4.0), rel_tol: float = 0.02,
                        max_steps: int = 20, progress: Callable[[float, float], None] | None = None) -> Calibration:
    """The contrast threshold (all else of ``config`` kept) whose recordings have a median event rate of
    ``target_rate_hz`` (within ``rel_tol``), by bisection on its logarithm: e.g. the rate a real sensor
    records in the scenes of a data set, so that simulated recordings are not denser or sparser than the
    real ones of other classes. The rate falls as the threshold rises; a target below what the noise and
    hot pixels alone give, or above what ``bounds[0]`` gives, is a ``ValueError`` naming the reachable range.
    ``progress`` is called with each step's threshold and rate; ``converged`` is false where ``max_steps``
    simulations did not reach ``rel_tol`` (the closest threshold is returned)."""
    if not (math.isfinite(target_rate_hz) and target_rate_hz > 0):
        raise ValueError(f"target rate must be a positive number of events per second, got {target_rate_hz!r}")

    def rate(threshold: float) -> float:
        r = median_segment_rate(parts, replace(config, contrast_threshold=threshold), seed=seed, length_us=length_us,
                                stride_us=stride_us)
        if progress is not None:
            progress(threshold, r)
        return r

    lo, hi = math.log(bounds[0]), math.log(bounds[1])
    r_lo, r_hi = rate(bounds[0]), rate(bounds[1])
    if not r_hi <= target_rate_hz <= r_lo:
        hint = (f"lower noise_rate_hz ({config.noise_rate_hz:g}) or hot_pixel_fraction for sparser recordings"
                if target_rate_hz < r_hi else "even the lowest threshold gives fewer events: a larger --size, or "
                "crops with more motion")
        raise ValueError(f"a median rate of {target_rate_hz:,.0f} ev/s is out of reach: contrast thresholds "
                         f"{bounds[0]:g} to {bounds[1]:g} give {r_lo:,.0f} to {r_hi:,.0f} ev/s ({hint})")
    best = min(((bounds[0], r_lo), (bounds[1], r_hi)), key=lambda tr: abs(tr[1] - target_rate_hz))
    steps = 2
    while abs(best[1] - target_rate_hz) > rel_tol * target_rate_hz and steps < max_steps:
        mid = (lo + hi) / 2
        threshold = float(round(math.exp(mid), 4))
        r = rate(threshold)
        steps += 1
        if abs(r - target_rate_hz) < abs(best[1] - target_rate_hz):
            best = (threshold, r)
        if r > target_rate_hz:
            lo = mid
        else:
            hi = mid
    return Calibration(best[0], best[1], float(target_rate_hz), steps,
                       abs(best[1] - target_rate_hz) <= rel_tol * target_rate_hz)
