"""Mutation fuzzing of the readers in a child process under a memory limit.

:func:`fuzz` writes mutants of one seed file per format (byte flips, cuts, insertions, deletions, biased
towards the header) and, with ``structured=``, structure-aware mutants of three families
(:data:`FAMILIES`: AEDAT 4.0 packets and header fields, EVT 3.0 vector words, HDF5 links), reads each through both paths (:func:`~eventtransact.events.io.read_events` and
:func:`~eventtransact.events.io.iter_chunks`) in a child process limited by ``resource.setrlimit
(RLIMIT_AS)``, and counts the outcomes per format and path: ``ok``, ``EventFormatError``, any other
exception (by type), a signal (a crash), or a timeout (a hang). A crash or hang is recorded against the
file being read and the child restarted after it.
"""

from __future__ import annotations

import io
import json
import os
import random
import struct
import subprocess
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Address-space limit of the child (bytes): enough for NumPy, h5py and aedat, not for a 4 GiB packet.
CHILD_MEMORY = 2 << 30

_CHILD = r"""
import json, resource, sys, time
def _hwm():  # peak RSS of this process image (ru_maxrss survives exec)
    line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024
limit = int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import numpy as np
from eventtransact.events import EventFormatError
from eventtransact.events.io import iter_chunks, read_events
jobs = json.loads(open(sys.argv[1]).read())
out = open(sys.argv[3], "a", buffering=1)
for i, fmt, path in jobs:
    for mode in ("read", "chunks"):
        out.write(json.dumps(["start", i, mode]) + "\n")
        try:
            if mode == "read":
                read_events(path, format=fmt)
            else:
                for _ in iter_chunks(path, format=fmt, chunk_events=997):
                    pass
            outcome = "ok"
        except EventFormatError as e:
            outcome = "EventFormatError" if path in str(e) else "EventFormatError without the file name"
        except MemoryError:
            outcome = "MemoryError"
        except BaseException as e:
            outcome = type(e).__name__
        out.write(json.dumps(["done", i, mode, outcome]) + "\n")
peak = _hwm()
out.write(json.dumps(["peak", peak]) + "\n")
"""


def _npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _events(n: int, w: int, h: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dtype = np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")])
    ev = np.empty(n, dtype=dtype)
    ev["x"], ev["y"] = rng.integers(0, w, n), rng.integers(0, h, n)
    ev["t"], ev["p"] = np.cumsum(rng.integers(0, 50, n)), rng.integers(0, 2, n)
    return ev


def _aedat3_bytes() -> bytes:
    rng = random.Random(3)
    out = [b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DVS128\r\n#!END-HEADER\r\n"]
    for k in range(6):
        evs = [(((rng.randrange(128) << 17) | (rng.randrange(128) << 2) | (rng.randrange(2) << 1) | 1), 1000 * k + i)
               for i in range(40)]
        out.append(struct.pack("<hhiiiiii", 1, 1, 8, 4, k // 3, 40, 40, 40))
        out.extend(struct.pack("<Ii", d, ts) for d, ts in evs)
        out.append(struct.pack("<hhiiiiii", 0, 1, 8, 4, 0, 1, 1, 1) + struct.pack("<Ii", rng.getrandbits(32), 0))
    return b"".join(out)


def _hdf5_bytes() -> bytes:
    import h5py

    ev = _events(300, 32, 32, 1)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as h:
        g = h.create_group("events")
        for k in "xytp":
            g.create_dataset(k, data=ev[k], compression="gzip" if k == "t" else None)
        g.attrs["sensor_size"] = (32, 32)
    return buf.getvalue()


def _npz_bytes() -> bytes:
    ev = _events(300, 64, 48, 2)
    buf = io.BytesIO()
    np.savez_compressed(buf, x=ev["x"], y=ev["y"], t=ev["t"], p=ev["p"], sensor_size=np.array([64, 48]))
    return buf.getvalue()


def _prefix(data: bytes, marker: bytes, keep: int, record: int, extra: int = 0) -> bytes:
    pos = 0
    while data[pos : pos + 1] == marker:
        pos = data.index(b"\n", pos) + 1
    pos += extra
    return data[: pos + (keep // record) * record]


def seeds(data: Path | None) -> dict[str, tuple[str, bytes]]:
    """Format -> (suffix, seed bytes): prefixes of the real recordings in ``data`` where present, else
    synthetic files (the array formats and AEDAT 3.1 are always synthetic)."""
    out = {
        "aedat3": (".aedat", _aedat3_bytes()),
        "npy": (".npy", _npy_bytes(_events(300, 128, 100))),
        "npz": (".npz", _npz_bytes()),
        "hdf5": (".h5", _hdf5_bytes()),
    }
    if data is not None and data.is_dir():
        real = {
            "aedat2": (".aedat", "dvs128_human_actions/alex_walking_again.aedat", b"#", 16_000, 8, 0),
            "aedat4": (".aedat4", "davis346_aedat4/davis.aedat4", None, 0, 0, 0),
            "nmnist": (".bs2", "nmnist_small/1.bs2", None, 0, 0, 0),
            "evt2": (".raw", "prophesee_samples/evt2_test_sparklers.raw", b"%", 20_000, 4, 0),
            "evt3": (".raw", "prophesee_samples/evt3_test_pedestrians.raw", None, 0, 0, 0),
            "dat": (".dat", "prophesee_samples/NCARS_obj_004397_td.dat", None, 0, 0, 0),
        }
        for fmt, (suffix, rel, marker, keep, record, extra) in real.items():
            p = data / rel
            if p.is_file():
                b = p.read_bytes()
                out[fmt] = (suffix, _prefix(b, marker, keep, record, extra) if marker else b)
    return dict(sorted(out.items()))


def mutate(data: bytes, rng: random.Random) -> bytes:
    """1-4 random byte flips, cuts, insertions or deletions (half of them in the first 4 KiB)."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not b:
            break
        i = rng.randrange(min(len(b), 4096) if rng.random() < 0.5 else len(b))
        op = rng.choice(("flip", "flip", "flip", "cut", "insert", "delete"))
        if op == "flip":
            b[i] = rng.randrange(256)
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 24)))
        else:
            del b[i : i + rng.randint(1, 24)]
    return bytes(b)


# ---------------------------------------------------------------------------------------------------------
# structure-aware mutants


def _aedat4_bytes(compression: int = 0, n_packets: int = 6) -> bytes:
    """A small AEDAT 4.0 file (one 64x48 events stream, ``n_packets`` packets of 50 events, a data table at
    the end), uncompressed (0) or as zstd raw blocks (3)."""
    xml = (b'<dv version="2.0"><node name="outInfo" path="/mainloop/Recorder/outInfo/"><node name="0" '
           b'path="/mainloop/Recorder/outInfo/0/"><attr key="compression" type="string">NONE</attr><attr '
           b'key="typeIdentifier" type="string">EVTS</attr><node name="info" path="/mainloop/Recorder/outInfo/0/'
           b'info/"><attr key="sizeX" type="int">64</attr><attr key="sizeY" type="int">48</attr></node></node>'
           b'</node></dv>')
    ev = _events(50 * n_packets, 64, 48, 4)
    ev["t"] += 1000
    packets = []
    for k in range(n_packets):
        rec = np.zeros(50, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "u1"), ("pad", "V3")])
        part = ev[50 * k : 50 * (k + 1)]
        rec["t"], rec["x"], rec["y"], rec["on"] = part["t"], part["x"], part["y"], part["p"]
        body = struct.pack("<I4sHHHxxxxxxiII", 20, b"EVTS", 6, 8, 4, 12, 8, 0) + struct.pack("<I", 50) + rec.tobytes()
        flat = struct.pack("<I", len(body)) + body
        if compression in (3, 4):
            flat = struct.pack("<IBB", 0xFD2FB528, 0, 0x38) + ((len(flat) << 3) | 1).to_bytes(3, "little") + flat
        packets.append(struct.pack("<iI", 0, len(flat)) + flat)

    def header(table: int) -> bytes:
        buf = bytearray(44)
        struct.pack_into("<I4sHHHHH", buf, 0, 24, b"IOHE", 10, 20, 4, 8, 16)
        struct.pack_into("<iiqI", buf, 24, 16, compression, table, 4)
        buf += struct.pack("<I", len(xml)) + xml + b"\0"
        buf += bytes(-len(buf) % 4)
        return b"#!AER-DAT4.0\r\n" + struct.pack("<I", len(buf)) + bytes(buf)

    body = b"".join(packets)
    return header(len(header(-1)) + len(body)) + body + bytes(32)


def _aedat4_fields(b: bytes) -> tuple[dict[str, int], list[tuple[int, int]]]:
    """Byte positions of the IOHeader's compression and dataTablePosition fields (where present) and the
    packets as (offset, size) up to the data table or the end."""
    size = struct.unpack_from("<I", b, 14)[0]
    head = b[18 : 18 + size]
    fields: dict[str, int] = {}
    try:
        root = struct.unpack_from("<I", head, 0)[0]
        vt = root - struct.unpack_from("<i", head, root)[0]
        vsize = struct.unpack_from("<H", head, vt)[0]
        for name, k in (("compression", 0), ("table", 1)):
            if vsize >= 6 + 2 * k:
                off = struct.unpack_from("<H", head, vt + 4 + 2 * k)[0]
                if off:
                    fields[name] = 18 + root + off
    except struct.error:
        pass
    table = struct.unpack_from("<q", b, fields["table"])[0] if "table" in fields else -1
    end = table if 0 < table <= len(b) else len(b)
    pos, packets = 18 + size, []
    while pos + 8 <= end:
        n = struct.unpack_from("<I", b, pos + 4)[0]
        packets.append((pos, n))
        pos += 8 + n
    return fields, packets


def _zstd_rle(blocks: int, prefix: bytes = b"") -> bytes:
    out = bytearray(struct.pack("<IBB", 0xFD2FB528, 0, 0x38))
    out += (len(prefix) << 3).to_bytes(3, "little") + prefix
    for j in range(blocks):
        out += (((128 << 10) << 3) | 2 | (j == blocks - 1)).to_bytes(3, "little") + b"\0"
    return bytes(out)


def mutate_aedat4(data: bytes, rng: random.Random) -> bytes:
    """1-3 structure-aware changes of an AEDAT 4.0 file: packet sizes and stream ids, the data table
    position, the compression, packet payloads replaced by decompression bombs or corrupt frames, event
    counts, packets dropped, repeated or swapped, the stream description nested deeper; sometimes followed
    by byte mutations."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        fields, packets = _aedat4_fields(bytes(b))
        op = rng.choice(("size", "size", "stream", "table", "table", "compression", "bomb", "bomb", "count",
                         "drop", "repeat", "swap", "deep"))
        if not packets and op not in ("table", "compression", "deep"):
            op = "table"
        k = rng.randrange(len(packets)) if packets else 0
        if op == "size":
            pos, n = packets[k]
            new = rng.choice((0, 1, n - 1, n + 1, n + rng.randint(2, 4096), 0xFFFFFFFF, 0x7FFFFFFF, rng.getrandbits(32)))
            struct.pack_into("<I", b, pos + 4, new & 0xFFFFFFFF)
        elif op == "stream":
            struct.pack_into("<i", b, packets[k][0], rng.choice((-1, 1, 2, 5, 1 << 20)))
        elif op == "table" and "table" in fields:
            bounds = [p for p, _n in packets] or [len(b)]
            new = rng.choice((-2, 0, 1, rng.choice(bounds) + rng.randint(-9, 9), len(b) + rng.randint(0, 99),
                              rng.getrandbits(40)))
            struct.pack_into("<q", b, fields["table"], new)
        elif op == "compression" and "compression" in fields:
            struct.pack_into("<i", b, fields["compression"], rng.choice((0, 1, 2, 3, 4, 5, 9, -1)))
        elif op == "bomb":
            pos, n = packets[k]
            kind = rng.choice(("zstd", "zstd", "lz4", "cut"))
            if kind == "zstd":
                payload = _zstd_rle(rng.choice((1, 600, 32 * 1024)))
                if "compression" in fields:
                    struct.pack_into("<i", b, fields["compression"], rng.choice((3, 4)))
            elif kind == "lz4":
                block = bytes([0x1F, 0, 1, 0]) + b"\xff" * rng.choice((16, 4096, 16380))
                payload = struct.pack("<IBBB", 0x184D2204, 0x60, 0x70, 0) + (
                    struct.pack("<I", len(block)) + block) * rng.choice((1, 20)) + bytes(4)
                if "compression" in fields:
                    struct.pack_into("<i", b, fields["compression"], rng.choice((1, 2)))
            else:
                payload = bytes(b[pos + 8 : pos + 8 + n])[: rng.randint(0, max(n - 1, 0))]
            b[pos : pos + 8 + n] = struct.pack("<iI", struct.unpack_from("<i", b, pos)[0], len(payload)) + payload
        elif op == "count":
            pos, n = packets[k]
            if n >= 40:  # the element count of an uncompressed EventPacket sits at byte 36 of the payload
                struct.pack_into("<I", b, pos + 8 + 36, rng.choice((0, 51, 1 << 16, 110_000_000, 0xFFFFFFFF)))
        elif op in ("drop", "repeat"):
            pos, n = packets[k]
            piece = bytes(b[pos : pos + 8 + n])
            b[pos : pos + 8 + n] = piece * (0 if op == "drop" else rng.randint(2, 5))
        elif op == "swap" and len(packets) > 1:
            (p1, n1), (p2, n2) = sorted(rng.sample(packets, 2))
            first, second = bytes(b[p1 : p1 + 8 + n1]), bytes(b[p2 : p2 + 8 + n2])
            b[p2 : p2 + 8 + n2] = first
            b[p1 : p1 + 8 + n1] = second
        elif op == "deep":
            size = struct.unpack_from("<I", b, 14)[0]
            head = bytes(b[18 : 18 + size])
            at = head.find(b"</dv>")
            if at > 0:
                depth = rng.choice((10, 70, 5000, 20_000))
                nested = b"<n>" * depth + b"</n>" * depth
                length_pos = head.rfind(b"<dv") - 4
                if length_pos >= 0:
                    new_head = bytearray(head[:at] + nested + head[at:])
                    struct.pack_into("<I", new_head, length_pos, struct.unpack_from("<I", head, length_pos)[0]
                                     + len(nested))
                    new_head += bytes(-len(new_head) % 4)
                    b[14 : 18 + size] = struct.pack("<I", len(new_head)) + bytes(new_head)
    out = bytes(b)
    return mutate(out, rng) if rng.random() < 0.25 else out


def _evt3_seed_words(data: Path | None) -> bytes:
    """An EVT 3.0 file: the real sample where present, else synthetic words with vectors."""
    p = None if data is None else data / "prophesee_samples/evt3_test_pedestrians.raw"
    if p is not None and p.is_file():
        return p.read_bytes()
    words = [0x8000 | 1]
    rng = random.Random(5)
    for k in range(300):
        words += [0x6000 | (k * 13 % 4096), 0x0000 | rng.randrange(480), 0x3000 | rng.randrange(600),
                  0x4000 | rng.getrandbits(12), 0x5000 | rng.getrandbits(8), 0x2000 | rng.randrange(640)]
        if k % 50 == 49:
            words.append(0x8000 | (2 + k // 50))
    return b"% evt 3.0\n% geometry 640x480\n" + np.array(words, dtype="<u2").tobytes()


def mutate_evt3(data: bytes, rng: random.Random) -> bytes:
    """1-3 changes to an EVT 3.0 file's words: runs of VECT_12 / VECT_8 words (up to 20,000) pushing the x base
    past the address range, VECT_BASE_X set near 2047 or removed, vector bursts at one time, TIME_HIGH values
    stepped back or far ahead, word types swapped among the vector types; sometimes followed by byte mutations."""
    start = 0
    while data[start : start + 1] == b"%":
        start = data.index(b"\n", start) + 1
    body = len(data) - start
    words = np.frombuffer(data[start : start + body - body % 2], dtype="<u2").copy()
    for _ in range(rng.randint(1, 3)):
        n = words.shape[0]
        i = rng.randrange(n + 1)
        op = rng.choice(("run", "run", "base", "nobase", "burst", "time", "type"))
        if op == "run":
            kind = rng.choice((0x4000, 0x5000))
            m = rng.choice((1, 12, 171, 2000, 6000, 20_000))
            mask = rng.choice((0, 0xFFF, 1, 0x800))
            words = np.insert(words, i, np.full(m, kind | (mask & (0xFFF if kind == 0x4000 else 0xFF)), dtype="<u2"))
        elif op == "base":
            bases = np.flatnonzero((words >> 12) == 0x3)
            j = int(rng.choice(bases)) if bases.shape[0] else min(i, n - 1)
            if n:
                words[j] = 0x3000 | (rng.getrandbits(1) << 11) | rng.choice((2035, 2040, 2047, rng.randrange(2048)))
        elif op == "nobase":
            words = words[(words >> 12) != 0x3]
        elif op == "burst":
            m = rng.choice((10, 1000, 30_000))
            group = np.array([0x3000 | rng.randrange(1200), *([0x4FFF] * 8)], dtype="<u2")
            words = np.insert(words, i, np.tile(group, m))
        elif op == "time":
            highs = np.flatnonzero((words >> 12) == 0x8)
            if highs.shape[0]:
                j = int(rng.choice(highs))
                words[j] = 0x8000 | rng.choice((0, 0xFFF, (int(words[j]) & 0xFFF) - 1 & 0xFFF, rng.getrandbits(12)))
        elif n:
            vec = np.flatnonzero(np.isin(words >> 12, (0x3, 0x4, 0x5)))
            if vec.shape[0]:
                j = int(rng.choice(vec))
                words[j] = (rng.choice((0x3, 0x4, 0x5)) << 12) | (int(words[j]) & 0xFFF)
    out = data[:start] + words.tobytes()
    return mutate(out, rng) if rng.random() < 0.25 else out


def hdf5_link_mutant(path: Path, rng: random.Random, tmpdir: Path) -> None:
    """Write an HDF5 recording at ``path`` whose events group or columns are reached through links: external
    links (to another recording, a missing file, a FIFO, itself), soft links (to other columns, dangling,
    cyclic, to an external link), or hard links (which must read); sometimes byte-mutated afterwards."""
    import h5py

    ev = _events(200, 32, 32, rng.randrange(1000))
    other = tmpdir / f"link_target_{rng.randrange(1 << 30)}.h5"
    if not other.exists():
        with h5py.File(other, "w") as h:
            g = h.create_group("events")
            for k in "xytp":
                g[k] = ev[k]
    fifo = tmpdir / "link_fifo.h5"
    if not fifo.exists():
        os.mkfifo(fifo)
    with h5py.File(path, "w") as h:
        data = h.create_group("data")
        for k in "xytp":
            data[k] = ev[k]
        data.attrs["sensor_size"] = (32, 32)
        kind = rng.choice(("external_group", "external_column", "external_fifo", "external_self", "external_missing",
                           "soft_group", "soft_column", "soft_dangling", "soft_cycle", "soft_to_external", "hard",
                           "root_links"))
        target = {"external_fifo": str(fifo), "external_self": str(path),
                  "external_missing": str(tmpdir / "missing.h5")}.get(kind, str(other))
        if kind == "external_group":
            h["events"] = h5py.ExternalLink(target, "/events")
        elif kind.startswith("external"):
            g = h.create_group("events")
            links = rng.sample("xytp", rng.randint(1, 4))
            for k in "xytp":
                g[k] = h5py.ExternalLink(target, f"/events/{k}") if k in links else ev[k]
        elif kind == "soft_group":
            h["events"] = h5py.SoftLink("/data")
        elif kind == "soft_column":
            g = h.create_group("events")
            for k in "xytp":
                g[k] = h5py.SoftLink(f"/data/{rng.choice('xytp')}") if rng.random() < 0.5 else ev[k]
            if all(isinstance(g.get(k, getlink=True), h5py.HardLink) for k in "xytp"):
                del g["x"]
                g["x"] = h5py.SoftLink("/data/x")
        elif kind == "soft_dangling":
            h["events"] = h5py.SoftLink("/nowhere")
        elif kind == "soft_cycle":
            h["events"] = h5py.SoftLink("/loop")
            h["loop"] = h5py.SoftLink("/events")
        elif kind == "soft_to_external":
            h["ext"] = h5py.ExternalLink(str(other), "/events")
            h["events"] = h5py.SoftLink("/ext")
        elif kind == "hard":
            h["events"] = data
        else:
            for k in "xytp":
                h[k] = h5py.ExternalLink(target, f"/events/{k}") if rng.random() < 0.5 else h5py.SoftLink(f"/data/{k}")
    if rng.random() < 0.2:
        path.write_bytes(mutate(path.read_bytes(), rng))


#: Structure-aware families: name -> (format read as, suffix).
FAMILIES = {"aedat4 packets": ("aedat4", ".aedat4"), "evt3 vectors": ("evt3", ".raw"), "hdf5 links": ("hdf5", ".h5")}


def _structured(family: str, k: int, rng: random.Random, tmpdir: Path, data: Path | None, path: Path) -> None:
    if family == "aedat4 packets":
        real = None if data is None else data / "davis346_aedat4/davis.aedat4"
        choice = k % 3
        base = real.read_bytes() if choice == 2 and real is not None and real.is_file() else _aedat4_bytes(3 * choice)
        path.write_bytes(mutate_aedat4(base, rng))
    elif family == "evt3 vectors":
        path.write_bytes(mutate_evt3(_evt3_seed_words(data), rng))
    else:
        hdf5_link_mutant(path, rng, tmpdir)


@dataclass
class FuzzReport:
    """Outcome counts per format and path (``read``: read_events, ``chunks``: iter_chunks)."""

    files: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)
    peak_rss_bytes: int = 0
    memory_limit_bytes: int = CHILD_MEMORY
    timeout_s: float = 0.0

    def unexpected(self) -> dict[str, dict[str, dict[str, int]]]:
        """The outcomes other than ``ok`` and ``EventFormatError``."""
        bad: dict[str, dict[str, dict[str, int]]] = {}
        for fmt, modes in self.outcomes.items():
            for mode, counts in modes.items():
                odd = {k: v for k, v in counts.items() if k not in ("ok", "EventFormatError")}
                if odd:
                    bad.setdefault(fmt, {})[mode] = odd
        return bad

    def as_dict(self) -> dict:
        return {"files": self.files, "outcomes": self.outcomes, "peak_rss_bytes": self.peak_rss_bytes,
                "memory_limit_bytes": self.memory_limit_bytes, "timeout_s": self.timeout_s}


def _run_child(jobs: list, log: Path, memory: int, timeout: float) -> tuple[int | None, str]:
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(jobs, f)
    env = dict(os.environ, RUST_BACKTRACE="0", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, f.name, str(memory), str(log)], capture_output=True,
                           text=True, timeout=timeout, env=env)
        return r.returncode, r.stderr[-500:]
    except subprocess.TimeoutExpired:
        return None, "timeout"
    finally:
        os.unlink(f.name)


def fuzz(per_format: int, data: Path | None, *, seed: int = 0, memory: int = CHILD_MEMORY,
         timeout: float = 60.0, formats: list[str] | None = None, structured: int = 0,
         families: list[str] | None = None) -> FuzzReport:
    """Fuzz every reader (or ``formats``) with ``per_format`` mutants each and every structure-aware family
    of :data:`FAMILIES` (or ``families``) with ``structured`` mutants each; see the module docstring.
    ``timeout``: seconds one child may run before the file being read counts as a hang."""
    rng = random.Random(seed)
    report = FuzzReport(memory_limit_bytes=memory, timeout_s=timeout)
    with tempfile.TemporaryDirectory(prefix="fuzz_readers_") as tmp:
        tmpdir = Path(tmp)
        jobs = []
        labels: list[str] = []  # the report row of each job (a format, or a structure-aware family)
        for fmt, (suffix, base) in seeds(data).items():
            if per_format <= 0 or (formats is not None and fmt not in formats):
                continue
            report.files[fmt] = per_format
            report.outcomes[fmt] = {"read": {}, "chunks": {}}
            for k in range(per_format):
                p = tmpdir / f"{fmt}_{k}{suffix}"
                p.write_bytes(mutate(base, rng))
                jobs.append([len(jobs), fmt, str(p)])
                labels.append(fmt)
        for family, (fmt, suffix) in FAMILIES.items():
            if structured <= 0 or (families is not None and family not in families):
                continue
            report.files[family] = structured
            report.outcomes[family] = {"read": {}, "chunks": {}}
            for k in range(structured):
                p = tmpdir / f"{family.replace(' ', '_')}_{k}{suffix}"
                _structured(family, k, rng, tmpdir, data, p)
                jobs.append([len(jobs), fmt, str(p)])
                labels.append(family)
        log = tmpdir / "log.jsonl"
        counts: dict[tuple[str, str], Counter] = {}
        todo = jobs
        while todo:
            log.write_text("")
            rc, err = _run_child(todo, log, memory, timeout)
            started: tuple[int, str] | None = None
            finished = -1
            for line in log.read_text().splitlines():
                rec = json.loads(line)
                if rec[0] == "start":
                    started = (rec[1], rec[2])
                elif rec[0] == "done":
                    counts.setdefault((labels[rec[1]], rec[2]), Counter())[rec[3]] += 1
                    started = None
                    if rec[2] == "chunks":
                        finished = rec[1]
                else:
                    report.peak_rss_bytes = max(report.peak_rss_bytes, int(rec[1]))
            if rc == 0:
                break
            # a crash or a hang: charge it to the file being read, then go on after it
            what = "timeout" if rc is None else (f"signal {-rc}" if rc < 0 else f"exit {rc}")
            if started is not None:
                i, mode = started
                counts.setdefault((labels[i], mode), Counter())[what] += 1
                nxt = i + 1
            else:
                nxt = finished + 1
                if nxt < len(jobs):
                    counts.setdefault((labels[nxt], "read"), Counter())[what + " (" + err.strip()[:80] + ")"] += 1
                    nxt += 1
            todo = [j for j in jobs if j[0] >= nxt]
        for (fmt, mode), c in counts.items():
            report.outcomes[fmt][mode] = dict(sorted(c.items()))
    return report
