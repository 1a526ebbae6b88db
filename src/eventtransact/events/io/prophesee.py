"""Prophesee EVT 2.0 and EVT 3.0 (``.raw``) and DAT (``.dat``, e.g. N-CARS): '%' header lines, then words.

All three are decoded here with vectorised NumPy, chunk by chunk (the decoder state is carried across
chunks). Timestamp counters wrap (EVT 2.0: 2**34 us, EVT 3.0: 2**24 us, DAT: 2**32 us); only a step from
the upper half of the range to the lower half counts as a wrap, any other backward step is an error.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from eventtransact.events.io.common import (
    Header,
    SensorSize,
    cut_message,
    first,
    header_lines,
    read_block,
    size_from_values,
    text,
    unwrap,
)
from eventtransact.events.types import EVENT_DTYPE, EventFormatError

#: Keys that mark a '%' line as a real Prophesee header line (a lone '%' byte is too weak a magic).
_PERCENT_KEYS = re.compile(
    rb"^%\s*(evt|format|geometry|version|date|data file|\w*plugin_name|\w*integrator_name|serial_number|"
    rb"system_id|firmware_version|\w*generation|height|width|end)\b",
    re.IGNORECASE,
)
#: Sensor sizes by Prophesee HAL plugin name (the sample headers state no geometry, only the plugin).
_PLUGIN_SIZES = (
    (re.compile(r"genx320", re.IGNORECASE), (320, 320)),
    (re.compile(r"gen3|gen31", re.IGNORECASE), (640, 480)),
    (re.compile(r"gen4|gen41|imx636|imx646", re.IGNORECASE), (1280, 720)),
)
#: EVT 2.0 word types (bits 28-31): CD_OFF, CD_ON, TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED.
_EVT2_TYPES = np.array([0x0, 0x1, 0x8, 0xA, 0xE, 0xF], dtype=np.uint32)
#: EVT 3.0 word types (bits 12-15): ADDR_Y, ADDR_X, VECT_BASE_X, VECT_12, VECT_8, TIME_LOW, CONTINUED_4,
#: TIME_HIGH, EXT_TRIGGER, OTHERS, CONTINUED_12. The others (0x1, 0x9, 0xB, 0xC, 0xD) are reserved.
_EVT3_TYPES = np.array([0x0, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8, 0xA, 0xE, 0xF], dtype=np.uint16)
#: Words per step when decoding a RAW body (bounds the temporary memory).
RAW_CHUNK = 1 << 21
#: Largest x an EVT 3.0 address (11 bits) can state.
_EVT3_MAX_X = 0x7FF


# ---------------------------------------------------------------------------------------------------------
# '%' headers


def evt_version(s: str) -> str | None:
    m = re.match(r"%\s*evt\s+(\S+)", s, re.IGNORECASE)
    if m:
        v = m.group(1).strip()
        return {"2.0": "evt2", "2": "evt2", "3.0": "evt3", "3": "evt3", "2.1": "evt21"}.get(v, f"evt {v}")
    m = re.match(r"%\s*format\s+([^;\s]+)", s, re.IGNORECASE)
    if m:
        v = m.group(1).upper()
        return {"EVT2": "evt2", "EVT3": "evt3", "EVT21": "evt21"}.get(v, f"format {v}")
    return None


def percent_header_kind(head: bytes) -> str | None:
    """'evt2' / 'evt3' / 'evt21' / ... / 'dat' / 'percent' (a Prophesee '%' header of unknown kind), or
    None when no '%' line at the start of ``head`` is a known Prophesee header key."""
    known = dat = False
    for line in head.split(b"\n"):
        if not line.startswith(b"%"):
            break
        kind = evt_version(text(line))
        if kind is not None:
            return kind
        dat = dat or re.match(rb"^%\s*(data file|version)\b", line, re.IGNORECASE) is not None
        known = known or _PERCENT_KEYS.match(line) is not None
    if dat:
        return "dat"
    return "percent" if known else None


def _parse_header(lines: list[bytes], path: Path) -> tuple[str | None, SensorSize | None, str, dict]:
    """(encoding, stated size, where the size came from, extra meta) from a '%' header."""
    enc: str | None = None
    width = height = None
    geometry: SensorSize | None = None
    plugin = ""
    for line in lines:
        s = text(line)
        v = evt_version(s)
        if v is not None and enc is None:
            enc = v
        m = re.match(r"%\s*format\s+(\S+)", s, re.IGNORECASE)
        if m:
            kv = dict(part.split("=", 1) for part in m.group(1).split(";")[1:] if "=" in part)
            if "width" in kv and "height" in kv:
                geometry = size_from_values(path, "the '% format' header line", kv["width"], kv["height"])
        m = re.match(r"%\s*geometry\s+(\d+)\s*x\s*(\d+)", s, re.IGNORECASE)
        if m:
            geometry = size_from_values(path, "the '% geometry' header line", m.group(1), m.group(2))
        m = re.match(r"%\s*(width|height)\s*[:=]?\s*(\d+)\s*$", s, re.IGNORECASE)
        if m:
            if m.group(1).lower() == "width":
                width = m.group(2)
            else:
                height = m.group(2)
        m = re.match(r"%\s*plugin_name\s+(\S+)", s, re.IGNORECASE)
        if m:
            plugin = m.group(1)
    meta = {"plugin_name": plugin} if plugin else {}
    if geometry is not None:
        return enc, geometry, "header (geometry)", meta
    if width is not None and height is not None:
        return enc, size_from_values(path, "the header", width, height), "header (Width/Height)", meta
    for rx, size in _PLUGIN_SIZES:
        if plugin and rx.search(plugin):
            return enc, size, f"header (plugin_name {plugin})", meta
    return enc, None, "", meta


def _raw_layout(path: Path, want: str) -> tuple[int, Header]:
    """Check a RAW file's header and body length: (body start, header)."""
    word_bytes, label = (4, "EVT 2.0") if want == "evt2" else (2, "EVT 3.0")
    with open(path, "rb") as f:
        lines = header_lines(f, path, b"%")
        if not lines:
            raise EventFormatError(f"{path}: not a Prophesee RAW file (no '%' header; starts with {f.read(16)!r})")
        start = f.tell()
        body = os.fstat(f.fileno()).st_size - start
    enc, stated, source, meta = _parse_header(lines, path)
    if enc is not None and enc != want:
        raise EventFormatError(f"{path}: the header says the encoding is {enc!r}, not {want!r}")
    if body % word_bytes:
        raise EventFormatError(cut_message(path, label, start, body, word_bytes))
    meta["header_bytes"] = start
    return start, Header(stated, source, meta)


def evt2_header(path: Path) -> Header:
    """Sensor size from '% geometry WxH', '% format ...;width=;height=' or the HAL plugin name
    (gen3* -> 640x480, gen4*/imx636 -> 1280x720)."""
    return _raw_layout(path, "evt2")[1]


def evt3_header(path: Path) -> Header:
    """As :func:`evt2_header`."""
    return _raw_layout(path, "evt3")[1]


def _raw_words(path: Path, want: str, start: int, chunk_words: int) -> Iterator[tuple[int, np.ndarray]]:
    """(index of the first word, words) for successive chunks of a RAW body, each checked for valid types."""
    dtype, shift, types, word_bytes = ("<u4", 28, _EVT2_TYPES, 4) if want == "evt2" else ("<u2", 12, _EVT3_TYPES, 2)
    label = "EVT 2.0" if want == "evt2" else "EVT 3.0"
    valid = np.zeros(16, dtype=bool)
    valid[types] = True
    done = 0
    with open(path, "rb") as f:
        total = (os.fstat(f.fileno()).st_size - start) // word_bytes
        f.seek(start)
        while done < total:
            words = read_block(f, path, dtype, min(chunk_words, total - done), f"{label} word {done}")
            kinds = words >> shift
            bad = ~valid[kinds]
            if bad.any():
                i = done + first(bad)
                raise EventFormatError(
                    f"{path}: {label} word {i} (byte {start + word_bytes * i}) has event type "
                    f"0x{int(kinds[i - done]):X}, which is not a valid type (corrupt file?)"
                )
            yield done, words
            done += words.shape[0]


def _chunk_words(chunk_events: int, events_per_word: int = 1) -> int:
    """Words per step so that a step gives at most ``chunk_events`` events (an EVT 3.0 VECT_12 word gives up
    to 12: 1e8 events at one time fit in 17 MB of them)."""
    return max(1, min(RAW_CHUNK, chunk_events // events_per_word))


# ---------------------------------------------------------------------------------------------------------
# EVT 2.0


def _decode_evt2(words: np.ndarray, done: int, state: dict, path: Path, start: int) -> np.ndarray:
    """One chunk of EVT 2.0 words. CD_OFF/CD_ON (types 0/1): ``x`` bits 11-21, ``y`` bits 0-10, the low 6
    bits of the time in bits 22-27; TIME_HIGH (type 8): the upper 28 bits of the 34-bit us counter. Events
    before the first TIME_HIGH are dropped (counted); triggers and OTHERS are skipped."""
    kind = words >> 28
    hi_pos = np.flatnonzero(kind == 0x8)
    highs = (words[hi_pos] & 0x0FFFFFFF).astype(np.int64)
    wraps = state["wraps"] + unwrap(highs, state["high"], 1 << 28, path, "EVT 2.0 TIME_HIGH",
                                    where=_byte_labels(hi_pos, done, start, 4))
    full = (wraps << 28) | highs
    cd = np.flatnonzero(kind <= 1)
    k = np.searchsorted(hi_pos, cd, side="right") - 1
    ok = k >= 0
    if state["high"] is None:
        state["dropped"] += int(np.count_nonzero(~ok))
        cd, k = cd[ok], k[ok]
        high = full[k]
    else:
        prev_full = (state["wraps"] << 28) | state["high"]
        high = np.where(k >= 0, full[np.maximum(k, 0)] if full.shape[0] else 0, prev_full)
    w = words[cd]
    ev = np.empty(cd.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = (w >> 11) & 0x7FF
    ev["y"] = w & 0x7FF
    ev["t"] = (high << 6) | ((w >> 22) & 0x3F)
    ev["p"] = kind[cd]
    if hi_pos.shape[0]:
        state["high"], state["wraps"] = int(highs[-1]), int(wraps[-1])
    return ev


class _ByteLabels:
    """Lazy 'word i (byte b)' labels for error messages (built only for the offending word)."""

    def __init__(self, pos: np.ndarray, done: int, start: int, word_bytes: int) -> None:
        self.pos, self.done, self.start, self.word_bytes = pos, done, start, word_bytes

    def __getitem__(self, j: int) -> str:
        i = self.done + int(self.pos[j])
        return f"word {i} (byte {self.start + self.word_bytes * i})"


def _byte_labels(pos: np.ndarray, done: int, start: int, word_bytes: int) -> _ByteLabels:
    return _ByteLabels(pos, done, start, word_bytes)


def iter_evt2(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a Prophesee EVT 2.0 ``.raw`` recording, about ``chunk_events`` words at a time."""
    start, _header = _raw_layout(path, "evt2")
    state = {"high": None, "wraps": 0, "dropped": 0}
    for done, words in _raw_words(path, "evt2", start, _chunk_words(chunk_events)):
        ev = _decode_evt2(words, done, state, path, start)
        stats["events_before_time_base_dropped"] = state["dropped"]
        if ev.shape[0]:
            yield ev
    stats["events_before_time_base_dropped"] = state["dropped"]


# ---------------------------------------------------------------------------------------------------------
# EVT 3.0


def _last_before(marks: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """For each position in ``pos``, the index into the sorted ``marks`` of the last mark before it (-1: none)."""
    return np.searchsorted(marks, pos, side="right") - 1


def _evt3_state() -> dict:
    return {"high": None, "full": 0, "wraps": 0, "low": 0, "y": None, "base": None, "pol": 0}


def _decode_evt3(words: np.ndarray, state: dict, path: Path, labels=None) -> tuple[np.ndarray, int]:
    """Vectorised EVT 3.0 decoder for one chunk of words; ``state`` carries the decoder state from the previous
    chunk and is updated. Returns (events in stream order, events dropped for lack of a time base).

    State words: ADDR_Y (y), TIME_HIGH / TIME_LOW (12 + 12 bits of a 24-bit us counter; a TIME_HIGH that
    steps from the upper half of its range to the lower half counts a wrap of 2**24 us, any other backward
    step is an error), VECT_BASE_X (x base and polarity). Events: ADDR_X (one event at x with polarity
    bit 11) and VECT_12 / VECT_8 (one event per set bit i at base + i; the base then advances by 12 / 8).
    Events before the first TIME_HIGH, ADDR_Y (or VECT_BASE_X, for vectors) are dropped, as the reference
    decoder does. Trigger, OTHERS and CONTINUED words are skipped.
    """
    kind = words >> 12
    is_v12 = kind == 0x4
    hi_pos = np.flatnonzero(kind == 0x8)
    lo_pos = np.flatnonzero(kind == 0x6)
    y_pos = np.flatnonzero(kind == 0x0)
    b_pos = np.flatnonzero(kind == 0x3)
    sx = np.flatnonzero(kind == 0x2)
    vec = np.flatnonzero(is_v12 | (kind == 0x5))
    # TIME_HIGH values with wraps counted across the chunk boundary
    highs = (words[hi_pos] & 0xFFF).astype(np.int64)
    full = highs
    if highs.shape[0]:
        where = labels(hi_pos) if labels is not None else None
        wraps = state["wraps"] + unwrap(highs, state["high"], 1 << 12, path, "EVT 3.0 TIME_HIGH", where=where)
        full = (wraps << 12) | highs
    # vector words: x bases, bit masks
    steps = np.where(is_v12[vec], 12, 8)
    done = np.concatenate(([0], np.cumsum(steps)))  # steps of the vector words before each one
    masks = (words[vec] & 0xFFF).astype(np.int64) & np.where(is_v12[vec], 0xFFF, 0xFF)
    kb = _last_before(b_pos, vec)
    b_done = done[np.searchsorted(vec, b_pos)]
    has_base = kb >= 0
    base = np.where(has_base, (words[b_pos[np.maximum(kb, 0)]] & 0x7FF).astype(np.int64)
                    - b_done[np.maximum(kb, 0)] if b_pos.shape[0] else 0,
                    state["base"] if state["base"] is not None else 0) + done[:-1]
    vpol = np.where(has_base, (words[b_pos[np.maximum(kb, 0)]] >> 11) & 1 if b_pos.shape[0] else 0,
                    state["pol"])
    vok = has_base | (state["base"] is not None)
    bits = ((masks[:, None] >> np.arange(12)) & 1).astype(bool)
    rows, cols = np.nonzero(bits)
    vx = base[rows] + cols
    over = (vx > _EVT3_MAX_X) & vok[rows]
    if over.any():  # VECT words advance the base by 12 / 8 each: a run of them can push x past any address
        j = first(over)
        where = labels(vec[rows])[j] if labels is not None else f"word {int(vec[rows][j])} of the chunk"
        raise EventFormatError(
            f"{path}: EVT 3.0 vector {where} puts an event at x={int(vx[j])}, past the 11-bit address range "
            f"(0..{_EVT3_MAX_X}): the vector words since the last VECT_BASE_X advanced the base beyond the "
            "sensor (corrupt data)"
        )
    # every event: word position, x, polarity
    pos = np.concatenate((sx, vec[rows]))
    x = np.concatenate(((words[sx] & 0x7FF).astype(np.int64), vx))
    pol = np.concatenate(((words[sx] >> 11) & 1, vpol[rows]))
    ok = np.concatenate((np.ones(sx.shape[0], dtype=bool), vok[rows]))
    kh, kl, ky = _last_before(hi_pos, pos), _last_before(lo_pos, pos), _last_before(y_pos, pos)
    ok &= (kh >= 0) | (state["high"] is not None)
    ok &= (ky >= 0) | (state["y"] is not None)
    high = np.where(kh >= 0, full[np.maximum(kh, 0)] if full.shape[0] else 0, state["full"])
    low = np.where(kl >= 0, (words[lo_pos[np.maximum(kl, 0)]] & 0xFFF) if lo_pos.shape[0] else 0, state["low"])
    y = np.where(ky >= 0, (words[y_pos[np.maximum(ky, 0)]] & 0x7FF) if y_pos.shape[0] else 0,
                 state["y"] if state["y"] is not None else 0)
    order = np.argsort(pos, kind="stable")
    order = order[ok[order]]
    ev = np.empty(order.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = x[order]
    ev["y"] = y[order]
    ev["t"] = (high[order] << 12) | low[order]
    ev["p"] = pol[order]
    # carry the state over to the next chunk
    if hi_pos.shape[0]:
        state["high"], state["full"] = int(highs[-1]), int(full[-1])
        state["wraps"] = int(full[-1]) >> 12
    if lo_pos.shape[0]:
        state["low"] = int(words[lo_pos[-1]] & 0xFFF)
    if y_pos.shape[0]:
        state["y"] = int(words[y_pos[-1]] & 0x7FF)
    if b_pos.shape[0]:
        last = int(b_pos[-1])
        state["base"] = int(words[last] & 0x7FF) + int(done[-1] - done[np.searchsorted(vec, last)])
        state["pol"] = int((words[last] >> 11) & 1)
    elif state["base"] is not None:
        state["base"] += int(done[-1])
    return ev, int(ok.shape[0] - order.shape[0])


def iter_evt3(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a Prophesee EVT 3.0 ``.raw`` recording, about ``chunk_events`` words at a time.

    Not expelliarmus: its EVT 3.0 decoder (1.1.12) counts a wrap of the 12-bit TIME_LOW on top of the
    TIME_HIGH step that accompanies it, adding 4096 us at every wrap, and it rejects EXT_TRIGGER words.
    """
    start, _header = _raw_layout(path, "evt3")
    state = _evt3_state()
    stats["events_before_time_base_dropped"] = 0
    for done, words in _raw_words(path, "evt3", start, _chunk_words(chunk_events, 12)):
        ev, dropped = _decode_evt3(words, state, path, lambda pos, d=done: _byte_labels(pos, d, start, 2))
        stats["events_before_time_base_dropped"] += dropped
        if ev.shape[0]:
            yield ev


# ---------------------------------------------------------------------------------------------------------
# DAT


def _dat_layout(path: Path) -> tuple[int, int, Header]:
    """(body start, event type, header) of a DAT file, checked."""
    with open(path, "rb") as f:
        lines = header_lines(f, path, b"%")
        if not lines:
            raise EventFormatError(f"{path}: not a Prophesee DAT file (no '%' header; starts with {f.read(16)!r})")
        enc, stated, source, meta = _parse_header(lines, path)
        if enc is not None:
            raise EventFormatError(f"{path}: the header says the encoding is {enc!r} (a RAW file), not DAT")
        type_size = f.read(2)
        start = f.tell()
        body = os.fstat(f.fileno()).st_size - start
    if len(type_size) < 2:
        raise EventFormatError(f"{path}: DAT file ends right after its header (no event type/size bytes)")
    ev_type, ev_size = type_size[0], type_size[1]
    if ev_size != 8 or ev_type not in (0x00, 0x0C):
        raise EventFormatError(
            f"{path}: DAT event type 0x{ev_type:02X} with {ev_size}-byte events at byte {start - 2} is not "
            "supported (expected type 0x00 or 0x0C with 8-byte events)"
        )
    if body % 8:
        raise EventFormatError(cut_message(path, "DAT", start, body, 8))
    meta.update(header_bytes=start, dat_event_type=ev_type)
    return start, ev_type, Header(stated, source, meta)


def dat_header(path: Path) -> Header:
    """Sensor size from '% Width'/'% Height' or '% geometry' lines if present (N-CARS samples are crops of a
    304x240 ATIS and state none)."""
    return _dat_layout(path)[2]


def iter_dat(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of a DAT recording, ``chunk_events`` records at a time: 8-byte little-endian records of a
    uint32 t (us) and a uint32 with x in bits 0-13, y in 14-27, p in 28-31. The 32-bit t wraps after
    71.6 min: a step from its upper half to its lower half adds 2**32 us, any other backward step is an
    error."""
    start, _type, _header = _dat_layout(path)
    prev: int | None = None
    wraps = 0
    with open(path, "rb") as f:
        total = (os.fstat(f.fileno()).st_size - start) // 8
        f.seek(start)
        done = 0
        while done < total:
            rec = read_block(f, path, "<u4", 2 * min(chunk_events, total - done), f"DAT record {done}").reshape(-1, 2)
            t = rec[:, 0].astype(np.int64)
            w = unwrap(t, prev, 1 << 32, path, "DAT timestamp",
                       where=_RecordLabels(done, start)) + wraps
            prev, wraps = int(t[-1]), int(w[-1])
            data = rec[:, 1]
            p = data >> 28
            bad = p > 1
            if bad.any():
                i = first(bad)
                raise EventFormatError(
                    f"{path}: DAT record {done + i} (byte {start + 8 * (done + i)}) has polarity {int(p[i])}, "
                    "expected 0 or 1"
                )
            done += rec.shape[0]
            yield _dat_events(data, t, w)


class _RecordLabels:
    def __init__(self, done: int, start: int) -> None:
        self.done, self.start = done, start

    def __getitem__(self, j: int) -> str:
        i = self.done + int(j)
        return f"record {i} (byte {self.start + 8 * i})"


def _dat_events(data: np.ndarray, t: np.ndarray, wraps: np.ndarray) -> np.ndarray:
    ev = np.empty(data.shape[0], dtype=EVENT_DTYPE)
    ev["x"] = data & 0x3FFF
    ev["y"] = (data >> 14) & 0x3FFF
    ev["t"] = (wraps << 32) | t
    ev["p"] = data >> 28
    return ev
