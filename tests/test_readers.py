"""Tests for ``eventtransact.events.io`` against the real recordings in ../shared/data.

Expected counts, sensor sizes and first/last timestamps were decoded once and hard-coded (the counts agree
with the SOURCES.md tables); samples of events are checked against independent decodes written here
(``struct`` / plain NumPy / a pure-Python EVT 3.0 state machine).

Fuzzing: the Rust (aedat) decoder runs in this process; expelliarmus (C) is only a reference here. Before these tests were written,
thousands of mutated files went through them in child processes: expelliarmus never crashed, and ``aedat``
aborted the interpreter only on a stream description that is not UTF-8, which the reader now rejects before
calling it. ``test_native_decoders_do_not_crash_in_a_child`` repeats a seeded batch in a child process, so
that a crash shows up as a failed test rather than a dead test run.
"""

from __future__ import annotations

import os
import random
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventtransact.events import EVENT_DTYPE, EventFormatError, EventStream
from eventtransact.events.io import READERS, detect_format, iter_chunks, read_events

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

pytestmark = pytest.mark.skipif(
    not DATA.is_dir(), reason=f"real event recordings not found at {DATA} (the shared data folder beside the checkout)"
)

# file -> (events, first t, last t); sensor 128x128
AEDAT2 = {
    "dvs128_human_actions/alex_walking_again.aedat": (19_182, 41_306_606, 48_193_156),
    "dvs128_human_actions/alex_walking_for_10secs.aedat": (125_028, 262_847_757, 270_891_631),
    "dvs128_human_actions/cam255_alex_standing_up.aedat": (290_292, 136_635_479, 161_721_146),
    "dvs128_human_actions/cam255_alex_standing_up2.aedat": (295_301, 184_148_526, 214_199_365),
    "dvs128_human_actions/cam255_neal_standing_up.aedat": (209_564, 314_384_738, 335_182_415),
    "dvs128_human_actions/cam255_right_clamp_test1.aedat": (110_228, 52_965_624, 70_984_609),
    "dvs128_human_actions/cam289_right_clamp_test1.aedat": (336_913, 14_240_887, 27_854_271),
    "dvs128_human_actions/cam300_fix_lense_alex_standing_up.aedat": (155_766, 63_137_881, 76_178_163),
    "dvs128_edvs_desk_scene/DVS128-2017-03-21-short.aedat": (130_114, 113_476_330, 119_657_829),
    "dvs128_edvs_desk_scene/DVS128-2017-03-21T16-00-20-0700-0.aedat": (370_039, 85_229_871, 108_732_906),
}
# file -> (events, first t, last t); sensor 34x34
NMNIST = {
    "nmnist_small/1.bs2": (4_681, 893, 305_924),
    "nmnist_small/10.bs2": (3_664, 208, 307_953),
    "nmnist_small/1000.bs2": (3_858, 596, 306_799),
}
# file -> (events, sensor, first t, last t, ON fraction from SOURCES.md or None)
AEDAT4 = {
    "dvxplorer_aedat4/test.aedat4": (111_954, (320, 240), 1_605_537_493_718_345, 1_605_537_494_308_262, 0.49),
    "dvxplorer_aedat4/data_sample.aedat4": (323_963, (320, 240), 1_605_116_853_975_736, 1_605_116_855_435_698, 0.52),
    "davis346_aedat4/davis.aedat4": (117_667, (346, 260), 1_633_953_690_975_950, 1_633_953_691_105_949, None),
}
EVT3_FILE = "prophesee_samples/evt3_test_pedestrians.raw"
EVT2_FILE = "prophesee_samples/evt2_test_sparklers.raw"
DAT_FILE = "prophesee_samples/NCARS_obj_004397_td.dat"
# file -> (format, events, sensor, first t, last t)
PROPHESEE = {
    # EVT3: 45.2 ms; expelliarmus (and the SOURCES.md table made with it) reports 5,930,770 as the last t.
    EVT3_FILE: ("evt3", 5_000, (1280, 720), 5_840_504, 5_885_714),
    EVT2_FILE: ("evt2", 521_252, (640, 480), 913_716_224, 913_812_095),
    # N-CARS crop: no size in the header, so inferred as (max x + 1, max y + 1)
    DAT_FILE: ("dat", 4_407, (54, 61), 0, 99_937),
}


# ---------------------------------------------------------------------------------------------------------
# independent decoders and helpers


def _hash_header_end(data: bytes, marker: bytes = b"#") -> int:
    pos = 0
    while data[pos : pos + 1] == marker:
        pos = data.index(b"\n", pos) + 1
    return pos


def _aedat2_record(data: bytes, start: int, i: int) -> tuple[int, int, int, int]:
    addr, t = struct.unpack_from(">II", data, start + 8 * i)
    return 127 - ((addr >> 1) & 0x7F), 127 - ((addr >> 8) & 0x7F), t, addr & 1


def _nmnist_record(data: bytes, i: int) -> tuple[int, int, int, int]:
    b = struct.unpack_from("5B", data, 5 * i)
    return b[0], b[1], ((b[2] & 0x7F) << 16) | (b[3] << 8) | b[4], b[2] >> 7


def _evt3_python(words: list[int]) -> list[tuple[int, int, int, int]]:
    """Plain EVT 3.0 state machine, one word at a time (t = (time_high << 12) | time_low)."""
    out, y, p, base, high, low, loops, seen_high = [], 0, 0, 0, 0, 0, 0, False
    for w in words:
        kind = w >> 12
        if kind == 0x8:
            new = w & 0xFFF
            if seen_high and new < high:
                loops += 1
            high, seen_high = new, True
        elif kind == 0x6:
            low = w & 0xFFF
        elif kind == 0x0:
            y = w & 0x7FF
        elif kind == 0x2:
            out.append((w & 0x7FF, y, (loops << 24) | (high << 12) | low, (w >> 11) & 1))
        elif kind == 0x3:
            base, p = w & 0x7FF, (w >> 11) & 1
        elif kind in (0x4, 0x5):
            n = 12 if kind == 0x4 else 8
            for i in range(n):
                if (w >> i) & 1:
                    out.append((base + i, y, (loops << 24) | (high << 12) | low, p))
            base += n
    return out


def _evt2_numpy(words: np.ndarray) -> np.ndarray:
    kind = words >> 28
    last_high = np.maximum.accumulate(np.where(kind == 0x8, np.arange(words.size), 0))
    high = (words[last_high] & 0x0FFFFFFF).astype(np.int64)
    cd = kind <= 1
    t = (high[cd] << 6) | ((words[cd] >> 22) & 0x3F)
    return np.stack([(words[cd] >> 11) & 0x7FF, words[cd] & 0x7FF, t, kind[cd]], axis=1).astype(np.int64)


def _columns(ev: np.ndarray) -> np.ndarray:
    return np.stack([ev["x"], ev["y"], ev["t"], ev["p"]], axis=1).astype(np.int64)


def _structured(x, y, t, p, dtype=None) -> np.ndarray:
    dtype = dtype or np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")])
    a = np.empty(len(x), dtype=dtype)
    a["x"], a["y"], a["t"], a["p"] = x, y, t, p
    return a


def _assert_valid(s: EventStream) -> None:
    e = s.events
    assert isinstance(s, EventStream) and e.dtype == EVENT_DTYPE and len(e) > 0
    assert ((e["x"] >= 0) & (e["x"] < s.width)).all() and ((e["y"] >= 0) & (e["y"] < s.height)).all()
    assert np.isin(e["p"], (0, 1)).all() and (e["t"] >= 0).all() and (np.diff(e["t"]) >= 0).all()


def _pol(x: int, y: int, p: int, valid: int = 1) -> int:
    return (x << 17) | (y << 2) | (p << 1) | valid


def _write_aedat3(path: Path, packets, source: str = "DVS128") -> Path:
    """packets: (event type, ts overflow, [(uint32 data, int32 ts), ...])."""
    out = [
        b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: " + source.encode() + b"\r\n",
        b"#Start-Time: 2017-01-01 00:00:00 (TZ+0000)\r\n#!END-HEADER\r\n",
    ]
    for etype, ovf, events in packets:
        n = len(events)
        out.append(struct.pack("<hhiiiiii", etype, 1, 8, 4, ovf, n, n, n))
        out.extend(struct.pack("<Ii", d, ts) for d, ts in events)
    path.write_bytes(b"".join(out))
    return path


def _raw_header(path: Path) -> bytes:
    data = path.read_bytes()
    return data[: _hash_header_end(data, b"%")]


# ---------------------------------------------------------------------------------------------------------
# real recordings


@pytest.mark.parametrize("name", sorted(AEDAT2))
def test_aedat2_real_files(name: str) -> None:
    path = DATA / name
    count, t0, t1 = AEDAT2[name]
    s = read_events(path)
    assert len(s) == count and s.sensor_size == (128, 128)
    assert s.meta["format"] == "aedat2" and s.meta["reader"] == "eventtransact"
    assert s.t_start == t0 and s.t_end == t1 + 1
    data = path.read_bytes()
    start = _hash_header_end(data)
    assert (len(data) - start) // 8 == count
    for i in (0, 1, 2, count - 3, count - 2, count - 1):
        assert tuple(int(v) for v in s.events[i][["x", "y", "t", "p"]]) == _aedat2_record(data, start, i)
    _assert_valid(s)


@pytest.mark.parametrize("name", sorted(NMNIST))
def test_nmnist_real_files(name: str) -> None:
    path = DATA / name
    count, t0, t1 = NMNIST[name]
    s = read_events(path)
    assert len(s) == count and s.sensor_size == (34, 34)
    assert s.meta["format"] == "nmnist" and s.meta["reader"] == "eventtransact"
    assert (s.t_start, s.t_end - 1) == (t0, t1)
    data = path.read_bytes()
    for i in (0, 1, 2, count - 2, count - 1):
        assert tuple(int(v) for v in s.events[i][["x", "y", "t", "p"]]) == _nmnist_record(data, i)


@pytest.mark.parametrize("name", sorted(AEDAT4))
def test_aedat4_real_files(name: str) -> None:
    count, size, t0, t1, on = AEDAT4[name]
    s = read_events(DATA / name)
    assert len(s) == count and s.sensor_size == size
    assert s.meta["format"] == "aedat4" and s.meta["reader"] == "aedat"
    assert (s.t_start, s.t_end - 1) == (t0, t1)
    if on is not None:
        assert round(float(s.events["p"].mean()), 2) == on
    _assert_valid(s)


def test_aedat4_matches_the_decoder_packets() -> None:
    import aedat

    name = "dvxplorer_aedat4/test.aedat4"
    decoder = aedat.Decoder(str(DATA / name))
    ref = np.concatenate([p["events"] for p in decoder if p["stream_id"] == 0 and "events" in p])
    got = read_events(DATA / name).events
    assert np.array_equal(got["x"], ref["x"]) and np.array_equal(got["y"], ref["y"])
    assert np.array_equal(got["t"], ref["t"].astype(np.int64)) and np.array_equal(got["p"], ref["on"])


@pytest.mark.parametrize("name", sorted(PROPHESEE))
def test_prophesee_real_files(name: str) -> None:
    fmt, count, size, t0, t1 = PROPHESEE[name]
    path = DATA / name
    assert detect_format(path) == fmt
    s = read_events(path)
    assert (len(s), s.sensor_size, s.t_start, s.t_end - 1) == (count, size, t0, t1)
    assert s.meta["format"] == fmt
    data = path.read_bytes()
    start = _hash_header_end(data, b"%")
    if fmt == "evt3":
        ref = np.array(_evt3_python(np.frombuffer(data, "<u2", offset=start).tolist()), dtype=np.int64)
        assert s.meta["reader"] == "eventtransact"
    elif fmt == "evt2":
        ref = _evt2_numpy(np.frombuffer(data, "<u4", offset=start))
        assert s.meta["reader"] == "eventtransact"
    else:
        assert data[start : start + 2] == b"\x00\x08"  # event type TD, 8-byte events
        rec = np.frombuffer(data, "<u4", offset=start + 2).reshape(-1, 2)
        ref = np.stack([rec[:, 1] & 0x3FFF, (rec[:, 1] >> 14) & 0x3FFF, rec[:, 0], rec[:, 1] >> 28], 1).astype(np.int64)
        assert s.meta["reader"] == "eventtransact" and s.meta["sensor_size_inferred"] is True
    assert np.array_equal(_columns(s.events), ref)


def test_dat_sensor_size_argument() -> None:
    s = read_events(DATA / DAT_FILE, sensor_size=(304, 240))
    assert s.sensor_size == (304, 240) and s.meta["sensor_size_source"] == "argument"
    assert s.meta["sensor_size_inferred"] is False


@pytest.mark.parametrize("name, encoding", [(EVT2_FILE, "evt2"), (DAT_FILE, "dat")])
def test_evt2_and_dat_equal_expelliarmus(name: str, encoding: str) -> None:
    """expelliarmus (C) is an independent decoder of EVT 2.0 and DAT: every field agrees."""
    from expelliarmus import Wizard

    ours = read_events(DATA / name).events
    theirs = Wizard(encoding=encoding).read(str(DATA / name))
    assert len(theirs) == len(ours)
    for k in ("x", "y", "t", "p"):
        assert np.array_equal(ours[k].astype(np.int64), theirs[k].astype(np.int64)), k


def test_evt3_differs_from_expelliarmus_only_by_its_time_low_wraps() -> None:
    """expelliarmus adds 4096 us at each TIME_LOW wrap; addresses and polarities agree."""
    from expelliarmus import Wizard

    ours = read_events(DATA / EVT3_FILE).events
    theirs = Wizard(encoding="evt3").read(str(DATA / EVT3_FILE))
    assert len(theirs) == len(ours)
    for k in ("x", "y", "p"):
        assert np.array_equal(ours[k], theirs[k].astype(ours[k].dtype))
    extra = theirs["t"].astype(np.int64) - ours["t"]
    assert (extra % 4096 == 0).all() and (np.diff(extra) >= 0).all()
    assert extra[0] == 0 and np.abs(np.diff(ours["t"])).max() < 200  # ours has no 4 ms holes


def test_detect_format_real_files() -> None:
    assert {detect_format(DATA / n) for n in AEDAT2} == {"aedat2"}
    assert {detect_format(DATA / n) for n in NMNIST} == {"nmnist"}
    assert {detect_format(DATA / n) for n in AEDAT4} == {"aedat4"}
    assert set(READERS) >= {"aedat2", "aedat3", "aedat4", "nmnist", "evt2", "evt3", "dat", "npy", "npz", "hdf5"}


# ---------------------------------------------------------------------------------------------------------
# truncated, corrupt and misnamed files


def _truncated(tmp_path: Path, name: str, keep: int, suffix: str | None = None) -> Path:
    src = DATA / name
    dst = tmp_path / ("cut" + (suffix or src.suffix))
    dst.write_bytes(src.read_bytes()[:keep])
    return dst


def test_truncated_aedat2_names_the_cut_record(tmp_path: Path) -> None:
    name = "dvs128_human_actions/alex_walking_again.aedat"
    start = _hash_header_end((DATA / name).read_bytes())
    p = _truncated(tmp_path, name, start + 8 * 1000 + 5)
    with pytest.raises(EventFormatError, match=rf"byte {start + 8000}\b.*cut after 5 byte") as e:
        read_events(p)
    assert str(p) in str(e.value)


def test_truncated_nmnist_names_the_cut_record(tmp_path: Path) -> None:
    p = _truncated(tmp_path, "nmnist_small/1.bs2", 5 * 100 + 3)
    with pytest.raises(EventFormatError, match=r"5-byte record: the last record, at byte 500, is cut after 3 byte") as e:
        read_events(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("name, word", [(EVT2_FILE, 4), (EVT3_FILE, 2), (DAT_FILE, 8)])
def test_truncated_prophesee_names_the_cut_record(tmp_path: Path, name: str, word: int) -> None:
    start = len(_raw_header(DATA / name)) + (2 if name == DAT_FILE else 0)
    p = _truncated(tmp_path, name, start + word * 300 + 1)
    with pytest.raises(EventFormatError, match=rf"byte {start + word * 300}\b") as e:
        read_events(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("name", ["davis346_aedat4/davis.aedat4", "dvxplorer_aedat4/test.aedat4"])
def test_truncated_aedat4(tmp_path: Path, name: str) -> None:
    p = _truncated(tmp_path, name, (DATA / name).stat().st_size // 2)
    with pytest.raises(EventFormatError, match=r"AEDAT 4.0 packet \d+ at byte \d+ .*declares .* bytes, only") as e:
        read_events(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("suffix", [".aedat", ".aedat4", ".bs2", ".bin", ".raw", ".dat", ".npy", ".npz", ".h5"])
def test_file_of_zeros(tmp_path: Path, suffix: str) -> None:
    p = tmp_path / ("zeros" + suffix)
    p.write_bytes(bytes(4000))
    with pytest.raises(EventFormatError) as e:
        read_events(p)
    assert str(p) in str(e.value)


def test_zeros_with_a_forced_format(tmp_path: Path) -> None:
    p = tmp_path / "zeros.bin"
    p.write_bytes(bytes(1000))
    for fmt in READERS:
        with pytest.raises(EventFormatError, match="zeros.bin"):
            read_events(p, format=fmt)


def test_random_bytes_with_every_suffix(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    for suffix in (".aedat", ".aedat4", ".bs2", ".raw", ".dat", ".npy", ".npz", ".h5", ".hdf5"):
        p = tmp_path / ("noise" + suffix)
        p.write_bytes(rng.integers(0, 256, 3001, dtype=np.uint8).tobytes())
        with pytest.raises(EventFormatError, match="noise"):
            read_events(p)


def test_wrong_suffix(tmp_path: Path) -> None:
    p = tmp_path / "digit.aedat4"
    p.write_bytes((DATA / "nmnist_small/1.bs2").read_bytes())
    with pytest.raises(EventFormatError, match=r"suffix '\.aedat4'.*first bytes") as e:
        read_events(p)
    assert str(p) in str(e.value)
    # the reader itself checks its magic too
    with pytest.raises(EventFormatError, match="not an AEDAT 4.0 file"):
        read_events(p, format="aedat4")
    q = tmp_path / "digit.xyz"
    q.write_bytes(p.read_bytes())
    with pytest.raises(EventFormatError, match=r"unknown event format \(suffix '\.xyz', first bytes") as e:
        detect_format(q)
    for fmt in ("aedat2", "aedat4", "nmnist", "evt3", "hdf5"):
        assert fmt in str(e.value)
    # a file with a known magic but a misleading suffix is read by its magic
    r = tmp_path / "actually_aedat2.bs2"
    r.write_bytes((DATA / "dvs128_human_actions/alex_walking_again.aedat").read_bytes())
    assert detect_format(r) == "aedat2" and len(read_events(r)) == 19_182


def test_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nope.aedat"
    with pytest.raises(FileNotFoundError, match="nope.aedat"):
        read_events(p)
    with pytest.raises(FileNotFoundError):
        detect_format(p)
    with pytest.raises(FileNotFoundError):
        READERS["npy"](p)


def test_unknown_format_name_and_bad_size_argument(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown event format 'nope'"):
        read_events(DATA / "nmnist_small/1.bs2", format="nope")
    with pytest.raises(ValueError, match="sensor_size"):
        read_events(DATA / "nmnist_small/1.bs2", sensor_size=(0, 34))


def test_other_aedat_versions_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "old.aedat"
    p.write_bytes(b"#!AER-DAT1.0\r\n" + bytes(16))
    with pytest.raises(EventFormatError, match="AEDAT version '1.0' is not supported"):
        read_events(p)


# ---------------------------------------------------------------------------------------------------------
# validation: range, order, sign, emptiness, sensor size


def test_out_of_range_coordinates(tmp_path: Path) -> None:
    p = tmp_path / "ev.npy"
    np.save(p, _structured([1, 200, 3], [0, 1, 2], [0, 1, 2], [0, 1, 0]))
    with pytest.raises(EventFormatError, match=r"event 1 has x=200, outside the sensor") as e:
        read_events(p, sensor_size=(128, 128))
    assert str(p) in str(e.value)
    s = read_events(p)  # no size stated: inferred
    assert s.sensor_size == (201, 3) and s.meta["sensor_size_inferred"] is True
    # tonic's DVSGesture layout fixes the sensor at 128x128
    q = tmp_path / "gesture.npy"
    np.save(q, np.array([[5, 6, 1, 0.5], [200, 7, 0, 1.0]], dtype=np.float32))
    with pytest.raises(EventFormatError, match="x=200"):
        read_events(q)


def test_polarity_and_non_integer_values(tmp_path: Path) -> None:
    p = tmp_path / "p.npy"
    np.save(p, _structured([1, 2], [0, 1], [0, 1], [1, 2]))
    with pytest.raises(EventFormatError, match="polarity p=2"):
        read_events(p)
    f = tmp_path / "f.npy"
    np.save(f, _structured([1.5, 2], [0, 1], [0, 1], [1, 0], dtype=np.dtype([(k, "<f8") for k in "xytp"])))
    with pytest.raises(EventFormatError, match="non-integer x=1.5"):
        read_events(f)


def test_unsorted_timestamps(tmp_path: Path) -> None:
    p = tmp_path / "unsorted.npy"
    np.save(p, _structured([1, 2, 3, 4], [0, 0, 0, 0], [10, 30, 20, 40], [0, 1, 0, 1]))
    with pytest.raises(EventFormatError, match=r"not sorted: event 2 has t=20 us after t=30 us.*sort=True"):
        read_events(p)
    s = read_events(p, sort=True)
    assert s.events["t"].tolist() == [10, 20, 30, 40] and s.events["x"].tolist() == [1, 3, 2, 4]


def test_negative_timestamps(tmp_path: Path) -> None:
    p = tmp_path / "negative.npy"
    np.save(p, _structured([1, 2], [0, 0], [-5, 3], [0, 1]))
    with pytest.raises(EventFormatError, match="negative timestamp t=-5"):
        read_events(p)


def test_empty_recordings(tmp_path: Path) -> None:
    src = (DATA / "dvs128_human_actions/alex_walking_again.aedat").read_bytes()
    p = tmp_path / "empty.aedat"
    p.write_bytes(src[: _hash_header_end(src)])
    with pytest.raises(EventFormatError, match="holds no events") as e:
        read_events(p)
    assert str(p) in str(e.value)
    s = read_events(p, allow_empty=True)
    assert len(s) == 0 and s.sensor_size == (128, 128) and s.events.dtype == EVENT_DTYPE
    raw = tmp_path / "empty.raw"
    raw.write_bytes(_raw_header(DATA / EVT3_FILE))
    assert len(read_events(raw, allow_empty=True)) == 0
    raw2 = tmp_path / "empty2.raw"
    raw2.write_bytes(_raw_header(DATA / EVT2_FILE))
    assert read_events(raw2, allow_empty=True).sensor_size == (640, 480)
    npy = tmp_path / "empty.npy"
    np.save(npy, _structured([], [], [], []))
    with pytest.raises(EventFormatError, match="no events and states no sensor size"):
        read_events(npy, allow_empty=True)
    assert read_events(npy, allow_empty=True, sensor_size=(4, 4)).sensor_size == (4, 4)


def test_sensor_size_override() -> None:
    path = DATA / "dvs128_human_actions/alex_walking_again.aedat"
    with pytest.raises(EventFormatError, match="outside the sensor"):
        read_events(path, sensor_size=(64, 64))
    s = read_events(path, sensor_size=(200, 150))
    assert s.sensor_size == (200, 150) and s.meta["file_sensor_size"] == (128, 128)


# ---------------------------------------------------------------------------------------------------------
# format details


def test_aedat2_external_events_and_foreign_addresses(tmp_path: Path) -> None:
    header = b"#!AER-DAT2.0\r\n# AEChip: ch.unizh.ini.jaer.chip.retina.DVS128\r\n"
    records = [(0x0000 | (3 << 1) | (5 << 8) | 1, 10), (0x8000, 11), ((127 << 1) | (0 << 8), 12)]
    p = tmp_path / "ext.aedat"
    p.write_bytes(header + b"".join(struct.pack(">II", a, t) for a, t in records))
    s = read_events(p)
    assert _columns(s.events).tolist() == [[124, 122, 10, 1], [0, 127, 12, 0]]
    assert s.meta["external_events_dropped"] == 1
    q = tmp_path / "wide.aedat"
    q.write_bytes(header + struct.pack(">II", 0x12345, 1))
    with pytest.raises(EventFormatError, match=rf"record 0 \(byte {len(header)}\) has address 0x00012345"):
        read_events(q)
    davis = tmp_path / "davis.aedat"
    davis.write_bytes(b"#!AER-DAT2.0\r\n# AEChip: eu.seebetter.ini.chips.davis.DAVIS240C\r\n" + bytes(8))
    with pytest.raises(EventFormatError, match="only DVS128"):
        read_events(davis)


def test_aedat3_polarity_packets(tmp_path: Path) -> None:
    p = _write_aedat3(
        tmp_path / "gesture.aedat",
        [
            (1, 0, [(_pol(3, 4, 1), 100), (_pol(127, 0, 0), 200), (_pol(5, 5, 1, valid=0), 250)]),
            (0, 0, [(0xFFFFFFFF, 260), (0x12345678, 270)]),  # special events: skipped
            (1, 1, [(_pol(10, 127, 1), 5)]),
        ],
    )
    assert detect_format(p) == "aedat3"
    s = read_events(p)
    assert s.sensor_size == (128, 128) and s.meta["format"] == "aedat3" and s.meta["packets"] == 3
    assert _columns(s.events).tolist() == [[3, 4, 100, 1], [127, 0, 200, 0], [10, 127, (1 << 31) | 5, 1]]
    unknown = _write_aedat3(tmp_path / "other.aedat", [(1, 0, [(_pol(300, 2, 0), 1)])], source="Mystery")
    u = read_events(unknown)
    assert u.sensor_size == (301, 3) and u.meta["sensor_size_inferred"] is True


def test_aedat3_faults(tmp_path: Path) -> None:
    p = _write_aedat3(tmp_path / "g.aedat", [(1, 0, [(_pol(1, 1, 1), i) for i in range(10)])])
    data = p.read_bytes()
    body = data.index(b"#!END-HEADER\r\n") + len(b"#!END-HEADER\r\n")
    cut = tmp_path / "cut.aedat"
    cut.write_bytes(data[: body + 28 + 8 * 5 + 3])
    with pytest.raises(EventFormatError, match=rf"packet at byte {body} promises 80 bytes"):
        read_events(cut)
    cut.write_bytes(data[: body + 20])
    with pytest.raises(EventFormatError, match=rf"packet header at byte {body} is cut"):
        read_events(cut)
    bad = bytearray(data)
    bad[body + 4 : body + 8] = struct.pack("<i", 16)  # eventSize 16 for polarity events ...
    bad[body + 20 : body + 24] = struct.pack("<i", 5)  # ... and eventNumber 5: still 80 bytes
    cut.write_bytes(bytes(bad))
    with pytest.raises(EventFormatError, match="eventSize=16"):
        read_events(cut)
    noend = tmp_path / "noend.aedat"
    noend.write_bytes(b"#!AER-DAT3.1\r\n#Format: RAW\r\n" + bytes(28))
    with pytest.raises(EventFormatError, match="END-HEADER"):
        read_events(noend)


def test_nmnist_overflow_markers(tmp_path: Path) -> None:
    recs = [(1, 2, 0x80, 0, 10), (0, 240, 0, 0, 0), (3, 4, 0x00, 0, 5)]  # second record: overflow marker
    p = tmp_path / "atis.bin"
    p.write_bytes(b"".join(bytes(r) for r in recs))
    s = read_events(p)
    assert _columns(s.events).tolist() == [[1, 2, 10, 1], [3, 4, 8192 + 5, 0]]
    assert s.meta["overflow_markers"] == 1


def _evt3_file(tmp_path: Path, words: list[int], name: str = "v.raw") -> Path:
    p = tmp_path / name
    p.write_bytes(b"% evt 3.0\n% geometry 64x32\n" + np.array(words, dtype="<u2").tobytes())
    return p


def test_evt3_vectors_wraps_and_triggers(tmp_path: Path) -> None:
    words = [
        0x2000 | 9,  # ADDR_X before any time base: dropped
        0x8000 | 0xFFF, 0x6000 | 0x010, 0x0000 | 7,  # TIME_HIGH, TIME_LOW, ADDR_Y=7
        0x2000 | (1 << 11) | 5,  # single ON event at x=5
        0x3000 | (0 << 11) | 20,  # VECT_BASE_X=20, OFF
        0x4000 | 0b100000000101,  # VECT_12: x=20, 22, 31
        0xA000 | 0x123,  # EXT_TRIGGER: skipped
        0x5000 | 0b10000001,  # VECT_8 at base 32: x=32, 39
        0x8000 | 0x001, 0x6000 | 0x002, 0x0000 | 3,  # TIME_HIGH wrapped past 0xFFF -> +2**24
        0xE000, 0xF000 | 0x555, 0x7000 | 0x5,  # OTHERS, CONTINUED_12, CONTINUED_4: skipped
        0x2000 | 63,
    ]
    s = read_events(_evt3_file(tmp_path, words))
    t0 = (0xFFF << 12) | 0x010
    t1 = (1 << 24) | (0x001 << 12) | 0x002
    expected = [[5, 7, t0, 1], [20, 7, t0, 0], [22, 7, t0, 0], [31, 7, t0, 0], [32, 7, t0, 0], [39, 7, t0, 0],
                [63, 3, t1, 0]]
    assert _columns(s.events).tolist() == expected
    assert [list(e) for e in _evt3_python(words)][1:] == expected  # the plain decoder agrees (it keeps event 0)
    assert s.sensor_size == (64, 32) and s.meta["sensor_size_source"] == "header (geometry)"
    assert s.meta["events_before_time_base_dropped"] == 1
    with pytest.raises(EventFormatError, match=r"word 1 \(byte \d+\) has event type 0x9"):
        read_events(_evt3_file(tmp_path, [0x8000, 0x9000], "bad.raw"))


@pytest.mark.parametrize("chunk", [1, 2, 5, 7, 97, 1000])
def test_evt3_decodes_the_same_in_chunks(tmp_path: Path, chunk: int) -> None:
    words = [0x8FFF, 0x6010, 0x0007, 0x3814, 0x4FFF, 0x50FF, 0x2005, 0x8001, 0x6002, 0x4003, 0x3005, 0x5001]
    files = [_evt3_file(tmp_path, words * 3)] + ([DATA / EVT3_FILE] if chunk > 50 else [])
    whole = [read_events(f).events for f in files]
    for f, ref in zip(files, whole, strict=True):
        assert np.array_equal(np.concatenate(list(iter_chunks(f, chunk_events=chunk))), ref)


def test_evt3_real_file_with_triggers_inserted(tmp_path: Path) -> None:
    data = (DATA / EVT3_FILE).read_bytes()
    header = _raw_header(DATA / EVT3_FILE)
    words = np.frombuffer(data[len(header) :], "<u2")
    p = tmp_path / "trig.raw"
    p.write_bytes(header + np.insert(words, [10, 500, 9000], 0xA021).astype("<u2").tobytes())
    assert np.array_equal(read_events(p).events, read_events(DATA / EVT3_FILE).events)


def test_raw_header_variants(tmp_path: Path) -> None:
    body = np.array([0x8000, 0x6001, 0x0002, 0x2003], dtype="<u2").tobytes()
    p = tmp_path / "fmt.raw"
    p.write_bytes(b"% camera_integrator_name Prophesee\n% format EVT3;height=720;width=1280\n% end\n" + body)
    s = read_events(p)
    assert s.meta["format"] == "evt3" and s.sensor_size == (1280, 720)
    q = tmp_path / "noversion.raw"
    q.write_bytes(b"% Date 2020-01-01\n" + body)
    with pytest.raises(EventFormatError, match="states no EVT version"):
        read_events(q)
    assert read_events(q, format="evt3").sensor_size == (4, 3)  # inferred
    r = tmp_path / "evt21.raw"
    r.write_bytes(b"% evt 2.1\n" + bytes(8))
    with pytest.raises(EventFormatError, match="not supported"):
        read_events(r)
    # a forced format that contradicts the header
    with pytest.raises(EventFormatError, match="encoding is 'evt3', not 'evt2'"):
        read_events(DATA / EVT3_FILE, format="evt2")


def test_evt2_and_dat_under_other_names(tmp_path: Path) -> None:
    p = tmp_path / "sparklers.bin"
    p.write_bytes((DATA / EVT2_FILE).read_bytes()[:20_166])
    s = read_events(p, format="evt2")
    assert s.meta["reader"] == "eventtransact" and len(s) > 0
    q = tmp_path / "cars.bin"
    q.write_bytes((DATA / DAT_FILE).read_bytes())
    assert detect_format(q) == "dat" and len(read_events(q)) == 4_407


def test_dat_event_size_checked(tmp_path: Path) -> None:
    data = bytearray((DATA / DAT_FILE).read_bytes())
    start = len(_raw_header(DATA / DAT_FILE))
    data[start + 1] = 16
    p = tmp_path / "wide.dat"
    p.write_bytes(bytes(data))
    with pytest.raises(EventFormatError, match="16-byte events"):
        read_events(p)


def test_aedat4_description_not_utf8_is_refused_before_decoding(tmp_path: Path) -> None:
    data = bytearray((DATA / "davis346_aedat4/davis.aedat4").read_bytes())
    pos = data.index(b'<attr key="compression"') + 1
    data[pos] = 0xC3  # a lone UTF-8 lead byte: `aedat` aborts the interpreter on it
    p = tmp_path / "bad.aedat4"
    p.write_bytes(bytes(data))
    with pytest.raises(EventFormatError, match=rf"not valid UTF-8 \(byte {pos}\)"):
        read_events(p)


def test_aedat4_panics_become_format_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import aedat

    panic = type("PanicException", (BaseException,), {})

    def boom(path):
        raise panic("called `Option::unwrap()` on a `None` value")

    monkeypatch.setattr(aedat, "Decoder", boom)
    with pytest.raises(EventFormatError, match="cannot read this file at all.*PanicException") as e:
        read_events(DATA / "davis346_aedat4/davis.aedat4")
    assert isinstance(e.value.__cause__, panic)


def test_npy_tonic_dvsgesture_layout(tmp_path: Path) -> None:
    ms = np.array([[0, 0, 1, 0.001], [127, 5, 0, 1234.567], [3, 127, 1, 6000.25]], dtype=np.float32)
    p = tmp_path / "gesture.npy"
    np.save(p, ms)
    s = read_events(p)
    assert s.sensor_size == (128, 128) and s.meta["layout"].startswith("tonic DVSGesture")
    tonic_t = ms.copy()
    tonic_t[:, 3] *= 1000  # what tonic.datasets.DVSGesture.__getitem__ does, then a cast to int64
    assert s.events["t"].tolist() == tonic_t[:, 3].astype(np.int64).tolist()
    assert _columns(s.events)[:, [0, 1, 3]].tolist() == [[0, 0, 1], [127, 5, 0], [3, 127, 1]]
    ints = tmp_path / "gesture_int.npy"
    np.save(ints, np.array([[1, 2, 1, 7]], dtype=np.int32))
    assert read_events(ints).events["t"].tolist() == [7000]


def test_npy_faults(tmp_path: Path) -> None:
    p = tmp_path / "obj.npy"
    np.save(p, np.array([1, "a"], dtype=object), allow_pickle=True)
    with pytest.raises(EventFormatError, match="pickles"):
        read_events(p)
    q = tmp_path / "flat.npy"
    np.save(q, np.arange(10))
    with pytest.raises(EventFormatError, match=r"shape \(10,\)"):
        read_events(q)
    good = tmp_path / "good.npy"
    np.save(good, _structured(range(100), range(100), range(100), [0, 1] * 50))
    data = good.read_bytes()
    cut = tmp_path / "cut.npy"
    cut.write_bytes(data[:-7])
    with pytest.raises(EventFormatError, match="data cut"):
        read_events(cut)
    cut.write_bytes(data + b"junk")
    with pytest.raises(EventFormatError, match="extra bytes"):
        read_events(cut)
    missing = tmp_path / "missing.npy"
    np.save(missing, np.zeros(3, dtype=[("x", "i2"), ("y", "i2"), ("t", "i8")]))
    with pytest.raises(EventFormatError, match=r"lack field\(s\) \['p'\]"):
        read_events(missing)


def test_npz_layouts(tmp_path: Path) -> None:
    ev = _structured([1, 2], [3, 4], [5, 6], [0, 1])
    a = tmp_path / "a.npz"
    np.savez(a, events=ev)
    s = read_events(a)
    assert _columns(s.events).tolist() == [[1, 3, 5, 0], [2, 4, 6, 1]] and s.meta["sensor_size_inferred"] is True
    b = tmp_path / "b.npz"
    np.savez_compressed(b, x=ev["x"], y=ev["y"], t=ev["t"], p=ev["p"], sensor_size=np.array([10, 20]))
    s = read_events(b)
    assert s.sensor_size == (10, 20) and s.meta["sensor_size_source"] == "file (npz keys)"
    c = tmp_path / "c.npz"
    np.savez(c, x=ev["x"], y=ev["y"][:1], t=ev["t"], p=ev["p"])
    with pytest.raises(EventFormatError, match="field 'y' has 1 values"):
        read_events(c)
    d = tmp_path / "d.npz"
    np.savez(d, foo=np.arange(3))
    with pytest.raises(EventFormatError, match="neither 'events'"):
        read_events(d)
    e = tmp_path / "e.npz"
    e.write_bytes(a.read_bytes()[:-30])
    with pytest.raises(EventFormatError, match="e.npz"):
        read_events(e)


def test_hdf5_layouts(tmp_path: Path) -> None:
    x, y, t, p = np.array([1, 2, 3]), np.array([4, 5, 6]), np.array([10, 20, 30]), np.array([1, 0, 1])
    root = tmp_path / "root.h5"
    with h5py.File(root, "w") as h:
        for k, v in zip("xytp", (x, y, t, p), strict=True):
            h[k] = v
        h.attrs["width"], h.attrs["height"] = 346, 260
    s = read_events(root)
    assert s.sensor_size == (346, 260) and _columns(s.events).tolist() == [[1, 4, 10, 1], [2, 5, 20, 0], [3, 6, 30, 1]]
    grp = tmp_path / "group.hdf5"
    with h5py.File(grp, "w") as h:
        g = h.create_group("events")
        for k, v in zip("xytp", (x, y, t, p.astype(bool)), strict=True):
            g.create_dataset(k, data=v, compression="gzip")
        g.attrs["sensor_size"] = (8, 8, 2)
    assert read_events(grp).sensor_size == (8, 8)
    comp = tmp_path / "compound.h5"
    with h5py.File(comp, "w") as h:
        h["events"] = _structured(x, y, t, p)
    s = read_events(comp)
    assert s.meta["sensor_size_inferred"] is True and s.sensor_size == (4, 7)
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as h:
        h["x"] = x
    with pytest.raises(EventFormatError, match=r"lacks dataset\(s\) \['y', 't', 'p'\]"):
        read_events(bad)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(root.read_bytes()[:1500])
    with pytest.raises(EventFormatError, match="cut.h5"):
        read_events(cut)


# ---------------------------------------------------------------------------------------------------------
# fuzzing: byte flips, cuts, insertions and deletions give an EventFormatError or a valid stream

_OPS = st.lists(
    st.tuples(
        st.sampled_from(["flip", "flip", "cut", "insert", "delete"]),
        st.booleans(),  # near the start (header) or anywhere
        st.integers(0, 2**31),
        st.binary(min_size=1, max_size=24),
    ),
    min_size=1,
    max_size=4,
)


def _mutate(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for op, head, pos, blob in ops:
        if not b:
            break
        i = pos % (min(len(b), 4096) if head else len(b))
        if op == "flip":
            b[i] = blob[0]
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b[i:i] = blob
        else:
            del b[i : i + len(blob)]
    return bytes(b)


def _aligned_prefix(name: str, size: int, record: int, extra: int = 0) -> bytes:
    data = (DATA / name).read_bytes()
    start = _hash_header_end(data, data[:1]) + extra
    return data[: start + (size // record) * record]


def _seed_npy() -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, _structured(np.arange(300) % 128, np.arange(300) % 100, np.arange(300) * 7, np.arange(300) % 2))
    return buf.getvalue()


def _seed_h5() -> bytes:
    import io

    buf = io.BytesIO()
    with h5py.File(buf, "w") as h:
        g = h.create_group("events")
        for k, v in zip("xytp", (np.arange(200) % 30, np.arange(200) % 20, np.arange(200) * 3, np.arange(200) % 2),
                        strict=True):
            g[k] = v
        g.attrs["sensor_size"] = (32, 32)
    return buf.getvalue()


def _seed_aedat3(tmp: Path) -> bytes:
    rng = random.Random(3)
    packets = []
    for k in range(5):
        packets.append((1, k // 3, [(_pol(rng.randrange(128), rng.randrange(128), rng.randrange(2)), 1000 * k + i)
                                    for i in range(40)]))
        packets.append((0, 0, [(rng.getrandbits(32), 1000 * k + 50)]))
    return _write_aedat3(tmp / "seed.aedat", packets).read_bytes()


_SEEDS = {
    "aedat2": (".aedat", lambda tmp: _aligned_prefix("dvs128_human_actions/alex_walking_again.aedat", 16_000, 8)),
    "aedat3": (".aedat", _seed_aedat3),
    "aedat4": (".aedat4", lambda tmp: (DATA / "davis346_aedat4/davis.aedat4").read_bytes()),
    "nmnist": (".bs2", lambda tmp: (DATA / "nmnist_small/1.bs2").read_bytes()),
    "evt2": (".raw", lambda tmp: _aligned_prefix(EVT2_FILE, 20_000, 4)),
    "evt3": (".raw", lambda tmp: (DATA / EVT3_FILE).read_bytes()),
    "dat": (".dat", lambda tmp: (DATA / DAT_FILE).read_bytes()),
    "npy": (".npy", lambda tmp: _seed_npy()),
    "hdf5": (".h5", lambda tmp: _seed_h5()),
}


@pytest.fixture(scope="module")
def fuzz_seeds(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, tuple[str, bytes]]]:
    tmp = tmp_path_factory.mktemp("fuzz")
    return tmp, {k: (suffix, make(tmp)) for k, (suffix, make) in _SEEDS.items()}


@pytest.mark.parametrize("fmt", sorted(_SEEDS))
def test_fuzz_reader(fmt: str, fuzz_seeds) -> None:
    tmp, seeds = fuzz_seeds
    suffix, seed = seeds[fmt]
    path = tmp / ("mutant_" + fmt + suffix)
    path.write_bytes(seed)
    _assert_valid(read_events(path))  # the unmutated seed reads

    @settings(max_examples=30, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(ops=_OPS)
    def check(ops) -> None:
        path.write_bytes(_mutate(seed, ops))
        try:
            s = read_events(path)
        except EventFormatError as e:
            assert str(path) in str(e)
        else:
            _assert_valid(s)

    check()


_CHILD = textwrap.dedent(
    """
    import os, random, sys
    from pathlib import Path
    from eventtransact.events import EventFormatError
    from eventtransact.events.io import read_events
    data, tmp = Path(sys.argv[1]), Path(sys.argv[2])
    rng = random.Random(12345)
    seeds = [("davis346_aedat4/davis.aedat4", ".aedat4"), ("prophesee_samples/evt2_test_sparklers.raw", ".raw"),
             ("prophesee_samples/NCARS_obj_004397_td.dat", ".dat")]
    seeds = [((data / n).read_bytes()[:200_000 if s == ".raw" else None], s) for n, s in seeds]
    bad = 0
    for i in range(int(sys.argv[3])):
        b, suffix = seeds[i % len(seeds)]
        b = bytearray(b[: 166 + (len(b) - 166) // 4 * 4] if suffix == ".raw" else b)
        for _ in range(rng.randint(1, 3)):
            j = rng.randrange(min(len(b), 4096) if rng.random() < 0.5 else len(b))
            b[j] = rng.randrange(256)
        p = tmp / ("child" + suffix)
        p.write_bytes(bytes(b))
        try:
            read_events(p)
        except EventFormatError:
            pass
        except BaseException as e:
            bad += 1
            print("unexpected", type(e).__name__, e)
    print("done", bad)
    """
)


def test_native_decoders_do_not_crash_in_a_child(tmp_path: Path) -> None:
    env = dict(os.environ, RUST_BACKTRACE="0")
    r = subprocess.run([sys.executable, "-c", _CHILD, str(DATA), str(tmp_path), "45"], capture_output=True,
                       text=True, timeout=120, env=env)
    assert r.returncode == 0, f"decoder crashed the child (rc={r.returncode}): {r.stderr[-2000:]}"
    assert r.stdout.strip().endswith("done 0"), r.stdout


# ---------------------------------------------------------------------------------------------------------
# orientation against independent facts: files written from the format specifications with known pixels,
# and a real recording whose content has a known up and down

_PIXELS = [(0, 0), (3, 1), (1, 5), (6, 2)]  # (x, y), origin top left, y down; no symmetry maps it to itself


def _spec_file(tmp_path: Path, fmt: str) -> Path:
    """A file holding ON events at _PIXELS (t = 10, 20, ...), encoded as the format's documentation says."""
    ts = [10 * (i + 1) for i in range(len(_PIXELS))]
    if fmt == "evt3":  # ADDR_Y (0x0: y), ADDR_X (0x2: x | pol << 11) after TIME_HIGH / TIME_LOW
        words = [0x8000]
        for (x, y), t in zip(_PIXELS, ts, strict=True):
            words += [0x6000 | t, 0x0000 | y, 0x2000 | (1 << 11) | x]
        return _evt3_file(tmp_path, words, "spec.raw")
    if fmt == "evt2":  # CD_ON: type 0x1 << 28 | t_low << 22 | x << 11 | y, after TIME_HIGH (0x8)
        words = [0x8 << 28] + [(0x1 << 28) | (t << 22) | (x << 11) | y for (x, y), t in zip(_PIXELS, ts, strict=True)]
        p = tmp_path / "spec2.raw"
        p.write_bytes(b"% evt 2.0\n% geometry 8x8\n" + np.array(words, dtype="<u4").tobytes())
        return p
    if fmt == "dat":  # uint32 t, uint32 x (bits 0-13) | y (bits 14-27) | p (bits 28-31)
        p = tmp_path / "spec.dat"
        body = b"".join(struct.pack("<II", t, x | (y << 14) | (1 << 28)) for (x, y), t in zip(_PIXELS, ts, strict=True))
        p.write_bytes(b"% Data file containing CD events.\n% Width 8\n% Height 8\n\x00\x08" + body)
        return p
    if fmt == "aedat3":  # cAER polarity event: x << 17 | y << 2 | p << 1 | valid, origin top left
        return _write_aedat3(tmp_path / "spec.aedat", [(1, 0, [(_pol(x, y, 1), t) for (x, y), t in
                                                               zip(_PIXELS, ts, strict=True)])])
    if fmt == "aedat2":
        # jAER DVS128: the address origin is the sensor's bottom right as seen in the image (jAER flips x and
        # draws y upwards), so the image pixel (x, y) has address x' = 127 - x, y' = 127 - y
        p = tmp_path / "spec2.aedat"
        recs = [struct.pack(">II", ((127 - y) << 8) | ((127 - x) << 1) | 1, t) for (x, y), t in zip(_PIXELS, ts, strict=True)]
        p.write_bytes(b"#!AER-DAT2.0\r\n# AEChip: ch.unizh.ini.jaer.chip.retina.DVS128\r\n" + b"".join(recs))
        return p
    if fmt == "nmnist":  # byte0 = x, byte1 = y, byte2 bit 7 = p, 23-bit t
        p = tmp_path / "spec.bin"
        p.write_bytes(b"".join(bytes([x, y, 0x80, 0, t]) for (x, y), t in zip(_PIXELS, ts, strict=True)))
        return p
    p = tmp_path / "spec.h5"
    with h5py.File(p, "w") as h:
        h["x"], h["y"] = [x for x, _ in _PIXELS], [y for _, y in _PIXELS]
        h["t"], h["p"] = ts, [1] * len(ts)
    return p


@pytest.mark.parametrize("fmt", ["evt3", "evt2", "dat", "aedat3", "aedat2", "nmnist", "hdf5"])
def test_orientation_of_files_written_from_the_specification(tmp_path: Path, fmt: str) -> None:
    s = read_events(_spec_file(tmp_path, fmt))
    assert [(int(e["x"]), int(e["y"])) for e in s.events] == _PIXELS
    assert s.events["p"].tolist() == [1] * len(_PIXELS)


def test_orientation_of_real_nmnist_digits() -> None:
    """Over the 1000 N-MNIST samples, a 7 (its bar on top) puts more events in the top half of the image
    than a 6 or a 2 (their loop and base at the bottom): y grows downwards as the readers promise."""
    labels = dict(line.split() for line in (DATA / "nmnist_small/train1K.txt").read_text().splitlines()[1:]
                  if line.strip())
    top: dict[str, list[float]] = {"2": [], "6": [], "7": []}
    for sample, digit in labels.items():
        if digit in top:
            y = read_events(DATA / f"nmnist_small/{sample}.bs2").events["y"]
            top[digit].append(float(np.mean(y < 17)))
    mean = {d: float(np.mean(v)) for d, v in top.items()}
    assert min(len(v) for v in top.values()) > 50
    assert mean["7"] > 0.5 > mean["6"] and mean["7"] > 0.5 > mean["2"], mean
    assert mean["7"] - max(mean["6"], mean["2"]) > 0.05, mean
