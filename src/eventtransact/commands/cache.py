"""``eventtransact cache --config CFG [--data.root PATH] [--splits train val test]``: decode a configured
data set's recordings into the on-disk event cache ahead of training (the work is
:func:`eventtransact.data.cache.fill_cache`'s)."""

from __future__ import annotations

import argparse

from eventtransact.commands.config import load_data_module


def main(argv: list[str]) -> int:
    from eventtransact.data import cache

    pre = argparse.ArgumentParser(
        prog="eventtransact cache",
        description="Decode a configured data set's recordings into the on-disk event cache ahead of training. "
        "Other options are the data module's, e.g. --data.root PATH or --data.init_args.cache_dir DIR.",
    )
    pre.add_argument("--config", action="append", required=True, help="a training YAML (its data: section is used)")
    pre.add_argument("--splits", nargs="+", default=["train", "val", "test"], choices=["train", "val", "test"])
    pre.add_argument("--no-progress", action="store_true", help="no progress bar")
    args, rest = pre.parse_known_args(argv)
    dm = load_data_module(args.config, rest)
    name = type(dm).__name__
    with cache.cache_activity(progress=not args.no_progress) as activity:
        dm.prepare_data()
        counts = []
        for split in args.splits:
            recs = dm.recordings(split)
            counts.append((split, len(recs), cache.fill_cache(recs, progress=not args.no_progress,
                                                              desc=f"{split}: decoding")))
    for split, n, report in counts:
        extra = f", {report.not_cacheable} not backed by the cache" if report.not_cacheable else ""
        print(f"{name} {split}: {n} samples from {report.sources} files ({report.events:,} events{extra})")
    folder = getattr(dm, "cache_dir", None)
    if folder is None:
        print(f"{name}: the event cache is off (cache_dir: null); nothing was written")
    else:
        print(f"cache folder: {folder} ({activity.decoded} files decoded now, the rest were cached)")
    return 0
