"""N-MNIST / N-Caltech101 ATIS 40-bit events (``.bin``, slayer's ``.bs2``)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from eventtransact.events.io.common import Header, cut_message, events_from, read_block
from eventtransact.events.types import EventFormatError


def _nmnist_size(path: Path) -> int:
    size = os.path.getsize(path)
    if size % 5:
        raise EventFormatError(cut_message(path, "N-MNIST", 0, size, 5))
    return size


def nmnist_header(path: Path) -> Header:
    """N-MNIST has no header: the sensor is 34x34 (pass ``sensor_size`` for other ATIS data sets)."""
    _nmnist_size(path)
    return Header((34, 34), "format (N-MNIST 34x34)", {})


def iter_nmnist(path: Path, chunk_events: int, stats: dict) -> Iterator[np.ndarray]:
    """Events of an N-MNIST / ATIS recording, ``chunk_events`` records at a time.

    5 bytes per event: ``x = byte0``, ``y = byte1``, ``p = byte2 >> 7``,
    ``t = ((byte2 & 0x7F) << 16) | (byte3 << 8) | byte4`` (us). As in tonic's ``read_mnist_file``, a record
    with ``y == 240`` is a timestamp-overflow marker (adds 2**13 us to all later events) and is dropped;
    markers are counted across chunks. A file that holds only zero bytes is refused.
    """
    # Own decoder rather than tonic.io.read_mnist_file (same bit layout): on a cut file tonic's strided slices
    # differ in length, so it drops the partial record silently or fails with a bare NumPy broadcasting error.
    size = _nmnist_size(path)
    overflows = 0
    leading_zeros = True
    stats.setdefault("overflow_markers", 0)
    done = 0
    with open(path, "rb") as f:
        while done < size:
            raw = read_block(f, path, np.uint8, min(5 * chunk_events, size - done), f"N-MNIST record {done // 5}")
            done += raw.shape[0]
            if leading_zeros:
                if raw.any():
                    leading_zeros = False
                elif done >= size:
                    raise EventFormatError(f"{path}: the file holds only zero bytes (not an N-MNIST recording)")
            r = raw.reshape(-1, 5)
            t = ((r[:, 2].astype(np.int64) & 0x7F) << 16) | (r[:, 3].astype(np.int64) << 8) | r[:, 4]
            x, y, p = r[:, 0], r[:, 1], r[:, 2] >> 7
            marker = y == 240
            n_markers = int(np.count_nonzero(marker))
            if overflows or n_markers:
                t = t + ((overflows + np.cumsum(marker)) << 13)
            if n_markers:
                keep = ~marker
                x, y, p, t = x[keep], y[keep], p[keep], t[keep]
                overflows += n_markers
                stats["overflow_markers"] += n_markers
            yield events_from(x, y, t, p)
