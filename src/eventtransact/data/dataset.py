"""A map-style dataset of clips from labelled recordings, with the twin view for ``L_EC``.

Items are indexed by ``(epoch, index)`` in training (see :class:`EpochSampler`): a sample's random
generator is ``default_rng([seed, epoch, index])``, so a run is reproducible, resuming continues the
same sequence, and DataLoader workers never repeat each other.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, DistributedSampler

from eventtransact.data.augment import mix_events, source_share, warp_events
from eventtransact.data.clips import random_clip_centers, uniform_clip_centers
from eventtransact.data.transforms import (
    NO_AUGMENT,
    EventAugment,
    EventCutMix,
    FrameSpec,
    SpatialAugment,
    capped_counts,
    make_clip,
)
from eventtransact.events import EventStream, validate_events
from eventtransact.events.filters import Chain, Denoise, check_filter_us


@dataclass(frozen=True)
class Recording:
    """One labelled sample: a picklable loader of its events, its label and name, and an optional
    time range ``[t0, t1)`` (microseconds) when the sample is a segment of a longer recording.
    ``group`` names that longer recording when several samples (windows) are cut from it, so test
    figures can be given per window and per recording (``None``: the sample is a recording)."""

    load: Callable[[], EventStream]
    label: int
    name: str
    t_range: tuple[int, int] | None = None
    group: str | None = None


def _slice_bounds(events: np.ndarray, lo: float, hi: float) -> tuple[int, int]:
    """The index range of the events with ``lo <= t < hi`` (``events`` sorted by ``t``)."""
    a, b = np.searchsorted(events["t"], [np.ceil(lo), np.ceil(hi)])
    return int(a), int(b)


def _slice_time(events: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The events with ``lo <= t < hi`` (a view; ``events`` sorted by ``t``)."""
    a, b = _slice_bounds(events, lo, hi)
    return events[a:b]


class ClipSampling(Dataset):
    """What every clip dataset shares: train/eval mode, the views and their augmentations, the
    per-sample generators. Subclasses say how a clip is cut from one sample (``__getitem__``)."""

    def __init__(
        self,
        spec: FrameSpec,
        *,
        train: bool,
        seed: int = 0,
        twin: EventAugment | None = None,
        view_aug: EventAugment | None = None,
        spatial: SpatialAugment | None = None,
        mix: EventCutMix | None = None,
        n_clips: int = 1,
    ) -> None:
        self.spec = spec
        self.train = train
        self.seed = int(seed)
        self.twin = twin if train else None
        self.view_aug = view_aug if train else None
        self.spatial = spatial if (train and spatial is not None and spatial.active) else None
        self.mix = mix if (train and mix is not None and mix.active) else None
        self.n_clips = int(n_clips)

    def rng_for(self, epoch: int, index: int) -> np.random.Generator:
        """The generator of sample ``index`` in ``epoch``."""
        return np.random.default_rng([self.seed, int(epoch), int(index)])

    def views(self, rng: np.random.Generator) -> Iterator[tuple[str, EventAugment | None, dict]]:
        """``(key, augmentation, drawn parameters)`` of the first view (``clip``) and, when a twin is
        made, of the ``twin``; drawn from ``rng`` in that order, lazily: each view's parameters are drawn
        just before the caller's own draws for that view (the sample streams depend on this order)."""
        for key, aug in [("clip", self.view_aug)] + ([("twin", self.twin)] if self.twin is not None else []):
            yield key, aug, (aug.sample(rng) if aug is not None else dict(NO_AUGMENT))


class ClipDataset(ClipSampling):
    """Clips of ``n`` frames from :class:`Recording` s.

    ``train=True``: one clip at a random position, plus (when ``twin`` is given) its twin with the
    same frame centres, another window and event drop; ``view_aug`` optionally augments the first
    view too; ``spatial`` is applied identically to both; ``mix`` (:class:`EventCutMix`) first replaces a box
    of the sensor by another training recording's events. ``train=False``: ``n_clips`` uniformly spaced clips
    per recording, stacked ``(n_clips, n, C, H, W)``, without augmentation.

    ``denoise_us``: the background-activity filter, then ``event_transform``. Alone, the filter runs on the events
    of each clip's span from ``denoise_us`` before it (exact: an event's support lies in that span), not on the whole
    recording for every item; with a user transform both run on the whole recording, in that order.
    ``balanced``: the mix partner's class is drawn uniformly (as a class-balanced sampler draws the samples).
    """

    def __init__(
        self,
        recordings: Sequence[Recording],
        sensor_size: tuple[int, int],
        spec: FrameSpec,
        event_transform: Callable[[np.ndarray], np.ndarray] | None = None,
        denoise_us: float | None = None,
        balanced: bool = False,
        **sampling: Any,
    ) -> None:
        super().__init__(spec, **sampling)  # train, seed, twin, view_aug, spatial, mix, n_clips: see ClipSampling
        self.recordings = list(recordings)
        self.sensor_size = (int(sensor_size[0]), int(sensor_size[1]))
        denoise = Denoise(self.sensor_size, denoise_us) if denoise_us is not None else None
        self.window_filter = denoise if event_transform is None else None
        self.filter_dt = check_filter_us(denoise_us, "denoise_us") if denoise is not None else 0  # the kernel's span
        self.event_transform = event_transform if denoise is None or event_transform is None \
            else Chain(denoise, event_transform)
        self.balanced = bool(balanced)
        if self.mix is not None:
            if len(self.recordings) < 2:
                raise ValueError(f"mix needs at least 2 training recordings, got {len(self.recordings)}")
            self._labels = np.array([r.label for r in self.recordings])
            groups = [r.group if r.group is not None else f"\0{i}" for i, r in enumerate(self.recordings)]
            self._groups = np.unique(groups, return_inverse=True)[1]

    def __len__(self) -> int:
        return len(self.recordings)

    def _events(self, rec: Recording) -> tuple[np.ndarray, tuple[float, float]]:
        """A recording's events (after the whole-recording transform, if any) and its time range."""
        stream = rec.load()
        events = stream.events if self.event_transform is None else validate_events(
            self.event_transform(stream.events), self.sensor_size, f"{rec.name} after event_transform")
        return events, (rec.t_range if rec.t_range is not None else (stream.t_start, stream.t_end))

    def __getitem__(self, item: int | tuple[int, int]) -> dict:
        epoch, index = item if isinstance(item, tuple) else (0, item)
        rec = self.recordings[index]
        events, (t0, t1) = self._events(rec)
        window = self._window
        spec = self.spec
        out = {"label": rec.label, "index": index}
        if not self.train:
            centers = uniform_clip_centers(t0, t1, spec.n_frames, spec.spacing_us, spec.rho_us, self.n_clips)
            ev = window(events, centers.min() - spec.rho_us / 2, centers.max() + spec.rho_us / 2)
            frames = make_clip(ev, self.sensor_size, centers.reshape(-1), spec)
            out["clip"] = frames.reshape(self.n_clips, spec.n_frames, *frames.shape[1:])
            out["centers_us"] = torch.from_numpy(centers)  # (n_clips, n)
            if spec.max_events is not None:  # how many events the capped frames left out, for the test report
                out["window_events"], out["counted_events"] = capped_counts(ev, centers, spec.rho_us, spec.max_events)
            return out
        rng = self.rng_for(epoch, index)
        centers = random_clip_centers(rng, t0, t1, spec.n_frames, spec.spacing_us, spec.rho_us)
        out["centers_us"] = torch.from_numpy(centers)  # (n,), shared by both views
        spatial = self.spatial.sample(rng, self.sensor_size) if self.spatial is not None else None
        from_other = None
        if self.mix is not None:
            events, from_other, out["mix_label"] = self._mix(rng, index, events, centers)
            out["mix_weight"] = 0.0
            if from_other is not None:
                window = _slice_time  # the mixed span is filtered already
        for key, aug, params in self.views(rng):
            rho = spec.rho_us * params["rho_scale"]
            lo, hi = centers[0] - rho / 2, centers[-1] + rho / 2
            if from_other is not None and key == "clip":  # the other recording's share of the clip's frame counts
                a, b = _slice_bounds(events, lo, hi)
                out["mix_weight"] = source_share(events[a:b], from_other[a:b], centers, rho,
                                                 spatial, self.spatial.domain if spatial is not None else "frames",
                                                 self.sensor_size)
            ev = window(events, lo, hi)
            n_before = ev.shape[0]
            if aug is not None:
                ev = EventAugment.apply(ev, params, self.sensor_size, (lo, hi), rng)
            out[f"{key}_dropped"] = float(1.0 - ev.shape[0] / n_before) if n_before else 0.0
            frame_spatial = spatial
            if spatial is not None and self.spatial.domain == "events":
                n_kept = ev.shape[0]
                ev, outside = warp_events(ev, self.sensor_size, spatial["box"], spatial.get("angle", 0.0), spatial["flip"])
                out[f"{key}_outside"] = float(outside / n_kept) if n_kept else 0.0
                frame_spatial = None
            out[key] = make_clip(ev, self.sensor_size, centers, spec, rho_us=rho, spatial=frame_spatial)
            out[f"{key}_rho_us"] = float(rho)
        return out

    def _partner(self, rng: np.random.Generator, index: int) -> int | None:
        """A training recording to mix with sample ``index``: not one of its own recording's windows; uniform over
        them, or over classes first with ``balanced``; ``None`` when there is none."""
        others = self._groups != self._groups[index]
        if self.balanced:
            classes = np.unique(self._labels[others])
            if classes.size == 0:
                return None
            others &= self._labels == classes[int(rng.integers(classes.size))]
        candidates = np.flatnonzero(others)
        return int(candidates[int(rng.integers(candidates.size))]) if candidates.size else None

    def _mix(self, rng: np.random.Generator, index: int, events: np.ndarray,
             centers: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, int]:
        """:class:`EventCutMix` (drawn from ``rng``): the events of the span any view reads, filtered, with a box
        taken from a partner recording time-aligned on a random clip of it; which came from it; its label. When no
        mix is drawn: the events as they are, ``None`` and the sample's own label."""
        label = self.recordings[index].label
        j = self._partner(rng, index) if rng.random() < self.mix.prob else None
        if j is None:
            return events, None, label
        spec = self.spec
        other, (o0, o1) = self._events(self.recordings[j])
        shift = int(round(centers[0] - random_clip_centers(rng, o0, o1, spec.n_frames, spec.spacing_us, spec.rho_us)[0]))
        box = self.mix.sample(rng, self.sensor_size)
        lo, hi = self._views_span(centers)
        theirs = self._window(other, lo - shift, hi - shift).copy()  # each recording filtered on its own
        theirs["t"] += shift
        mixed, from_other = mix_events(self._window(events, lo, hi), theirs, box)
        return mixed, from_other, self.recordings[j].label

    def _views_span(self, centers: np.ndarray) -> tuple[float, float]:
        """The time span any view of a clip at ``centers`` reads: the widest window of either view around it."""
        scales = [a.rho_scale[1] for a in (self.view_aug, self.twin) if a is not None]
        reach = self.spec.rho_us * max([1.0, *scales]) / 2
        return centers[0] - reach, centers[-1] + reach

    def _window(self, events: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """The events with ``lo <= t < hi``, filtered (``denoise_us`` alone): the filter run on ``[lo - denoise_us, hi)``."""
        if self.window_filter is None:
            return _slice_time(events, lo, hi)
        return _slice_time(self.window_filter(_slice_time(events, lo - self.filter_dt, hi)), lo, hi)


class EpochSampler(DistributedSampler):
    """A seeded shuffling sampler that yields ``(epoch, index)``, sharded over processes.

    Its order depends only on (seed, epoch), like :class:`~torch.utils.data.DistributedSampler`
    (Lightning calls ``set_epoch``), so resuming a run replays the same order.
    """

    #: Called when a pass starts: how many of its items to leave out (a fit resumed mid-epoch: those it did).
    skip_fn: Callable[[], int] | None = None

    def __iter__(self):
        epoch, skip = self.epoch, int(self.skip_fn()) if self.skip_fn is not None else 0
        return ((epoch, int(i)) for i in itertools.islice(super().__iter__(), skip, None))


class BalancedEpochSampler(torch.utils.data.Sampler):
    """Class-balanced training order: each epoch draws ``len(labels)`` samples (rounded up to a multiple
    of the process count), each class equally likely and the sample uniform within its class, with
    replacement; seeded by ``(seed, epoch)``, sharded over processes, yielding ``(epoch, index)``."""

    def __init__(self, labels: Sequence[int], num_replicas: int = 1, rank: int = 0, seed: int = 0) -> None:
        self.labels = np.asarray(labels, dtype=np.int64)
        if self.labels.size == 0:
            raise ValueError("BalancedEpochSampler: no samples")
        self.num_replicas, self.rank, self.seed = int(num_replicas), int(rank), int(seed)
        self.num_samples = -(-self.labels.size // self.num_replicas)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.num_samples

    def draw(self, epoch: int) -> np.ndarray:
        """The sample indices of ``epoch`` over all processes."""
        rng = np.random.default_rng([self.seed, int(epoch), 7717])
        present = np.unique(self.labels)
        members = [np.flatnonzero(self.labels == c) for c in present]
        total = self.num_samples * self.num_replicas
        cls = rng.integers(0, present.size, size=total)
        pick = rng.random(total)
        return np.array([members[c][int(u * members[c].size)] for c, u in zip(cls, pick, strict=True)], dtype=np.int64)

    #: Called when a pass starts: how many of its items to leave out (a fit resumed mid-epoch: those it did).
    skip_fn: Callable[[], int] | None = None

    def __iter__(self):
        epoch, skip = self.epoch, int(self.skip_fn()) if self.skip_fn is not None else 0
        return ((epoch, int(i)) for i in self.draw(epoch)[self.rank :: self.num_replicas][skip:])


class ShardSampler(DistributedSampler):
    """In-order evaluation sampler: process ``r`` of ``R`` takes items ``r, r + R, ...`` with no
    padding, so no recording is counted twice when metrics are reduced over processes."""

    def __init__(self, dataset: Dataset, num_replicas: int = 1, rank: int = 0) -> None:
        super().__init__(dataset, num_replicas=num_replicas, rank=rank, shuffle=False, drop_last=False)

    def __iter__(self):
        return iter(range(self.rank, len(self.dataset), self.num_replicas))

    def __len__(self) -> int:
        return len(range(self.rank, len(self.dataset), self.num_replicas))


def collate(batch: list[dict]) -> dict:
    """Stack tensors, turn numbers into tensors."""
    return torch.utils.data.default_collate(batch)
