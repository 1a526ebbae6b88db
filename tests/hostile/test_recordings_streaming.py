"""The streaming path under a dense burst: 1e8 events at one timestamp (a 33 MB EVT 3.0 file) peaked at
6.75 GB and made no decision. Now the EVT 3.0 decoder's steps hold at most ``chunk_events`` events,
``iter_packets`` passes a burst on in packets of at most ``max_packet_events``, and the recogniser keeps
at most ``max_window_events`` events in any frame window, counting the rest (``RunSummary.events_dropped``,
printed in its summary line). Running out of memory is reported as a resource limit
(:class:`EventResourceError`), not as a file that cannot be read."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from hostile_support import evt3

from eventtransact.events import EventResourceError, make_events
from eventtransact.events.io import iter_chunks
from eventtransact.streaming import iter_packets, open_recording

torch.set_num_threads(1)
SPEC_RHO = 50_000


def burst_words(n_burst: int, sparse_ms: int = 0, burst_high: int = 1) -> np.ndarray:
    """EVT 3.0 words (64x32 sensor): one event every 4.096 ms for ``sparse_ms`` ms, with ``n_burst`` events
    (VECT_12 words of 12) at t = ``burst_high`` * 4096 us."""
    groups = np.tile(np.array([0x0000, 0x3000, *([0x4FFF] * 5)], dtype=np.uint16), (n_burst // 60, 1))
    groups[:, 0] = np.arange(n_burst // 60) % 32  # ADDR_Y, then x = 0..59
    burst = groups.reshape(-1)
    if not sparse_ms:
        return np.concatenate([np.array([0x8000 | burst_high, 0x6000], dtype=np.uint16), burst])
    parts = []
    for k in range(1, 1 + sparse_ms * 1000 // 4096):
        parts.append(np.array([0x8000 | k, 0x6000 | 7, 0x0000 | (k % 32), 0x2000 | (k % 64)], dtype=np.uint16))
        if k == burst_high:
            parts += [np.array([0x6000 | 8], dtype=np.uint16), burst]
    return np.concatenate(parts)


def recogniser(**kwargs):
    from eventtransact.data.transforms import FrameSpec
    from eventtransact.models import VTN
    from eventtransact.streaming import StreamingRecognizer
    from eventtransact.training.checkpoint import TrainedModel

    torch.manual_seed(0)
    vtn = VTN("vit_tiny_patch16_224", num_classes=2, img_size=32, num_frames=4, attention_window=2,
              backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None, dropout=0.0, head_dropout=0.0).eval()
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=SPEC_RHO, img_size=32)
    return StreamingRecognizer(TrainedModel(vtn, ("a", "b"), spec, (64, 32), "<memory>"), **kwargs)


def test_a_burst_at_one_timestamp_is_bounded_and_counted(tmp_path: Path) -> None:
    # the burst at t = 573,448 us lies in frame 6's window [550, 600) ms, which the clips need
    p = evt3(tmp_path / "burst.raw", burst_words(2_000_040, sparse_ms=1200, burst_high=140))
    assert p.stat().st_size < 500_000
    start = time.perf_counter()
    rec = recogniser(max_window_events=50_000)
    packets = list(iter_packets(open_recording(p, chunk_events=1 << 18).chunks(), max_packet_events=100_000))
    assert max(pk.events.shape[0] for pk in packets) <= 100_000 + (1 << 18)
    decisions = list(rec.run(packets))
    s = rec.summary()
    assert time.perf_counter() - start < 60
    n_sparse = sum(pk.events.shape[0] for pk in packets) - 2_000_040
    assert s.events == 2_000_040 + n_sparse
    # the cap counts the sparse events of the 50 ms before the burst too (about 12)
    assert 2_000_040 - 50_000 <= s.events_dropped <= 2_000_040 - 50_000 + 20
    assert f"{s.events_dropped:,} events dropped: more than max_window_events=50,000 in one frame window" in str(s)
    assert s.as_dict()["events_dropped"] == s.events_dropped
    assert rec.buffer_capacity <= 4 * 50_000  # not 2,000,040
    assert len(decisions) >= 5 and all(d.events <= 4 * 50_000 for d in decisions)


def test_a_burst_alone_at_the_start_streams_in_bounded_memory(tmp_path: Path) -> None:
    """The report's shape: the burst is the whole recording (shorter than a clip: no decision, and a note)."""
    p = evt3(tmp_path / "burst_only.raw", burst_words(1_200_000))
    rec = recogniser()
    for pk in iter_packets(open_recording(p, chunk_events=1 << 16).chunks(), max_packet_events=100_000):
        rec.feed(pk)
        assert rec.buffered_events <= 100_000 + (1 << 16)
    rec.finish()
    s = rec.summary()
    assert s.events == 1_200_000 and s.decisions == 0 and s.events_dropped == 0
    assert rec.buffer_capacity <= 1 << 18


def test_every_frame_window_holds_at_most_the_cap() -> None:
    """Three dense stretches, each 3x the cap inside one frame window: decisions come at the same times as
    without a cap, and no frame counts more than the cap."""
    cap = 1000
    rng = np.random.default_rng(0)
    t = np.sort(np.concatenate([rng.integers(0, 1_500_000, 3000),
                                *(c + rng.integers(0, 30_000, 3 * cap) for c in (260_000, 660_000, 960_000))]))
    ev = make_events(rng.integers(0, 64, t.shape[0]), rng.integers(0, 32, t.shape[0]), t, rng.integers(0, 2, t.shape[0]))
    capped, free = recogniser(max_window_events=cap), recogniser(max_window_events=None)
    da = [d for pk in iter_packets([ev]) for d in capped.feed(pk)] + capped.finish()
    db = [d for pk in iter_packets([ev]) for d in free.feed(pk)] + free.finish()
    assert [d.t_us for d in da] == [d.t_us for d in db] and len(da) >= 10
    assert capped.summary().events_dropped > 0 and free.summary().events_dropped == 0
    assert max(d.events for d in db) > 3 * cap > max(d.events for d in da) - 3 * 200


def test_the_cap_kernel_against_a_brute_force_count() -> None:
    from eventtransact.streaming.checks import cap_window

    rng = np.random.default_rng(1)
    for _ in range(20):
        old = np.sort(rng.integers(0, 1000, rng.integers(0, 30)))
        new = np.sort(rng.integers(int(old[-1]) if old.size else 0, 3000, 400))
        span, cap = float(rng.integers(1, 200)), int(rng.integers(1, 40))
        keep = cap_window(old, new, span, cap)
        kept = new[keep]
        both = np.concatenate([old, kept])
        for t in kept:  # the kept events within span before each kept one (itself included) never exceed cap
            assert np.count_nonzero((both >= t - span) & (both <= t)) <= cap
        for t in new[~keep]:  # and each dropped one had cap kept events within span before it
            assert np.count_nonzero((both >= t - span) & (both <= t)) >= cap


@pytest.mark.parametrize("value", [0, -1, True, 2.5, "10"])
def test_max_window_events_is_checked(value) -> None:
    with pytest.raises(ValueError, match="max_window_events must be a positive number of events or None"):
        recogniser(max_window_events=value)


def test_iter_packets_passes_a_burst_on_in_bounded_packets() -> None:
    """30 chunks of 100,000 events at one time: before, each chunk was concatenated onto all the earlier
    ones (quadratic copying, 3 M events held); now packets of at most max_packet_events."""
    chunk = make_events(np.arange(100_000) % 64, np.arange(100_000) % 32, np.full(100_000, 5000), np.arange(100_000) % 2)
    start = time.perf_counter()
    sizes, ends = [], []
    for pk in iter_packets((chunk for _ in range(30)), max_packet_events=250_000):
        sizes.append(pk.events.shape[0])
        ends.append(pk.t_end_us)
    assert time.perf_counter() - start < 10
    assert sum(sizes) == 3_000_000 and max(sizes) <= 350_000
    assert ends[-1] in (None, 5001) and all(e is None for e in ends[:-1])


def test_evt3_burst_chunks_stay_within_chunk_events(tmp_path: Path) -> None:
    p = evt3(tmp_path / "burst.raw", burst_words(600_000))
    sizes = [c.shape[0] for c in iter_chunks(p, chunk_events=10_000)]
    assert sum(sizes) == 600_000 and max(sizes) <= 10_000


_CHILD = r"""
import json, os, resource, sys
from eventtransact.events.io import iter_chunks, read_events
from eventtransact.events import EventFormatError
from eventtransact.commands.errors import run_command
def size():
    return int(next(x for x in open("/proc/self/status") if x.startswith("VmSize:")).split()[1]) * 1024
limit = size() + int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
out = {}
try:
    read_events(sys.argv[1])
    out["read"] = ["ok"]
except BaseException as e:
    out["read"] = [type(e).__name__, str(e), isinstance(e, MemoryError), isinstance(e, EventFormatError)]
from eventtransact.commands.describe import main as describe
import io, contextlib
err = io.StringIO()
with contextlib.redirect_stderr(err):
    out["describe"] = [run_command(describe, [sys.argv[1]], "eventtransact describe"), err.getvalue()]
print(json.dumps(out))
"""


def test_running_out_of_memory_is_reported_as_a_resource_limit(tmp_path: Path) -> None:
    """Under an address-space limit 120 MB above the interpreter's, reading 6 M events fails for lack of
    memory: reported as that (EventResourceError, a MemoryError), not as a fault of the file."""
    p = evt3(tmp_path / "dense.raw", burst_words(6_000_000))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _CHILD, str(p), str(120 << 20)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-800:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    kind, message, is_memory, is_format = out["read"]
    assert kind == "EventResourceError" and is_memory and not is_format, out["read"]
    assert message.startswith(f"{p}: ran out of memory while reading it as Prophesee EVT 3.0")
    assert "a memory limit of this process or machine, not a fault found in the file" in message
    code, err = out["describe"]
    assert code == 1 and "eventtransact describe: error: " in err and "ran out of memory" in err
    assert "unexpected" not in err and "cannot read it" not in err


def test_eventresourceerror_is_a_memory_error() -> None:
    assert issubclass(EventResourceError, MemoryError) and not issubclass(EventResourceError, ValueError)


_STREAM_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[2])
from test_recordings_streaming import recogniser
from eventtransact.streaming import iter_packets, open_recording
def hwm():
    return int(next(x for x in open("/proc/self/status") if x.startswith("VmHWM:")).split()[1]) * 1024
base = hwm()
rec = recogniser()
t0 = time.perf_counter()
for pk in iter_packets(open_recording(sys.argv[1]).chunks()):
    rec.feed(pk)
rec.finish()
s = rec.summary()
print(json.dumps({"events": s.events, "dropped": s.events_dropped, "peak": hwm(), "base": base,
                  "seconds": time.perf_counter() - t0, "line": str(s)}))
"""


@pytest.mark.slow
def test_1e8_events_at_one_timestamp_stream_in_bounded_memory(tmp_path: Path) -> None:
    """The case of the report, through the default bounds: 1e8 events at one time (a 20 MB EVT 3.0 file), here
    inside a frame window the clips need (alone at the start of a recording, they fall before the first clip's
    first window and are let go as they come, dropping none)."""
    p = evt3(tmp_path / "1e8.raw", burst_words(100_000_020, sparse_ms=1200, burst_high=140))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _STREAM_CHILD, str(p), str(Path(__file__).parent)], capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-800:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["events"] > 100_000_020 and 0 <= out["dropped"] - (100_000_020 - (1 << 24)) <= 20, out
    assert out["peak"] - out["base"] < 1500 << 20, out  # was 6.75 GB
    assert "events dropped: more than max_window_events=16,777,216" in out["line"]


def test_the_recogniser_reports_running_out_of_memory_as_such(monkeypatch: pytest.MonkeyPatch) -> None:
    rec = recogniser(max_window_events=1000)

    def no_memory(_events):
        raise MemoryError

    monkeypatch.setattr(rec, "_append", no_memory)
    ev = make_events(np.arange(500) % 64, np.arange(500) % 32, np.arange(500) * 10, np.arange(500) % 2)
    with pytest.raises(EventResourceError, match=r"the streaming recogniser ran out of memory with 0 events buffered "
                                                 r"and a packet of 500 \(max_window_events=1000\): a memory limit"):
        rec.feed(ev)
