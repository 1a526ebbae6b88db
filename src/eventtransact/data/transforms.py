"""Clip transforms: small frozen dataclasses that validate their parameters and call pure functions.

* :class:`FrameSpec`: how a clip's frames are made (``n`` frames, spacing, window ``rho``, size,
  normalisation, channels).
* :class:`EventAugment`: the event-specific augmentation of a view (random ``rho``, event drop).
* :class:`SpatialAugment`: crop/scale/translation (and an off-by-default flip), shared by both views.
* :class:`EventCutMix`: a box of the sensor taken from another training recording, labels weighted by events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from eventtransact.data.augment import add_noise, drop_area, drop_random, drop_time_span, flip_polarity
from eventtransact.events import to_frames
from eventtransact.events.binning import window_edges

NORMALIZATIONS = ("log1p", "clip", "binary", "active_mean", "none")


def _check_range(name: str, value: tuple[float, float], lo: float, hi: float) -> None:
    if len(value) != 2 or not lo <= value[0] <= value[1] <= hi:
        raise ValueError(f"{name} must be a range (a, b) with {lo} <= a <= b <= {hi}, got {value}")


def _check_prob(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value}")


@dataclass(frozen=True)
class FrameSpec:
    """How a clip is made: ``n_frames`` frames ``spacing_us`` apart, each counting a window ``rho_us``.

    ``normalize``: ``log1p`` (default: log(1 + count), keeps dense and sparse frames in range),
    ``clip`` (min(count, clip_max) / clip_max), ``binary`` (count > 0), ``active_mean`` (log(1 + count / m),
    ``m`` the mean count of the frame's non-zero entries: a sensor or scene that fires more events per edge gives
    the same frame, so density is no cue) or ``none`` (raw counts, as the authors' released code). Frames are
    resized to ``img_size`` x ``img_size`` (bilinear, antialiased); ``in_chans`` 2 = (OFF, ON), 3 adds an empty
    channel for 3-channel weights.
    ``time_bins``: each frame's window cut into this many equal consecutive parts, each counted per polarity,
    as the frame's channels (OFF, ON of the first part, then of the next...: ``2 * time_bins`` channels, the
    stacked histograms of RVT), so that a frame encoder sees the order of events within a frame, e.g. which way an
    edge moved; 1 (default): one count per polarity. The model's input channels are :attr:`channels`.
    ``max_events``: a frame whose window holds more events counts only this many, evenly spaced in time order
    (every ``n / max_events``-th; deterministic, so training, testing and streaming count the same ones): dense and
    sparse recordings of one motion then give similar frames; ``None`` (default): every event.
    """

    n_frames: int = 16
    spacing_us: float = 25_000.0
    rho_us: float = 25_000.0
    img_size: int = 224
    in_chans: int = 2
    normalize: str = "log1p"
    clip_max: float = 4.0
    time_bins: int = 1
    max_events: int | None = None

    def __post_init__(self) -> None:
        if self.n_frames < 1:
            raise ValueError(f"n_frames must be >= 1, got {self.n_frames}")
        if not self.spacing_us > 0:
            raise ValueError(f"spacing_us must be > 0 microseconds, got {self.spacing_us}")
        if not self.rho_us > 0:
            raise ValueError(f"rho_us must be > 0 microseconds, got {self.rho_us}")
        if self.img_size < 8:
            raise ValueError(f"img_size must be >= 8 pixels, got {self.img_size}")
        if self.in_chans not in (2, 3):
            raise ValueError(f"in_chans must be 2 (OFF, ON) or 3 (with an empty channel), got {self.in_chans}")
        if self.normalize not in NORMALIZATIONS:
            raise ValueError(f"normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}")
        if not self.clip_max > 0:
            raise ValueError(f"clip_max must be > 0, got {self.clip_max}")
        if isinstance(self.time_bins, bool) or not isinstance(self.time_bins, int) or self.time_bins < 1:
            raise ValueError(f"time_bins must be an integer >= 1 (parts of a frame's window), got {self.time_bins!r}")
        if self.time_bins > 1 and self.in_chans == 3:
            raise ValueError("in_chans: 3 (an empty third channel for 3-channel weights) takes time_bins: 1; "
                             f"with time_bins: {self.time_bins} the frames have {2 * self.time_bins} channels")
        if self.max_events is not None and (isinstance(self.max_events, bool) or not isinstance(self.max_events, int)
                                            or self.max_events < 1):
            raise ValueError(f"max_events must be null (every event) or an integer >= 1 (events per frame), "
                             f"got {self.max_events!r}")

    @property
    def channels(self) -> int:
        """The model's input channels: ``in_chans`` (2, or 3 with the empty channel), ``2 * time_bins`` with time bins."""
        return self.in_chans if self.time_bins == 1 else 2 * self.time_bins


@dataclass(frozen=True)
class EventAugment:
    """Event-specific augmentation of one view (the paper's Section III-C).

    ``rho_scale``: with probability ``rho_prob`` the window becomes ``rho * s``, ``s`` drawn
    log-uniformly from the range (coarser or finer frames). ``drop_prob``: drop a uniformly drawn
    fraction in ``drop_fraction`` of the events; ``time_drop_prob`` / ``area_drop_prob``: drop the
    events of one random time span / box covering a fraction drawn from the given range;
    ``noise_prob``: add background-activity noise at a rate (events per pixel per second) drawn
    uniformly from ``noise_hz``; ``polarity_flip_prob``: swap ON and OFF for every event of the view
    (tonic's ``RandomFlipPolarity``: a scene brighter or darker than its background gives the other sign).
    """

    rho_prob: float = 1.0
    rho_scale: tuple[float, float] = (0.25, 4.0)
    drop_prob: float = 0.5
    drop_fraction: tuple[float, float] = (0.05, 0.3)
    time_drop_prob: float = 0.0
    time_drop_fraction: tuple[float, float] = (0.05, 0.2)
    area_drop_prob: float = 0.0
    area_drop_fraction: tuple[float, float] = (0.05, 0.2)
    noise_prob: float = 0.0
    noise_hz: tuple[float, float] = (0.0, 1.0)
    polarity_flip_prob: float = 0.0

    def __post_init__(self) -> None:
        _check_range("noise_hz", self.noise_hz, 0.0, 1e3)
        for name in ("rho_prob", "drop_prob", "time_drop_prob", "area_drop_prob", "noise_prob",
                     "polarity_flip_prob"):
            _check_prob(name, getattr(self, name))
        _check_range("rho_scale", self.rho_scale, 1e-3, 1e3)
        if self.rho_scale[0] <= 0:
            raise ValueError(f"rho_scale must be positive, got {self.rho_scale}")
        for name in ("drop_fraction", "time_drop_fraction", "area_drop_fraction"):
            _check_range(name, getattr(self, name), 0.0, 1.0)

    def sample(self, rng: np.random.Generator) -> dict:
        """Draw this view's parameters: window scale and drop fractions (0 where not applied)."""
        a, b = self.rho_scale
        scale = math.exp(rng.uniform(math.log(a), math.log(b))) if rng.random() < self.rho_prob else 1.0
        drop = rng.uniform(*self.drop_fraction) if rng.random() < self.drop_prob else 0.0
        tdrop = rng.uniform(*self.time_drop_fraction) if rng.random() < self.time_drop_prob else 0.0
        adrop = rng.uniform(*self.area_drop_fraction) if rng.random() < self.area_drop_prob else 0.0
        out = {"rho_scale": scale, "drop": drop, "time_drop": tdrop, "area_drop": adrop, "noise_hz": 0.0}
        if self.noise_prob > 0 and rng.random() < self.noise_prob:  # no draw when off: older streams unchanged
            out["noise_hz"] = float(rng.uniform(*self.noise_hz))
        if self.polarity_flip_prob > 0 and rng.random() < self.polarity_flip_prob:
            out["flip_polarity"] = True
        return out

    @staticmethod
    def apply(
        events: np.ndarray, params: dict, sensor_size: tuple[int, int], t_range: tuple[float, float],
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Apply drawn drop and noise parameters to ``events`` (the window scale is applied when binning)."""
        events = drop_random(events, params["drop"], rng)
        events = drop_time_span(events, params["time_drop"], rng, t_range)
        events = drop_area(events, params["area_drop"], sensor_size, rng)
        events = add_noise(events, params.get("noise_hz", 0.0), sensor_size, t_range, rng)
        return flip_polarity(events) if params.get("flip_polarity", False) else events


#: The paper's twin-view augmentation: a random window and random event drop.
DEFAULT_TWIN = EventAugment()

#: The parameters of a view without augmentation (as :meth:`EventAugment.sample` returns them).
NO_AUGMENT: dict = {"rho_scale": 1.0, "drop": 0.0, "time_drop": 0.0, "area_drop": 0.0, "noise_hz": 0.0}


SPATIAL_DOMAINS = ("frames", "events")


@dataclass(frozen=True)
class SpatialAugment:
    """Random crop/scale, translation and rotation applied identically to every frame of a clip (and both views).

    ``scale``: the crop box's area as a fraction of the sensor's (below 1 zooms in; above 1 zooms out, the
    sensor's events then fill part of the frame); ``translate``: the largest shift as a
    fraction of the sensor size (the crop may then reach outside; outside is empty); ``rotate``: the
    largest rotation in degrees (``domain: events`` only). ``hflip_prob`` is 0 by default: DVS Gesture labels
    depend on handedness, so a flip can change the class.

    ``domain``: ``frames`` crops the binned frames and resizes the crop (bilinear: a zoomed training frame is
    smoother than an unzoomed test frame), ``events`` moves the events themselves before binning
    (:func:`~eventtransact.data.augment.warp_events`), so training and test frames are the same kind of
    exact counts; events moved off the sensor are left out (their share is the item's ``*_outside``).
    """

    scale: tuple[float, float] = (1.0, 1.0)
    translate: float = 0.0
    hflip_prob: float = 0.0
    rotate: float = 0.0
    domain: str = "frames"

    def __post_init__(self) -> None:
        _check_range("scale", self.scale, 1e-3, 16.0)
        if not 0.0 <= self.translate <= 0.5:
            raise ValueError(f"translate must be in [0, 0.5], got {self.translate}")
        _check_prob("hflip_prob", self.hflip_prob)
        if not 0.0 <= self.rotate <= 180.0:
            raise ValueError(f"rotate must be in [0, 180] degrees, got {self.rotate}")
        if self.domain not in SPATIAL_DOMAINS:
            raise ValueError(f"domain must be one of {SPATIAL_DOMAINS}, got {self.domain!r}")
        if self.rotate and self.domain != "events":
            raise ValueError("rotate needs domain: events (frames are only cropped and resized)")

    @property
    def active(self) -> bool:
        return self.scale != (1.0, 1.0) or self.translate > 0 or self.hflip_prob > 0 or self.rotate > 0

    def sample(self, rng: np.random.Generator, sensor_size: tuple[int, int]) -> dict:
        """A crop box ``(x0, y0, w, h)`` in sensor pixels and a flip flag."""
        width, height = sensor_size
        side = math.sqrt(rng.uniform(*self.scale))
        w, h = max(1, round(width * side)), max(1, round(height * side))
        # a box larger than the sensor (scale > 1) zooms out: the sensor lands anywhere inside it
        x0 = rng.uniform(*sorted((0.0, width - w))) + rng.uniform(-self.translate, self.translate) * width
        y0 = rng.uniform(*sorted((0.0, height - h))) + rng.uniform(-self.translate, self.translate) * height
        out = {"box": (int(round(x0)), int(round(y0)), int(w), int(h)), "flip": bool(rng.random() < self.hflip_prob)}
        if self.rotate:
            out["angle"] = float(rng.uniform(-self.rotate, self.rotate))
        return out


@dataclass(frozen=True)
class EventCutMix:
    """CutMix on events: with probability ``prob`` a training sample's events inside a box of the sensor (its area a
    fraction of the sensor's drawn uniformly from ``area``, the sensor's aspect) are replaced by another training
    recording's, time-aligned on a random clip of that recording; the target is the two labels weighted by their
    shares of the mixed clip's events (as EventMix weighs them, Shen et al.), not by the box's area. Both views are
    cut from the mixed events. Training only."""

    prob: float = 0.5
    area: tuple[float, float] = (0.1, 0.5)

    def __post_init__(self) -> None:
        _check_prob("prob", self.prob)
        _check_range("area", self.area, 0.0, 1.0)

    @property
    def active(self) -> bool:
        return self.prob > 0 and self.area[1] > 0

    def sample(self, rng: np.random.Generator, sensor_size: tuple[int, int]) -> tuple[int, int, int, int]:
        """The box ``(x0, y0, w, h)`` inside the sensor."""
        width, height = sensor_size
        side = math.sqrt(rng.uniform(*self.area))
        w, h = min(width, round(width * side)), min(height, round(height * side))
        return int(rng.integers(0, width - w + 1)), int(rng.integers(0, height - h + 1)), int(w), int(h)


def crop_frames(frames: torch.Tensor, box: tuple[int, int, int, int]) -> torch.Tensor:
    """Crop ``(n, C, H, W)`` frames to ``box`` = (x0, y0, w, h); parts outside the sensor are zeros."""
    x0, y0, w, h = box
    H, W = frames.shape[-2:]
    pad_l, pad_t = max(0, -x0), max(0, -y0)
    pad_r, pad_b = max(0, x0 + w - W), max(0, y0 + h - H)
    if pad_l or pad_t or pad_r or pad_b:
        frames = F.pad(frames, (pad_l, pad_r, pad_t, pad_b))
        x0, y0 = x0 + pad_l, y0 + pad_t
    return frames[..., y0 : y0 + h, x0 : x0 + w]


def normalize_counts(frames: np.ndarray, how: str, clip_max: float = 4.0) -> np.ndarray:
    """Normalise count frames in place (see :class:`FrameSpec`)."""
    if how == "log1p":
        np.log1p(frames, out=frames)
    elif how == "clip":
        np.minimum(frames, clip_max, out=frames)
        frames *= 1.0 / clip_max
    elif how == "binary":
        np.minimum(frames, 1.0, out=frames)
    elif how == "active_mean":
        frames *= active_mean_scale(frames)
        np.log1p(frames, out=frames)
    elif how != "none":
        raise ValueError(f"unknown normalisation {how!r}; expected one of {NORMALIZATIONS}")
    return frames


def active_mean_scale(frames: np.ndarray) -> np.ndarray:
    """``1 / m`` per frame of ``(n, C, H, W)`` frames, broadcastable: ``m`` the mean absolute value of the frame's
    non-zero entries (1 for an empty frame)."""
    flat = np.abs(frames.reshape(frames.shape[0], -1))
    active = np.count_nonzero(flat, axis=1)
    mean = np.where(active > 0, flat.sum(axis=1) / np.maximum(active, 1), 1.0)
    return (1.0 / mean).astype(frames.dtype).reshape(-1, *([1] * (frames.ndim - 1)))


def crop_resize(x: torch.Tensor, img_size: int, spatial: dict | None = None) -> torch.Tensor:
    """Frames ``(n, C, H, W)`` cropped and flipped as ``spatial`` says (:meth:`SpatialAugment.sample`), then
    resized to ``img_size`` x ``img_size`` (bilinear, antialiased)."""
    if spatial is not None:
        x = crop_frames(x, spatial["box"])
        if spatial["flip"]:
            x = x.flip(-1)
    if tuple(x.shape[-2:]) != (img_size, img_size):
        x = F.interpolate(x, size=(img_size, img_size), mode="bilinear", align_corners=False, antialias=True)
    return x


def capped_window(events: np.ndarray, lo: int, hi: int, max_events: int) -> np.ndarray:
    """The events with ``lo <= t < hi`` (``events`` sorted by ``t``), at most ``max_events`` of them: where there
    are ``n`` more, the ones at indices ``floor(i * n / max_events)``, evenly spaced in time order."""
    a, b = np.searchsorted(events["t"], [lo, hi], side="left")
    n = int(b - a)
    if n <= max_events:
        return events[a:b]
    return events[a + (np.arange(max_events, dtype=np.int64) * n) // max_events]


def window_counts(events: np.ndarray, centers: np.ndarray, rho_us: float) -> np.ndarray:
    """The number of events (sorted by ``t``) in each window ``rho_us`` at ``centers``, as the frames count them."""
    lo, hi = window_edges(np.asarray(centers, dtype=np.float64).reshape(-1), rho_us)
    return np.searchsorted(events["t"], hi, side="left") - np.searchsorted(events["t"], lo, side="left")


def capped_counts(events: np.ndarray, centers: np.ndarray, rho_us: float, max_events: int) -> tuple[int, int]:
    """``(in the windows, counted)``: the events in the windows ``rho_us`` at ``centers`` (one in two overlapping
    windows counts twice) and how many of them frames capped at ``max_events`` count."""
    n = window_counts(events, centers, rho_us)
    return int(n.sum()), int(np.minimum(n, max_events).sum())


def bin_frames(events: np.ndarray, sensor_size: tuple[int, int], centers: np.ndarray, rho_us: float,
               time_bins: int = 1, max_events: int | None = None) -> np.ndarray:
    """Count frames ``(n, 2 * time_bins, H, W)`` float32 of windows ``rho_us`` at ``centers``: with ``time_bins``
    > 1 each window is cut into that many consecutive parts (:attr:`FrameSpec.time_bins`), counted per polarity;
    the parts tile the window's integer microseconds exactly (equal to a microsecond), so they sum to the frame of
    :func:`~eventtransact.events.to_frames`, which ``time_bins = 1`` is. ``max_events``: each frame counts at most
    that many of its window's events (:func:`capped_window`)."""
    if max_events is not None:
        centers = np.asarray(centers, dtype=np.float64).reshape(-1)
        lo, hi = window_edges(centers, rho_us)
        frames = [bin_frames(capped_window(events, int(a), int(b), max_events), sensor_size, centers[k:k + 1], rho_us,
                             time_bins) for k, (a, b) in enumerate(zip(lo, hi, strict=True))]
        return np.concatenate(frames) if frames else bin_frames(events, sensor_size, centers, rho_us, time_bins)
    if time_bins == 1:
        return to_frames(events, sensor_size, centers, rho_us)
    centers = np.asarray(centers, dtype=np.float64).reshape(-1)
    lo, hi = window_edges(centers, rho_us)  # the frame counts lo <= t < hi
    edges = lo[:, None] + np.round(np.arange(time_bins + 1) * ((hi - lo)[:, None] / time_bins)).astype(np.int64)
    a, b = edges[:, :-1].reshape(-1), edges[:, 1:].reshape(-1)
    parts = to_frames(events, sensor_size, (a + b) / 2.0, (b - a).astype(np.float64))  # integer edges: exact
    return parts.reshape(centers.shape[0], 2 * time_bins, *parts.shape[-2:])


def frames_to_input(frames: np.ndarray, spec: FrameSpec, spatial: dict | None = None) -> torch.Tensor:
    """Normalised count frames ``(n, 2 * time_bins, H, W)`` -> model input ``(n, channels, img, img)`` float32."""
    x = crop_resize(torch.from_numpy(normalize_counts(frames, spec.normalize, spec.clip_max)), spec.img_size, spatial)
    if spec.in_chans == 3:
        x = torch.cat([x, x.new_zeros(x.shape[0], 1, *x.shape[-2:])], dim=1)
    return x.contiguous()


def make_clip(
    events: np.ndarray,
    sensor_size: tuple[int, int],
    centers: np.ndarray,
    spec: FrameSpec,
    *,
    rho_us: float | None = None,
    spatial: dict | None = None,
) -> torch.Tensor:
    """Bin ``events`` at ``centers`` with window ``rho_us`` (default ``spec.rho_us``) into a model input."""
    frames = bin_frames(events, sensor_size, centers, spec.rho_us if rho_us is None else rho_us, spec.time_bins,
                        spec.max_events)
    return frames_to_input(frames, spec, spatial)
