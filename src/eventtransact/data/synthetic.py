"""The embedded default data set: synthetic DVS gesture recordings from the simulator.

Recordings are generated once (``prepare_data``), deterministically from fixed per-split seeds, and
cached as ``.npy`` event files under ``root``; later runs and DataLoader workers memory-map them.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from eventtransact.data.base import EventDataModule
from eventtransact.data.dataset import Recording, cached_recording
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

    def _path(self, label: int, seed: int) -> Path:
        key = json.dumps([SIMULATOR_VERSION, label, seed, self.sensor_size, self.duration_us])
        digest = hashlib.sha1(key.encode()).hexdigest()[:12]
        return self.root / f"{self.sensor_size[0]}x{self.sensor_size[1]}" / f"{self.classes[label]}_{seed}_{digest}.npy"

    def prepare_data(self) -> None:
        """Generate (once) and cache every split's recordings, with a progress bar."""
        todo = [(lab, s) for split in ("train", "val", "test") for lab, s in self._specs(split) if not self._path(lab, s).exists()]
        if not todo:
            return
        from tqdm.auto import tqdm

        for label, seed in tqdm(todo, desc=f"simulating recordings into {self.root}", unit="rec"):
            stream = simulate_gesture(label, seed, sensor_size=self.sensor_size, duration_us=self.duration_us)
            path = self._path(label, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp.npy")
            np.save(tmp, stream.events)
            os.replace(tmp, path)  # atomic: concurrent writers never leave a half-written file

    def recordings(self, split: str) -> list[Recording]:
        recs = []
        for label, seed in self._specs(split):
            path = self._path(label, seed)
            if not path.exists():
                self.prepare_data()
            recs.append(cached_recording(str(path), self.sensor_size, label, f"{self.classes[label]}_{seed}"))
        return recs
