"""The embedded default data set: synthetic DVS gesture recordings from the simulator.

Recordings are generated once (``prepare_data``), deterministically from fixed per-split seeds, into the
event cache (:class:`~eventtransact.data.cache.GeneratedSource`: the same checked, atomically written
entries as decoded files) under ``root``; later runs and DataLoader workers memory-map them.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

from eventtransact.data.base import EventDataModule
from eventtransact.data.cache import GeneratedSource, fill_cache
from eventtransact.data.dataset import Recording
from eventtransact.data.synthetic_scenes import GESTURE_CLASSES, simulate_gesture

#: Bump when the simulator's output changes, so old caches are not reused.
SIMULATOR_VERSION = 1
_SPLIT_OFFSET = {"train": 0, "val": 1_000_000, "test": 2_000_000}


class SyntheticGesturesDataModule(EventDataModule):
    """Synthetic gestures (:data:`~eventtransact.data.synthetic_scenes.GESTURE_CLASSES`), no download needed.

    Args:
        root: cache folder for the generated recordings.
        train_per_class, val_per_class, test_per_class: recordings per class in each split.
        sensor_size: simulated sensor (width, height).
        duration_us: recording length; ``None`` draws 1-3 s per recording.
        sim_seed: base seed; the splits use disjoint seeds derived from it, fixed per split.
        (other arguments: see :class:`~eventtransact.data.base.EventDataModule`)
    """

    classes = GESTURE_CLASSES

    def __init__(
        self,
        root: str = ".cache/synthetic",
        train_per_class: int = 40,
        val_per_class: int = 10,
        test_per_class: int = 20,
        sensor_size: tuple[int, int] = (128, 128),
        duration_us: int | None = None,
        sim_seed: int = 0,
        **kwargs,
    ) -> None:
        super().__init__(root=root, **kwargs)
        for name, v in (("train_per_class", train_per_class), ("val_per_class", val_per_class), ("test_per_class", test_per_class)):
            if v < 1:
                raise ValueError(f"{name} must be >= 1, got {v}")
        self.per_class = {"train": train_per_class, "val": val_per_class, "test": test_per_class}
        self.sensor_size = (int(sensor_size[0]), int(sensor_size[1]))
        self.duration_us = duration_us
        self.sim_seed = sim_seed

    def _specs(self, split: str) -> list[tuple[int, int]]:
        """(label, seed) of every recording of ``split``: labels interleaved, seeds fixed per split."""
        n = self.per_class[split] * len(self.classes)
        base = self.sim_seed * 10_000_000 + _SPLIT_OFFSET[split]
        return [(i % len(self.classes), base + i) for i in range(n)]

    @property
    def cache_dir(self) -> Path:
        """The event cache folder of the generated recordings (one per sensor size under ``root``)."""
        return self.root / f"{self.sensor_size[0]}x{self.sensor_size[1]}"

    def _source(self, label: int, seed: int) -> GeneratedSource:
        """The cache-backed loader of recording (label, seed): generated on first use."""
        make = partial(simulate_gesture, label, seed, sensor_size=self.sensor_size, duration_us=self.duration_us)
        key = json.dumps([SIMULATOR_VERSION, label, seed, self.sensor_size, self.duration_us])
        return GeneratedSource(make, key, f"{self.classes[label]}_{seed}", str(self.cache_dir))

    def prepare_data(self) -> None:
        """Generate (once) and cache every split's recordings, with a progress bar."""
        recs = [r for split in ("train", "val", "test") for r in self.recordings(split)]
        fill_cache(recs, desc=f"simulating recordings into {self.root}")

    def recordings(self, split: str) -> list[Recording]:
        return [Recording(self._source(label, seed), label, f"{self.classes[label]}_{seed}")
                for label, seed in self._specs(split)]
