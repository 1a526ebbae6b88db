"""Clip sampling, views, augmentations and the base data module."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
import torch

from eventtransact.data import (
    ClipDataset,
    EpochSampler,
    EventAugment,
    EventDataModule,
    FrameSpec,
    Recording,
    ShardSampler,
    SpatialAugment,
    random_clip_centers,
    uniform_clip_centers,
)
from eventtransact.data.augment import drop_area, drop_random, drop_time_span
from eventtransact.data.transforms import crop_frames, frames_to_input
from eventtransact.events import EventStream, make_events


def synthetic_stream(seed: int, n: int = 20_000, size=(32, 24), duration=2_000_000) -> EventStream:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, duration, n))
    ev = make_events(rng.integers(0, size[0], n), rng.integers(0, size[1], n), t, rng.integers(0, 2, n))
    return EventStream(ev, size)


def recordings(k: int = 6, size=(32, 24)) -> list[Recording]:
    return [Recording(partial(synthetic_stream, i, size=size), i % 3, f"rec{i}") for i in range(k)]


SPEC = FrameSpec(n_frames=6, spacing_us=100_000, rho_us=50_000, img_size=16)


def test_random_clip_centres_are_spaced_and_inside():
    rng = np.random.default_rng(0)
    for _ in range(50):
        c = random_clip_centers(rng, 1000, 2_001_000, 6, 100_000, 50_000)
        np.testing.assert_allclose(np.diff(c), 100_000)
        assert c[0] - 25_000 >= 1000 and c[-1] + 25_000 <= 2_001_000


def test_short_recording_clip_is_centred():
    c = random_clip_centers(np.random.default_rng(0), 0, 100_000, 6, 100_000, 50_000)
    assert c.mean() == pytest.approx(50_000)


def test_test_clips_uniformly_spaced_and_cover_the_recording():
    c = uniform_clip_centers(0, 2_000_000, 6, 100_000, 50_000, 5)
    assert c.shape == (5, 6)
    starts = c[:, 0]
    np.testing.assert_allclose(np.diff(starts), np.diff(starts)[0])  # uniform
    assert starts[0] - 25_000 == pytest.approx(0)  # first clip starts at the beginning
    assert c[-1, -1] + 25_000 == pytest.approx(2_000_000)  # last clip ends at the end
    assert uniform_clip_centers(0, 2_000_000, 6, 100_000, 50_000, 1).mean() == pytest.approx(1_000_000)


def test_train_item_views_share_centres_and_differ():
    ds = ClipDataset(recordings(), (32, 24), SPEC, train=True, seed=3, twin=EventAugment(drop_prob=1.0))
    item = ds[(0, 1)]
    assert item["clip"].shape == (6, 2, 16, 16) and item["twin"].shape == (6, 2, 16, 16)
    assert item["centers_us"].shape == (6,)
    assert not torch.equal(item["clip"], item["twin"])
    assert item["twin_dropped"] > 0 and item["clip_dropped"] == 0
    assert item["clip_rho_us"] == 50_000
    # the twin's frames are the same centres with another window: rebuild and compare
    stream = ds.recordings[1].load()
    from eventtransact.data.transforms import make_clip

    same = make_clip(stream.events, (32, 24), item["centers_us"].numpy(), SPEC)
    torch.testing.assert_close(item["clip"], same)


def test_items_are_deterministic_per_seed_epoch_index():
    ds = ClipDataset(recordings(), (32, 24), SPEC, train=True, seed=3, twin=EventAugment(),
                     spatial=SpatialAugment(scale=(0.5, 1.0), translate=0.1))
    a, b = ds[(2, 4)], ds[(2, 4)]
    for key in ("clip", "twin", "centers_us"):
        assert torch.equal(a[key], b[key])
    c = ds[(3, 4)]
    assert not torch.equal(a["centers_us"], c["centers_us"])
    other_seed = ClipDataset(recordings(), (32, 24), SPEC, train=True, seed=4, twin=EventAugment())
    assert not torch.equal(a["centers_us"], other_seed[(2, 4)]["centers_us"])


def test_test_item_stacks_uniform_clips_without_augmentation():
    ds = ClipDataset(recordings(), (32, 24), SPEC, train=False, twin=EventAugment(), n_clips=5)
    item = ds[0]
    assert item["clip"].shape == (5, 6, 2, 16, 16) and "twin" not in item
    assert torch.equal(item["clip"], ds[0]["clip"])


def test_epoch_sampler_order_depends_on_seed_and_epoch_and_shards():
    ds = list(range(10))
    s = EpochSampler(ds, num_replicas=1, rank=0, shuffle=True, seed=1)
    s.set_epoch(0)
    first = list(s)
    assert all(e == 0 for e, _ in first) and sorted(i for _, i in first) == ds
    s.set_epoch(0)
    assert list(s) == first
    s.set_epoch(1)
    assert [i for _, i in s] != [i for _, i in first]
    shards = [list(ShardSampler(ds, 3, r)) for r in range(3)]
    assert sorted(sum(shards, [])) == ds and len(shards[0]) == 4 and len(shards[2]) == 3


def test_drops_remove_what_they_say():
    rng = np.random.default_rng(0)
    ev = synthetic_stream(0, 50_000).events
    kept = drop_random(ev, 0.3, rng)
    assert abs(1 - len(kept) / len(ev) - 0.3) < 0.02
    assert drop_random(ev, 0.0, rng) is ev
    kept = drop_time_span(ev, 0.25, rng)
    gap = np.diff(kept["t"]).max()
    assert gap >= 0.24 * (ev["t"][-1] - ev["t"][0])
    kept = drop_area(ev, 0.25, (32, 24), rng)
    assert 0.15 < 1 - len(kept) / len(ev) < 0.35
    with pytest.raises(ValueError, match="drop fraction"):
        drop_random(ev, 1.5, rng)


def test_spatial_crop_pads_outside_with_zeros():
    x = torch.ones(2, 2, 4, 6)
    out = crop_frames(x, (-2, 1, 4, 4))
    assert out.shape == (2, 2, 4, 4)
    assert out[..., :, :2].sum() == 0 and out[..., :3, 2:].min() == 1 and out[..., 3, :].sum() == 0


def test_frames_to_input_normalises_and_pads_channels():
    frames = np.full((3, 2, 8, 8), 3.0, dtype=np.float32)
    x = frames_to_input(frames.copy(), FrameSpec(n_frames=3, img_size=8, normalize="log1p", in_chans=3))
    assert x.shape == (3, 3, 8, 8) and torch.allclose(x[:, :2], torch.tensor(np.log1p(3.0), dtype=torch.float32))
    assert x[:, 2].abs().sum() == 0
    x = frames_to_input(frames.copy(), FrameSpec(n_frames=3, img_size=8, normalize="clip", clip_max=2.0))
    assert torch.all(x == 1.0)


@pytest.mark.parametrize("time_bins", [1, 3])
def test_max_events_counts_evenly_spaced_events_of_each_window(time_bins):
    from eventtransact.data.transforms import bin_frames, capped_window
    from eventtransact.deploy.numpy_input import count_frames

    rng = np.random.default_rng(0)
    n = 5000
    ev = make_events(rng.integers(0, 16, n), rng.integers(0, 12, n), np.sort(rng.integers(0, 1_000_000, n)),
                     rng.integers(0, 2, n))
    picked = capped_window(ev, 100_000, 300_000, 64)
    inside = ev[(ev["t"] >= 100_000) & (ev["t"] < 300_000)]
    assert len(picked) == 64 and np.array_equal(picked, inside[(np.arange(64) * len(inside)) // 64])
    assert len(capped_window(ev, 0, 10_000, 1000)) == np.count_nonzero(ev["t"] < 10_000)  # fewer: all of them
    centers = np.array([50_000.0, 200_000.0, 250_000.0, 990_000.0])  # overlapping windows; one reaches past the end
    capped = bin_frames(ev, (16, 12), centers, 200_000, time_bins, max_events=64)
    assert capped.shape == (4, 2 * time_bins, 12, 16)
    for k, c in enumerate(centers):
        lo, hi = int(np.ceil(c - 100_000)), int(np.ceil(c + 100_000))
        sel = capped_window(ev, lo, hi, 64)
        np.testing.assert_array_equal(capped[k], bin_frames(sel, (16, 12), centers[k:k + 1], 200_000, time_bins)[0])
        assert capped[k].sum() == min(64, np.count_nonzero((ev["t"] >= lo) & (ev["t"] < hi)))
    np.testing.assert_array_equal(count_frames(ev, (16, 12), centers, 200_000, time_bins, 64), capped)
    np.testing.assert_array_equal(bin_frames(ev, (16, 12), centers, 200_000, time_bins, max_events=10**6),
                                  bin_frames(ev, (16, 12), centers, 200_000, time_bins))
    with pytest.raises(ValueError, match="max_events must be null"):
        FrameSpec(max_events=0)
    from eventtransact.data.transforms import capped_counts

    events, counted = capped_counts(ev, centers, 200_000, 64)  # what the test report says the cap left out
    per_frame = [np.count_nonzero((ev["t"] >= np.ceil(c - 100_000)) & (ev["t"] < np.ceil(c + 100_000))) for c in centers]
    assert events == sum(per_frame) and counted == sum(min(64, k) for k in per_frame) == capped.sum()


def test_active_mean_normalisation_removes_the_event_density():
    """``active_mean``: log(1 + count / m) with m the frame's mean non-zero count, so a frame with k times the
    events on the same pixels gives the same input; an empty frame stays zero."""
    rng = np.random.default_rng(0)
    frames = np.zeros((3, 2, 8, 8), dtype=np.float32)
    frames[0, :, 2:5, 2:6] = rng.integers(1, 5, size=(2, 3, 4))
    frames[1] = 3 * frames[0]  # the same edges, three times the events
    spec = FrameSpec(n_frames=3, img_size=8, normalize="active_mean")
    x = frames_to_input(frames.copy(), spec)
    m = frames[0][frames[0] > 0].mean()
    assert torch.allclose(x[0], torch.from_numpy(np.log1p(frames[0] / m)), atol=1e-6)
    assert torch.allclose(x[1], x[0], atol=1e-6) and x[2].abs().sum() == 0
    plain = frames_to_input(frames.copy(), FrameSpec(n_frames=3, img_size=8, normalize="log1p"))
    assert not torch.allclose(plain[1], plain[0])  # log1p keeps the density


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_frames=0), "n_frames"),
        (dict(rho_us=-1), "rho_us"),
        (dict(normalize="zscore"), "normalize"),
        (dict(in_chans=4), "in_chans"),
    ],
)
def test_frame_spec_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FrameSpec(**kwargs)


def test_augment_specs_reject_bad_values():
    with pytest.raises(ValueError, match="drop_prob"):
        EventAugment(drop_prob=2.0)
    with pytest.raises(ValueError, match="rho_scale"):
        EventAugment(rho_scale=(2.0, 1.0))
    with pytest.raises(ValueError, match="translate"):
        SpatialAugment(translate=0.9)


class TinyModule(EventDataModule):
    sensor_size = (32, 24)
    classes = ("a", "b", "c")

    def recordings(self, split):
        return recordings(6 if split == "train" else 3)


def test_base_module_batches():
    dm = TinyModule(frames=SPEC, batch_size=2, test_clips=3)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["clip"].shape == (2, 6, 2, 16, 16) and batch["twin"].shape == (2, 6, 2, 16, 16)
    assert batch["label"].dtype == torch.int64
    dm.setup("test")
    batch = next(iter(dm.test_dataloader()))
    assert batch["clip"].shape == (2, 3, 6, 2, 16, 16)
    no_twin = TinyModule(frames=SPEC, batch_size=2, make_twin=False)
    assert "twin" not in next(iter(no_twin.train_dataloader()))
    assert dm.num_classes == 3 and dm.state_dict()["classes"] == ["a", "b", "c"]


def _ev(x: int, y: int, t: int, p: int) -> np.ndarray:
    return make_events([x], [y], [t], [p])


def test_warp_events_identity_shift_rotation_and_outside_count():
    from eventtransact.data.augment import warp_events
    from eventtransact.events import to_frames

    ev = _ev(3, 2, 100, 1)
    ev = np.concatenate([ev, _ev(0, 0, 200, 0), _ev(9, 7, 300, 1)])
    same, out = warp_events(ev, (10, 8), (0, 0, 10, 8))
    assert out == 0 and np.array_equal(same, ev)
    # a box shifted by (+2, +1): every event moves by (-2, -1); the one at (0, 0) leaves the sensor
    moved, out = warp_events(ev, (10, 8), (2, 1, 10, 8))
    assert out == 1 and moved["x"].tolist() == [1, 7] and moved["y"].tolist() == [1, 6]
    # the same shift on frames: crop_frames of the binned frames is the binning of the moved events
    frames = to_frames(ev, (10, 8), np.array([200.0]), 1000.0)
    assert torch.equal(crop_frames(torch.from_numpy(frames), (2, 1, 10, 8)),
                       torch.from_numpy(to_frames(moved, (10, 8), np.array([200.0]), 1000.0)))
    # 90 degrees about the centre of a 10x10 sensor: pixel (7, 5) -> (4, 7); a flip mirrors x
    rot, _ = warp_events(_ev(7, 5, 0, 1), (10, 10), (0, 0, 10, 10), angle_deg=90.0)
    assert (int(rot["x"][0]), int(rot["y"][0])) == (4, 7)
    flip, _ = warp_events(_ev(7, 5, 0, 1), (10, 10), (0, 0, 10, 10), flip=True)
    assert (int(flip["x"][0]), int(flip["y"][0])) == (2, 5)
    # zoom x2 on the top-left quarter: (1, 1) -> (2 or 3, 2 or 3), (6, 6) leaves
    zoom, out = warp_events(np.concatenate([_ev(1, 1, 0, 1), _ev(6, 6, 1, 1)]), (10, 10), (0, 0, 5, 5))
    assert out == 1 and (int(zoom["x"][0]), int(zoom["y"][0])) == (3, 3)


def test_spatial_on_events_gives_count_frames():
    ev = np.sort(np.concatenate([_ev(x, y, t, 1) for x, y, t in
                                 [(3, 3, 10), (4, 4, 20), (5, 5, 30), (6, 2, 40)]]), order="t")
    rec = Recording(lambda: EventStream(ev, (16, 16)), 0, "r")
    spec = FrameSpec(n_frames=1, spacing_us=100.0, rho_us=100.0, img_size=16, normalize="none")
    ds = ClipDataset([rec], (16, 16), spec, train=True, spatial=SpatialAugment(scale=(0.6, 0.9), rotate=10, domain="events"))
    item = ds[(0, 0)]
    vals = item["clip"].unique()
    assert set(vals.tolist()) <= {0.0, 1.0, 2.0, 3.0, 4.0}  # counts, not interpolated values
    assert 0.0 <= item["clip_outside"] <= 1.0
    with pytest.raises(ValueError, match="rotate needs domain: events"):
        SpatialAugment(rotate=5)
    with pytest.raises(ValueError, match="domain must be one of"):
        SpatialAugment(domain="pixels")


def test_added_noise_has_the_rate_and_keeps_time_order():
    from eventtransact.data.augment import add_noise

    rng = np.random.default_rng(0)
    ev = synthetic_stream(1, 2_000).events  # 2 s on 32 x 24
    noisy = add_noise(ev, 2.0, (32, 24), (0.0, 2_000_000.0), rng)
    added = noisy.shape[0] - ev.shape[0]
    assert abs(added - 2.0 * 32 * 24 * 2.0) < 5 * np.sqrt(2.0 * 32 * 24 * 2.0)  # Poisson mean 3072
    assert np.all(np.diff(noisy["t"]) >= 0) and noisy["x"].max() < 32 and noisy["y"].max() < 24
    assert noisy["t"].min() >= 0 and noisy["t"].max() < 2_000_000 and set(np.unique(noisy["p"])) <= {0, 1}
    assert add_noise(ev, 0.0, (32, 24), (0.0, 1e6), rng) is ev
    with pytest.raises(ValueError, match="noise rate"):
        add_noise(ev, -1.0, (32, 24), (0.0, 1e6), rng)


def test_polarity_flip_and_noise_are_drawn_only_when_asked():
    from eventtransact.data.augment import flip_polarity

    ev = synthetic_stream(2, 500).events
    flipped = flip_polarity(ev)
    assert np.array_equal(flipped["p"], 1 - ev["p"]) and np.array_equal(flipped["t"], ev["t"])
    on = EventAugment(rho_prob=0.0, drop_prob=0.0, noise_prob=1.0, noise_hz=(0.5, 0.5), polarity_flip_prob=1.0)
    params = on.sample(np.random.default_rng(0))
    assert params["noise_hz"] == 0.5 and params["flip_polarity"] is True
    out = EventAugment.apply(ev, params, (32, 24), (0.0, 2e6), np.random.default_rng(1))
    assert out.shape[0] > ev.shape[0]
    # off (the defaults): the same draws as before these options existed, so older runs replay unchanged
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    got = EventAugment(rho_prob=1.0, drop_prob=1.0).sample(a)
    scale = float(np.exp(b.uniform(np.log(0.25), np.log(4.0)))) if b.random() < 1.0 else 1.0
    drop = b.uniform(0.05, 0.3) if b.random() < 1.0 else 0.0
    b.random(), b.random()  # the time and area drop draws
    assert got == {"rho_scale": scale, "drop": drop, "time_drop": 0.0, "area_drop": 0.0, "noise_hz": 0.0}
    assert a.random() == b.random()
    with pytest.raises(ValueError, match="noise_prob"):
        EventAugment(noise_prob=1.5)
    with pytest.raises(ValueError, match="noise_hz"):
        EventAugment(noise_hz=(1.0, 0.5))


def test_spatial_scale_above_one_zooms_out():
    aug = SpatialAugment(scale=(4.0, 4.0))
    x0, y0, w, h = aug.sample(np.random.default_rng(0), (32, 24))["box"]
    assert (w, h) == (64, 48) and -32 <= x0 <= 0 and -24 <= y0 <= 0
    from eventtransact.data.augment import warp_events

    # the sensor's centre lands inside the box; a zoom-out never loses an event
    moved, outside = warp_events(synthetic_stream(3, 1_000).events, (32, 24), (x0, y0, w, h))
    assert outside == 0 and moved["x"].max() < 32 and moved["y"].max() < 24
    with pytest.raises(ValueError, match="scale"):
        SpatialAugment(scale=(0.5, 20.0))


def test_denoise_option_filters_every_split_and_is_validated():
    from eventtransact.events.filters import background_activity_filter

    dm = TinyModule(frames=SPEC, batch_size=2, denoise_us=5_000, make_twin=False)
    ds = dm.make_dataset("test")
    ev = synthetic_stream(0).events
    assert ds.event_transform is None  # filtered window by window
    assert np.array_equal(ds.window_filter(ev), background_activity_filter(ev, (32, 24), 5_000))
    assert dm.hparams["denoise_us"] == 5_000
    plain = TinyModule(frames=SPEC).make_dataset("train")
    assert plain.event_transform is None and plain.window_filter is None
    for bad in (0, float("inf"), True):
        with pytest.raises(ValueError, match="denoise_us must be a number of microseconds >= 1"):
            TinyModule(frames=SPEC, denoise_us=bad)


@pytest.mark.parametrize("train", [True, False])
def test_windowed_denoise_equals_filtering_the_whole_recording(train):
    from eventtransact.events.filters import Denoise

    kw = dict(train=train, seed=5, twin=EventAugment(rho_scale=(0.5, 2.0), drop_prob=0.5), n_clips=3)
    dense = [Recording(partial(synthetic_stream, i, 60_000), i % 3, f"r{i}") for i in range(4)]
    whole = ClipDataset(dense, (32, 24), SPEC, event_transform=Denoise((32, 24), 20_000), **kw)
    windowed = ClipDataset(dense, (32, 24), SPEC, denoise_us=20_000, **kw)
    assert windowed.window_filter is not None and windowed.event_transform is None
    for item in ([(0, i) for i in range(4)] + [(3, 1)] if train else range(4)):
        a, b = whole[item], windowed[item]
        assert a.keys() == b.keys()
        for key in a:
            va, vb = a[key], b[key]
            assert torch.equal(va, vb) if isinstance(va, torch.Tensor) else va == vb, key
        assert a["clip"].sum() > 0


@pytest.mark.parametrize("denoise_us", [11, 10.6])  # the kernel rounds to whole microseconds
def test_windowed_denoise_keeps_support_from_just_before_the_window(denoise_us):
    """An event whose only support fired exactly ``round(denoise_us)`` before it, across the window's start."""
    ds = ClipDataset([], (8, 8), SPEC, denoise_us=denoise_us, train=False)
    ev = make_events([1, 2, 5], [1, 1, 5], [89, 100, 150], [1, 1, 0])
    from eventtransact.events.filters import background_activity_filter

    assert background_activity_filter(ev, (8, 8), denoise_us)["t"].tolist() == [100]
    assert ds._window(ev, 100, 200)["t"].tolist() == [100]
    assert ds._window(ev, 101, 200).shape[0] == 0


def test_mix_events_merges_in_time_order():
    from eventtransact.data.augment import in_box, mix_events

    a = synthetic_stream(0, 500, (16, 16)).events
    b = synthetic_stream(1, 400, (16, 16)).events
    box = (4, 2, 6, 9)
    mixed, from_b = mix_events(a, b, box)
    assert np.all(np.diff(mixed["t"]) >= 0)
    assert np.array_equal(np.sort(mixed[~from_b], order="t"), a[~in_box(a, box)])  # a's events outside the box
    assert np.array_equal(mixed[from_b], b[in_box(b, box)]) and in_box(mixed[from_b], box).all()
    assert not in_box(mixed[~from_b], box).any()
    # equal timestamps: the first recording's event first
    one = make_events([0], [0], [5], [1])
    two = make_events([5], [5], [5], [0])
    m, f = mix_events(one, two, (4, 4, 4, 4))
    assert f.tolist() == [False, True] and m["x"].tolist() == [0, 5]


def test_event_cutmix_box_and_validation():
    from eventtransact.data.transforms import EventCutMix

    rng = np.random.default_rng(0)
    mix = EventCutMix(prob=1.0, area=(0.25, 0.25))
    for _ in range(50):
        x0, y0, w, h = mix.sample(rng, (32, 24))
        assert (w, h) == (16, 12) and 0 <= x0 <= 16 and 0 <= y0 <= 12
    assert EventCutMix(area=(1.0, 1.0)).sample(rng, (32, 24)) == (0, 0, 32, 24)
    assert not EventCutMix(prob=0.0).active
    with pytest.raises(ValueError, match="prob must be a probability"):
        EventCutMix(prob=1.5)
    with pytest.raises(ValueError, match="area must be a range"):
        EventCutMix(area=(0.5, 1.2))


def _half_recordings(k: int = 2) -> list[Recording]:
    """Recordings on a 32x32 sensor: even ones with all their events at x < 16 (label 0), odd ones at x >= 16 (1)."""
    def half(seed: int, right: bool) -> EventStream:
        ev = synthetic_stream(seed, 20_000, (16, 32)).events.copy()
        ev["x"] += 16 * right
        return EventStream(ev, (32, 32))
    return [Recording(partial(half, i, bool(i % 2)), i % 2, f"r{i}") for i in range(k)]


COUNTS = FrameSpec(n_frames=6, spacing_us=100_000, rho_us=50_000, img_size=32, normalize="none")  # raw counts


def test_cutmix_takes_the_box_from_another_recording():
    from eventtransact.data.transforms import EventCutMix

    recs = _half_recordings()
    # the whole sensor as the box: every event comes from the other recording, whose label then has all the weight
    whole = ClipDataset(recs, (32, 32), COUNTS, train=True, seed=2, mix=EventCutMix(prob=1.0, area=(1.0, 1.0)))
    item = whole[(0, 0)]
    assert item["mix_label"] == 1 and item["mix_weight"] == 1.0
    assert item["clip"][..., :16].sum() == 0 and item["clip"].sum() > 0  # nothing left of the left recording
    # a box anywhere: the right recording's events are exactly the counts at x >= 16, so its share is known
    part = ClipDataset(recs, (32, 32), COUNTS, train=True, seed=2, mix=EventCutMix(prob=1.0, area=(0.2, 0.6)))
    weights = []
    for e in range(12):
        item = part[(e, 0)]
        clip = item["clip"]
        assert item["mix_weight"] == pytest.approx(float(clip[..., 16:].sum() / clip.sum()))
        weights.append(item["mix_weight"])
    assert 0 < min(weights) < max(weights) < 1
    again = part[(3, 1)]
    assert again["mix_weight"] == part[(3, 1)]["mix_weight"] and torch.equal(again["clip"], part[(3, 1)]["clip"])
    # with a spatial crop: the share of what the crop keeps
    crop = ClipDataset(recs, (32, 32), COUNTS, train=True, seed=2, mix=EventCutMix(prob=1.0, area=(0.2, 0.6)),
                       spatial=SpatialAugment(scale=(0.3, 0.6), domain="events"))
    for e in range(8):
        item = crop[(e, 0)]
        assert 0 <= item["mix_weight"] <= 1 and item["mix_label"] == 1
    # off, or never drawn: no mix keys, or weight 0 and the sample's own label; evaluation never mixes
    plain = ClipDataset(recs, (32, 32), COUNTS, train=True, seed=2)
    assert "mix_weight" not in plain[(0, 0)]
    never = ClipDataset(recs, (32, 32), COUNTS, train=True, seed=2, mix=EventCutMix(prob=1e-12, area=(0.5, 0.5)))
    assert never[(0, 0)]["mix_weight"] == 0.0 and never[(0, 0)]["mix_label"] == 0
    assert torch.equal(never[(0, 0)]["clip"], plain[(0, 0)]["clip"])
    assert ClipDataset(recs, (32, 32), COUNTS, train=False, mix=EventCutMix(prob=1.0)).mix is None
    with pytest.raises(ValueError, match="mix needs at least 2 training recordings"):
        ClipDataset(recs[:1], (32, 32), COUNTS, train=True, mix=EventCutMix())


def test_cutmix_partner_choice():
    """Never a window of the sample's own recording; with ``balanced`` the partner's class is uniform."""
    from eventtransact.data.transforms import EventCutMix

    recs = [Recording(partial(synthetic_stream, i), int(i == 9), f"r{i}", group=f"g{i // 3}") for i in range(10)]
    ds = ClipDataset(recs, (32, 24), SPEC, train=True, mix=EventCutMix(prob=1.0))
    rng = np.random.default_rng(0)
    picks = [ds._partner(rng, 0) for _ in range(2_000)]
    assert not {0, 1, 2} & set(picks) and set(picks) == set(range(3, 10))  # g0 holds recordings 0-2
    assert np.mean([recs[j].label for j in picks]) == pytest.approx(1 / 7, abs=0.03)
    balanced = ClipDataset(recs, (32, 24), SPEC, train=True, mix=EventCutMix(prob=1.0), balanced=True)
    picks = [balanced._partner(rng, 0) for _ in range(2_000)]
    assert np.mean([recs[j].label for j in picks]) == pytest.approx(0.5, abs=0.04)
    alone = [Recording(partial(synthetic_stream, i), 0, f"w{i}", group="one") for i in range(3)]
    assert ClipDataset(alone, (32, 24), SPEC, train=True, mix=EventCutMix())._partner(rng, 0) is None


class _WholeRecordingMix(ClipDataset):
    """The mix of whole recordings (the reference): the span of the views is everything."""

    def _views_span(self, centers):
        return -1e18, 1e18


@pytest.mark.parametrize("denoise_us", [None, 7_000])
def test_cutmix_span_holds_every_event_the_views_read(denoise_us):
    """Mixing only the span the views read gives the items that mixing (and filtering) whole recordings gives, with
    both views' widest windows, the filter and a spatial warp on."""
    from eventtransact.data.transforms import EventCutMix

    spec = FrameSpec(n_frames=4, spacing_us=30_000, rho_us=40_000, img_size=16)
    recs = [Recording(partial(synthetic_stream, i, 30_000, duration=1_000_000), i % 3, f"r{i}") for i in range(5)]
    kw = dict(train=True, seed=3, twin=EventAugment(rho_scale=(0.5, 3.0), rho_prob=1.0),
              view_aug=EventAugment(rho_scale=(1.0, 2.5), rho_prob=1.0, drop_prob=0.0), denoise_us=denoise_us,
              mix=EventCutMix(prob=1.0, area=(0.2, 0.6)), spatial=SpatialAugment(scale=(0.5, 1.0), domain="events"))
    span, whole = ClipDataset(recs, (32, 24), spec, **kw), _WholeRecordingMix(recs, (32, 24), spec, **kw)
    for item in [(e, i) for e in range(4) for i in range(5)]:
        a, b = span[item], whole[item]
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]) if isinstance(a[key], torch.Tensor) else a[key] == b[key], (item, key)


def test_cutmix_filters_each_recording_as_the_whole_recording_filter_does():
    """With mix, the windowed filter (``denoise_us``) gives the items that filtering whole recordings first gives."""
    from eventtransact.data.transforms import EventCutMix
    from eventtransact.events.filters import Denoise

    recs = [Recording(partial(synthetic_stream, i, 40_000), i % 3, f"r{i}") for i in range(4)]
    kw = dict(train=True, seed=1, twin=EventAugment(), mix=EventCutMix(prob=1.0, area=(0.2, 0.6)))
    windowed = ClipDataset(recs, (32, 24), SPEC, denoise_us=20_000, **kw)
    whole = ClipDataset(recs, (32, 24), SPEC, event_transform=Denoise((32, 24), 20_000), **kw)
    for item in [(e, i) for e in range(3) for i in range(4)]:
        a, b = windowed[item], whole[item]
        for key in a:
            assert torch.equal(a[key], b[key]) if isinstance(a[key], torch.Tensor) else a[key] == b[key], (item, key)


def test_mixed_cross_entropy_weighs_the_two_labels():
    from eventtransact.training.module import mixed_cross_entropy

    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 0.0]])
    y, y2 = torch.tensor([0, 1]), torch.tensor([2, 1])
    ce = torch.nn.functional.cross_entropy
    w = torch.tensor([0.25, 1.0])
    by_hand = ((0.75 * ce(logits[:1], y[:1]) + 0.25 * ce(logits[:1], y2[:1])) + ce(logits[1:], y2[1:])) / 2
    torch.testing.assert_close(mixed_cross_entropy(logits, y, y2, w), by_hand)
    torch.testing.assert_close(mixed_cross_entropy(logits, y, y2, torch.zeros(2)), ce(logits, y))
    torch.testing.assert_close(mixed_cross_entropy(logits, y), ce(logits, y))
    with pytest.raises(ValueError, match="needs its per-sample weight"):
        mixed_cross_entropy(logits, y, y2)


def test_time_bins_make_every_view_and_split_with_their_channels():
    """frames.time_bins: training views (augmented window and twin included) and test clips have 2 x bins channels,
    each frame's parts summing to its one-bin frame; the data module reports them as in_chans for the model."""
    from dataclasses import replace

    from eventtransact.data.transforms import make_clip

    spec = replace(SPEC, time_bins=3, normalize="none")
    ds = ClipDataset(recordings(), (32, 24), spec, train=True, seed=1, twin=EventAugment(drop_prob=0.0),
                     view_aug=EventAugment(rho_prob=1.0, drop_prob=0.0))
    item = ds[(0, 2)]
    assert item["clip"].shape == (6, 6, 16, 16) and item["twin"].shape == (6, 6, 16, 16)
    events = ds.recordings[2].load().events
    one_bin = make_clip(events, (32, 24), item["centers_us"].numpy(), replace(SPEC, normalize="none"),
                        rho_us=item["clip_rho_us"])
    resized_sum = make_clip(events, (32, 24), item["centers_us"].numpy(), spec, rho_us=item["clip_rho_us"])
    torch.testing.assert_close(resized_sum.view(6, 3, 2, 16, 16).sum(1), one_bin)  # resize is linear
    test = ClipDataset(recordings(), (32, 24), spec, train=False, n_clips=2)
    assert test[0]["clip"].shape == (2, 6, 6, 16, 16)
    dm = TinyModule(frames=spec, batch_size=2)
    assert dm.in_chans == 6
