"""Hostile recordings: sizes that would abort or exhaust memory, timestamps that step back, sensors that
would allocate gigabytes, unwritten HDF5 data. Every case is read through both paths (``read_events`` and
the chunked ``iter_chunks`` the streaming source uses) and must end in an EventFormatError naming the file."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from eventtransact.events import EventFormatError
from eventtransact.events.io import iter_chunks, read_events
from eventtransact.streaming import open_recording

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"real event recordings not found at {DATA}")
LIMIT = 1 << 30  # address space of the child processes below


def both_paths_refuse(path: Path, match: str, **kwargs) -> None:
    with pytest.raises(EventFormatError, match=match) as e:
        read_events(path, **kwargs)
    assert str(path) in str(e.value)
    with pytest.raises(EventFormatError, match=match) as e:
        for _ in iter_chunks(path, chunk_events=1000):
            pass
    assert str(path) in str(e.value)


def run_limited(path: Path, memory: int = LIMIT, timeout: float = 60) -> subprocess.CompletedProcess:
    """Read ``path`` through both paths in a child under ``RLIMIT_AS = memory``; it prints one outcome each."""
    code = textwrap.dedent(
        f"""
        import resource
        def _hwm():
            line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
            return int(line.split()[1]) * 1024
        resource.setrlimit(resource.RLIMIT_AS, ({memory}, {memory}))
        from eventtransact.events import EventFormatError
        from eventtransact.events.io import iter_chunks, read_events
        for mode in ("read", "chunks"):
            try:
                if mode == "read":
                    read_events({str(path)!r})
                else:
                    for _ in iter_chunks({str(path)!r}, chunk_events=4096):
                        pass
                print(mode, "ok")
            except EventFormatError as e:
                print(mode, "EventFormatError", e)
            except BaseException as e:
                print(mode, "other", type(e).__name__, e)
        print("peak", _hwm() // 1024)
        """
    )
    env = dict(os.environ, RUST_BACKTRACE="0", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env)


def assert_refused_in_child(path: Path, match: str, peak_kb: int = 600_000) -> None:
    r = run_limited(path)
    assert r.returncode == 0, f"the child died (rc={r.returncode}): {r.stderr[-800:]}"
    lines = r.stdout.splitlines()
    for mode in ("read", "chunks"):
        line = next(x for x in lines if x.startswith(mode + " "))
        assert line.startswith(f"{mode} EventFormatError") and match in line and str(path) in line, line
    assert int(lines[-1].split()[1]) < peak_kb, lines[-1]


# ---------------------------------------------------------------------------------------------------------
# AEDAT 4.0: a packet that declares ~4 GiB


@needs_data
def test_aedat4_packet_declaring_4_gib_is_refused_before_the_decoder(tmp_path: Path) -> None:
    """The Rust decoder allocates a packet's declared size first and aborts the interpreter (SIGABRT) when
    that fails; the framing is now checked against the bytes left."""
    data = bytearray((DATA / "davis346_aedat4/davis.aedat4").read_bytes())
    (header_size,) = struct.unpack_from("<I", data, 14)
    first_packet = 18 + header_size
    second = first_packet + 8 + struct.unpack_from("<I", data, first_packet + 4)[0]
    struct.pack_into("<I", data, second + 4, 0xFFFFFF00)  # the events packet now declares 4 GiB - 256
    p = tmp_path / "huge_packet.aedat4"
    p.write_bytes(bytes(data))
    assert_refused_in_child(p, "declares 4,294,967,040 bytes, only")


@needs_data
def test_aedat4_deletion_shifting_the_framing_is_refused(tmp_path: Path) -> None:
    data = bytearray((DATA / "davis346_aedat4/davis.aedat4").read_bytes())
    (header_size,) = struct.unpack_from("<I", data, 14)
    del data[18 + header_size + 3 : 18 + header_size + 6]  # three bytes out of the first packet header
    p = tmp_path / "shifted.aedat4"
    p.write_bytes(bytes(data))
    assert_refused_in_child(p, "AEDAT 4.0 packet")


# ---------------------------------------------------------------------------------------------------------
# DAT, EVT 3.0, EVT 2.0: a backward step is a wrap only from near the top of the range to near zero


def _dat(path: Path, ts: list[int]) -> Path:
    body = b"".join(struct.pack("<II", t, (i % 30) | ((i % 20) << 14) | ((i % 2) << 28)) for i, t in enumerate(ts))
    path.write_bytes(b"% Data file containing CD events.\n% Width 304\n% Height 240\n\x00\x08" + body)
    return path


def test_dat_backward_step_is_an_error_not_a_wrap(tmp_path: Path) -> None:
    p = _dat(tmp_path / "back.dat", [0, 50_000, 99_937, 12])  # 0.1 s, then back to 12 us
    both_paths_refuse(p, r"record 3 \(byte \d+\) steps back from 99937 to 12, which is not a wrap")


def test_dat_genuine_wrap_is_kept(tmp_path: Path) -> None:
    top = (1 << 32) - 100
    p = _dat(tmp_path / "wrap.dat", [top - 10, top, 20, 30])
    s = read_events(p)
    assert s.events["t"].tolist() == [top - 10, top, (1 << 32) + 20, (1 << 32) + 30]
    assert np.concatenate(list(iter_chunks(p, chunk_events=1)))["t"].tolist() == s.events["t"].tolist()


def _evt3(path: Path, words: list[int]) -> Path:
    path.write_bytes(b"% evt 3.0\n% geometry 64x32\n" + np.array(words, dtype="<u2").tobytes())
    return path


def test_evt3_backward_time_high_is_an_error_not_a_wrap(tmp_path: Path) -> None:
    # TIME_HIGH 0x018 (98 ms) then 0x000: read before as a 2**24 us wrap (16.8 s later)
    words = [0x8000 | 0x018, 0x6000, 0x0007, 0x2005, 0x8000 | 0x000, 0x6001, 0x2006]
    both_paths_refuse(_evt3(tmp_path / "back.raw", words), r"TIME_HIGH at word 4 .*steps back from 24 to 0")


def test_evt3_genuine_wrap_is_kept(tmp_path: Path) -> None:
    words = [0x8000 | 0xFFE, 0x6000, 0x0007, 0x2005, 0x8000 | 0xFFF, 0x8000 | 0x000, 0x6001, 0x2006]
    p = _evt3(tmp_path / "wrap.raw", words)
    assert read_events(p).events["t"].tolist() == [0xFFE << 12, 1 << 24 | 1]
    assert np.concatenate(list(iter_chunks(p, chunk_events=2)))["t"].tolist() == [0xFFE << 12, 1 << 24 | 1]


def test_evt2_backward_time_high_is_an_error_not_a_wrap(tmp_path: Path) -> None:
    def cd(x: int, y: int, t_low: int, p: int) -> int:
        return (p << 28) | (t_low << 22) | (x << 11) | y

    p = tmp_path / "back.raw"
    words = [0x8000_0000 | 5000, cd(3, 4, 1, 1), 0x8000_0000 | 7, cd(3, 4, 2, 0)]
    p.write_bytes(b"% evt 2.0\n% geometry 640x480\n" + np.array(words, dtype="<u4").tobytes())
    both_paths_refuse(p, r"TIME_HIGH at word 2 .*steps back from 5000 to 7")


# ---------------------------------------------------------------------------------------------------------
# HDF5: unwritten datasets, declared sizes, zeros, streaming memory


def test_hdf5_declared_but_unwritten_datasets(tmp_path: Path) -> None:
    """A 2 KB file declaring 100,000,000 events that were never written (read before as zeros: 2.7 GB)."""
    p = tmp_path / "unwritten.h5"
    with h5py.File(p, "w") as h:
        for k, dt in zip("xytp", ("<i2", "<i2", "<i8", "u1"), strict=True):
            h.create_dataset(k, shape=(100_000_000,), dtype=dt)
    assert p.stat().st_size < 4096
    assert_refused_in_child(p, "declares 100,000,000 values but none were ever written", peak_kb=300_000)


def test_hdf5_declaring_far_more_than_its_size(tmp_path: Path) -> None:
    p = tmp_path / "zeros_gzip.h5"
    with h5py.File(p, "w") as h:
        for k in "xytp":
            h.create_dataset(k, data=np.zeros(2_000_000, dtype="<i8"), compression="gzip", chunks=(1 << 18,))
    assert p.stat().st_size < 400_000
    both_paths_refuse(p, r"declares 64,000,000 bytes of events, more than 256 times")


def test_hdf5_zero_events_are_refused_as_zero_bytes(tmp_path: Path) -> None:
    p = tmp_path / "zeros.h5"
    with h5py.File(p, "w") as h:
        for k in "xytp":
            h[k] = np.zeros(5000, dtype="<i8")
    both_paths_refuse(p, "all zero")


def test_hdf5_event_limit_is_configurable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "ten.h5"
    with h5py.File(p, "w") as h:
        for k, v in zip("xytp", (np.arange(10), np.arange(10), np.arange(10) + 1, np.arange(10) % 2), strict=True):
            h[k] = v
    assert len(read_events(p)) == 10
    monkeypatch.setenv("EVENTTRANSACT_MAX_EVENTS", "9")
    both_paths_refuse(p, "declares 10 events, more than the limit 9")


def test_hdf5_streams_in_bounded_memory(tmp_path: Path) -> None:
    import tracemalloc

    n = 2_000_000
    p = tmp_path / "big.h5"
    with h5py.File(p, "w") as h:
        g = h.create_group("events")
        g["x"], g["y"] = np.arange(n) % 128, np.arange(n) % 100
        g["t"], g["p"] = np.arange(n, dtype=np.int64) * 5, np.arange(n) % 2
    tracemalloc.start()
    try:
        count = sum(c.shape[0] for c in open_recording(p, chunk_events=1 << 16).chunks())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == n
    assert peak < 8_000_000, f"peak {peak / 1e6:.1f} MB streaming a {n * 15 / 1e6:.0f} MB recording"


# ---------------------------------------------------------------------------------------------------------
# sensor sizes


def test_sensor_size_from_a_header_is_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = _evt3(tmp_path / "huge.raw", [0x8000, 0x6000, 0x0007, 0x2005])
    p.write_bytes(p.read_bytes().replace(b"64x32", b"32768x32768"))
    both_paths_refuse(p, r"sensor size 32768x32768 \(header \(geometry\)\) exceeds the limit 4096x4096")
    with pytest.raises(EventFormatError, match="32768x32768"):
        open_recording(p)
    assert read_events(p, max_sensor_size=(32768, 32768)).sensor_size == (32768, 32768)
    monkeypatch.setenv("EVENTTRANSACT_MAX_SENSOR_SIZE", "32768x32768")
    assert open_recording(p).sensor_size == (32768, 32768)


def test_sensor_size_inferred_from_one_event_is_bounded(tmp_path: Path) -> None:
    p = tmp_path / "one.npy"
    ev = np.zeros(1, dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "u1")])
    ev["x"], ev["y"], ev["t"] = 32000, 5, 1
    np.save(p, ev)
    with pytest.raises(EventFormatError, match=r"sensor size 32001x6 \(inferred .*\) exceeds the limit") as e:
        read_events(p)
    assert str(p) in str(e.value)
    assert read_events(p, sensor_size=(32001, 6)).sensor_size == (32001, 6)


def test_hdf5_attribute_sensor_size_is_bounded(tmp_path: Path) -> None:
    p = tmp_path / "attrs.h5"
    with h5py.File(p, "w") as h:
        for k in "xytp":
            h[k] = np.arange(3) % 2 + (k == "t")
        h.attrs["sensor_size"] = (20_000, 20_000)
    both_paths_refuse(p, "sensor size 20000x20000")


# ---------------------------------------------------------------------------------------------------------
# .npy: what the chunked path used to raise raw, and timestamps out of range


@pytest.mark.parametrize("header", [
    b"{'descr': '<i8', 'fortran_order': False, 'shape': (10,",  # tokenize.TokenError
    b"{'descr': '<i8', 'fortran_order': False, 'shape': (10**400,), }",  # not a literal
    b"{'descr': [('x', '<i2')], 'fortran_order': False, 'shape': (99999999999999999999,), }",
    b"\xff\xfe{'descr': '<i8'}",  # UnicodeDecodeError
])
def test_corrupt_npy_headers(tmp_path: Path, header: bytes) -> None:
    p = tmp_path / "bad.npy"
    h = header + b" " * (-(len(header) + 11) % 64) + b"\n"
    p.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h + bytes(80))
    both_paths_refuse(p, "bad.npy")


def test_tonic_timestamp_1e300_is_out_of_range_not_negative(tmp_path: Path) -> None:
    p = tmp_path / "tonic.npy"
    np.save(p, np.array([[1, 2, 1, 0.5], [3, 4, 0, 1e300]], dtype=np.float64))
    both_paths_refuse(p, r"event 1 has an out-of-range timestamp t=1e\+300 ms")
