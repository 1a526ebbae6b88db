"""Every reader, whole-file and chunked, over mutated files in a child process under a memory limit:
the only outcomes allowed are a stream and an EventFormatError naming the file; no signal, no hang, no
other exception, and a bounded peak memory. (``benchmarks/fuzz_readers.py`` runs the same, larger.)"""

from __future__ import annotations

from pathlib import Path

from eventtransact.events.io import REGISTRY
from eventtransact.events.io.fuzz import CHILD_MEMORY, fuzz, mutate, seeds

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


def test_mutations_change_the_seeds() -> None:
    import random

    rng = random.Random(1)
    for _fmt, (_suffix, seed) in seeds(None).items():
        assert sum(mutate(seed, rng) != seed for _ in range(20)) >= 18


def test_fuzz_every_reader_in_a_memory_limited_child() -> None:
    report = fuzz(12, DATA if DATA.is_dir() else None, seed=7, timeout=120)
    expected = set(REGISTRY) if DATA.is_dir() else {"aedat3", "npy", "npz", "hdf5"}
    assert set(report.files) == expected
    for fmt, modes in report.outcomes.items():
        for mode in ("read", "chunks"):
            assert sum(modes[mode].values()) == report.files[fmt], (fmt, mode, modes[mode])
    assert report.unexpected() == {}, report.unexpected()
    assert 0 < report.peak_rss_bytes < CHILD_MEMORY // 2
