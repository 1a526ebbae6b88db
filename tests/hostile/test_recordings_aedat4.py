"""AEDAT 4.0 files that bypass the packet check or expand without bound: a data table the decoder never
lands on, packets that decompress (zstd, LZ4) to gigabytes or declare more events than they hold, and a
stream description nested deeper than the decoder's XML parser survives. Every case is read through
``read_events``, ``iter_chunks`` and the streaming source in a child under a 1 GiB address-space limit and
a deadline, and must end in an EventFormatError naming the file and the field."""

from __future__ import annotations

import numpy as np
import pytest
from hostile_support import (
    aedat4,
    description,
    event_packet,
    events,
    io_header,
    lz4_bomb,
    packet,
    refused_everywhere,
    run_child,
    zstd_bomb,
    zstd_raw,
)

from eventtransact.events.io import iter_chunks, read_events

EV = events(700)
PACKETS = [packet(0, event_packet(EV[:400])), packet(0, event_packet(EV[400:]))]
ZSTD_FIRST = packet(0, zstd_raw(event_packet(EV[:400])))
FIRST = len(io_header())  # where the first packet starts


@pytest.mark.parametrize("compression, wrap", [(0, lambda b: b), (3, zstd_raw), (4, zstd_raw)])
def test_valid_synthetic_files_pass_the_checks(tmp_path, compression, wrap) -> None:
    p = aedat4(tmp_path / "ok.aedat4", [packet(0, wrap(event_packet(EV[:400]))), packet(0, wrap(event_packet(EV[400:])))],
               compression=compression, table="end")
    s = read_events(p)
    assert s.sensor_size == (64, 48) and np.array_equal(s.events["t"], EV["t"]) and np.array_equal(s.events["x"], EV["x"])
    assert np.array_equal(np.concatenate(list(iter_chunks(p, chunk_events=100)))["y"], EV["y"])
    out = run_child(p)
    assert out["read"] == ["ok", 700] and out["chunks"] == ["ok", 700] and out["stream"] == ["ok", 700]


# ---------------------------------------------------------------------------------------------------------
# dataTablePosition: the decoder stops only on landing exactly on it


def test_data_table_before_the_first_packet(tmp_path) -> None:
    """dataTablePosition = 1: the old check stopped at byte 1 (no packet checked), the decoder read on and
    allocated the 4 GiB the next packet declares."""
    huge = packet(0, b"")[:4] + (0xFFFFFF00).to_bytes(4, "little")
    p = aedat4(tmp_path / "table1.aedat4", [*PACKETS, huge], table=1)
    refused_everywhere(p, "dataTablePosition = 1 lies before the first packet")


def test_data_table_inside_a_packet(tmp_path) -> None:
    p = aedat4(tmp_path / "table_mid.aedat4", PACKETS, table=FIRST + 100)
    refused_everywhere(p, "AEDAT 4.0 packet 0 at byte")
    refused_everywhere(p, "remain before the data table")


def test_data_table_past_the_end_of_a_cut_file(tmp_path) -> None:
    p = aedat4(tmp_path / "table_past.aedat4", PACKETS, table=FIRST + sum(map(len, PACKETS)) + 4096)
    refused_everywhere(p, "past the end of the file")


def test_data_table_at_the_end_of_the_packets_is_read(tmp_path) -> None:
    p = aedat4(tmp_path / "table_end.aedat4", PACKETS, table="end")
    p.write_bytes(p.read_bytes() + b"\x00" * 64)  # the table's bytes, never decoded as packets
    assert len(read_events(p)) == 700


# ---------------------------------------------------------------------------------------------------------
# decompression bombs and declared event counts


def test_zstd_packet_of_128_kib_expanding_to_4_gib(tmp_path) -> None:
    bomb = zstd_bomb(b"", 32 * 1024)  # 32 Ki RLE blocks of 128 KiB: 4 GiB from 128 KiB
    assert len(bomb) < 140_000
    p = aedat4(tmp_path / "zstd_bomb.aedat4", [ZSTD_FIRST, packet(0, bomb)], compression=3)
    refused_everywhere(p, "AEDAT 4.0 packet 1 at byte")
    refused_everywhere(p, "(stream 0, 131,081 bytes of zstd data) decompresses to more than 67,108,864 bytes")


def test_zstd_packet_declaring_110_million_events(tmp_path) -> None:
    """A 55 KB packet: an EventPacket header declaring 110 M events, then RLE blocks of zeros (1.76 GB)."""
    head = event_packet(EV[:0], declared=110_000_000)
    bomb = zstd_bomb(head, 110_000_000 * 16 // (128 << 10) + 1)
    assert len(bomb) < 60_000
    p = aedat4(tmp_path / "declared.aedat4", [packet(0, bomb)], compression=4)
    refused_everywhere(p, "zstd (high) data) decompresses to more than 67,108,864 bytes")


def test_uncompressed_packet_declaring_more_events_than_it_holds(tmp_path) -> None:
    p = aedat4(tmp_path / "declared_raw.aedat4", [packet(0, event_packet(EV[:10], declared=110_000_000))])
    refused_everywhere(p, "events packet 0 at byte")
    refused_everywhere(p, "declares 110,000,000 events, but its 200 bytes hold at most 12")


def test_lz4_packet_expanding_past_the_limit(tmp_path) -> None:
    p = aedat4(tmp_path / "lz4_bomb.aedat4", [packet(0, lz4_bomb(17))], compression=1)
    refused_everywhere(p, "bytes of LZ4 data) decompresses to more than 67,108,864 bytes")


def test_a_bomb_in_another_stream_is_refused_too(tmp_path) -> None:
    """The decoder decompresses every packet, whatever its stream, before it looks at the stream id."""
    p = aedat4(tmp_path / "imu_bomb.aedat4", [ZSTD_FIRST, packet(5, zstd_bomb(b"", 1024))], compression=3)
    refused_everywhere(p, "(stream 5, ")


@pytest.mark.parametrize("payload, match", [
    (b"\x28\xb5\x2f\xfd\x00\x38" + (((10 << 3) | (3 << 1) | 1).to_bytes(3, "little")) + bytes(10), "(type 3)"),
    (b"\x28\xb5\x2f\xfd\x08", "sets its reserved bit"),
    (b"ZSTD!", "no zstd frame at byte 0"),
    (b"\x28\xb5\x2f\xfd\x00\x38" + (((1000 << 3) | 1).to_bytes(3, "little")) + bytes(10), "declares 1,000 bytes"),
])
def test_malformed_zstd_is_refused_before_the_decoder(tmp_path, payload, match) -> None:
    p = aedat4(tmp_path / "bad_zstd.aedat4", [packet(0, payload)], compression=3)
    refused_everywhere(p, "is not valid zstd data")
    refused_everywhere(p, match)


def test_unknown_compression_is_refused(tmp_path) -> None:
    p = aedat4(tmp_path / "comp9.aedat4", PACKETS, compression=9)
    refused_everywhere(p, "header states compression 9, expected one of 0 (none)", modes=("header", "read", "chunks"))


# ---------------------------------------------------------------------------------------------------------
# the stream description


def test_stream_description_nested_20000_deep(tmp_path) -> None:
    """The decoder's XML parser recursed into it and overflowed the stack (SIGSEGV) in read_header."""
    p = aedat4(tmp_path / "deep.aedat4", PACKETS, xml=description(depth=20_000))
    refused_everywhere(p, "stream description nests XML elements more than 64 deep",
                       modes=("header", "read", "chunks", "stream"), memory=0)


def test_stream_description_nested_60_deep_is_read(tmp_path) -> None:
    p = aedat4(tmp_path / "nested.aedat4", PACKETS, xml=description(depth=55))
    assert len(read_events(p)) == 700


def test_stream_description_that_is_not_xml(tmp_path) -> None:
    p = aedat4(tmp_path / "notxml.aedat4", PACKETS, xml=description()[:-6])
    refused_everywhere(p, "stream description is not well-formed XML", modes=("header", "read", "chunks"))
