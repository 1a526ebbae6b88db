"""The background-activity filter: against a brute-force reference, packet by packet, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eventtransact.events import make_events
from eventtransact.events.filters import (
    BackgroundActivityFilter,
    Chain,
    Denoise,
    background_activity_filter,
    background_activity_mask,
)


def _reference(events: np.ndarray, filter_us: int) -> np.ndarray:
    """Keep event i when an event at one of its 8 neighbours came earlier (in array order) at most filter_us before."""
    keep = np.zeros(events.shape[0], dtype=bool)
    for i in range(events.shape[0]):
        x, y, t = int(events["x"][i]), int(events["y"][i]), int(events["t"][i])
        for j in range(i):
            dx, dy = abs(int(events["x"][j]) - x), abs(int(events["y"][j]) - y)
            if max(dx, dy) == 1 and t - int(events["t"][j]) <= filter_us:
                # the neighbour's last event before i must be recent: a later event at that pixel replaces it
                later = [k for k in range(j + 1, i) if events["x"][k] == events["x"][j] and events["y"][k] == events["y"][j]]
                if not later:
                    keep[i] = True
                    break
    return keep


def _events(seed: int, n: int = 400, size=(8, 6), duration=200_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, duration, n))
    return make_events(rng.integers(0, size[0], n), rng.integers(0, size[1], n), t, rng.integers(0, 2, n))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mask_equals_the_brute_force_reference(seed):
    ev = _events(seed)
    mask = background_activity_mask(ev, (8, 6), 5_000)
    assert np.array_equal(mask, _reference(ev, 5_000))
    assert 0 < mask.sum() < ev.shape[0]  # the case is not trivial


def test_isolated_events_go_and_supported_ones_stay():
    # (5, 5) fires at t=0; its neighbour (6, 5) 3 ms later is supported; (20, 20) has no neighbour; the same pixel
    # twice does not support itself; a neighbour 20 ms later is too late for a 10 ms filter
    ev = make_events([5, 6, 20, 20, 7], [5, 5, 20, 20, 5], [0, 3_000, 4_000, 5_000, 30_000], [1, 0, 1, 1, 1])
    kept = background_activity_filter(ev, (32, 32), 10_000)
    assert kept["t"].tolist() == [3_000]


def test_packets_in_time_order_equal_the_whole_recording():
    ev = _events(3, n=3_000, size=(16, 16), duration=2_000_000)
    whole = background_activity_filter(ev, (16, 16), 20_000)
    live = BackgroundActivityFilter((16, 16), 20_000)
    parts = [live(ev[a:b]) for a, b in [(0, 1), (1, 700), (700, 700), (700, 2_999), (2_999, 3_000)]]
    assert np.array_equal(np.concatenate(parts), whole)
    assert live.seen == ev.shape[0] and live.kept == whole.shape[0]
    live.reset()
    assert live.seen == 0 and np.array_equal(live(ev), whole)


def test_denoise_and_chain_are_event_transforms():
    ev = _events(4)
    assert np.array_equal(Denoise((8, 6), 5_000)(ev), background_activity_filter(ev, (8, 6), 5_000))
    assert np.array_equal(Chain(Denoise((8, 6), 5_000), None)(ev), Denoise((8, 6), 5_000)(ev))
    assert Chain(None, None)(ev) is ev


def test_bad_input_is_refused_with_the_value():
    ev = make_events([1, 40], [1, 2], [0, 10], [1, 1])
    with pytest.raises(ValueError, match=r"event 1 at \(x=40, y=2\) lies outside the 32x32 sensor"):
        background_activity_filter(ev, (32, 32), 1_000)
    for bad in (0, 0.4, -5, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="filter_us must be a number of microseconds >= 1"):
            background_activity_mask(ev[:1], (32, 32), bad)
        with pytest.raises(ValueError, match="filter_us must be a number of microseconds >= 1"):
            Denoise((32, 32), bad)
    with pytest.raises(ValueError, match="sensor_size"):
        Denoise((0, 32))
    with pytest.raises(TypeError, match="callables"):
        Chain(5)
    live = BackgroundActivityFilter((4, 4))
    assert live != BackgroundActivityFilter((4, 4)) and live == live  # identity, not an array comparison
    assert background_activity_filter(ev[:0], (32, 32), 1_000).shape == (0,)


# -- the filter of training follows the model into every inference path --------------------------------
def test_numpy_input_filter_equals_the_compiled_one():
    from eventtransact.deploy import numpy_input

    for seed in range(3):
        ev = _events(seed, n=5_000, size=(20, 12), duration=1_000_000)
        ev["t"][100:110] = ev["t"][100]  # simultaneous events: array order decides, as in the compiled filter
        np.testing.assert_array_equal(numpy_input.background_activity_mask(ev, (20, 12), 8_000),
                                      background_activity_mask(ev, (20, 12), 8_000))
    rng = np.random.default_rng(9)
    for size in [(1, 1), (2, 3), (5, 1), (4, 4)]:  # every event at a border, many at the same microsecond
        n = 3_000
        ev = make_events(rng.integers(0, size[0], n), rng.integers(0, size[1], n), np.sort(rng.integers(0, 20_000, n)),
                         rng.integers(0, 2, n))
        for dt in (1, 37.4, 500):
            np.testing.assert_array_equal(numpy_input.background_activity_mask(ev, size, dt),
                                          background_activity_mask(ev, size, dt))
    assert numpy_input.background_activity_mask(ev[:0], (20, 12), 8_000).shape == (0,)


def _denoising_model():
    import torch

    from eventtransact.data.transforms import FrameSpec
    from eventtransact.models import VTN
    from eventtransact.training.checkpoint import TrainedModel

    torch.manual_seed(0)
    model = VTN("event_cnn_s", num_classes=3, img_size=32, num_frames=4, proj_dim=None).eval()
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32)
    return TrainedModel(model, ("a", "b", "c"), spec, (32, 32), "<memory>", denoise_us=5_000.0)


def _noisy_gesture():
    from eventtransact.data.augment import add_noise
    from eventtransact.data.synthetic_scenes import simulate_gesture

    st = simulate_gesture(1, 4, sensor_size=(32, 32), duration_us=2_000_000)
    return st, add_noise(st.events, 5.0, (32, 32), (st.t_start, st.t_end), np.random.default_rng(0))


def test_prediction_export_and_stream_filter_as_in_training(tmp_path):
    import torch

    from eventtransact.deploy import numpy_input
    from eventtransact.deploy.export import ExportedModel, export_model
    from eventtransact.deploy.inference import predict_recording, recording_clips
    from eventtransact.streaming import StreamingRecognizer, iter_packets

    trained = _denoising_model()
    st, noisy = _noisy_gesture()
    kept = background_activity_filter(noisy, (32, 32), 5_000)
    assert kept.shape[0] < noisy.shape[0]
    t_range = (float(noisy["t"][0]), float(noisy["t"][-1]) + 1.0)  # the clips stay where the raw recording puts them
    clips = recording_clips(noisy, (32, 32), trained.frames, 3, denoise_us=5_000)
    torch.testing.assert_close(clips, recording_clips(kept, (32, 32), trained.frames, 3, t_range))
    probs = predict_recording(trained.model, noisy, (32, 32), trained.frames, 3, denoise_us=5_000)
    assert not np.allclose(probs, predict_recording(trained.model, noisy, (32, 32), trained.frames, 3), atol=1e-6)
    # an exported model and the NumPy-only input read the filter from FILE.json
    export_model(trained, "torchscript", tmp_path / "vtn.pt", verify=False)
    meta = json.loads((tmp_path / "vtn.pt.json").read_text())
    assert meta["denoise_us"] == 5_000.0
    exported = ExportedModel(tmp_path / "vtn.pt")
    np.testing.assert_allclose(numpy_input.clips(noisy, meta, 3), clips.numpy(), atol=1e-5)
    np.testing.assert_allclose(exported.clips_from_events(noisy, (32, 32), 3), clips.numpy(), atol=1e-5)
    # the live recogniser filters packet by packet: the events it counts are the filter's survivors
    rec = StreamingRecognizer(trained, hop_us=200_000)
    decisions = list(rec.run(list(iter_packets([noisy], 10_000.0))))
    summary = rec.summary()
    assert decisions and summary.events == noisy.shape[0] and summary.events_filtered == noisy.shape[0] - kept.shape[0]
    assert "removed by the background-activity filter" in str(summary)


def test_a_checkpoint_names_its_filter(tmp_path):
    import torch

    from eventtransact.training.checkpoint import CheckpointError, load_trained

    trained = _denoising_model()
    ckpt = {"vtn_config": {"backbone": "event_cnn_s", "num_classes": 3, "img_size": 32, "num_frames": 4, "proj_dim": None},
            "state_dict": {f"model.{k}": v for k, v in trained.model.state_dict().items()},
            "datamodule_hyper_parameters": {"frames": {"n_frames": 4, "spacing_us": 100_000, "rho_us": 50_000,
                                                       "img_size": 32}, "denoise_us": 5_000},
            "TinyDataModule": {"classes": ["a", "b", "c"], "sensor_size": [32, 32]}}
    torch.save(ckpt, tmp_path / "a.ckpt")
    assert load_trained(tmp_path / "a.ckpt").denoise_us == 5_000.0
    ckpt["datamodule_hyper_parameters"]["denoise_us"] = -1
    torch.save(ckpt, tmp_path / "b.ckpt")
    with pytest.raises(CheckpointError, match=r"denoise_us'\] is -1"):
        load_trained(tmp_path / "b.ckpt")
    del ckpt["datamodule_hyper_parameters"]["denoise_us"]  # written before the option: no filter
    torch.save(ckpt, tmp_path / "c.ckpt")
    assert load_trained(tmp_path / "c.ckpt").denoise_us is None
