"""The fuzzer's structure-aware families (AEDAT 4.0 packets and header fields, EVT 3.0 vector words, HDF5
links) in a memory-limited child: every mutant reads or ends in an EventFormatError naming the file; no
other exception, no signal, no hang. (``benchmarks/fuzz_readers.py`` runs them larger.)"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
from hostile_support import DATA

from eventtransact.events.io import read_events
from eventtransact.events.io.fuzz import (
    CHILD_MEMORY,
    FAMILIES,
    _aedat4_bytes,
    _aedat4_fields,
    _evt3_seed_words,
    fuzz,
    mutate_aedat4,
    mutate_evt3,
)


def test_the_seeds_of_the_families_read(tmp_path: Path) -> None:
    for compression in (0, 3):
        p = tmp_path / f"seed{compression}.aedat4"
        p.write_bytes(_aedat4_bytes(compression))
        assert len(read_events(p)) == 300
        fields, packets = _aedat4_fields(p.read_bytes())
        assert set(fields) == {"compression", "table"} and len(packets) == 6
    p = tmp_path / "seed.raw"
    p.write_bytes(_evt3_seed_words(None))
    assert len(read_events(p)) > 3000


def test_structure_aware_mutations_change_the_structure() -> None:
    rng = random.Random(3)
    seed = _aedat4_bytes(0)
    changed = [mutate_aedat4(seed, rng) for _ in range(40)]
    assert sum(m != seed for m in changed) >= 36
    assert any(len(m) < len(seed) for m in changed) and any(len(m) > len(seed) for m in changed)
    evt = _evt3_seed_words(None)
    bodies = [mutate_evt3(evt, rng)[29:] for _ in range(40)]
    words = [np.frombuffer(b[: len(b) // 2 * 2], dtype="<u2") for b in bodies]
    assert any(np.count_nonzero(w >> 12 == 0x4) > 2000 for w in words)  # long VECT_12 runs


def test_structure_aware_families_in_a_memory_limited_child() -> None:
    report = fuzz(0, DATA if DATA.is_dir() else None, seed=11, structured=10, timeout=120)
    assert set(report.files) == set(FAMILIES) and all(n == 10 for n in report.files.values())
    for family, modes in report.outcomes.items():
        for mode in ("read", "chunks"):
            assert sum(modes[mode].values()) == 10, (family, mode, modes[mode])
            assert modes[mode].get("EventFormatError", 0) >= 1, (family, mode, modes[mode])
    assert report.unexpected() == {}, report.unexpected()
    assert 0 < report.peak_rss_bytes < CHILD_MEMORY // 2
