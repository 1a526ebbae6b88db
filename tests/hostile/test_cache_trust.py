"""Hostile cache entries: another recording's entry copied in, a byte changed in the middle with the times kept,
an entry truncated while in use. Each is noticed (a CacheWarning naming the entry and the source) and decoded
again, or read safely; nothing ends in a signal."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from eventtransact.data import cache as cache_mod
from eventtransact.data.cache import (
    CacheWarning,
    EntryChanged,
    ensure_cached,
    ensure_generated,
    is_cached,
    load_source,
    read_entry,
)
from eventtransact.data.synthetic_scenes import simulate_gesture
from eventtransact.events import read_events


def _recording(tmp_path: Path, name: str, seed: int = 0, duration_us: int = 500_000) -> Path:
    st = simulate_gesture(seed, 2, sensor_size=(32, 32), duration_us=duration_us)
    path = tmp_path / f"{name}.npy"
    np.save(path, st.events)
    return path


def _flip_middle(path: Path) -> None:
    """Change one byte in the middle of ``path``, keeping its size and both of its times."""
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    with open(path, "r+b") as f:
        f.write(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_another_recordings_entry_copied_in_is_noticed(tmp_path):
    a, b = _recording(tmp_path, "a", seed=0), _recording(tmp_path, "b", seed=5, duration_us=900_000)
    folder = tmp_path / "cache"
    ea, eb = ensure_cached(a, folder), ensure_cached(b, folder)
    assert ea.info["n_events"] != eb.info["n_events"]
    shutil.copyfile(eb.events_path, ea.events_path)
    shutil.copyfile(eb.events_path.with_suffix(".json"), ea.events_path.with_suffix(".json"))
    assert not is_cached(a, folder)
    with pytest.warns(CacheWarning, match="made from") as record:
        stream = load_source(str(a), str(folder))
    message = str(record[0].message)
    assert str(ea.events_path) in message and str(a) in message and str(b) in message
    np.testing.assert_array_equal(stream.events, read_events(a).events)


@pytest.mark.parametrize("key, value", [("size", 1), ("mtime_ns", 0), ("source", "/elsewhere/rec.npy")])
def test_an_entry_whose_json_describes_another_file_is_noticed(tmp_path, key, value):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    meta = entry.events_path.with_suffix(".json")
    info = json.loads(meta.read_text())
    info[key] = value
    meta.write_text(json.dumps(info))
    with pytest.warns(CacheWarning, match=key if key != "source" else "made from") as record:
        again = ensure_cached(src, folder)
    assert again.decoded and str(value) in str(record[0].message)


def test_a_byte_changed_in_the_middle_is_noticed_in_a_new_process(tmp_path):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    _flip_middle(entry.events_path)
    cache_mod._CHECKED_STATE.clear()  # as a new process finds it
    assert not is_cached(src, folder)
    with pytest.warns(CacheWarning, match="checksum") as record:
        stream = load_source(str(src), str(folder))
    assert str(entry.events_path) in str(record[0].message)
    np.testing.assert_array_equal(stream.events, read_events(src).events)


def test_a_byte_changed_after_this_process_checked_the_entry_is_noticed(tmp_path):
    """The CRC is not computed again for a file in the same state; a write changes the state (its ctime)."""
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    load_source(str(src), str(folder))
    load_source(str(src), str(folder))  # checked and remembered
    entry = ensure_cached(src, folder)
    _flip_middle(entry.events_path)
    with pytest.raises(EntryChanged, match="checksum"):
        read_entry(entry)
    with pytest.warns(CacheWarning, match="checksum"):
        stream = load_source(str(src), str(folder))
    np.testing.assert_array_equal(stream.events, read_events(src).events)


def test_an_entry_truncated_between_its_check_and_its_read_is_decoded_again(tmp_path):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    with open(entry.events_path, "r+b") as f:
        f.truncate(entry.info["npy_bytes"] // 2)
    with pytest.raises(EntryChanged, match="bytes"):
        read_entry(entry)
    with pytest.warns(CacheWarning, match="damaged cache entry") as record:
        stream = load_source(str(src), str(folder))
    assert str(src) in str(record[0].message)
    assert len(stream) == entry.info["n_events"]


def test_a_json_claiming_a_huge_entry_allocates_nothing(tmp_path):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    forged = cache_mod.CacheEntry(entry.events_path, {**entry.info, "npy_bytes": 1 << 45}, False)
    with pytest.raises(EntryChanged, match=str(1 << 45)):
        read_entry(forged)


def test_truncating_an_entry_in_use_does_not_kill_the_process(tmp_path):
    """Memory-mapped, this was a SIGBUS as soon as the events past the new end were touched."""
    src = _recording(tmp_path, "rec", duration_us=2_000_000)
    folder = tmp_path / "cache"
    code = textwrap.dedent(f"""
        import os
        from eventtransact.data.cache import ensure_cached, load_source
        stream = load_source({str(src)!r}, {str(folder)!r})
        path = ensure_cached({str(src)!r}, {str(folder)!r}).events_path
        os.truncate(path, 128)
        print("sum", int(stream.events["t"].astype("int64").sum()), len(stream))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"rc={r.returncode}: {r.stderr[-1000:]}"
    events = read_events(src).events
    assert r.stdout.split() == ["sum", str(int(events["t"].astype("int64").sum())), str(len(events))]


def test_a_generated_entry_from_another_generator_is_noticed(tmp_path):
    folder = tmp_path / "cache"

    def make():
        return simulate_gesture(0, 1, sensor_size=(32, 32), duration_us=300_000)

    entry = ensure_generated(make, "gen-v1", "rec", folder)
    meta = entry.events_path.with_suffix(".json")
    info = json.loads(meta.read_text())
    info["generator"] = "gen-v0"
    meta.write_text(json.dumps(info))
    with pytest.warns(CacheWarning, match="gen-v0"):
        again = ensure_generated(make, "gen-v1", "rec", folder)
    assert again.decoded


def test_loaded_events_are_read_only(tmp_path):
    src = _recording(tmp_path, "rec")
    stream = load_source(str(src), str(tmp_path / "cache"))
    with pytest.raises(ValueError):
        stream.events["x"][0] = 1
