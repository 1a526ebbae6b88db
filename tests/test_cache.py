"""The event cache: writes are fsynced before the rename; a damaged or swapped entry is noticed on load
(byte count, event count, checksum) and decoded again with a warning naming both files; ``auto`` puts
the cache in the user's cache folder, never inside a data set."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from eventtransact.data import cache as cache_mod
from eventtransact.data.cache import CacheWarning, ensure_cached, is_cached, load_source, resolve_cache_dir
from eventtransact.data.synthetic_scenes import simulate_gesture
from eventtransact.events import read_events


def _recording(tmp_path: Path, name: str, seed: int = 0) -> Path:
    st = simulate_gesture(seed, 2, sensor_size=(32, 32), duration_us=500_000)
    path = tmp_path / f"{name}.npy"
    np.save(path, st.events)
    return path


def test_a_zero_byte_entry_is_not_cached_and_is_decoded_again_with_a_warning(tmp_path):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    entry.events_path.write_bytes(b"")  # what a crash after an unsynced rename can leave
    assert not is_cached(src, folder)
    with pytest.warns(CacheWarning, match="damaged cache entry") as record:
        stream = load_source(str(src), str(folder))
    message = str(record[0].message)
    assert str(entry.events_path) in message and str(src) in message and "0 bytes" in message
    np.testing.assert_array_equal(stream.events, read_events(src).events)
    assert is_cached(src, folder)  # the entry was rewritten


def test_an_entry_replaced_by_another_recording_of_the_same_size_is_noticed(tmp_path):
    a = _recording(tmp_path, "a")
    events = np.load(a).copy()
    events["x"] = 31 - events["x"]  # another recording with the same number of events: same file size
    b = tmp_path / "b.npy"
    np.save(b, events)
    folder = tmp_path / "cache"
    entry_a, entry_b = ensure_cached(a, folder), ensure_cached(b, folder)
    assert entry_a.events_path.stat().st_size == entry_b.events_path.stat().st_size
    shutil.copyfile(entry_b.events_path, entry_a.events_path)
    assert not is_cached(a, folder)
    with pytest.warns(CacheWarning, match="checksum") as record:
        stream = load_source(str(a), str(folder))
    assert str(entry_a.events_path) in str(record[0].message) and str(a) in str(record[0].message)
    np.testing.assert_array_equal(stream.events, read_events(a).events)


def test_an_entry_with_a_wrong_event_count_is_noticed(tmp_path):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    entry = ensure_cached(src, folder)
    np.save(entry.events_path, np.load(entry.events_path)[:-1])
    with pytest.warns(CacheWarning, match="damaged cache entry"):
        again = ensure_cached(src, folder)
    assert again.decoded and len(load_source(str(src), str(folder))) == len(read_events(src))


def test_an_intact_entry_is_served_without_decoding(tmp_path, recwarn):
    src = _recording(tmp_path, "rec")
    folder = tmp_path / "cache"
    assert ensure_cached(src, folder).decoded
    again = ensure_cached(src, folder)
    assert not again.decoded and is_cached(src, folder)
    assert not [w for w in recwarn if issubclass(w.category, CacheWarning)]


def test_every_file_is_fsynced_before_its_rename(tmp_path, monkeypatch):
    calls: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        calls.append(("fsync", os.path.realpath(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else "?"))
        return real_fsync(fd)

    def replace(a, b):
        calls.append(("replace", os.path.realpath(a)))
        return real_replace(a, b)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    ensure_cached(_recording(tmp_path, "rec"), tmp_path / "cache")
    renamed = [path for what, path in calls if what == "replace"]
    assert len(renamed) == 2  # the .json and the .npy
    for path in renamed:
        i = calls.index(("replace", path))
        assert ("fsync", path) in calls[:i] or (os.path.exists("/proc/self/fd") is False and calls[i - 1][0] == "fsync")


def test_auto_uses_the_user_cache_folder_never_the_data_folder(shared_data, tmp_path, monkeypatch):
    from eventtransact.data import EventFolderDataModule
    from eventtransact.data.transforms import FrameSpec

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    user = tmp_path / "xdg" / "eventtransact" / "events"
    data = tmp_path / "data"  # a writable data folder
    for cls, name in (("walking", "alex_walking_again.aedat"), ("clamp", "cam255_right_clamp_test1.aedat")):
        (data / cls).mkdir(parents=True)
        (data / cls / name).symlink_to(shared_data / "dvs128_human_actions" / name)
    before = sorted(p.relative_to(data) for p in data.rglob("*"))
    assert resolve_cache_dir("auto", data) == user
    assert resolve_cache_dir(str(tmp_path / "mine"), data) == tmp_path / "mine"  # an explicit path is kept
    dm = EventFolderDataModule(root=str(data), class_from="folder", cache_dir="auto", test_all=True,
                               frames=FrameSpec(n_frames=2, spacing_us=100_000, rho_us=100_000, img_size=32))
    dm.prepare_data()
    report = cache_mod.fill_cache(dm.recordings("test"), progress=False)
    assert report.sources == 2 and dm.cache_dir == user
    assert sorted(p.relative_to(data) for p in data.rglob("*")) == before  # nothing written into the data set
    assert len(list(user.glob("*.npy"))) == 2
