"""``eventtransact download dvs-gesture --root PATH [--mirror URL] [--ibm]`` (the work is
:mod:`eventtransact.data.download`'s)."""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str]) -> int:
    from eventtransact.data.download import download_dvs_gesture, ibm_instructions

    parser = argparse.ArgumentParser(
        prog="eventtransact download",
        description="Fetch a data set into the layout its data module reads. dvs-gesture: tonic's preprocessed "
        "DVS128 Gesture archives (about 2.4 GB + 0.7 GB, md5-checked, resumable) unpacked to ROOT/DVSGesture; "
        "afterwards train with --data.root ROOT.",
    )
    parser.add_argument("dataset", choices=["dvs-gesture"])
    parser.add_argument("--root", required=True, help="the data folder (the data module's --data.root)")
    parser.add_argument("--mirror", default=None, help="a base URL serving ibmGestureTrain.tar.gz and ibmGestureTest.tar.gz")
    parser.add_argument("--ibm", action="store_true", help="print how to fetch the original IBM release by hand, download nothing")
    parser.add_argument("--remove-archives", action="store_true", help="delete each .tar.gz once unpacked")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.ibm:
        print(ibm_instructions(args.root))
        return 0
    base = download_dvs_gesture(args.root, mirror=args.mirror, keep_archives=not args.remove_archives,
                                progress=not args.no_progress)
    print(f"DVS128 Gesture is in {base}; train with --data.root {Path(args.root).expanduser()}")
    return 0
