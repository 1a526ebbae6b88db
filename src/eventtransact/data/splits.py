"""Splits by recording, shared by the data set modules: seeded stratified train/val/test splits,
stratified k-fold cross-validation, the class-coverage check, the validation fallback, windows, and
the missing-data error."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:
    from eventtransact.data.base import EventDataModule
    from eventtransact.data.dataset import Recording

T = TypeVar("T")


class SplitWarning(UserWarning):
    """A split that cannot measure what it is used for (e.g. a validation split without every class)."""


def data_not_found(dataset: str, searched: Path | str, layout: str, published: str) -> FileNotFoundError:
    """The error of a data set that is not where the config says: what was searched, what to put there."""
    if isinstance(searched, Path):
        searched = searched.absolute()
    return FileNotFoundError(
        f"{dataset}: no data at {searched}.\nExpected layout:\n{layout}\nThe data set is published at {published} "
        "(nothing is downloaded at run time: fetch it, then point --data.root at it)."
    )


def split_counts(n: int, val_fraction: float, test_fraction: float) -> tuple[int, int, int]:
    """(train, val, test) sizes of a class of ``n`` recordings.

    Fractions are rounded half up; a requested split (fraction > 0) gets at least one recording while
    training keeps one: training first, then validation, then test (so every class reaches the
    validation split whenever it has two recordings, and the test split when it has three).
    """
    n_val = math.floor(n * val_fraction + 0.5)
    n_test = math.floor(n * test_fraction + 0.5)
    if val_fraction > 0 and n >= 2:
        n_val = max(n_val, 1)
    if test_fraction > 0 and n >= 3:
        n_test = max(n_test, 1)
    while n_val + n_test > max(n - 1, 0):
        if n_test > 1 or (n_test == 1 and n_val <= 1):
            n_test -= 1
        else:
            n_val -= 1
    return n - n_val - n_test, n_val, n_test


def _check_fractions(val_fraction: float, test_fraction: float) -> None:
    for name, v in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
        if not 0.0 <= v < 1.0:
            raise ValueError(f"{name} must be in [0, 1), got {v}")


def seeded_split(groups: dict[str, list], val_fraction: float, test_fraction: float, seed: int) -> dict[str, list]:
    """Split each group (a class) with its own seeded shuffle; items keep their sorted order within a split."""
    _check_fractions(val_fraction, test_fraction)
    out: dict[str, list] = {"train": [], "val": [], "test": []}
    for i, key in enumerate(sorted(groups)):
        items = sorted(groups[key])
        order = np.random.default_rng([int(seed), i]).permutation(len(items))
        n_train, n_val, _ = split_counts(len(items), val_fraction, test_fraction)
        picked = [items[j] for j in order]
        out["train"] += sorted(picked[:n_train])
        out["val"] += sorted(picked[n_train : n_train + n_val])
        out["test"] += sorted(picked[n_train + n_val :])
    return out


def stratified_folds(groups: dict[str, list[T]], k: int, seed: int) -> list[list[T]]:
    """``k`` folds of the items, stratified by group (class): each class is shuffled (seeded) and dealt
    round-robin, continuing where the previous class stopped, so fold sizes differ by at most one and
    every item is in exactly one fold. ``k`` = the number of items is leave-one-out."""
    total = sum(len(v) for v in groups.values())
    if not 2 <= k <= total:
        raise ValueError(f"folds must be between 2 and the number of recordings ({total}), got {k}")
    folds: list[list[T]] = [[] for _ in range(k)]
    pos = 0
    for i, key in enumerate(sorted(groups)):
        items = sorted(groups[key])
        for j in np.random.default_rng([int(seed), 104729, i]).permutation(len(items)):
            folds[pos % k].append(items[j])
            pos += 1
    return [sorted(f) for f in folds]


def class_counts(labels: Sequence[int], n_classes: int) -> list[int]:
    """How many of ``labels`` fall in each class."""
    return np.bincount(np.asarray(labels, dtype=np.int64), minlength=n_classes).tolist()


def check_class_coverage(
    owner: str, split: str, recordings: Sequence[Recording], classes: Sequence[str], counts: dict[str, list[int]] | None = None,
) -> list[str]:
    """Warn (:class:`SplitWarning`) when ``split`` lacks some of ``classes``; returns the missing ones.

    A validation split without every class lets a model that predicts one class win checkpoint selection;
    the warning gives the per-class counts of every split and what to do instead.
    """
    have = class_counts([r.label for r in recordings], len(classes))
    missing = [c for c, n in zip(classes, have, strict=True) if n == 0]
    if missing and recordings:
        table = counts or {split: have}
        lines = "; ".join(
            f"{c}: " + ", ".join(f"{s} {v[i]}" for s, v in table.items()) for i, c in enumerate(classes)
        )
        use = ("best.ckpt is chosen on it, so a model can win by predicting the classes present"
               if split == "val" else "its figures say nothing about the missing classes")
        warnings.warn(
            f"{owner}: the {split} split has no sample of class(es) {missing} ({use}). Samples per class: {lines}. "
            "Add recordings of those classes, use cross-validation (data folds: K, fold: I, e.g. "
            "benchmarks/ablation.py --folds K), list the split yourself (val_list / test_list), or set val_fraction: 0 "
            "(validate on the training recordings) and test the last checkpoint.",
            SplitWarning,
            stacklevel=3,
        )
    return missing


def val_fallback(module: EventDataModule, split: str, recs: list[Recording]) -> list[Recording]:
    """The validation policy when a data set has no validation split: validate on the *training*
    recordings without augmentation (uniform clips), so fit and checkpointing still run; the validation
    figures then measure fit, not generalisation. Never the test set."""
    if split != "val" or recs:
        return recs
    if not getattr(module, "_warned_no_val", False):
        warnings.warn(
            f"{type(module).__name__}: no validation split configured; validating on the training recordings "
            "(without augmentation). val/acc then measures fit, not generalisation; the test set is never used.",
            SplitWarning,
            stacklevel=3,
        )
        module._warned_no_val = True
    return module.recordings("train")


def windows(t_start: int, t_end: int, length_us: int, stride_us: int) -> list[tuple[int, int]]:
    """Windows ``[t, t + length)`` every ``stride`` inside ``[t_start, t_end)``; a recording shorter than
    one window gives one sample covering all of it."""
    out = []
    t = int(t_start)
    while t + length_us <= t_end:
        out.append((t, t + length_us))
        t += stride_us
    return out or [(int(t_start), int(t_end))]

