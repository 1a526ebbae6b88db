"""Zero-size and link-bearing arrays: a ``.npy`` / ``.npz`` whose shape holds no element but 2**62 rows
(it passed every size check and then walked 2**42 empty chunks), and HDF5 files whose datasets are
external or soft links (an external link to a FIFO hung on open; one to another file returned that file's
events). Each is read through ``read_events``, ``iter_chunks`` and the streaming source in a child under a
memory limit and a deadline."""

from __future__ import annotations

import io
import os
import struct
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hostile_support import refused_everywhere, run_child

from eventtransact.events import EventFormatError
from eventtransact.events.io import iter_chunks, read_events

DT = np.dtype([("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "u1")])


def npy_bytes(shape: tuple, descr: str = repr(DT.descr)) -> bytes:
    """A .npy header stating ``shape`` (no data follows: the shape holds no element or the test wants none)."""
    h = f"{{'descr': {descr}, 'fortran_order': False, 'shape': {shape!r}, }}".encode()
    h += b" " * (-(len(h) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h


# ---------------------------------------------------------------------------------------------------------
# zero-size arrays


@pytest.mark.parametrize("shape", [(2**62, 0), (0, 2**62), (3, 2**40, 0), (2**31, 0)])
def test_npy_with_no_elements_but_huge_dimensions(tmp_path: Path, shape: tuple) -> None:
    p = tmp_path / "zero.npy"
    p.write_bytes(npy_bytes(shape))
    assert p.stat().st_size < 256
    refused_everywhere(p, f"the array's shape {shape} has a dimension of {max(shape):,}, more than the event limit",
                       timeout=30)


def test_npz_member_with_no_elements_but_2_62_rows(tmp_path: Path) -> None:
    p = tmp_path / "zero.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("events.npy", npy_bytes((2**62, 0)))
    refused_everywhere(p, "has a dimension of 4,611,686,018,427,387,904, more than the event limit", timeout=30)


def test_npz_columns_of_2_62_zero_byte_values(tmp_path: Path) -> None:
    p = tmp_path / "columns.npz"
    with zipfile.ZipFile(p, "w") as z:
        for k in "xytp":
            z.writestr(f"{k}.npy", npy_bytes((2**62,), descr="[]"))
    refused_everywhere(p, "declares 4,611,686,018,427,387,904 events, more than the limit", timeout=30)


def test_small_zero_size_arrays_are_empty_recordings(tmp_path: Path) -> None:
    for shape in [(0,), (5, 0), (0, 3)]:
        p = tmp_path / f"empty_{len(shape)}_{shape[-1]}.npy"
        p.write_bytes(npy_bytes(shape))
        with pytest.raises(EventFormatError, match="holds no events") as e:
            read_events(p)
        assert str(p) in str(e.value)
        assert list(iter_chunks(p)) == []
        assert len(read_events(p, allow_empty=True, sensor_size=(4, 4))) == 0


def test_the_event_limit_bounds_dimensions_too(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "rows.npy"
    ev = np.zeros((4, 0), dtype=DT)
    np.save(p, ev)
    monkeypatch.setenv("EVENTTRANSACT_MAX_EVENTS", "3")
    with pytest.raises(EventFormatError, match=r"shape \(4, 0\) has a dimension of 4, more than the event limit 3"):
        read_events(p)


# ---------------------------------------------------------------------------------------------------------
# HDF5 links


def _columns(g, n: int = 50, t0: int = 1) -> None:
    for k, v in zip("xytp", (np.arange(n) % 30, np.arange(n) % 20, t0 + np.arange(n), np.arange(n) % 2), strict=True):
        g[k] = v


def test_hdf5_external_link_to_another_file(tmp_path: Path) -> None:
    """Read before as the other file's events, silently."""
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as h:
        _columns(h.create_group("events"), 80)
    p = tmp_path / "external.h5"
    with h5py.File(p, "w") as h:
        h["events"] = h5py.ExternalLink(str(other), "/events")
    refused_everywhere(p, "'/events' is an external link (to '/events' in")
    refused_everywhere(p, "which is not followed")


def test_hdf5_external_link_to_a_fifo_does_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    p = tmp_path / "fifo_link.h5"
    with h5py.File(p, "w") as h:
        g = h.create_group("events")
        for k in "xyt":
            g[k] = np.arange(5) + 1
        g["p"] = h5py.ExternalLink(str(fifo), "/p")
    refused_everywhere(p, "'/events/p' is an external link", timeout=30)


def test_hdf5_external_link_at_the_root(tmp_path: Path) -> None:
    p = tmp_path / "root_links.h5"
    with h5py.File(p, "w") as h:
        for k in "xytp":
            h[k] = h5py.ExternalLink(str(tmp_path / "missing.h5"), f"/{k}")
    refused_everywhere(p, "'/x' is an external link")


def test_hdf5_soft_links_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "soft.h5"
    with h5py.File(p, "w") as h:
        _columns(h.create_group("data"))
        g = h.create_group("events")
        for k in "xytp":
            g[k] = h5py.SoftLink(f"/data/{k}")
    refused_everywhere(p, "'/events/x' is a soft link (to '/data/x')")


def test_hdf5_soft_link_for_the_events_group(tmp_path: Path) -> None:
    p = tmp_path / "soft_group.h5"
    with h5py.File(p, "w") as h:
        _columns(h.create_group("data"))
        h["events"] = h5py.SoftLink("/data")
    refused_everywhere(p, "'/events' is a soft link (to '/data')")


def test_hdf5_dangling_soft_link(tmp_path: Path) -> None:
    p = tmp_path / "dangling.h5"
    with h5py.File(p, "w") as h:
        _columns(h)
        h["events"] = h5py.SoftLink("/nowhere")
    refused_everywhere(p, "'/events' is a soft link (to '/nowhere')")


def test_hdf5_hard_links_still_read(tmp_path: Path) -> None:
    p = tmp_path / "hard.h5"
    with h5py.File(p, "w") as h:
        _columns(h.create_group("data"), 40)
        h["events"] = h["data"]  # a second hard link to the same group
    out = run_child(p)
    assert out["read"] == ["ok", 40] and out["chunks"] == ["ok", 40] and out["stream"] == ["ok", 40]


def test_hdf5_in_memory_copy_is_not_a_link(tmp_path: Path) -> None:
    buf = io.BytesIO()
    with h5py.File(buf, "w") as h:
        _columns(h, 30)
    p = tmp_path / "plain.h5"
    p.write_bytes(buf.getvalue())
    assert len(read_events(p)) == 30
