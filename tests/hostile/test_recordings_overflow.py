"""Coordinates and times that overflow: EVT 3.0 vector words that push x past the 11-bit address range
(read before as int16 values that wrapped: 12 events at x = 8..19), times at or beyond 2**53 us, where
the streaming clock (float64) stops telling microseconds apart (``read_events`` accepted such a file, the
streaming path refused it): both paths now agree, refusing those times with the same message and reading
everything below them."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import torch
from hostile_support import (
    aedat4,
    event_packet,
    events,
    evt3,
    packet,
    refused_everywhere,
    run_child,
)

from eventtransact.events import MAX_TIME_US, EventFormatError, make_events
from eventtransact.events.io import iter_chunks, read_events

torch.set_num_threads(1)

# EVT 3.0 words: TIME_HIGH 0x8, TIME_LOW 0x6, ADDR_Y 0x0, ADDR_X 0x2, VECT_BASE_X 0x3, VECT_12 0x4, VECT_8 0x5
HEAD = [0x8000 | 1, 0x6000 | 5, 0x0000 | 7]


def both_refuse(path: Path, match: str, chunk_events: int = 1000) -> None:
    with pytest.raises(EventFormatError, match=match) as e:
        read_events(path)
    assert str(path) in str(e.value)
    with pytest.raises(EventFormatError, match=match) as e:
        for _ in iter_chunks(path, chunk_events=chunk_events):
            pass
    assert str(path) in str(e.value)


# ---------------------------------------------------------------------------------------------------------
# EVT 3.0 vectors


def test_vector_words_pushing_x_past_65535(tmp_path: Path) -> None:
    """5,500 empty VECT_12 words advance the base by 66,000, then one with all bits set: x wrapped to 8..19."""
    words = [*HEAD, 0x3000 | 0x7F0, *([0x4000] * 5500), 0x4FFF]
    p = evt3(tmp_path / "wrap.raw", words, geometry=None)
    both_refuse(p, r"EVT 3.0 vector word 5504 \(byte \d+\) puts an event at x=68032")
    both_refuse(p, r"past the 11-bit address range \(0\.\.2047\)")
    refused_everywhere(p, "puts an event at x=68032, past the 11-bit address range")


def test_vector_past_2047_in_one_word(tmp_path: Path) -> None:
    p = evt3(tmp_path / "edge.raw", [*HEAD, 0x3000 | 2040, 0x4FFF])
    both_refuse(p, r"vector word 4 \(byte \d+\) puts an event at x=2048")


def test_vector_overflow_across_chunk_boundaries(tmp_path: Path) -> None:
    """The base is carried from chunk to chunk: cut into chunks of a few words, the same word is named."""
    words = [*HEAD, 0x3000 | 1000, *([0x5000] * 131), 0x5001]  # VECT_8 words: 1000 + 8 * 131 = 2048
    p = evt3(tmp_path / "chunks.raw", words, geometry=None)
    for chunk_events in (12, 13, 100, 5000):
        with pytest.raises(EventFormatError, match=r"vector word 135 \(byte \d+\) puts an event at x=2048"):
            for _ in iter_chunks(p, chunk_events=chunk_events):
                pass
    with pytest.raises(EventFormatError, match="vector word 135"):
        read_events(p)


def test_vectors_up_to_the_last_address_still_read(tmp_path: Path) -> None:
    p = evt3(tmp_path / "last.raw", [*HEAD, 0x3000 | 2036, 0x4FFF], geometry="2048x8")
    s = read_events(p)
    assert s.events["x"].tolist() == list(range(2036, 2048))
    assert np.concatenate(list(iter_chunks(p, chunk_events=1)))["x"].tolist() == list(range(2036, 2048))


def test_vectors_without_a_base_are_dropped_not_wrapped(tmp_path: Path) -> None:
    """Before the first VECT_BASE_X, vectors have no x: dropped and counted (as before), whatever their run."""
    words = [*HEAD, *([0x4FFF] * 6000), 0x3000 | 3, 0x4001]
    s = read_events(evt3(tmp_path / "nobase.raw", words, geometry=None))
    assert s.events["x"].tolist() == [3]
    assert s.meta["events_before_time_base_dropped"] == 72_000


def test_evt3_chunks_hold_at_most_chunk_events(tmp_path: Path) -> None:
    """A VECT_12 word holds 12 events: the decoder's steps are sized so that no chunk exceeds the request."""
    words = [*HEAD, *([0x3000, *([0x4FFF] * 100)] * 50)]
    p = evt3(tmp_path / "dense.raw", words, geometry="1280x720")
    sizes = [c.shape[0] for c in iter_chunks(p, chunk_events=1000)]
    assert sum(sizes) == 60_000 and max(sizes) <= 1000


# ---------------------------------------------------------------------------------------------------------
# times at or beyond 2**53 us


def _npy(path: Path, t: list[int]) -> Path:
    n = len(t)
    ev = np.zeros(n, dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "u1")])
    ev["x"], ev["y"], ev["t"], ev["p"] = np.arange(n) % 8, 1, t, np.arange(n) % 2
    np.save(path, ev)
    return path


@pytest.mark.parametrize("t", [MAX_TIME_US, MAX_TIME_US + 1, 2**62, 2**63 - 1])
def test_times_at_or_beyond_2_53_are_refused_by_every_path(tmp_path: Path, t: int) -> None:
    p = _npy(tmp_path / "late.npy", [1, 2, t])
    refused_everywhere(p, f"event 2 has t={t:,} us, at or beyond 2**53 us")


def test_aedat3_overflow_counter_reaching_2_53(tmp_path: Path) -> None:
    head = b"#!AER-DAT3.1\r\n#Source 1: DVS128\r\n#!END-HEADER\r\n"
    pk = struct.pack("<hhiiiiii", 1, 1, 8, 4, 1 << 22, 2, 2, 2)  # eventTSOverflow 2**22: t = 2**53 + ts
    pk += struct.pack("<Ii", (3 << 17) | (4 << 2) | 1, 10) + struct.pack("<Ii", (3 << 17) | (4 << 2) | 3, 11)
    p = tmp_path / "overflow.aedat"
    p.write_bytes(head + pk)
    refused_everywhere(p, f"event 0 has t={MAX_TIME_US + 10:,} us, at or beyond 2**53 us")


def test_aedat4_time_beyond_2_53(tmp_path: Path) -> None:
    ev = events(20, t0=MAX_TIME_US - 100)
    p = aedat4(tmp_path / "late.aedat4", [packet(0, event_packet(ev))])
    out = run_child(p)
    for mode in ("read", "chunks", "stream"):
        assert out[mode][0] == "EventFormatError" and "at or beyond 2**53 us" in out[mode][1], out[mode]


def _recogniser(**kwargs):
    from eventtransact.data.transforms import FrameSpec
    from eventtransact.models import VTN
    from eventtransact.streaming import StreamingRecognizer
    from eventtransact.training.checkpoint import TrainedModel

    torch.manual_seed(0)
    vtn = VTN("vit_tiny_patch16_224", num_classes=2, img_size=32, num_frames=4, attention_window=2,
              backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None, dropout=0.0, head_dropout=0.0).eval()
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32)
    return StreamingRecognizer(TrainedModel(vtn, ("a", "b"), spec, (32, 32), "<memory>"), **kwargs)


def test_times_just_below_2_53_read_and_stream_alike(tmp_path: Path) -> None:
    """A file read_events accepts streams too: 0.9 s of events ending 1 us below 2**53 us."""
    from eventtransact.streaming import iter_packets, open_recording

    t = (MAX_TIME_US - 1 - np.arange(9000, dtype=np.int64)[::-1] * 100).tolist()
    p = _npy(tmp_path / "just_below.npy", t)
    s = read_events(p, sensor_size=(32, 32))
    assert int(s.events["t"][-1]) == MAX_TIME_US - 1
    rec = _recogniser(hop_us=100_000)
    decisions = list(rec.run(iter_packets(open_recording(p, sensor_size=(32, 32), chunk_events=1000).chunks())))
    summary = rec.summary()
    assert summary.events == len(s) and summary.events_dropped == 0
    assert len(decisions) >= 4 and all(np.isfinite(d.t_us) for d in decisions)
    assert [d.t_us for d in decisions] == sorted({d.t_us for d in decisions})


def test_the_recogniser_refuses_a_packet_beyond_2_53() -> None:
    rec = _recogniser()
    with pytest.raises(EventFormatError, match=rf"packet event 1 has t={MAX_TIME_US} us, at or beyond 2\*\*53 us"):
        rec.feed(make_events([1, 2], [1, 2], [MAX_TIME_US - 5, MAX_TIME_US], [0, 1]))
    assert rec.summary().events == 0  # the packet was refused whole
