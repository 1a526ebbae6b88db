"""Builders of small recordings (AEDAT 4.0 with any compression, EVT 2.0/3.0, AEDAT 2.0) and a child
process that reads a file through every path (``read_events``, ``iter_chunks``, the streaming source) under
a memory limit and a deadline, for the hostile-recording tests."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
LIMIT = 1 << 30  # address space of the child processes below

# ---------------------------------------------------------------------------------------------------------
# AEDAT 4.0


def description(width: int = 64, height: int = 48, depth: int = 0) -> str:
    """A DV stream description with one events stream (id 0); ``depth`` extra nested elements in it."""
    deep = "<node name='x'>" * depth + "</node>" * depth
    return (
        '<dv version="2.0"><node name="outInfo" path="/mainloop/Recorder/outInfo/">'
        '<node name="0" path="/mainloop/Recorder/outInfo/0/">'
        '<attr key="compression" type="string">NONE</attr>'
        '<attr key="typeIdentifier" type="string">EVTS</attr>'
        '<node name="info" path="/mainloop/Recorder/outInfo/0/info/">'
        f'<attr key="sizeX" type="int">{width}</attr><attr key="sizeY" type="int">{height}</attr>'
        f"</node>{deep}</node></node></dv>"
    )


def io_header(compression: int = 0, table: int = -1, xml: str | None = None) -> bytes:
    """The size-prefixed IOHeader flatbuffer: compression, dataTablePosition, the stream description."""
    text = (description() if xml is None else xml).encode()
    buf = bytearray(44)
    struct.pack_into("<I4s", buf, 0, 24, b"IOHE")
    struct.pack_into("<HHHHH", buf, 8, 10, 20, 4, 8, 16)  # vtable: 3 fields
    struct.pack_into("<iiqI", buf, 24, 16, compression, table, 4)  # the table; the string follows at 44
    buf += struct.pack("<I", len(text)) + text + b"\0"
    buf += bytes(-len(buf) % 4)
    return b"#!AER-DAT4.0\r\n" + struct.pack("<I", len(buf)) + bytes(buf)


def event_packet(events: np.ndarray, declared: int | None = None) -> bytes:
    """A size-prefixed EventPacket flatbuffer ('EVTS') of ``events`` (fields t, x, y, p); ``declared``: the
    element count written into the vector (default: the true one)."""
    n = len(events)
    body = bytearray(40 - 4)
    struct.pack_into("<I4s", body, 0, 20, b"EVTS")  # root at 24 of the whole buffer
    struct.pack_into("<HHH", body, 8, 6, 8, 4)  # vtable at 12
    struct.pack_into("<iI", body, 20, 12, 8)  # the table at 24: soffset, vector uoffset (-> 36)
    struct.pack_into("<I", body, 32, n if declared is None else declared)
    rec = np.zeros(n, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "u1"), ("pad", "V3")])
    rec["t"], rec["x"], rec["y"], rec["on"] = events["t"], events["x"], events["y"], events["p"]
    body += rec.tobytes()
    return struct.pack("<I", len(body)) + bytes(body)


def packet(stream_id: int, payload: bytes) -> bytes:
    return struct.pack("<iI", stream_id, len(payload)) + payload


def zstd_raw(data: bytes) -> bytes:
    """``data`` as a zstd frame of raw blocks (valid zstd, no compression)."""
    out = bytearray(struct.pack("<I", 0xFD2FB528) + bytes([0x00, 0x38]))  # window 128 KiB, no content size
    blocks = [data[i : i + (128 << 10)] for i in range(0, len(data), 128 << 10)] or [b""]
    for j, b in enumerate(blocks):
        out += ((len(b) << 3) | (j == len(blocks) - 1)).to_bytes(3, "little") + b
    return bytes(out)


def zstd_bomb(prefix: bytes, rle_blocks: int) -> bytes:
    """A zstd frame: ``prefix`` as a raw block, then ``rle_blocks`` RLE blocks of 128 KiB of zeros each
    (4 bytes each on disk)."""
    out = bytearray(struct.pack("<I", 0xFD2FB528) + bytes([0x00, 0x38]))
    out += ((len(prefix) << 3) | 0).to_bytes(3, "little") + prefix
    for j in range(rle_blocks):
        out += (((128 << 10) << 3) | (1 << 1) | (j == rle_blocks - 1)).to_bytes(3, "little") + b"\0"
    return bytes(out)


def lz4_bomb(blocks: int, block_bytes: int = 16 << 10) -> bytes:
    """An LZ4 frame (4 MiB block maximum) of ``blocks`` compressed blocks of ``block_bytes`` each, every one
    a single match whose length bytes (255 each) would expand to the block maximum."""
    out = bytearray(struct.pack("<I", 0x184D2204) + bytes([0x60, 0x70, 0x00]))
    body = bytes([0x1F, 0x00, 0x01, 0x00]) + b"\xff" * (block_bytes - 4)
    for _ in range(blocks):
        out += struct.pack("<I", len(body)) + body
    return bytes(out + struct.pack("<I", 0))


def aedat4(path: Path, packets: list[bytes], *, compression: int = 0, table: int | str = -1,
           xml: str | None = None) -> Path:
    """An AEDAT 4.0 file of ``packets`` (each from :func:`packet`); ``table="end"``: the data table right
    after the last packet (an empty one)."""
    head = io_header(compression, -1, xml)
    body = b"".join(packets)
    if table == "end":
        head = io_header(compression, len(head) + len(body), xml)
    elif isinstance(table, int) and table != -1:
        head = io_header(compression, table, xml)
    path.write_bytes(head + body)
    return path


def events(n: int, w: int = 64, h: int = 48, t0: int = 1000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i1")])
    ev["x"], ev["y"] = rng.integers(0, w, n), rng.integers(0, h, n)
    ev["t"], ev["p"] = t0 + np.cumsum(rng.integers(0, 20, n)), rng.integers(0, 2, n)
    return ev


# ---------------------------------------------------------------------------------------------------------
# Prophesee RAW and AEDAT 2.0


def evt3(path: Path, words, geometry: str | None = "64x32") -> Path:
    head = b"% evt 3.0\n" + (f"% geometry {geometry}\n".encode() if geometry else b"")
    path.write_bytes(head + np.asarray(words, dtype="<u2").tobytes())
    return path


def evt2(path: Path, words, geometry: str = "640x480") -> Path:
    path.write_bytes(b"% evt 2.0\n% geometry " + geometry.encode() + b"\n" + np.asarray(words, dtype="<u4").tobytes())
    return path


def evt2_cd(x: int, y: int, t_low: int, p: int) -> int:
    return (p << 28) | (t_low << 22) | (x << 11) | y


def aedat2(path: Path, n: int) -> Path:
    addr = ((np.arange(n) % 128) << 1) | (((np.arange(n) // 128) % 128) << 8) | (np.arange(n) % 2)
    body = np.empty(2 * n, dtype=">u4")
    body[0::2], body[1::2] = addr, 10 * np.arange(n) + 1
    path.write_bytes(b"#!AER-DAT2.0\r\n# This is a raw AE data file\r\n" + body.tobytes())
    return path


# ---------------------------------------------------------------------------------------------------------
# a child process under a memory limit

_CHILD = r"""
import json, resource, sys
def _hwm():
    line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024
path, memory, modes = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(",")
if memory:
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
from eventtransact.events import EventFormatError
from eventtransact.events.io import iter_chunks, read_events, read_header
out = {}
for mode in modes:
    try:
        if mode == "read":
            n = len(read_events(path))
        elif mode == "header":
            read_header(path)
            n = 0
        elif mode == "chunks":
            n = sum(c.shape[0] for c in iter_chunks(path, chunk_events=4096))
        else:
            from eventtransact.streaming import iter_packets, open_recording
            n = sum(p.events.shape[0] for p in iter_packets(open_recording(path, chunk_events=4096).chunks()))
        out[mode] = ["ok", n]
    except EventFormatError as e:
        out[mode] = ["EventFormatError", str(e)]
    except BaseException as e:
        out[mode] = [type(e).__name__, str(e)]
out["peak"] = _hwm()
print(json.dumps(out))
"""

PATHS = ("read", "chunks", "stream")


def run_child(path: Path, modes=PATHS, memory: int = LIMIT, timeout: float = 60) -> dict:
    """Read ``path`` in each of ``modes`` in a child (address space ``memory``, 0: unlimited); returns
    ``{mode: [outcome, event count or message], 'peak': bytes}``. A signal or a hang fails the test."""
    env = dict(os.environ, RUST_BACKTRACE="0", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(memory), ",".join(modes)],
                       capture_output=True, text=True, timeout=timeout, env=env)
    assert r.returncode == 0, f"the child died (rc={r.returncode}): {r.stderr[-800:]}"
    return json.loads(r.stdout.strip().splitlines()[-1])


def refused_everywhere(path: Path, match: str, modes=PATHS, memory: int = LIMIT, peak: int = 700 << 20,
                       timeout: float = 60) -> dict:
    """Every path ends in an EventFormatError naming the file and containing ``match``, within the memory
    limit and the deadline, with a bounded peak."""
    out = run_child(path, modes, memory, timeout)
    for mode in modes:
        kind, message = out[mode]
        assert kind == "EventFormatError" and match in message and str(path) in message, (mode, out[mode])
    assert out["peak"] < peak, f"peak {out['peak'] / 2**20:.0f} MiB"
    return out
