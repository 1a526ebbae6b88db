"""``eventtransact simulate``: events from a video (the ESIM-style simulator), written as recordings.

Each crop of the video is resized to the sensor, simulated as one continuous stream and cut into
recordings of ``--clip-s`` seconds every ``--stride-s``; each is an ``.npz`` (``events`` and
``sensor_size``) that every reader of this package reads, named ``<prefix>_crop<i>_<start ms>ms.npz``,
so a ``class_patterns`` entry (or a class folder) labels them. ``<prefix>.simulate.json`` beside them
records the video, its md5, the crops, the simulator settings, the seeds and each file's event count.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from eventtransact.commands import checks
from eventtransact.commands.errors import UserError

MANIFEST = "simulate.json"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventtransact simulate",
        description="Simulate the events a DVS would record watching a video (per-pixel log-intensity "
        "thresholds, interpolated timestamps, background noise and hot pixels) and write them as "
        "recordings of fixed length, e.g. extra training recordings of a class.",
        epilog="Example: eventtransact simulate street.avi --out sim/ --prefix walking_sim --crop 300 100 384 384 "
        "--size 128 128 --clip-s 10. Reading a video needs the video extra (opencv-python-headless).",
    )
    p.add_argument("video", help="a video file OpenCV reads (AVI, MP4, ...)")
    p.add_argument("--out", required=True, help="output folder (created; files of the same names are an error "
                   "unless --overwrite)")
    p.add_argument("--prefix", default="sim", help="file-name prefix of the recordings (default sim)")
    p.add_argument("--crop", type=int, nargs=4, action="append", metavar=("X", "Y", "W", "H"),
                   help="a rectangle of the video (repeat for several; default: the whole frame)")
    p.add_argument("--size", type=int, nargs=2, metavar=("W", "H"),
                   help="sensor width and height each crop is resized to (default: the crop's own size)")
    p.add_argument("--clip-s", type=float, help="length of each recording in seconds (default: the whole video)")
    p.add_argument("--stride-s", type=float,
                   help="start of one recording to the next, whole milliseconds (default: --clip-s)")
    p.add_argument("--fps", type=float, help="frame rate, overriding the one the file states")
    p.add_argument("--max-frames", type=int, help="read at most this many frames")
    p.add_argument("--seed", type=int, default=0, help="seed of crop 0; crop i uses seed + i (default 0)")
    level = p.add_mutually_exclusive_group()
    level.add_argument("--contrast-threshold", type=float, help="log-intensity step per event (default 0.2)")
    level.add_argument("--target-rate-hz", type=float,
                       help="choose the contrast threshold whose recordings have this median event rate "
                       "(events per second; e.g. the median rate `eventtransact describe` gives for the real "
                       "recordings the simulated ones join), by bisection; recorded in the manifest")
    p.add_argument("--noise-rate-hz", type=float, help="background events per pixel per second (default 0.3)")
    p.add_argument("--overwrite", action="store_true", help="replace recordings of the same names")
    return p


def _md5(path: Path) -> str:
    h = hashlib.md5()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _config(args: argparse.Namespace):
    from eventtransact.events.simulate import DEFAULT_CONFIG, SimulatorConfig

    changes = {k: v for k, v in (("contrast_threshold", args.contrast_threshold),
                                 ("noise_rate_hz", args.noise_rate_hz)) if v is not None}
    try:
        return SimulatorConfig(**{**asdict(DEFAULT_CONFIG), **changes})
    except ValueError as err:
        raise UserError(str(err)) from err


def _seconds_us(option: str, value: float | None) -> int | None:
    """A duration option in seconds as whole microseconds: finite and at least 1 ms."""
    if value is None:
        return None
    if not (math.isfinite(value) and value >= 1e-3):
        raise UserError(f"{option} must be a finite number of seconds >= 0.001, got {value:g}")
    return int(round(value * 1e6))


def segment_name(prefix: str, crop: int, t0_us: int) -> str:
    """The file of the recording of crop ``crop`` starting ``t0_us`` into the video (whole milliseconds)."""
    return f"{prefix}_crop{crop}_{t0_us // 1000:07d}ms.npz"


def main(argv: list[str]) -> int:
    """``eventtransact simulate VIDEO --out DIR``."""
    args = _parser().parse_args(argv)
    length_arg, stride_arg = _seconds_us("--clip-s", args.clip_s), _seconds_us("--stride-s", args.stride_s)
    checks.in_range("--fps", args.fps, 0, exclusive_low=True)
    checks.in_range("--max-frames", args.max_frames, 2)
    if stride_arg is not None and length_arg is None:
        raise UserError("--stride-s needs --clip-s")
    if args.size is not None:
        checks.in_range("--size", min(args.size), 1)
    if not args.prefix or any(c in args.prefix for c in "/\\") or args.prefix.startswith("."):
        raise UserError(f"--prefix {args.prefix!r}: give a plain file-name prefix")
    video = Path(args.video)
    config = _config(args)
    from eventtransact.events.video import Crop, cut_segments, read_video, segment_starts, simulate_video

    crops = [Crop(*c) for c in args.crop] if args.crop else None
    try:
        parts = read_video(video, crops, None if args.size is None else tuple(args.size), fps=args.fps,
                           max_frames=args.max_frames)
    except (ValueError, FileNotFoundError) as err:
        raise UserError(str(err)) from err
    duration_us = int(round((len(parts[0].frames) - 1) * 1e6 / parts[0].fps))
    length = duration_us if length_arg is None else length_arg
    stride = length if stride_arg is None else stride_arg
    starts = segment_starts(0, duration_us, length, stride) if length >= 1 else []
    if not starts:
        raise UserError(f"{video}: {duration_us / 1e6:g} s of video is shorter than --clip-s {args.clip_s:g}")
    if len(starts) > 1 and stride % 1000:
        raise UserError(f"{'--stride-s' if stride_arg is not None else '--clip-s'} must be a whole number of "
                        f"milliseconds (the files are named by their start), got {stride / 1e6:g}")
    out = Path(args.out)
    manifest_path = out / f"{args.prefix}.{MANIFEST}"
    names = [segment_name(args.prefix, i, t0) for i in range(len(parts)) for t0 in starts]
    taken = [n for n in [*names, manifest_path.name] if (out / n).exists()]
    if taken and not args.overwrite:
        raise UserError(f"{out}: {len(taken)} file(s) of this run exist already (e.g. {taken[0]}); pass --overwrite "
                        "to replace them, or another --prefix or --out")
    calibration = None
    if args.target_rate_hz is not None:
        from eventtransact.events.video import calibrate_threshold

        def step(threshold: float, rate: float) -> None:
            print(f"  contrast threshold {threshold:g}: median {rate:,.0f} ev/s", flush=True)

        print(f"choosing the contrast threshold for a median of {args.target_rate_hz:,.0f} ev/s per recording "
              "(a simulation of every crop per step):")
        try:
            calibration = calibrate_threshold(parts, args.target_rate_hz, seed=args.seed, config=config,
                                              length_us=length, stride_us=stride, progress=step)
        except ValueError as err:
            raise UserError(f"--target-rate-hz: {err}") from err
        config = replace(config, contrast_threshold=calibration.contrast_threshold)
        print(f"contrast threshold {calibration.contrast_threshold:g}: median {calibration.median_rate_hz:,.0f} ev/s "
              f"per recording (target {calibration.target_rate_hz:,.0f}; {calibration.steps} simulations)"
              + ("" if calibration.converged else "; not within 2 % of the target after the most steps: the "
                 "closest threshold is used"))
    out.mkdir(parents=True, exist_ok=True)
    rows, empty = [], 0
    for i, part in enumerate(parts):
        stream = simulate_video(part, seed=args.seed + i, config=config, source=f"{video.name} crop {i}")
        n_written = 0
        for t0, seg in cut_segments(stream, length, stride):
            if not len(seg):
                empty += 1
                continue
            name = segment_name(args.prefix, i, t0)
            np.savez(out / name, events=seg.events, sensor_size=np.array(seg.sensor_size, dtype=np.int64))
            rows.append({"file": name, "crop": i, "start_s": t0 / 1e6, "events": len(seg)})
            n_written += 1
        print(f"crop {i} {asdict(part.crop)} -> {part.frames.shape[2]}x{part.frames.shape[1]}: {len(stream):,} "
              f"events in {duration_us / 1e6:.1f} s ({stream.meta['n_signal']:,} signal, {stream.meta['n_noise']:,} "
              f"noise, {stream.meta['n_hot_pixel']:,} hot pixel), {n_written} recording(s)")
    stale = sorted(p.name for p in out.glob(f"{args.prefix}_crop*.npz") if p.name not in {r["file"] for r in rows})
    manifest = {
        "video": str(video), "md5": _md5(video), "fps": parts[0].fps, "frames": len(parts[0].frames),
        "frame_size": list(parts[0].frame_size), "crops": [asdict(p.crop) for p in parts],
        "size": None if args.size is None else list(args.size), "clip_s": length / 1e6, "stride_s": stride / 1e6,
        "seed": args.seed, "config": asdict(config),
        "calibration": None if calibration is None else asdict(calibration), "recordings": rows,
    }
    manifest_path.write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"wrote {len(rows)} recording(s) and {manifest_path.name} to {out}"
          + (f"; {empty} segment(s) without events skipped" if empty else ""))
    if stale:
        print(f"note: {len(stale)} other file(s) with the prefix {args.prefix!r} in {out} are not from this run "
              f"(e.g. {stale[0]}); a data module reading {out} trains on them too")
    return 0
