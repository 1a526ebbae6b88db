"""Files that change while they are read, and paths the file system refuses: a recording truncated by
another process during the read (AEDAT 2.0, EVT 2.0 and EVT 3.0 returned the part before the cut, 997 of
2,000 events, without an error), appended to, rewritten or replaced, is now an EventFormatError in every
path (a short read at once, any other change when the decoder is done, by size, modification time and
inode); a 300-character file name is a one-line error with exit status 2 instead of an unexpected error."""

from __future__ import annotations

import errno
import os
import shutil
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hostile_support import DATA, aedat2, evt2, evt2_cd, evt3

from eventtransact.events import EventFormatError
from eventtransact.events.io import aedat, atis, iter_chunks, prophesee, read_events
from eventtransact.streaming import open_recording


def _evt2(path: Path, n: int = 2000) -> Path:
    words = [0x8000_0000 | 3]
    for i in range(n):
        words.append(evt2_cd(i % 640, (i // 640) % 480, i % 64, i % 2))
        if i % 64 == 63:
            words.append(0x8000_0000 | (4 + i // 64))
    return evt2(path, words)


def _evt3(path: Path, n: int = 2000) -> Path:
    words = [0x8000 | 1, 0x0000 | 3]
    for i in range(n):
        words += [0x6000 | (i % 4096), 0x2000 | (i % 64)]
    return evt3(path, words)


def _dat(path: Path, n: int = 2000) -> Path:
    body = b"".join(struct.pack("<II", 10 * i, (i % 30) | ((i % 20) << 14) | ((i % 2) << 28)) for i in range(n))
    path.write_bytes(b"% Data file containing CD events.\n% Width 304\n% Height 240\n\x00\x08" + body)
    return path


def _nmnist(path: Path, n: int = 2000) -> Path:
    r = np.zeros((n, 5), dtype=np.uint8)
    r[:, 0], r[:, 1], r[:, 2] = np.arange(n) % 34, (np.arange(n) // 34) % 34, (np.arange(n) % 2) << 7
    t = 10 * np.arange(n) + 1
    r[:, 3], r[:, 4] = (t >> 8) & 0xFF, t & 0xFF
    r[:, 2] |= (t >> 16).astype(np.uint8)
    path.write_bytes(r.tobytes())
    return path


BUILDERS: dict[str, tuple[str, Callable[[Path], Path]]] = {
    "aedat2": (".aedat", lambda p: aedat2(p, 2000)),
    "evt2": (".raw", _evt2),
    "evt3": (".raw", _evt3),
    "dat": (".dat", _dat),
    "nmnist": (".bs2", _nmnist),
}
#: The function each format's decoder calls once per chunk: patched to change the file after the first.
DECODERS = {"aedat2": (aedat, "decode_aedat2"), "evt2": (prophesee, "_decode_evt2"), "evt3": (prophesee, "_decode_evt3"),
            "dat": (prophesee, "_dat_events"), "nmnist": (atis, "events_from")}


def _build(tmp_path: Path, fmt: str) -> Path:
    suffix, build = BUILDERS[fmt]
    p = build(tmp_path / f"rec{suffix}")
    assert len(read_events(p)) == 2000
    return p


def _truncate(p: Path) -> None:
    os.truncate(p, p.stat().st_size // 2)


def _append(p: Path) -> None:
    with open(p, "ab") as f:
        f.write(bytes(64))


def _rewrite(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[-8:] = bytes(8)
    st = p.stat()
    p.write_bytes(bytes(data))
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))


def _replace(p: Path) -> None:
    other = p.with_name("other" + p.suffix)
    shutil.copyfile(p, other)
    os.replace(other, p)


CHANGES = {"truncated": (_truncate, "shrank while it was read|changed size from"),
           "appended": (_append, r"changed size from [\d,]+ to [\d,]+ bytes while it was read"),
           "rewritten": (_rewrite, "was modified"),
           "replaced": (_replace, "was replaced by another file")}


@pytest.mark.parametrize("change", list(CHANGES))
@pytest.mark.parametrize("fmt", list(BUILDERS))
def test_chunked_read_of_a_changing_file(tmp_path: Path, fmt: str, change: str) -> None:
    p = _build(tmp_path, fmt)
    act, match = CHANGES[change]
    for source in ("iter_chunks", "stream"):
        q = shutil.copyfile(p, tmp_path / f"{source}{p.suffix}")
        chunks = iter_chunks(q, chunk_events=100) if source == "iter_chunks" else open_recording(
            q, chunk_events=100).chunks()
        first = next(chunks)
        assert 0 < first.shape[0] <= 100
        act(q)
        with pytest.raises(EventFormatError, match=match) as e:
            for _ in chunks:
                pass
        assert str(q) in str(e.value)


@pytest.mark.parametrize("change", ["truncated", "appended", "rewritten"])
@pytest.mark.parametrize("fmt", list(BUILDERS))
def test_whole_read_of_a_changing_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: str, change: str) -> None:
    """read_events reads 2,000 events in one chunk: the file is changed by another process right after."""
    p = _build(tmp_path, fmt)
    act, match = CHANGES[change]
    module, name = DECODERS[fmt]
    original = getattr(module, name)
    calls = []

    def decode_then_change(*args, **kwargs):
        out = original(*args, **kwargs)
        if not calls:
            act(p)
        calls.append(1)
        return out

    monkeypatch.setattr(module, name, decode_then_change)
    with pytest.raises(EventFormatError, match=match) as e:
        read_events(p)
    assert str(p) in str(e.value)


def test_truncated_in_the_middle_of_a_long_read(tmp_path: Path) -> None:
    """Cut while later records are still to be read: the short read itself is the error, naming the record."""
    p = aedat2(tmp_path / "long.aedat", 50_000)
    chunks = iter_chunks(p, chunk_events=1000)
    next(chunks)
    os.truncate(p, p.stat().st_size - 8 * 20_000)
    with pytest.raises(EventFormatError, match=r"changed size from 400,044 to 240,044 bytes while it was read.*the "
                                               r"decoder then found: AEDAT 2.0 record 30000 at byte 240,044: 8,000 "
                                               r"bytes expected, only 0 could be read"):
        for _ in chunks:
            pass


def test_aedat4_changed_while_read(tmp_path: Path) -> None:
    src = DATA / "davis346_aedat4/davis.aedat4"
    if not src.is_file():
        pytest.skip(f"real recording not found at {src}")
    p = shutil.copyfile(src, tmp_path / "davis.aedat4")
    chunks = iter_chunks(p, chunk_events=100)
    next(chunks)
    _append(p)
    with pytest.raises(EventFormatError, match="changed size from 1,191,471 to 1,191,535 bytes while it was read"):
        for _ in chunks:
            pass


def test_real_evt2_truncated_while_read(tmp_path: Path) -> None:
    src = DATA / "prophesee_samples/evt2_test_sparklers.raw"
    if not src.is_file():
        pytest.skip(f"real recording not found at {src}")
    p = shutil.copyfile(src, tmp_path / "sparklers.raw")
    chunks = iter_chunks(p, chunk_events=50_000)
    n = next(chunks).shape[0]
    os.truncate(p, (p.stat().st_size // 8) * 4)
    with pytest.raises(EventFormatError, match="changed size from 2,109,142 to 1,054,568 bytes while it was read"):
        for c in chunks:
            n += c.shape[0]
    assert n < 521_252


def test_unchanged_files_read_as_before(tmp_path: Path) -> None:
    for fmt in BUILDERS:
        p = _build(tmp_path, fmt)
        assert sum(c.shape[0] for c in iter_chunks(p, chunk_events=128)) == 2000


# ---------------------------------------------------------------------------------------------------------
# paths the file system refuses


def test_a_300_character_file_name(tmp_path: Path) -> None:
    p = tmp_path / ("a" * 300 + ".aedat")
    for call in (read_events, lambda q: list(iter_chunks(q)), open_recording):
        with pytest.raises(EventFormatError, match=r"cannot look up the recording: File name too long \(a part of "
                                                   r"the path is 306 bytes long; file systems allow at most 255") as e:
            call(p)
        assert str(p) in str(e.value)


def test_a_loop_of_links(tmp_path: Path) -> None:
    a, b = tmp_path / "a.raw", tmp_path / "b.raw"
    a.symlink_to(b)
    b.symlink_to(a)
    with pytest.raises(EventFormatError, match="cannot look up the recording: Too many levels of symbolic links"):
        read_events(a)


def test_cli_describe_with_a_300_character_name_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from eventtransact.cli import main

    p = tmp_path / ("b" * 300 + ".raw")
    assert main(["describe", str(p)]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "File name too long" in err and "unexpected" not in err
    assert len(err.strip().splitlines()) <= 2  # the message (and the --traceback hint)


def test_os_errors_about_a_path_are_user_errors() -> None:
    """Where a command looks at the path itself first (Path.is_dir raises ENAMETOOLONG), one line, exit 2."""
    from eventtransact.commands.errors import EXIT_USAGE, describe_error, run_command

    long = "/tmp/" + "c" * 300

    def command(_argv):
        Path(long).is_dir()

    with pytest.raises(OSError) as e:
        command([])
    assert e.value.errno == errno.ENAMETOOLONG
    assert describe_error(e.value) == f"File name too long: {long}"
    assert run_command(command, [], "eventtransact predict") == EXIT_USAGE


def _other_formats(tmp_path: Path) -> list[Path]:
    import h5py
    from hostile_support import aedat4, event_packet, events, packet

    from eventtransact.events.io.fuzz import _aedat3_bytes

    ev = events(3000, 32, 32)
    npy = tmp_path / "rec.npy"
    np.save(npy, ev)
    h5 = tmp_path / "rec.h5"
    with h5py.File(h5, "w") as h:
        for k in "xytp":
            h[k] = ev[k]
    a3 = tmp_path / "rec3.aedat"
    a3.write_bytes(_aedat3_bytes())
    a4 = aedat4(tmp_path / "rec.aedat4", [packet(0, event_packet(ev[i : i + 500])) for i in range(0, 3000, 500)])
    return [npy, h5, a3, a4]


@pytest.mark.parametrize("change", ["appended", "rewritten", "replaced"])
def test_other_formats_changed_while_read(tmp_path: Path, change: str) -> None:
    act, match = CHANGES[change]
    for p in _other_formats(tmp_path):
        chunks = iter_chunks(p, chunk_events=50)
        next(chunks)
        act(p)
        with pytest.raises(EventFormatError, match=match) as e:
            for _ in chunks:
                pass
        assert str(p) in str(e.value)
