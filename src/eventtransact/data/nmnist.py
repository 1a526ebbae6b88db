"""N-MNIST (Orchard et al. 2015): MNIST digits recorded with an ATIS sensor (34x34) in three saccades.

Official layout ``Train/<digit>/<id>.bin`` and ``Test/<digit>/<id>.bin``; a validation split is held out
from ``Train`` (seeded, stratified by digit).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from eventtransact.data.base import EventDataModule
from eventtransact.data.cache import AUTO, cached_loader, fill_cache, resolve_cache_dir
from eventtransact.data.dataset import Recording
from eventtransact.data.splits import data_not_found, seeded_split, val_fallback

NMNIST_CLASSES = tuple(str(d) for d in range(10))
NMNIST_URL = "https://www.garrickorchard.com/datasets/n-mnist"
_SUFFIXES = (".bin", ".bs2")
_LAYOUT = "  root/Train/<digit 0-9>/<id>.bin\n  root/Test/<digit 0-9>/<id>.bin"


class NMNISTDataModule(EventDataModule):
    """N-MNIST digits ``'0'`` ... ``'9'`` on the 34x34 ATIS sensor.

    Args:
        root: the folder holding ``Train/`` and ``Test/``.
        val_fraction: share of each digit's ``Train`` recordings held out for validation (seeded by
            ``split_seed``); 0: no validation split (validation then runs on the training recordings,
            see :func:`~eventtransact.data.folder.val_fallback`).
        limit_per_class: keep at most this many recordings per digit in ``Train`` and in ``Test``
            (a seeded choice; ``None``: all), for quick runs.
        cache_dir: decoded-events cache (see :class:`~eventtransact.data.folder.EventFolderDataModule`).
        (other arguments: see :class:`~eventtransact.data.base.EventDataModule`)
    """

    sensor_size = (34, 34)
    classes = NMNIST_CLASSES

    def __init__(
        self,
        root: str = "data/N-MNIST",
        val_fraction: float = 0.1,
        split_seed: int = 0,
        limit_per_class: int | None = None,
        cache_dir: str | None = AUTO,
        **kwargs,
    ) -> None:
        super().__init__(root=root, **kwargs)
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
        if limit_per_class is not None and limit_per_class < 1:
            raise ValueError(f"limit_per_class must be >= 1, got {limit_per_class}")
        self.val_fraction = val_fraction
        self.split_seed = split_seed
        self.limit_per_class = limit_per_class
        self.cache_dir = resolve_cache_dir(cache_dir, self.root)
        self._splits: dict[str, list[tuple[str, int]]] | None = None

    def _folder(self, name: str) -> dict[str, list[tuple[str, int]]]:
        """digit -> sorted [(path, label)] of ``root/name``."""
        base = self.root / name
        if not base.is_dir():
            raise data_not_found(type(self).__name__, base, _LAYOUT, NMNIST_URL)
        groups: dict[str, list[tuple[str, int]]] = {}
        for label, digit in enumerate(self.classes):
            folder = base / digit
            files = sorted(p for p in folder.glob("*") if p.suffix.lower() in _SUFFIXES) if folder.is_dir() else []
            groups[digit] = [(str(p), label) for p in files]
        empty = [d for d, v in groups.items() if not v]
        if len(empty) == len(groups):
            raise data_not_found(type(self).__name__, base, _LAYOUT + "\n(no .bin files found)", NMNIST_URL)
        if self.limit_per_class is not None:
            groups = {d: _choose(v, self.limit_per_class, self.split_seed, i) for i, (d, v) in enumerate(groups.items())}
        return groups

    def _build_index(self) -> dict[str, list[tuple[str, int]]]:
        """The (path, label) lists of the three splits (assigns nothing; :meth:`_index` keeps them)."""
        train = seeded_split(self._folder("Train"), self.val_fraction, 0.0, self.split_seed)
        test = [x for v in self._folder("Test").values() for x in v]
        return {"train": train["train"], "val": train["val"], "test": sorted(test)}

    def _index(self) -> dict[str, list[tuple[str, int]]]:
        if self._splits is None:
            self._splits = self._build_index()
        return self._splits

    def split_files(self, split: str) -> list[str]:
        """The recording paths of ``split``."""
        return [p for p, _ in self._index()[split]]

    def recordings(self, split: str) -> list[Recording]:
        return val_fallback(self, split, self._recordings_of(self._index()[split]))

    def _recordings_of(self, items: list[tuple[str, int]]) -> list[Recording]:
        folder = None if self.cache_dir is None else str(self.cache_dir)
        return [Recording(cached_loader(p, folder, format="nmnist", sensor_size=self.sensor_size), label,
                          f"{self.classes[label]}/{Path(p).stem}") for p, label in items]

    def prepare_data(self) -> None:
        """Check ``Train/`` and ``Test/`` and decode every recording into the cache (assigns nothing:
        Lightning runs it on one process only; ``setup`` builds the index)."""
        splits = self._splits if self._splits is not None else self._build_index()
        if self.cache_dir is not None:
            recs = [r for s in ("train", "val", "test") for r in self._recordings_of(splits[s])]
            fill_cache(recs, desc=f"decoding N-MNIST into {self.cache_dir}")


def _choose(items: list, k: int, seed: int, i: int) -> list:
    """A seeded choice of ``k`` of the (sorted) ``items``, kept in sorted order."""
    if len(items) <= k:
        return list(items)
    idx = np.random.default_rng([int(seed), 7919, i]).choice(len(items), size=k, replace=False)
    return sorted(items[j] for j in idx)


def nmnist_tree_from_list(
    files: str | os.PathLike, labels: str | os.PathLike, dest: str | os.PathLike, split: str = "Train",
    ids: list[int] | None = None, symlink: bool = True,
) -> Path:
    """Lay out flat N-MNIST files (``<id>.bs2`` or ``<id>.bin`` in ``files``, labels in a text file of
    ``<id> <digit>`` rows, ``#`` header) as ``dest/<split>/<digit>/<id>.bin`` (symlinks by default).

    For the 1000-sample subset shipped with slayerPytorch (``train1K.txt``). Returns ``dest``.
    """
    src, out = Path(files), Path(dest)
    rows = []
    for ln in Path(labels).read_text().splitlines():
        ln = ln.split("#", 1)[0].strip()
        if ln:
            parts = ln.split()
            if len(parts) != 2:
                raise ValueError(f"{labels}: expected '<id> <digit>' rows, got {ln!r}")
            rows.append((int(parts[0]), int(parts[1])))
    wanted = None if ids is None else set(ids)
    for sample, digit in rows:
        if wanted is not None and sample not in wanted:
            continue
        found = next((src / f"{sample}{s}" for s in _SUFFIXES if (src / f"{sample}{s}").is_file()), None)
        if found is None:
            raise FileNotFoundError(f"{src}: no {sample}.bs2 or {sample}.bin for the row of {labels}")
        target = out / split / str(digit) / f"{sample}.bin"
        target.parent.mkdir(parents=True, exist_ok=True)
        source = found.resolve()
        if symlink and target.is_symlink() and target.resolve() == source:
            continue  # already laid out
        # a temporary name renamed over the target: two processes laying out the same tree cannot collide
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        try:
            if symlink:
                tmp.symlink_to(source)
            else:
                shutil.copyfile(found, tmp)
            os.replace(tmp, target)
        finally:
            if tmp.is_symlink() or tmp.exists():  # a failed copy leaves no temporary file behind
                tmp.unlink()
    return out
