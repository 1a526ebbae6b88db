"""AEDAT 2.0 (jAER, DVS128), AEDAT 3.1 (cAER, e.g. DVS Gesture) and AEDAT 4.0 (DV; decoded by PyPI ``aedat``).

Each format: ``<name>_header(path) -> Header`` and ``iter_<name>(path, chunk_events, stats)`` yielding
:data:`EVENT_DTYPE` chunks in file order; ``stats`` receives counts found while decoding.
"""

from __future__ import annotations

import os
import re
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from eventtransact.events.io.common import (
    HEADER_LIMIT,
    INT16_MAX,
    PASS_THROUGH,
    Header,
    cut_message,
    events_from,
    first,
    header_lines,
    read_block,
    size_from_values,
    text,
)
from eventtransact.events.types import EVENT_DTYPE, EventFormatError

# ---------------------------------------------------------------------------------------------------------
# AEDAT 2.0 (jAER, DVS128)

_DVS128_HW = re.compile(r"davis|dvs240|dvs346|dvxplorer|cochlea", re.IGNORECASE)


def _aedat2_layout(path: Path) -> tuple[int, str, str]:
    """Check a jAER AEDAT 2.0 file's header and body length: body offset, chip and hardware interface."""
    with open(path, "rb") as f:
        lines = header_lines(f, path, b"#")
        if not lines or not lines[0].startswith(b"#!AER-DAT2.0"):
            head = lines[0][:40] if lines else f.read(16)
            raise EventFormatError(f"{path}: not a jAER AEDAT 2.0 file (starts with {head!r}, "
                                   "expected '#!AER-DAT2.0')")
        start = f.tell()
        texts = [text(line) for line in lines]
        chip = next((t.split(":", 1)[1].strip() for t in texts if t.lower().startswith("# aechip:")), "")
        hw = next((t.split(":", 1)[1].strip() for t in texts if t.lower().startswith("# hardwareinterface:")), "")
        if chip and _DVS128_HW.search(chip.rsplit(".", 1)[-1]):
            raise EventFormatError(f"{path}: AEDAT 2.0 from chip {chip!r}: only DVS128 addresses are supported")
        body = os.fstat(f.fileno()).st_size - start
    if body % 8:
        raise EventFormatError(cut_message(path, "AEDAT 2.0", start, body, 8))
    return start, chip, hw


def aedat2_header(path: Path) -> Header:
    """A DVS128 (128x128) AEDAT 2.0 file: its chip, hardware interface and body offset."""
    start, chip, hw = _aedat2_layout(path)
    meta = {"orientation": "upright: x = 127 - addr_x, y = 127 - addr_y", "header_bytes": start,
            "chip": chip, "hardware_interface": hw}
    return Header((128, 128), "format (DVS128)", meta)


def decode_aedat2(raw: np.ndarray, path: Path, start: int, first_record: int = 0) -> tuple[np.ndarray, int]:
    """DVS128 records (big-endian uint32 address, timestamp pairs; record ``first_record`` of the body at
    byte ``start``) -> upright events and the number of external events dropped.

    ``x = 127 - ((addr >> 1) & 0x7F)``, ``y = 127 - ((addr >> 8) & 0x7F)``, ``p = addr & 1``: the DVS128's
    address origin is the bottom right of the image. Bit 15 marks external events (dropped); higher bits
    are an error.
    """
    addr = raw[0::2].astype(np.uint32)  # native byte order, contiguous: the arithmetic below runs on it
    high = addr > 0xFFFF
    if high.any():
        j = first(high)
        i = first_record + j
        raise EventFormatError(
            f"{path}: record {i} (byte {start + 8 * i}) has address 0x{int(addr[j]):08X}, "
            "which sets bits above the 16-bit DVS128 address (corrupt file, or not a DVS128 recording)"
        )
    a = addr.astype(np.int16)  # 16 bits from here on
    ts = raw[1::2]
    ext = a < 0  # bit 15: an external event
    n_ext = int(np.count_nonzero(ext))
    if n_ext:
        a, ts = a[~ext], ts[~ext]
    ev = np.empty(a.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = 127 - ((a >> 1) & 0x7F)
    ev["y"] = 127 - ((a >> 8) & 0x7F)
    ev["p"] = a & 1
    ev["t"] = ts
    return ev, n_ext


def iter_aedat2(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a jAER AEDAT 2.0 DVS128 recording, ``chunk_events`` records at a time."""
    start = _aedat2_layout(path)[0]
    stats.setdefault("external_events_dropped", 0)
    with open(path, "rb") as f:
        records = (os.fstat(f.fileno()).st_size - start) // 8
        f.seek(start)
        record = 0
        while record < records:
            raw = read_block(f, path, ">u4", 2 * min(chunk_events, records - record), f"AEDAT 2.0 record {record}")
            ev, n_ext = decode_aedat2(raw, path, start, record)
            stats["external_events_dropped"] += n_ext
            record += raw.shape[0] // 2
            yield ev


# ---------------------------------------------------------------------------------------------------------
# AEDAT 3.1 (cAER)

_AEDAT3_SOURCES = (
    (re.compile(r"DVS128|DAVIS128", re.IGNORECASE), (128, 128)),
    (re.compile(r"DAVIS240|DVS240", re.IGNORECASE), (240, 180)),
    (re.compile(r"DAVIS346|DVS346", re.IGNORECASE), (346, 260)),
    (re.compile(r"DAVIS640", re.IGNORECASE), (640, 480)),
)
_AEDAT3_HEADER = struct.Struct("<hhiiiiii")


def _aedat3_layout(path: Path) -> tuple[int, str]:
    with open(path, "rb") as f:
        lines = header_lines(f, path, b"#", end=b"#!END-HEADER")
        if not lines or not lines[0].startswith(b"#!AER-DAT3.1"):
            head = lines[0][:40] if lines else f.read(16)
            raise EventFormatError(f"{path}: not an AEDAT 3.1 file (starts with {head!r}, expected '#!AER-DAT3.1')")
        if not lines[-1].startswith(b"#!END-HEADER"):
            raise EventFormatError(f"{path}: AEDAT 3.1 header has no '#!END-HEADER' line")
        start = f.tell()
    texts = [text(line) for line in lines]
    source = next((t.split(":", 1)[1].strip() for t in texts if re.match(r"#-?Source\s+\d+:", t)), "")
    return start, source


def aedat3_header(path: Path) -> Header:
    """An AEDAT 3.1 file: the sensor named by its '#Source N: <camera>' line (DVS128, DAVIS240/346/640)."""
    start, source = _aedat3_layout(path)
    stated = next((size for rx, size in _AEDAT3_SOURCES if rx.search(source)), None)
    return Header(stated, f"header (source {source!r})", {"source_camera": source, "header_bytes": start})


def _aedat3_polarity(data: np.ndarray, overflows: list[int], counts: list[int], path: Path, done: int) -> np.ndarray:
    words = data.view("<u4")
    word, ts = words[0::2], words[1::2]
    neg = ts > 0x7FFFFFFF
    if neg.any():
        i = first(neg)
        raise EventFormatError(f"{path}: polarity event {done + i} has a negative timestamp {int(ts[i]) - 2**32}")
    ovf = np.repeat(np.asarray(overflows, dtype=np.int64), counts)
    valid = (word & 1).astype(bool)
    if not valid.all():
        word, ts, ovf = word[valid], ts[valid], ovf[valid]
    return events_from((word >> 17) & 0x7FFF, (word >> 2) & 0x7FFF, (ovf << 31) | ts, (word >> 1) & 1)


def iter_aedat3(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Polarity events of an AEDAT 3.1 recording, a few packets (about ``chunk_events`` events) at a time.

    Packets: a 28-byte little-endian header (eventType, eventSource int16; eventSize, eventTSOffset,
    eventTSOverflow, eventCapacity, eventNumber, eventValid int32) and ``eventNumber * eventSize`` bytes.
    Polarity events (type 1, 8 bytes): uint32 data with ``valid = data & 1``, ``p = (data >> 1) & 1``,
    ``y = (data >> 2) & 0x7FFF``, ``x = (data >> 17) & 0x7FFF``, and an int32 timestamp;
    ``t = (eventTSOverflow << 31) | timestamp``. Invalid events and other packet types are skipped; no axis
    flip (cAER's origin is already top left).
    """
    start, _source = _aedat3_layout(path)
    stats.setdefault("packets", 0)
    parts: list[np.ndarray] = []
    overflows: list[int] = []
    counts: list[int] = []
    pending = done = 0
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size - start
        f.seek(start)
        off = 0
        while off < size:
            head = f.read(28)
            if len(head) < 28:
                raise EventFormatError(
                    f"{path}: AEDAT 3.1 packet header at byte {start + off} is cut after {len(head)} of 28 bytes"
                )
            etype, _src, esize, ets_off, ovf, _cap, enum, _valid = _AEDAT3_HEADER.unpack(head)
            if esize <= 0 or enum < 0 or ovf < 0:
                raise EventFormatError(
                    f"{path}: AEDAT 3.1 packet at byte {start + off} has an invalid header "
                    f"(eventSize={esize}, eventNumber={enum}, eventTSOverflow={ovf})"
                )
            nbytes = esize * enum
            if off + 28 + nbytes > size:
                raise EventFormatError(
                    f"{path}: AEDAT 3.1 packet at byte {start + off} promises {nbytes} bytes of events, only "
                    f"{size - off - 28} remain (file truncated?)"
                )
            if etype == 1 and enum:
                if esize != 8 or ets_off != 4:
                    raise EventFormatError(
                        f"{path}: AEDAT 3.1 polarity packet at byte {start + off} has eventSize={esize}, "
                        f"eventTSOffset={ets_off} (expected 8 and 4)"
                    )
                parts.append(read_block(f, path, np.uint8, nbytes, f"AEDAT 3.1 packet at byte {start + off}: its events"))
                overflows.append(ovf)
                counts.append(enum)
                pending += enum
            else:
                f.seek(nbytes, os.SEEK_CUR)
            off += 28 + nbytes
            stats["packets"] += 1
            if pending >= chunk_events:
                yield _aedat3_polarity(np.concatenate(parts), overflows, counts, path, done)
                done += pending
                parts, overflows, counts, pending = [], [], [], 0
    if parts:
        yield _aedat3_polarity(np.concatenate(parts), overflows, counts, path, done)


# ---------------------------------------------------------------------------------------------------------
# AEDAT 4.0 (DV) — PyPI `aedat` (Rust), after checking the header and the packet framing here


#: Deepest element nesting of the stream description handed to the decoder (real files nest 5 levels; the
#: decoder's XML parser recurses per level and overflows the stack at some thousands).
AEDAT4_MAX_XML_DEPTH = 64
#: Most bytes one packet may decompress to (4 Mi events of 16 bytes): the decoder decompresses each packet
#: whole into memory before anything is checked, so this is bounded here first.
AEDAT4_MAX_PACKET_BYTES = 64 << 20
#: IOHeader ``compression`` values the decoder knows.
AEDAT4_COMPRESSIONS = {0: "none", 1: "LZ4", 2: "LZ4 (high)", 3: "zstd", 4: "zstd (high)"}


class _TooDeep(Exception):
    pass


def _check_description(path: Path, xml: str) -> None:
    """Refuse a stream description that is not well-formed XML or nests deeper than AEDAT4_MAX_XML_DEPTH
    (expat, which does not recurse, parses it first)."""
    from xml.parsers import expat

    parser = expat.ParserCreate()
    depth = 0

    def start(_name, _attrs) -> None:
        nonlocal depth
        depth += 1
        if depth > AEDAT4_MAX_XML_DEPTH:
            raise _TooDeep

    def end(_name) -> None:
        nonlocal depth
        depth -= 1

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(xml, True)
    except _TooDeep:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 stream description nests XML elements more than {AEDAT4_MAX_XML_DEPTH} deep "
            f"(line {parser.CurrentLineNumber}; real descriptions nest 5): not handed to the decoder, whose "
            "parser recurses on every level"
        ) from None
    except expat.ExpatError as e:
        raise EventFormatError(f"{path}: AEDAT 4.0 stream description is not well-formed XML ({e})") from None


def _aedat4_io_header(path: Path, f: BinaryIO) -> tuple[int, int, int]:
    """Check the AEDAT 4.0 IOHeader; return (first packet's offset, data table position or -1, compression).

    The header is a size-prefixed flatbuffer (file identifier 'IOHE'; fields compression,
    dataTablePosition, infoNode), which the decoder reads unchecked; so its offsets, the compression, the
    stream description's encoding (the decoder aborts on one that is not UTF-8) and its XML nesting are
    checked here first.
    """
    magic = f.read(14)
    if not magic.startswith(b"#!AER-DAT4.0"):
        raise EventFormatError(f"{path}: not an AEDAT 4.0 file (starts with {magic!r}, expected '#!AER-DAT4.0')")
    offset = f.tell()
    prefix = f.read(4)
    if len(prefix) < 4:
        raise EventFormatError(f"{path}: AEDAT 4.0 file ends inside its header")
    (size,) = struct.unpack("<I", prefix)
    buf = f.read(size) if size <= HEADER_LIMIT else b""
    if len(buf) != size or size < 12:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 header at byte {offset} claims {size} bytes, file holds {len(buf)} of them"
        )

    def get(pos: int, fmt: str = "<I") -> int:
        if pos < 0 or pos + struct.calcsize(fmt) > size:
            raise EventFormatError(f"{path}: AEDAT 4.0 header is malformed (offset {pos} outside its {size} bytes)")
        return struct.unpack_from(fmt, buf, pos)[0]

    if buf[4:8] != b"IOHE":
        raise EventFormatError(f"{path}: AEDAT 4.0 header lacks the 'IOHE' identifier (has {buf[4:8]!r})")
    root = get(0)
    vtable = root - get(root, "<i")
    vsize = get(vtable, "<H")
    comp_field = get(vtable + 4, "<H") if vsize >= 6 else 0  # field 0: compression (int32)
    compression = get(root + comp_field, "<i") if comp_field else 0
    if compression not in AEDAT4_COMPRESSIONS:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 header states compression {compression}, expected one of "
            f"{', '.join(f'{k} ({v})' for k, v in AEDAT4_COMPRESSIONS.items())}"
        )
    table_field = get(vtable + 6, "<H") if vsize >= 8 else 0  # field 1: dataTablePosition (int64)
    table = get(root + table_field, "<q") if table_field else -1
    info_field = get(vtable + 8, "<H") if vsize >= 10 else 0  # field 2: infoNode
    if info_field == 0:
        raise EventFormatError(f"{path}: AEDAT 4.0 header has no stream description")
    string = root + info_field + get(root + info_field)
    length = get(string)
    if string + 4 + length > size:
        raise EventFormatError(f"{path}: AEDAT 4.0 header's stream description runs past the header")
    try:
        xml = buf[string + 4:string + 4 + length].decode("utf-8")
    except UnicodeDecodeError as e:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 stream description is not valid UTF-8 (byte {offset + 4 + string + 4 + e.start}); "
            "not handed to the decoder, which would abort on it"
        ) from e
    _check_description(path, xml)
    return offset + 4 + size, table, compression


def _aedat4_data_end(path: Path, first_packet: int, table: int, file_size: int) -> int:
    """Where the packets end: the data table, or the end of the file when there is none (-1) or when the
    table lies past it (a cut file: the packets are then walked to the end, and the cut is reported). The
    decoder stops only on landing exactly on the table, so a table before the first packet is refused."""
    if table < 0 or table > file_size:
        return file_size
    if table < first_packet:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 header's dataTablePosition = {table} lies before the first packet (byte "
            f"{first_packet}); the decoder would miss it and read on"
        )
    return table


def _aedat4_check_packets(path: Path) -> tuple[int, int, int]:
    """Walk the packet framing (int32 stream id, uint32 size, then ``size`` bytes) up to the data table or
    the end of the file; return (first packet's offset, where the packets end, compression). A packet that
    declares more bytes than remain, or that runs past the data table (the decoder would then miss the
    table and read on), is refused here: the decoder allocates the declared size first and aborts the
    interpreter when that fails."""
    with open(path, "rb") as f:
        start, table, compression = _aedat4_io_header(path, f)
        end = _aedat4_data_end(path, start, table, os.fstat(f.fileno()).st_size)
        where = "the data table" if end == table else "the end of the file"
        pos = start
        k = 0
        while pos < end:
            f.seek(pos)
            head = f.read(8)
            if len(head) < 8 or pos + 8 > end:
                raise EventFormatError(
                    f"{path}: AEDAT 4.0 packet {k} header at byte {pos} is cut ({end - pos} byte(s) before "
                    f"{where}; file truncated?)"
                )
            stream_id, size = struct.unpack("<iI", head)
            if pos + 8 + size > end:
                raise EventFormatError(
                    f"{path}: AEDAT 4.0 packet {k} at byte {pos} (stream {stream_id}) declares {size:,} bytes, "
                    f"only {end - pos - 8:,} remain before {where} (file truncated or corrupt)"
                )
            pos += 8 + size
            k += 1
    if table > end:
        raise EventFormatError(
            f"{path}: AEDAT 4.0 header places the data table at byte {table:,}, past the end of the file "
            f"({end:,} bytes): file truncated"
        )
    return start, end, compression


def _u32(b: bytes, i: int) -> int:
    return int.from_bytes(b[i : i + 4], "little")


class _Bad(Exception):
    pass


def _lz4_bound(b: bytes, limit: int) -> int:
    """An upper bound of what LZ4 frames ``b`` decompress to (stops once past ``limit``)."""
    i = total = 0
    n = len(b)
    while i < n:
        if i + 4 > n:
            raise _Bad(f"LZ4 frame header cut at byte {i}")
        magic = _u32(b, i)
        if 0x184D2A50 <= magic <= 0x184D2A5F:  # skippable frame
            i += 8 + _u32(b, i + 4)
            continue
        if magic != 0x184D2204 or i + 7 > n:
            raise _Bad(f"no LZ4 frame at byte {i} (magic 0x{magic:08X})")
        flg, bd = b[i + 4], b[i + 5]
        block_max = {4: 64 << 10, 5: 256 << 10, 6: 1 << 20, 7: 4 << 20}.get((bd >> 4) & 7)
        if flg >> 6 != 1 or block_max is None:
            raise _Bad(f"LZ4 frame at byte {i} has an invalid descriptor (FLG 0x{flg:02X}, BD 0x{bd:02X})")
        i += 7 + (8 if flg & 0x08 else 0) + (4 if flg & 0x01 else 0)
        check = 4 if flg & 0x10 else 0
        while True:
            if i + 4 > n:
                raise _Bad(f"LZ4 block header cut at byte {i}")
            size = _u32(b, i)
            i += 4
            if size == 0:
                break
            raw, size = size >> 31, size & 0x7FFFFFFF
            if size > block_max or i + size + check > n:
                raise _Bad(f"LZ4 block at byte {i - 4} declares {size:,} bytes (block maximum {block_max:,}, "
                           f"{n - i:,} left)")
            # an LZ4 sequence turns each byte of a match length into at most 255 output bytes
            total += size if raw else min(block_max, 255 * size + 64)
            i += size + check
            if total > limit:
                return total
        i += 4 if flg & 0x04 else 0
    return total


def _zstd_bound(b: bytes, limit: int) -> int:
    """An upper bound of what zstd frames ``b`` decompress to (stops once past ``limit``): raw and RLE
    blocks state their size, a compressed block gives at most the block maximum (<= 128 KiB)."""
    i = total = 0
    n = len(b)
    while i < n:
        if i + 5 > n:
            raise _Bad(f"zstd frame header cut at byte {i}")
        magic = _u32(b, i)
        if 0x184D2A50 <= magic <= 0x184D2A5F:  # skippable frame
            i += 8 + _u32(b, i + 4)
            continue
        if magic != 0xFD2FB528:
            raise _Bad(f"no zstd frame at byte {i} (magic 0x{magic:08X})")
        fhd = b[i + 4]
        i += 5
        single, fcs_flag = (fhd >> 5) & 1, fhd >> 6
        if fhd & 0x08:
            raise _Bad(f"zstd frame header at byte {i - 5} sets its reserved bit")
        window = 0
        if not single:
            if i >= n:
                raise _Bad("zstd window descriptor cut")
            exp, mantissa = b[i] >> 3, b[i] & 7
            base = 1 << (10 + exp)
            window = base + (base >> 3) * mantissa
            i += 1
        i += (0, 1, 2, 4)[fhd & 3]
        fcs_size = (single, 2, 4, 8)[fcs_flag]
        if i + fcs_size > n:
            raise _Bad("zstd frame header cut")
        fcs = int.from_bytes(b[i : i + fcs_size], "little") + (256 if fcs_size == 2 else 0)
        i += fcs_size
        block_max = min(fcs if single else window, 128 << 10)
        while True:
            if i + 3 > n:
                raise _Bad(f"zstd block header cut at byte {i}")
            head = int.from_bytes(b[i : i + 3], "little")
            i += 3
            kind, size = (head >> 1) & 3, head >> 3
            body = 1 if kind == 1 else size
            if kind == 3 or size > max(block_max, 1) or i + body > n:
                raise _Bad(f"zstd block at byte {i - 3} (type {kind}) declares {size:,} bytes (block maximum "
                           f"{block_max:,}, {n - i:,} left)")
            total += block_max if kind == 2 else size
            i += body
            if total > limit:
                return total
            if head & 1:
                break
        i += 4 if fhd & 0x04 else 0
    return total


def _declared_events(data: bytes) -> int | None:
    """The element count an uncompressed, size-prefixed EventPacket flatbuffer declares (None: unreadable)."""
    try:
        root = 4 + _u32(data, 4)
        vtable = root - struct.unpack_from("<i", data, root)[0]
        vsize = struct.unpack_from("<H", data, vtable)[0]
        field = struct.unpack_from("<H", data, vtable + 4)[0] if vsize >= 6 else 0
        if not field:
            return None
        vec = root + field + _u32(data, root + field)
        return struct.unpack_from("<I", data, vec)[0]
    except struct.error:
        return None


def _aedat4_packet_checks(path: Path, start: int, end: int, compression: int, event_streams: set[int]
                          ) -> Iterator[int]:
    """Check each packet, in file order, before the decoder reads it: what it decompresses to is bounded
    (by its frame and block headers, without decompressing) by :data:`AEDAT4_MAX_PACKET_BYTES`, and an
    uncompressed events packet may not declare more events than its bytes hold. Yields each packet's index
    once checked."""
    limit = AEDAT4_MAX_PACKET_BYTES
    name = AEDAT4_COMPRESSIONS[compression]
    with open(path, "rb") as f:
        f.seek(start)
        pos = start
        k = 0
        while pos < end:
            head = f.read(8)
            if len(head) < 8:
                raise EventFormatError(f"{path}: AEDAT 4.0 packet {k} header at byte {pos} is cut (the file "
                                       "shrank while being read?)")
            stream_id, size = struct.unpack("<iI", head)
            data = f.read(size) if pos + 8 + size <= end else b""
            if len(data) != size:
                raise EventFormatError(f"{path}: AEDAT 4.0 packet {k} at byte {pos} declares {size:,} bytes, "
                                       f"{len(data):,} were read (the file shrank while being read?)")
            try:
                if compression == 0:
                    bound = size
                elif compression in (1, 2):
                    bound = _lz4_bound(data, limit)
                else:
                    bound = _zstd_bound(data, limit)
            except _Bad as e:
                raise EventFormatError(
                    f"{path}: AEDAT 4.0 packet {k} at byte {pos} (stream {stream_id}) is not valid {name} data: {e}"
                ) from None
            if bound > limit:
                raise EventFormatError(
                    f"{path}: AEDAT 4.0 packet {k} at byte {pos} (stream {stream_id}, {size:,} bytes of {name} "
                    f"data) decompresses to more than {limit:,} bytes, the most one packet may hold (a "
                    "decompression bomb or a corrupt packet): not handed to the decoder, which decompresses "
                    "a whole packet into memory"
                )
            if compression == 0 and stream_id in event_streams:
                declared = _declared_events(data)
                if declared is not None and 16 * declared > size:
                    raise EventFormatError(
                        f"{path}: AEDAT 4.0 events packet {k} at byte {pos} declares {declared:,} events, but its "
                        f"{size:,} bytes hold at most {size // 16:,} (16 bytes each): corrupt packet"
                    )
            yield k
            pos += 8 + size
            k += 1


def _aedat4_decoder(path: Path, *, packets: bool):
    """An ``aedat.Decoder`` and its streams, after checking the IOHeader (and, if ``packets``, the framing
    of every packet, which must precede iterating the decoder)."""
    import aedat

    layout = None
    if packets:
        layout = _aedat4_check_packets(path)
    else:
        with open(path, "rb") as f:
            _aedat4_io_header(path, f)
    try:
        decoder = aedat.Decoder(str(path))
        streams = decoder.id_to_stream()
    except PASS_THROUGH:
        raise
    except BaseException as e:  # RuntimeError or pyo3_runtime.PanicException
        raise EventFormatError(
            f"{path}: the aedat decoder cannot read this file at all ({type(e).__name__}: {e})"
        ) from e
    return decoder, streams, layout


def aedat4_header(path: Path) -> Header:
    """An AEDAT 4.0 file: its events stream with the lowest id (width/height give the sensor size)."""
    _decoder, streams, _layout = _aedat4_decoder(path, packets=False)
    ids = sorted(i for i, s in streams.items() if s.get("type") == "events")
    others = sorted({str(s.get("type")) for s in streams.values()} - {"events"})
    stated = None
    if ids:
        info = streams[ids[0]]
        if info.get("width") and info.get("height"):
            stated = size_from_values(path, "the events stream", info["width"], info["height"])
    meta = {"event_stream_id": ids[0] if ids else None, "other_streams": others}
    return Header(stated, "file (events stream)", meta)


def _aedat4_chunk(packets: list[np.ndarray], path: Path, done: int) -> np.ndarray:
    """The decoder's packets (fields t uint64, x, y uint16, on bool) copied once into one EVENT_DTYPE chunk."""
    ev = np.empty(sum(int(c.shape[0]) for c in packets), dtype=EVENT_DTYPE)
    o = 0
    for c in packets:
        m = int(c.shape[0])
        if m == 0:
            continue
        for name in ("x", "y"):
            if int(c[name].max()) > INT16_MAX:
                j = first(c[name] > INT16_MAX)
                raise EventFormatError(f"{path}: event {done + o + j} has {name}={int(c[name][j])}, outside any sensor")
        if int(c["t"].max()) > np.iinfo(np.int64).max:
            raise EventFormatError(f"{path}: event timestamps beyond the int64 range near event {done + o}")
        seg = ev[o : o + m]
        seg["x"] = c["x"]
        seg["y"] = c["y"]
        seg["t"] = c["t"]
        seg["p"] = c["on"]
        o += m
    return ev


def iter_aedat4(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of an AEDAT 4.0 recording's first events stream, a few packets (about ``chunk_events``
    events) at a time; frames, IMU samples and triggers are skipped. Decoder failures, including Rust
    panics, become :class:`EventFormatError`."""
    decoder, streams, (start, end, compression) = _aedat4_decoder(path, packets=True)
    ids = sorted(i for i, s in streams.items() if s.get("type") == "events")
    stats.setdefault("packets", 0)
    if not ids:
        return
    sid = ids[0]
    parts: list[np.ndarray] = []
    pending = done = 0
    k = -1
    it = iter(decoder)
    checks = _aedat4_packet_checks(path, start, end, compression, set(ids))
    while True:
        if next(checks, None) is None:  # the packet the decoder reads next, checked first; past the last one
            break  # checked (a file grown since) the decoder is not called: the end-of-read check reports it
        try:
            packet = next(it, None)
        except PASS_THROUGH:
            raise
        except BaseException as e:
            raise EventFormatError(
                f"{path}: the aedat decoder failed after {k + 1} packet(s) ({type(e).__name__}: {e})"
            ) from e
        if packet is None:
            break
        k += 1
        if packet.get("stream_id") == sid and "events" in packet:
            parts.append(packet["events"])
            pending += int(parts[-1].shape[0])
            stats["packets"] += 1
            if pending >= chunk_events:
                yield _aedat4_chunk(parts, path, done)
                done += pending
                parts, pending = [], 0
    if parts:
        yield _aedat4_chunk(parts, path, done)
