"""Event I/O: one module per format family, one registry, one decoder per format for files and streams.

=========  =====================================================  ==================================
format     file                                                   decoded by
=========  =====================================================  ==================================
aedat2     jAER AEDAT 2.0 ``.aedat`` (DVS128)                     :mod:`.aedat` (NumPy)
aedat3     iniVation AEDAT 3.1 ``.aedat`` (polarity events)       :mod:`.aedat` (NumPy)
aedat4     iniVation AEDAT 4.0 ``.aedat4``                        :mod:`.aedat` (PyPI ``aedat``, Rust)
nmnist     N-MNIST / ATIS 40-bit ``.bin`` / ``.bs2``              :mod:`.atis` (NumPy)
evt2       Prophesee EVT 2.0 ``.raw``                             :mod:`.prophesee` (NumPy)
evt3       Prophesee EVT 3.0 ``.raw``                             :mod:`.prophesee` (NumPy)
dat        Prophesee DAT ``.dat`` (e.g. N-CARS)                   :mod:`.prophesee` (NumPy)
npy        ``.npy``: structured (x, y, t, p) or tonic DVSGesture  :mod:`.arrays` (NumPy, no pickles)
npz        ``.npz``: key ``events`` or arrays x, y, t, p          :mod:`.arrays` (NumPy, no pickles)
hdf5       ``.h5`` / ``.hdf5``: x, y, t, p at the root or         :mod:`.arrays` (h5py)
           under ``events``, or a compound ``events``
=========  =====================================================  ==================================

Each format is a :class:`Format` in :data:`REGISTRY` with ``header(path)`` (the sensor size it states) and
``iter_chunks(path, chunk_events, stats)``. :func:`iter_chunks` streams any recording in bounded memory;
:func:`read_events` is ``finish(concat(iter_chunks(...)))``: the same chunks, validated once
(coordinates inside the sensor, ``p`` in {0, 1}, ``t >= 0`` and sorted unless ``sort=True``). Events are
:data:`~eventtransact.events.EVENT_DTYPE` (``t`` in us, ``p`` 0 = OFF, 1 = ON, origin top left).

Limits (hostile files): a stated or inferred sensor beyond 4096x4096 (``max_sensor_size=`` or
``$EVENTTRANSACT_MAX_SENSOR_SIZE=WxH``), more than 2**30 events (``$EVENTTRANSACT_MAX_EVENTS``; also the
largest array dimension), a container declaring over 256 times its size on disk, unwritten HDF5 datasets,
HDF5 soft and external links, AEDAT 4.0 packets that decompress to more than 64 MiB or declare more events
than they hold, a data table the decoder would not land on, a stream description nested more than 64 deep,
EVT 3.0 vectors past the 11-bit address range, times at or beyond 2**53 us, recordings that start with zero
bytes in place of events and files that change while they are read are refused with
:class:`~eventtransact.events.EventFormatError`. Running out of memory is
:class:`~eventtransact.events.EventResourceError` (a ``MemoryError``): a limit of the process, not the file.
"""

from eventtransact.events.io.common import (
    MAX_EVENTS,
    MAX_EVENTS_ENV,
    MAX_SENSOR_ENV,
    MAX_SENSOR_SIZE,
    READ_CHUNK_EVENTS,
    Header,
    max_events,
    max_sensor_size,
)
from eventtransact.events.io.reading import READERS, finish, iter_chunks, read_events, read_header
from eventtransact.events.io.registry import (
    ALIASES,
    FORMATS,
    REGISTRY,
    SUFFIXES,
    Format,
    detect_format,
    get_format,
)

read_aedat2 = READERS["aedat2"]
read_aedat3 = READERS["aedat3"]
read_aedat4 = READERS["aedat4"]
read_nmnist = READERS["nmnist"]
read_evt2 = READERS["evt2"]
read_evt3 = READERS["evt3"]
read_dat = READERS["dat"]
read_npy = READERS["npy"]
read_npz = READERS["npz"]
read_hdf5 = READERS["hdf5"]

__all__ = [
    "ALIASES",
    "FORMATS",
    "MAX_EVENTS",
    "MAX_EVENTS_ENV",
    "MAX_SENSOR_ENV",
    "MAX_SENSOR_SIZE",
    "READERS",
    "READ_CHUNK_EVENTS",
    "REGISTRY",
    "SUFFIXES",
    "Format",
    "Header",
    "detect_format",
    "finish",
    "get_format",
    "iter_chunks",
    "max_events",
    "max_sensor_size",
    "read_aedat2",
    "read_aedat3",
    "read_aedat4",
    "read_dat",
    "read_events",
    "read_evt2",
    "read_evt3",
    "read_hdf5",
    "read_header",
    "read_nmnist",
    "read_npy",
    "read_npz",
]
