"""Streaming recogniser: cache == recompute, the frame grid, bounded memory, order/gap policies, chunked
sources, a class change followed by a trained model, and the `stream` command."""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("OMP_NUM_THREADS", "1")
torch.set_num_threads(1)

from eventtransact.data.clips import random_clip_centers  # noqa: E402
from eventtransact.data.synthetic_scenes import GESTURE_CLASSES, simulate_gesture  # noqa: E402
from eventtransact.data.transforms import FrameSpec, make_clip  # noqa: E402
from eventtransact.events import (  # noqa: E402
    EventFormatError,
    iter_chunks,
    make_events,
    read_events,
)
from eventtransact.events.binning import window_edges  # noqa: E402
from eventtransact.models import VTN  # noqa: E402
from eventtransact.streaming import (  # noqa: E402
    EventPacket,
    StreamingRecognizer,
    iter_packets,
    open_recording,
    paced,
)
from eventtransact.training.checkpoint import TrainedModel, load_trained  # noqa: E402

SENSOR = (32, 32)
SPEC = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32)


def tiny_vtn(num_classes: int = 3, n: int = 4, seed: int = 0) -> VTN:
    torch.manual_seed(seed)
    return VTN("vit_tiny_patch16_224", num_classes=num_classes, img_size=32, num_frames=n, attention_window=2,
               backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None, dropout=0.0, head_dropout=0.0).eval()


@pytest.fixture(scope="module")
def trained() -> TrainedModel:
    return TrainedModel(tiny_vtn(), ("a", "b", "c"), SPEC, SENSOR, "<memory>")


@pytest.fixture(scope="module")
def recording():
    return simulate_gesture(2, 7, sensor_size=SENSOR, duration_us=3_000_000)


def packets_of(events: np.ndarray, packet_us: float = 10_000.0) -> list[EventPacket]:
    return list(iter_packets([events], packet_us))


def random_events(rng: np.random.Generator, t0: int, t1: int, rate_hz: float, sensor=SENSOR) -> np.ndarray:
    n = int(rng.poisson(rate_hz * (t1 - t0) / 1e6))
    t = np.sort(rng.integers(t0, t1, n))
    return make_events(rng.integers(0, sensor[0], n), rng.integers(0, sensor[1], n), t, rng.integers(0, 2, n))


def probs(decisions) -> np.ndarray:
    return np.array([d.probs for d in decisions])


# --------------------------------------------------------------------------------------------------
# cache, grid, training path


@pytest.mark.parametrize("rho_us", [50_000, 150_000])  # windows apart, and overlapping
def test_cached_predictions_equal_recomputed(trained, recording, rho_us):
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=rho_us, img_size=32)
    tm = TrainedModel(trained.model, trained.classes, spec, SENSOR, "<memory>")
    runs = {}
    for cache in (True, False):
        rec = StreamingRecognizer(tm, hop_us=200_000, cache_embeddings=cache)
        runs[cache] = list(rec.run(packets_of(recording.events)))
    cached, full = runs[True], runs[False]
    assert len(cached) == len(full) > 5
    assert [d.t_us for d in cached] == [d.t_us for d in full]
    np.testing.assert_allclose(probs(cached), probs(full), atol=1e-5)
    assert [d.events for d in cached] == [d.events for d in full]
    assert cached[0].new_frames == 4 and all(d.new_frames == 2 for d in cached[1:])  # hop = 2 frames
    assert all(d.new_frames == 4 for d in full)


@pytest.mark.parametrize("cache", [True, False])
def test_backends_give_the_torch_decisions(trained, recording, cache):
    pytest.importorskip("onnxruntime")
    runs = {}
    for backend in ("torch", "bf16", "bf16-weights", "onnx"):
        rec = StreamingRecognizer(trained, hop_us=200_000, cache_embeddings=cache, backend=backend)
        rec.warm_up()
        runs[backend] = list(rec.run(packets_of(recording.events)))
        assert rec.summary().backend == backend and f"backend {backend}" in str(rec.summary())
    ref = runs["torch"]
    assert len(ref) > 5 and all([d.t_us for d in r] == [d.t_us for d in ref] for r in runs.values())
    np.testing.assert_allclose(probs(runs["onnx"]), probs(ref), atol=1e-5)  # float32 rounding only
    np.testing.assert_allclose(probs(runs["bf16"]), probs(ref), atol=0.05)  # bf16 rounding
    np.testing.assert_allclose(probs(runs["bf16-weights"]), probs(ref), atol=0.05)
    assert next(trained.model.parameters()).dtype == torch.float32  # the bf16 copy left the model as it was
    assert [d.events for d in runs["onnx"]] == [d.events for d in ref]


def test_openvino_backends_give_the_torch_decisions(trained, recording):
    """OpenVINO in float32 matches torch to float32 rounding; in bfloat16 (where the CPU has bf16 units) to bf16
    rounding, with the same events counted in every decision."""
    pytest.importorskip("openvino")
    from eventtransact.streaming.backends import native_bf16

    runs = {}
    for backend in ("torch", "openvino", "openvino-bf16"):
        if backend == "openvino-bf16" and not native_bf16("cpu"):
            continue
        rec = StreamingRecognizer(trained, hop_us=200_000, backend=backend)
        rec.warm_up()
        runs[backend] = list(rec.run(packets_of(recording.events)))
        assert rec.summary().backend == backend
    ref = runs["torch"]
    assert len(ref) > 5 and all([d.t_us for d in r] == [d.t_us for d in ref] for r in runs.values())
    np.testing.assert_allclose(probs(runs["openvino"]), probs(ref), atol=1e-5)
    assert [d.events for d in runs["openvino"]] == [d.events for d in ref]
    if "openvino-bf16" in runs:
        np.testing.assert_allclose(probs(runs["openvino-bf16"]), probs(ref), atol=0.05)


def test_openvino_streams_embed_the_same_frames(trained):
    """The encoder's frames cut into parallel parts give each frame's embedding as one request does (static
    and dynamic shapes, odd counts, more parts than frames); a count of streams beyond the threads is refused."""
    pytest.importorskip("openvino")
    from eventtransact.streaming.backends import OpenVinoBackend, make_backend

    spec = trained.frames
    kw = dict(n_frames=spec.n_frames, in_chans=spec.in_chans, img_size=spec.img_size, threads=2)
    one = OpenVinoBackend(trained.model, streams=1, **kw)
    frames = torch.rand(5, spec.in_chans, spec.img_size, spec.img_size, generator=torch.Generator().manual_seed(0))
    ref = one.embed(frames)
    assert OpenVinoBackend(trained.model, **kw).streams == 1  # the default: one request over all the threads
    for static in (True, False):
        two = OpenVinoBackend(trained.model, streams=2, static=static, **kw)
        for m in (5, 4, 1):
            torch.testing.assert_close(two.embed(frames[:m]), ref[:m], rtol=0, atol=1e-5)
    linear = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(spec.n_frames * spec.in_chans * spec.img_size ** 2, 3))
    assert OpenVinoBackend(linear, static=False, **kw).clip(frames[:4][None]).shape == (1, 3)  # no encoder of its own
    with pytest.raises(ValueError, match="streams must be an integer from 1 to the 2 inference threads"):
        OpenVinoBackend(trained.model, streams=3, **kw)
    with pytest.raises(ValueError, match="streams applies to the OpenVINO backends"):
        make_backend("onnx", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32, streams=2)


def test_openvino_bf16_is_refused_without_bf16_units(trained, monkeypatch):
    ov = pytest.importorskip("openvino")
    from eventtransact.streaming.backends import make_backend

    monkeypatch.setattr(ov.Core, "get_property", lambda self, device, key: ["FP32", "INT8"])
    with pytest.raises(ValueError, match="needs a CPU with bfloat16 units"):
        make_backend("openvino-bf16", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32)
    with pytest.raises(ValueError, match="not to openvino"):
        make_backend("openvino", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32, compile=True)


@pytest.mark.slow
def test_compiled_backends_give_the_same_decisions(trained, recording):
    """torch.compile (weights frozen) changes nothing beyond float32 / bf16 rounding, and warm_up compiles
    both embedding shapes (a segment's first clip and a hop), so no decision waits for a compilation."""
    from torch._dynamo.utils import counters

    runs = {}
    for backend, compiled in (("torch", False), ("torch", True), ("bf16-weights", True)):
        rec = StreamingRecognizer(trained, hop_us=200_000, backend=backend, compile=compiled)
        rec.warm_up()
        graphs = counters["stats"]["unique_graphs"]
        runs[rec.backend] = list(rec.run(packets_of(recording.events)))
        assert counters["stats"]["unique_graphs"] == graphs  # nothing compiled after warm_up
    ref = runs["torch"]
    assert set(runs) == {"torch", "torch+compile", "bf16-weights+compile"}
    np.testing.assert_allclose(probs(runs["torch+compile"]), probs(ref), atol=1e-4)
    np.testing.assert_allclose(probs(runs["bf16-weights+compile"]), probs(ref), atol=0.05)


def test_a_compiled_backend_only_sees_the_warmed_up_shapes(trained):
    """After skipped hops a decision embeds more than a hop's frames: a compiled backend gets them as padded
    hop-sized chunks (the shapes warm_up compiled), with the embeddings of a single batch."""
    from eventtransact.streaming.backends import make_backend

    engine = make_backend("torch", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32)
    rec = StreamingRecognizer(trained, hop_us=2 * trained.frames.spacing_us, backend=engine)
    x = torch.rand(3, 2, 32, 32)  # 3 frames: neither n (4) nor a hop (2)
    with torch.inference_mode():
        direct = engine.embed(x)
        seen, embed = [], engine.embed
        engine.embed = lambda frames: seen.append(frames.shape[0]) or embed(frames)
        engine.compiled = True
        chunked = rec._embed(x)
    assert seen == [2, 2] and chunked.shape == direct.shape
    torch.testing.assert_close(chunked, direct, atol=1e-5, rtol=1e-5)


def test_exported_attention_is_written_out_and_restored(tmp_path):
    """The exported parts write timm's attention out; the model keeps its fused attention, the ONNX parts compute
    the same function to float32 rounding."""
    ort = pytest.importorskip("onnxruntime")
    onnx = pytest.importorskip("onnx")

    from eventtransact.models.logits import written_out_attention
    from eventtransact.streaming.backends import _export_parts

    model = tiny_vtn()
    fused = [m for m in model.modules() if hasattr(m, "fused_attn")]
    assert fused and all(m.fused_attn for m in fused)
    frames = torch.rand(3, 2, 32, 32)
    with torch.no_grad():
        ref = model.spatial.forward_frames(frames)
        with written_out_attention(model):
            assert not any(m.fused_attn for m in fused)
            torch.testing.assert_close(model.spatial.forward_frames(frames), ref, atol=1e-5, rtol=1e-5)
    assert all(m.fused_attn for m in fused)
    paths = _export_parts(model, tmp_path, n_frames=4, in_chans=2, img_size=32)
    assert all(m.fused_attn for m in fused)  # restored after the export
    session = ort.InferenceSession(str(paths["embed"]), providers=["CPUExecutionProvider"])
    ops = {node.op_type for node in onnx.load(str(paths["embed"])).graph.node}
    assert "Softmax" in ops
    np.testing.assert_allclose(session.run(None, {"x": frames.numpy()})[0], ref.numpy(), atol=1e-5)


def test_compile_is_refused_for_onnx(trained):
    from eventtransact.streaming.backends import make_backend

    with pytest.raises(ValueError, match="not to onnx"):
        make_backend("onnx", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32, compile=True)


def test_auto_backend_is_bf16_weights_only_where_bf16_is_native(monkeypatch):
    from eventtransact.streaming import backends

    assert backends.resolve_backend("onnx", "cpu") == "onnx"  # a named backend is kept
    monkeypatch.setattr(backends, "native_bf16", lambda device: True)
    real_find_spec = backends.importlib.util.find_spec
    monkeypatch.setattr(backends.importlib.util, "find_spec", lambda name: None if name == "openvino" else real_find_spec(name))
    assert backends.resolve_backend("auto", "cpu") == "bf16-weights"  # no OpenVINO
    monkeypatch.setattr(backends.importlib.util, "find_spec", lambda name: object() if name == "openvino" else real_find_spec(name))
    assert backends.resolve_backend("auto", "cpu") == "openvino-bf16"
    assert backends.resolve_backend("auto", "cuda") == "bf16-weights"  # OpenVINO runs on the CPU here
    monkeypatch.setattr(backends, "native_bf16", lambda device: False)
    assert backends.resolve_backend("auto", "cpu") == "torch"
    assert backends.native_bf16("meta") is False


def test_a_backend_is_shared_and_unknown_ones_are_refused(trained, recording):
    from eventtransact.streaming.backends import make_backend

    engine = make_backend("torch", trained.model, torch.device("cpu"), n_frames=4, in_chans=2, img_size=32)
    a = StreamingRecognizer(trained, hop_us=200_000, backend=engine)
    b = StreamingRecognizer(trained, hop_us=200_000, backend=engine)
    assert a.engine is b.engine is engine and a.backend == "torch"
    with pytest.raises(ValueError, match="backend must be one of"):
        StreamingRecognizer(trained, backend="tensorrt")


def test_decisions_are_training_clips_on_a_fixed_grid(trained, recording):
    rec = StreamingRecognizer(trained, hop_us=300_000)
    fed_until = -np.inf
    decisions = []
    for packet in packets_of(recording.events, 7_000):
        for d in rec.feed(packet):
            assert fed_until < d.t_us <= packet.t_end_us  # made as soon as every event before it arrived
            decisions.append(d)
        fed_until = packet.t_end_us
    decisions += rec.finish()
    assert all(d.t_us % 300_000 == 0 for d in decisions)
    first = decisions[0]
    assert first.t_us - 3 * SPEC.spacing_us - SPEC.rho_us >= recording.t_start  # a full clip, after the start
    assert first.t_us - 3 * SPEC.spacing_us - SPEC.rho_us - 300_000 < recording.t_start
    for d in decisions[::3]:  # each equals the model on make_clip at the grid centres (the training path)
        centers = d.t_us - SPEC.rho_us / 2 - SPEC.spacing_us * np.arange(3, -1, -1)
        with torch.no_grad():
            p = trained.model(make_clip(recording.events, SENSOR, centers, SPEC)[None]).logits.softmax(-1)[0]
        np.testing.assert_allclose(d.probs, p.numpy(), atol=1e-5)


@pytest.mark.parametrize("cache", [True, False])
def test_capped_frames_stream_as_they_train(trained, recording, cache):
    """``max_events``: the live recogniser counts the same events per frame as the training path."""
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=150_000, img_size=32, max_events=40)
    tm = TrainedModel(trained.model, trained.classes, spec, SENSOR, "<memory>")
    decisions = list(StreamingRecognizer(tm, hop_us=200_000, cache_embeddings=cache).run(packets_of(recording.events)))
    assert len(decisions) > 5
    changed = 0
    for d in decisions[::2]:
        centers = d.t_us - spec.rho_us / 2 - spec.spacing_us * np.arange(3, -1, -1)
        with torch.no_grad():
            p = trained.model(make_clip(recording.events, SENSOR, centers, spec)[None]).logits.softmax(-1)[0]
            full = trained.model(make_clip(recording.events, SENSOR, centers, SPEC)[None]).logits.softmax(-1)[0]
        np.testing.assert_allclose(d.probs, p.numpy(), atol=1e-5)
        changed += not np.allclose(p.numpy(), full.numpy(), atol=1e-4)
        lo, hi = window_edges(centers, spec.rho_us)  # each frame's window, counted by hand
        t = recording.events["t"]
        per_frame = np.searchsorted(t, hi) - np.searchsorted(t, lo)
        assert d.events == int(per_frame.sum()) and d.counted == int(np.minimum(per_frame, 40).sum())
        assert d.as_dict()["counted"] == d.counted
    assert changed  # the cap counted fewer events in some frames
    plain = next(StreamingRecognizer(trained, hop_us=200_000).run(packets_of(recording.events)))
    assert plain.counted is None and "counted" not in plain.as_dict()  # without a cap every event counts


def test_hop_must_be_a_multiple_of_the_spacing(trained):
    with pytest.raises(ValueError, match=r"hop_us=150000 must be a positive multiple of .*spacing_us=100000"):
        StreamingRecognizer(trained, hop_us=150_000)
    with pytest.raises(ValueError, match="on_gap"):
        StreamingRecognizer(trained, on_gap="ignore")


def test_smoothing_is_the_mean_of_the_last_k(trained, recording):
    rec = StreamingRecognizer(trained, hop_us=100_000, smooth=3)
    ds = list(rec.run(packets_of(recording.events)))
    raw = np.array([d.raw_probs for d in ds])
    for i, d in enumerate(ds):
        np.testing.assert_allclose(d.probs, raw[max(0, i - 2) : i + 1].mean(0), atol=1e-12)
        assert d.index == int(np.argmax(d.probs)) and d.label == trained.classes[d.index]


# --------------------------------------------------------------------------------------------------
# memory


@pytest.mark.parametrize("cache", [True, False])
def test_memory_stays_bounded_on_a_long_stream(trained, cache):
    rng = np.random.default_rng(0)
    duration, packet_us = 60_000_000, 20_000
    parts = [random_events(rng, s, s + 1_000_000, rate) for s, rate in
             zip(range(0, duration, 1_000_000), rng.choice([2_000, 20_000, 60_000], 60), strict=True)]
    events = np.concatenate(parts)
    rec = StreamingRecognizer(trained, hop_us=500_000, cache_embeddings=cache)
    t = events["t"]
    # the most events a clip (plus one hop and one packet) can hold anywhere in the stream
    span = rec.clip_span_us + rec.hop_us + packet_us
    bound = int((np.searchsorted(t, t + span) - np.arange(t.shape[0])).max())
    most = cap = n_dec = 0
    for packet in iter_packets([events], packet_us):
        n_dec += len(rec.feed(packet))
        most, cap = max(most, rec.buffered_events), max(cap, rec.buffer_capacity)
        assert rec.cached_frames <= SPEC.n_frames
    assert n_dec >= 110 and events.shape[0] > 1_000_000
    assert most <= bound < events.shape[0] / 20  # the buffer never holds more than 5 % of the stream
    assert cap <= max(1 << 15, 2 * bound + 2 * int(rng.poisson(60_000 * packet_us / 1e6) + 100))


# --------------------------------------------------------------------------------------------------
# order and gaps


def test_out_of_order_packet_is_rejected_and_state_kept(trained, recording):
    pk = packets_of(recording.events, 50_000)
    rec = StreamingRecognizer(trained, hop_us=100_000)
    out = []
    for p in pk[:20]:
        out += rec.feed(p)
    late = pk[10].events  # a packet that arrives again, after later ones
    with pytest.raises(EventFormatError, match=rf"t={int(late['t'][0])} us is earlier than .*out of order"):
        rec.feed(late)
    with pytest.raises(EventFormatError, match="declares t_end_us"):
        rec.feed(EventPacket(pk[20].events, float(pk[20].events["t"][-1])))  # its end is not past its events
    with pytest.raises(EventFormatError, match=r"empty packet declares t_end_us=.*before the stream's earlier end"):
        rec.feed(EventPacket(pk[0].events[:0], pk[0].t_end_us))
    for p in pk[20:]:
        out += rec.feed(p)
    out += rec.finish()
    clean = list(StreamingRecognizer(trained, hop_us=100_000).run(pk))
    assert [d.t_us for d in out] == [d.t_us for d in clean]
    np.testing.assert_allclose(probs(out), probs(clean), atol=1e-6)


def test_unsorted_events_inside_a_packet_are_rejected(trained, recording):
    ev = recording.events[:2000].copy()
    ev["t"][1000], ev["t"][1001] = ev["t"][1001] + 5, ev["t"][1000]
    with pytest.raises(EventFormatError, match=r"packet event 1001 at t=\d+ us is earlier than the previous event"):
        StreamingRecognizer(trained).feed(ev)


def _jumped(recording, offset_us: int) -> tuple[np.ndarray, np.ndarray]:
    a = recording.events
    b = recording.events.copy()
    b["t"] = b["t"] - b["t"][0] + offset_us
    return a, b


def test_time_jump_is_an_error_naming_the_timestamps(trained, recording):
    a, b = _jumped(recording, int(recording.events["t"][-1]) + 5_000_000)
    rec = StreamingRecognizer(trained, max_gap_us=1_000_000)
    for p in packets_of(a):
        rec.feed(p)
    with pytest.raises(EventFormatError, match=rf"t={int(b['t'][0])} us is 5\.000 s after the previous event at "
                                               rf"t={int(a['t'][-1])} us, more than max_gap_us=1e\+06"):
        rec.feed(b[:100])


@pytest.mark.parametrize("kind", ["jump", "clock restart"])
def test_reset_policy_starts_a_clean_segment(trained, recording, kind):
    offset = int(recording.events["t"][-1]) + 30_000_000 if kind == "jump" else 1_000
    a, b = _jumped(recording, offset)
    both = np.concatenate([a, b])
    rec = StreamingRecognizer(trained, hop_us=100_000, on_gap="reset")
    # one packet holding the whole stream: the recogniser cuts it at the fault
    ds = rec.feed(both) + rec.finish()
    seg0 = [d for d in ds if d.segment == 0]
    seg1 = [d for d in ds if d.segment == 1]
    assert seg0 and seg1 and rec.segment == 1
    assert all(d.t_us <= a["t"][-1] for d in seg0)
    # the new segment is what a fresh recogniser makes of b alone: no clip mixes the two sides
    fresh = list(StreamingRecognizer(trained, hop_us=100_000).run([b]))
    assert [d.t_us for d in seg1] == [d.t_us for d in fresh]
    np.testing.assert_allclose(probs(seg1), probs(fresh), atol=1e-6)
    assert rec.summary().segments == 2


def test_events_outside_the_sensor_are_rejected(trained):
    ev = make_events([3, 40], [1, 2], [10, 20], [0, 1])
    with pytest.raises(EventFormatError, match=r"x=40, outside the 32x32 sensor"):
        StreamingRecognizer(trained).feed(ev)


# --------------------------------------------------------------------------------------------------
# sources


def test_iter_packets_cuts_on_a_time_grid(recording):
    ev = recording.events
    chunks = [ev[i : i + 777] for i in range(0, ev.shape[0], 777)]
    pk = list(iter_packets(chunks, 20_000))
    np.testing.assert_array_equal(np.concatenate([p.events for p in pk]), ev)
    for p in pk[:-1]:
        assert p.t_end_us % 20_000 == 0
        if p.events.shape[0]:
            assert p.t_end_us - 20_000 <= p.events["t"][0] and p.events["t"][-1] < p.t_end_us
    assert pk[-1].t_end_us == ev["t"][-1] + 1
    # a short silence is filled with empty packets, a long one is left for the recogniser to see
    quiet = make_events([0, 0, 0], [0, 0, 0], [5_000, 205_000, 5_205_000], [0, 0, 0])
    pk = list(iter_packets([quiet], 10_000, max_fill_us=1_000_000))
    assert [p.t_end_us for p in pk] == [10_000 * k for k in range(1, 22)] + [5_205_001]


def test_paced_follows_the_stream_clock():
    now = [0.0]
    slept = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    pk = [EventPacket(np.empty(0, dtype=make_events([], [], [], []).dtype), t) for t in (1e6, 1.5e6, 3e6)]
    out = list(paced(pk, speed=2.0, clock=lambda: now[0], sleep=sleep))
    assert out == pk and now[0] == pytest.approx(1.0)  # 2 s of stream at twice real speed


def test_chunked_aedat2_equals_the_reader(shared_data):
    path = shared_data / "dvs128_human_actions" / "alex_walking_again.aedat"
    chunks = list(iter_chunks(path, chunk_events=4096))
    assert len(chunks) > 3 and all(c.shape[0] <= 4096 for c in chunks)
    np.testing.assert_array_equal(np.concatenate(chunks), read_events(path).events)
    src = open_recording(path, chunk_events=4096)
    assert src.chunked and src.format == "aedat2" and src.sensor_size == (128, 128)


def test_a_large_recording_is_read_in_bounded_memory(tmp_path):
    """A 2 M-event AEDAT 2.0 file (26 MB decoded) replayed in 64 k-event chunks never holds it whole."""
    import tracemalloc

    n = 2_000_000
    rng = np.random.default_rng(0)
    addr = (rng.integers(0, 128, n) << 1) | (rng.integers(0, 128, n) << 8) | rng.integers(0, 2, n)
    body = np.empty(2 * n, dtype=">u4")
    body[0::2], body[1::2] = addr, np.arange(n) * 5  # 200 k events/s for 10 s
    path = tmp_path / "big.aedat"
    with open(path, "wb") as f:
        f.write(b"#!AER-DAT2.0\r\n# HardwareInterface: DVS128\r\n")
        body.tofile(f)
    del body, addr
    tracemalloc.start()
    try:
        count = 0
        for packet in iter_packets(open_recording(path, chunk_events=1 << 16).chunks(), 10_000):
            count += packet.events.shape[0]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == n
    assert peak < 8_000_000, f"peak {peak / 1e6:.1f} MB while reading a {n * 13 / 1e6:.0f} MB recording"


def test_chunked_nmnist_and_evt3_equal_the_readers(shared_data):
    for rel, fmt in (("nmnist_small/1.bs2", "nmnist"), ("prophesee_samples/evt3_test_pedestrians.raw", "evt3")):
        path = shared_data / rel
        src = open_recording(path, chunk_events=500)
        assert src.chunked and src.format == fmt
        np.testing.assert_array_equal(np.concatenate(list(src.chunks())), read_events(path).events)
    assert open_recording(shared_data / "prophesee_samples/evt3_test_pedestrians.raw").sensor_size == (1280, 720)


def test_chunked_npy_and_hdf5_equal_the_readers(tmp_path, recording):
    import h5py

    ev = recording.events
    np.save(tmp_path / "s.npy", ev)
    tonic = np.stack([ev["x"], ev["y"], ev["p"], ev["t"] / 1000.0], axis=1).astype(np.float64)
    np.save(tmp_path / "tonic.npy", tonic)
    with h5py.File(tmp_path / "e.h5", "w") as h:
        g = h.create_group("events")
        for k in "xytp":
            g[k] = ev[k]
        g.attrs["sensor_size"] = SENSOR
    for name, size in (("s.npy", None), ("tonic.npy", (128, 128)), ("e.h5", SENSOR)):
        src = open_recording(tmp_path / name, chunk_events=1000)
        assert src.chunked and src.sensor_size == size
        chunks = list(src.chunks())
        assert len(chunks) > 5
        np.testing.assert_array_equal(np.concatenate(chunks), read_events(tmp_path / name).events)


@pytest.mark.parametrize("rel, fmt, size", [
    ("davis346_aedat4/davis.aedat4", "aedat4", (346, 260)),
    ("prophesee_samples/evt2_test_sparklers.raw", "evt2", (640, 480)),
    ("prophesee_samples/NCARS_obj_004397_td.dat", "dat", None),
])
def test_every_format_streams_with_the_readers_decoder(shared_data, rel, fmt, size):
    path = shared_data / rel
    src = open_recording(path, chunk_events=1000)
    assert src.chunked and src.format == fmt and src.sensor_size == size
    chunks = list(src.chunks())
    assert len(chunks) > 3
    np.testing.assert_array_equal(np.concatenate(chunks), read_events(path).events)


def test_streaming_refuses_what_the_reader_refuses(tmp_path):
    """One decoder: an empty or zero-filled .bs2 fails in both paths, with the file named."""
    for name, data in (("empty.bs2", b""), ("zeros.bs2", bytes(50)), ("zeros1.bs2", bytes(5))):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(EventFormatError, match=name):
            read_events(p)
        with pytest.raises(EventFormatError, match=name):
            list(open_recording(p).chunks())


# --------------------------------------------------------------------------------------------------
# a class change, followed by a model trained on the synthetic set

CLASSES = (2, 5)  # clockwise, push_pull


def _train_two_classes(recs, max_steps: int = 150) -> VTN:
    """Fit a tiny VTN on random clips of the two recordings (the pattern of test_overfits_a_batch), until
    a few batches in a row are all classified right."""
    model = tiny_vtn(num_classes=2, seed=1)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=3e-4)
    rng = np.random.default_rng(0)
    streak = 0
    for _ in range(max_steps):
        clips, labels = [], []
        for label, st in enumerate(recs):
            for _ in range(3):
                c = random_clip_centers(rng, st.t_start, st.t_end, SPEC.n_frames, SPEC.spacing_us, SPEC.rho_us)
                clips.append(make_clip(st.events, SENSOR, c, SPEC))
                labels.append(label)
        y = torch.tensor(labels)
        logits = model(torch.stack(clips)).logits
        loss = torch.nn.functional.cross_entropy(logits, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        streak = streak + 1 if bool((logits.argmax(-1) == y).all()) and float(loss.detach()) < 0.2 else 0
        if streak >= 5:
            break
    return model.eval()


def test_predictions_follow_a_class_change():
    recs = [simulate_gesture(c, 3, sensor_size=SENSOR, duration_us=2_000_000) for c in CLASSES]
    model = _train_two_classes(recs)
    names = tuple(GESTURE_CLASSES[c] for c in CLASSES)
    tm = TrainedModel(model, names, SPEC, SENSOR, "<memory>")
    switch = 2_000_000
    second = recs[1].events.copy()
    second["t"] += switch
    stream = np.concatenate([recs[0].events, second])
    ds = list(StreamingRecognizer(tm, hop_us=100_000, smooth=1).run(iter_packets([stream], 10_000)))
    span = 3 * SPEC.spacing_us + SPEC.rho_us
    before = [d.label for d in ds if d.t_us <= switch]
    after = [d.label for d in ds if d.t_us - span >= switch]
    assert len(before) >= 10 and len(after) >= 10
    assert np.mean([lab == names[0] for lab in before]) >= 0.8, before
    assert np.mean([lab == names[1] for lab in after]) >= 0.8, after


# --------------------------------------------------------------------------------------------------
# the `stream` command


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A real checkpoint of the synthetic config, one training step of a tiny model."""
    from eventtransact.commands.lightning import run_lightning_cli

    tmp = tmp_path_factory.mktemp("ckpt")
    config = Path(__file__).resolve().parents[1] / "configs" / "synthetic.yaml"
    cli = run_lightning_cli([
        "fit", "--config", str(config), f"--data.init_args.root={tmp / 'cache'}",
        "--data.init_args.sensor_size=[32, 32]", "--data.init_args.train_per_class=1",
        "--data.init_args.val_per_class=1", "--data.init_args.test_per_class=1",
        "--data.init_args.batch_size=4", "--data.init_args.num_workers=0",
        "--data.init_args.frames.img_size=32", "--data.init_args.frames.n_frames=4",
        "--data.init_args.frames.spacing_us=100000", "--data.init_args.frames.rho_us=50000",
        "--model.model.init_args.backbone=vit_tiny_patch16_224",
        "--model.model.init_args.backbone_kwargs={patch_size: 8, depth: 1}",
        f"--trainer.logger.init_args.save_dir={tmp / 'runs'}", "--trainer.max_epochs=1",
        "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1",
        "--trainer.enable_progress_bar=false", "--trainer.enable_model_summary=false",
    ])
    return Path(cli.trainer.checkpoint_callback.last_model_path)


def test_cli_stream_writes_json_lines(checkpoint, tmp_path, capsys):
    from eventtransact.cli import main

    trained = load_trained(checkpoint)
    st = simulate_gesture(0, 11, sensor_size=SENSOR, duration_us=2_000_000)
    np.save(tmp_path / "rec.npy", st.events)
    out = tmp_path / "out.jsonl"
    rc = main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"),
               "--output", str(out), "--hop-ms", "100", "--smooth", "2", "--summary-json", str(tmp_path / "s.json"),
               "--backend", "torch"])
    assert rc == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) >= 10
    for d in lines:
        assert {"t_us", "wall_time", "lag_ms", "label", "confidence", "probs", "latency_ms", "skipped"} <= set(d)
        assert list(d["probs"]) == list(trained.classes)  # probabilities by class name
        assert d["label"] in trained.classes and abs(sum(d["probs"].values()) - 1) < 1e-4 and d["latency_ms"] > 0
        assert d["confidence"] == max(d["probs"].values()) and d["lag_ms"] is None  # no lag without --realtime
    assert [d["t_us"] for d in lines] == sorted(d["t_us"] for d in lines)
    err = capsys.readouterr().err
    assert "real-time factor" in err and "latency median" in err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["decisions"] == len(lines) and summary["real_time_factor"] > 0
    if importlib.util.find_spec("onnxruntime") is not None:  # the same decisions through ONNX Runtime
        out_onnx = tmp_path / "onnx.jsonl"
        assert main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"), "--output",
                     str(out_onnx), "--hop-ms", "100", "--smooth", "2", "--backend", "onnx"]) == 0
        onnx = [json.loads(line) for line in out_onnx.read_text().splitlines()]
        assert [d["label"] for d in onnx] == [d["label"] for d in lines]
        assert max(abs(a["probs"][c] - b["probs"][c]) for a, b in zip(onnx, lines, strict=True) for c in a["probs"]) < 1e-4
        assert "backend onnx" in capsys.readouterr().err
    # the default (auto): openvino-bf16 or bf16-weights where the CPU has bfloat16 units, float32 torch elsewhere;
    # named in the summary
    from eventtransact.streaming.backends import resolve_backend

    out_auto = tmp_path / "auto.jsonl"
    assert main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"), "--output",
                 str(out_auto), "--hop-ms", "100", "--smooth", "2"]) == 0
    auto = [json.loads(line) for line in out_auto.read_text().splitlines()]
    assert f"backend {resolve_backend('auto', 'cpu')}" in capsys.readouterr().err
    assert len(auto) == len(lines)
    assert max(abs(a["probs"][c] - b["probs"][c]) for a, b in zip(auto, lines, strict=True) for c in a["probs"]) < 0.05
    # a bad hop is a clear error, not a traceback
    bad_hop = 1.5 * trained.frames.spacing_us / 1e3
    rc = main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"), "--hop-ms", str(bad_hop)])
    err = capsys.readouterr().err
    assert rc == 2 and "multiple of the frame spacing" in err and len(err.splitlines()) <= 3
    rc = main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"), "--backend", "onnx",
               "--compile"])
    err = capsys.readouterr().err
    assert rc == 2 and "--compile applies to the torch backends" in err and len(err.splitlines()) <= 3


def test_hop_defaults_to_a_multiple_of_the_models_spacing(trained):
    """A model with 200 ms frame spacing used to fail with the fixed 100 ms default hop."""
    from eventtransact.streaming.types import default_hop_us

    slow = TrainedModel(trained.model, trained.classes, FrameSpec(n_frames=4, spacing_us=200_000, rho_us=50_000,
                                                                  img_size=32), SENSOR, "<memory>")
    assert StreamingRecognizer(slow).hop_us == 200_000
    assert StreamingRecognizer(trained).hop_us == 100_000
    assert default_hop_us(25_000) == 100_000 and default_hop_us(37_500) == 112_500 and default_hop_us(300_000) == 300_000


def test_feed_latest_drops_to_the_newest_decision(trained, recording):
    pk = packets_of(recording.events)
    rec = StreamingRecognizer(trained, hop_us=100_000)
    ds = rec.feed_latest(pk[:150])  # 1.5 s of packets at once: one decision, the others counted as skipped
    one = list(StreamingRecognizer(trained, hop_us=100_000).run(pk[:150], finish=False))
    assert len(ds) == 1 and len(one) > 3 and ds[0].t_us == one[-1].t_us and ds[0].skipped == len(one) - 1
    np.testing.assert_allclose(ds[0].probs, one[-1].probs, atol=1e-6)  # the newest is made as it would be
    assert rec.summary().skipped == len(one) - 1


def test_realtime_replay_that_falls_behind_does_not_queue(trained, recording):
    """Each decision takes 0.35 s of (simulated) wall time for 0.1 s of stream: decisions skip, lag stays bounded."""
    from eventtransact.streaming.sources import Pacer

    now = [0.0]
    pacer = Pacer(1.0, clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    rec = StreamingRecognizer(trained, hop_us=100_000)
    lags, made = [], []
    for batch in pacer.batches(packets_of(recording.events)):
        for d in rec.feed_latest(batch):
            now[0] += 0.35  # the decision's processing time
            lags.append(pacer.lag_ms(d.t_us))
            made.append(d)
    summary = rec.summary()
    assert summary.skipped > 0 and summary.decisions == len(made)
    assert summary.decisions + summary.skipped == len(list(StreamingRecognizer(trained, hop_us=100_000).run(
        packets_of(recording.events), finish=False)))
    assert max(lags) < 2 * 350 + 100  # never more than about one decision behind
    assert made[-1].as_dict(lag_ms=lags[-1])["lag_ms"] == round(lags[-1], 3)


def test_min_confidence_reports_none(trained, recording):
    d = next(StreamingRecognizer(trained).run(packets_of(recording.events)))
    assert d.as_dict(min_confidence=1.0)["label"] == "none" and d.as_dict(min_confidence=1.0)["index"] is None
    assert d.as_dict(min_confidence=0.0)["label"] == d.label


def test_non_finite_model_output_is_an_error(recording):
    model = tiny_vtn()
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    bad = TrainedModel(model, ("a", "b", "c"), SPEC, SENSOR, "bad.ckpt")
    with pytest.raises(ValueError, match=r"non-finite outputs .* at t=\d+ us .*bad.ckpt is not usable"):
        list(StreamingRecognizer(bad).run(packets_of(recording.events)))


def test_cli_stream_on_a_recording_shorter_than_one_clip(checkpoint, tmp_path, capsys):
    from eventtransact.cli import main

    st = simulate_gesture(0, 3, sensor_size=SENSOR, duration_us=200_000)  # a clip spans 350 ms
    np.save(tmp_path / "short.npy", st.events)
    assert main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "short.npy"),
                 "--output", str(tmp_path / "o.jsonl"), "--summary-json", str(tmp_path / "s.json")]) == 0
    err = capsys.readouterr().err
    assert "shorter than one clip (350 ms" in err and "nan" not in err
    assert json.loads((tmp_path / "s.json").read_text())["latency_median_ms"] is None


@pytest.mark.parametrize("args, expected", [
    (["--threads", "-1"], "--threads must be >= 1"),
    (["--output", "/nonexistent_folder_x/o.jsonl"], "the folder /nonexistent_folder_x does not exist"),
    (["--hop-ms", "0"], "--hop-ms must be > 0"),
    (["--min-confidence", "2"], "--min-confidence must be >= 0 and <= 1"),
])
def test_cli_stream_checks_arguments_before_work(checkpoint, tmp_path, capsys, args, expected):
    from eventtransact.cli import main

    np.save(tmp_path / "rec.npy", simulate_gesture(0, 1, sensor_size=SENSOR, duration_us=600_000).events)
    assert main(["stream", "--ckpt_path", str(checkpoint), "--input", str(tmp_path / "rec.npy"), *args]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.splitlines()) <= 3 and "Traceback" not in err


def test_packet_scan_matches_the_array_checks():
    """The one-pass packet check finds what the array formulation does: the first event outside the sensor (x,
    then y), the first bad polarity, and every break (backward, or a jump past max_gap) with its kind."""
    from eventtransact.streaming.checks import scan_packet as _scan_packet

    rng = np.random.default_rng(0)
    for trial in range(200):
        n = int(rng.integers(1, 40))
        t = np.cumsum(rng.integers(-3, 40, n)) + int(rng.integers(0, 100))
        ev = make_events(rng.integers(-1, 17, n), rng.integers(-1, 13, n), t, rng.choice([0, 1, 1, 0, 2], n))
        prev0 = np.nan if trial % 3 == 0 else float(rng.integers(0, 120))
        floor0, gap = float(rng.integers(0, 120)), [-1.0, 0.0, 25.0][trial % 3]
        bad_x, bad_y, bad_p, breaks, back = _scan_packet(ev["x"], ev["y"], ev["t"], ev["p"], 16, 12, prev0, floor0, gap)
        first = lambda mask: int(np.flatnonzero(mask)[0]) if mask.any() else -1  # noqa: E731
        assert (bad_x, bad_y, bad_p) == (first((ev["x"] < 0) | (ev["x"] >= 16)), first((ev["y"] < 0) | (ev["y"] >= 12)),
                                         first((ev["p"] != 0) & (ev["p"] != 1)))
        prev = np.concatenate([[prev0], ev["t"][:-1]]).astype(np.float64)
        floor = np.concatenate([[floor0], ev["t"][:-1]]).astype(np.float64)
        backward = ev["t"] < floor
        jump = (ev["t"] - prev > gap) if gap >= 0 else np.zeros(n, bool)
        assert breaks.tolist() == np.flatnonzero(backward | jump).tolist()
        assert back.tolist() == backward[backward | jump].tolist()


def test_frame_event_counts_are_the_binned_totals(trained, recording):
    """The events counted into each embedded frame (from the window edges) equal the binned frame's total."""
    from eventtransact.events.binning import to_frames

    rec = StreamingRecognizer(trained, hop_us=200_000)
    rec.feed(recording.events[: recording.events.shape[0] // 2])
    k = int(rec._next_k)
    ks = list(range(k - rec.n + 1, k + 1))
    _, counts = rec._frames_input(ks)
    centers = np.asarray(ks, dtype=np.float64) * rec.spacing - rec.rho / 2.0
    frames = to_frames(rec._view(), rec.sensor_size, centers, rec.rho)
    assert counts == frames.reshape(len(ks), -1).sum(1).astype(int).tolist() and sum(counts) > 0


@pytest.mark.parametrize("cache", [True, False])
def test_summary_splits_the_processing_into_model_and_the_rest(trained, recording, cache):
    """``model_s`` is the time inside the backend's calls: a backend that sleeps a known time per call gives
    at least calls x sleep, and the processing time is at least that."""
    import time

    from eventtransact.streaming.backends import TorchBackend

    class Slow(TorchBackend):
        calls = 0

        def _wait(self):
            type(self).calls += 1
            time.sleep(0.002)

        def embed(self, frames):
            self._wait()
            return super().embed(frames)

        def classify(self, embeddings):
            self._wait()
            return super().classify(embeddings)

        def clip(self, clip):
            self._wait()
            return super().clip(clip)

    engine = Slow(trained.model, torch.device("cpu"))
    rec = StreamingRecognizer(trained, hop_us=200_000, cache_embeddings=cache, backend=engine)
    rec.warm_up()
    Slow.calls = 0  # warm_up's calls are not the stream's
    decisions = list(rec.run(packets_of(recording.events)))
    s = rec.summary()
    assert len(decisions) > 5 and Slow.calls >= len(decisions)
    assert s.model_s >= 0.002 * Slow.calls and s.processing_s > s.model_s
    assert s.as_dict()["model_s"] == s.model_s


def test_time_bins_stream_as_training_clips(recording):
    """A model of frames cut into time bins (2 x 3 channels): the recogniser's decisions, cached and recomputed,
    are the model on make_clip's training clips at the grid centres."""
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=150_000, img_size=32, time_bins=3)
    torch.manual_seed(0)
    vtn = VTN("vit_tiny_patch16_224", num_classes=3, in_chans=spec.channels, img_size=32, num_frames=4,
              attention_window=2, backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None, dropout=0.0,
              head_dropout=0.0).eval()
    tm = TrainedModel(vtn, ("a", "b", "c"), spec, SENSOR, "<memory>")
    runs = {cache: list(StreamingRecognizer(tm, hop_us=200_000, cache_embeddings=cache).run(
        packets_of(recording.events))) for cache in (True, False)}
    assert len(runs[True]) > 5
    np.testing.assert_allclose(probs(runs[True]), probs(runs[False]), atol=1e-5)
    for d in runs[True][::3]:
        centers = d.t_us - spec.rho_us / 2 - spec.spacing_us * np.arange(3, -1, -1)
        clip = make_clip(recording.events, SENSOR, centers, spec)
        assert clip.shape == (4, 6, 32, 32)
        with torch.no_grad():
            p = vtn(clip[None]).logits.softmax(-1)[0]
        np.testing.assert_allclose(d.probs, p.numpy(), atol=1e-5)


def test_temporal_shift_model_streams_without_the_cache(recording):
    """A VTN whose encoder shifts channels between frames (TSM) has no per-frame embeddings to reuse: the cache
    is refused with the reason and the way out, and without it each decision equals the model on that clip."""
    torch.manual_seed(0)
    vtn = VTN("event_cnn_s", num_classes=3, img_size=32, num_frames=4, attention_window=None, temporal_heads=4,
              backbone_kwargs={"temporal_shift": 0.25}, proj_dim=None).eval()
    tm = TrainedModel(vtn, ("a", "b", "c"), SPEC, SENSOR, "<memory>")
    with pytest.raises(ValueError, match="mixes neighbouring frames.*cache_embeddings=False"):
        StreamingRecognizer(tm, hop_us=200_000)
    decisions = list(StreamingRecognizer(tm, hop_us=200_000, cache_embeddings=False).run(packets_of(recording.events)))
    assert len(decisions) > 5 and all(d.new_frames == 4 for d in decisions)
    for d in decisions[::3]:  # each equals the model on make_clip at the grid centres (the training path)
        centers = d.t_us - SPEC.rho_us / 2 - SPEC.spacing_us * np.arange(3, -1, -1)
        with torch.no_grad():
            p = vtn(make_clip(recording.events, SENSOR, centers, SPEC)[None]).logits.softmax(-1)[0]
        np.testing.assert_allclose(d.probs, p.numpy(), atol=1e-5)
    if importlib.util.find_spec("onnxruntime") is not None:  # the exported clip shifts as the model does
        onnx = list(StreamingRecognizer(tm, hop_us=200_000, cache_embeddings=False, backend="onnx").run(
            packets_of(recording.events)))
        np.testing.assert_allclose(probs(onnx), probs(decisions), atol=1e-5)
