"""``eventtransact predict``: class probabilities of recordings from a checkpoint, as at test time.

``predict --ckpt_path CKPT --input FILE_OR_FOLDER [...] --output preds.csv|preds.jsonl`` reads each
recording, makes ``--clips`` clips uniformly spaced over it with the checkpoint's frame settings and
averages their probabilities (the test protocol); ``--window-ms W [--stride-ms S]`` also predicts every
window ``[t0 + j S, t0 + j S + W)`` of a long recording (the windows that fit; one row each, then the
recording's row: the mean of its windows). ``predict --config CFG --ckpt_path CKPT`` is Lightning's predict on a data module's test
split (it writes ``predictions.csv`` in its run folder).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

from eventtransact.commands import checks
from eventtransact.commands.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventtransact predict",
        description="Predict the class of recordings with a trained model: one row per recording (predicted class, "
        "confidence, probabilities by class name), clips made with the checkpoint's frame settings and averaged "
        "as `eventtransact test` does. With --config instead of --input: Lightning's predict on the data "
        "module's test split (predictions.csv in the run folder).",
    )
    p.add_argument("--ckpt_path", "--ckpt-path", required=True, help="checkpoint written by `eventtransact fit`")
    p.add_argument("--input", nargs="+", required=True, metavar="PATH",
                   help="recordings, or folders searched recursively for readable recordings")
    p.add_argument("--output", default="-", help="preds.csv or preds.jsonl (default '-': CSV on stdout)")
    p.add_argument("--format", dest="out_format", choices=("csv", "jsonl"), help="default: from the --output suffix")
    p.add_argument("--clips", type=int, default=5, help="clips averaged per recording or window (default 5)")
    p.add_argument("--window-ms", type=float, help="also predict windows of this length (long recordings)")
    p.add_argument("--stride-ms", type=float, help="start of one window to the next (default: the window)")
    p.add_argument("--sensor-size", type=int, nargs=2, metavar=("W", "H"), help="sensor size of the recordings")
    p.add_argument("--allow-other-sensor", action="store_true",
                   help="predict recordings of another aspect ratio than the training sensor's (an error otherwise)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def find_recordings(inputs: list[str]) -> list[tuple[str, Path]]:
    """``(name, path)`` of every recording named or found under a folder (sorted; names relative to it)."""
    from eventtransact.events import SUFFIXES

    found: list[tuple[str, Path]] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            files = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in SUFFIXES)
            if not files:
                raise UserError(f"--input {path}: the folder holds no recordings (suffixes {', '.join(sorted(SUFFIXES))})")
            found += [(f"{path.name}/{f.relative_to(path).as_posix()}", f) for f in files]
        elif path.is_file():
            found.append((str(path), path))
        else:
            raise UserError(f"--input {path}: no such file or folder")
    return found


def windows_us(t_start: float, t_end: float, window_us: float, stride_us: float) -> list[tuple[float, float]]:
    """The windows ``[t_start + j * stride, ... + window)`` that fit in ``[t_start, t_end)``; one window from
    ``t_start`` when the recording is shorter than a window."""
    n = max(1, int((t_end - t_start - window_us) // stride_us) + 1)
    return [(t_start + j * stride_us, t_start + j * stride_us + window_us) for j in range(n)]


def _rows(trained, recordings, args, progress) -> Iterator:
    import numpy as np

    from eventtransact.deploy.inference import predict_recording
    from eventtransact.deploy.predictions import Prediction
    from eventtransact.events import read_events

    model = trained.model.to(args.device).eval()
    sensor = tuple(args.sensor_size) if args.sensor_size else None

    def run(clips):
        return model(clips.to(args.device))

    from eventtransact.deploy.geometry import geometry_problems
    from eventtransact.events.types import EventFormatError

    for name, path in recordings:
        try:
            stream = read_events(path, sensor_size=sensor)
        except (EventFormatError, OSError) as err:  # skipped and counted; the command fails if nothing was read
            args.skipped.append(f"{name}: {err}")
            progress.update(1)
            continue
        for message in geometry_problems(name, stream.sensor_size, stream.t_end - stream.t_start,
                                         trained.sensor_size, trained.frames, args.allow_other_sensor):
            progress.write(f"warning: {message}", file=sys.stderr)
        try:
            if args.window_ms is None:
                yield Prediction(name, predict_recording(run, stream.events, stream.sensor_size, trained.frames,
                                                         args.clips, denoise_us=trained.denoise_us))
            else:
                wins = windows_us(stream.t_start, stream.t_end, args.window_ms * 1e3,
                                  (args.stride_ms or args.window_ms) * 1e3)
                probs = []
                events = stream.events  # filtered once for every window (each window's range is given)
                if trained.denoise_us is not None:
                    from eventtransact.events.filters import background_activity_filter

                    events = background_activity_filter(events, stream.sensor_size, trained.denoise_us)
                for a, b in wins:
                    p = predict_recording(run, events, stream.sensor_size, trained.frames, args.clips, (a, b))
                    probs.append(p)
                    yield Prediction(name, p, ((a - stream.t_start) / 1e3, (b - stream.t_start) / 1e3))
                yield Prediction(name, np.mean(probs, axis=0))
        except FloatingPointError as err:
            raise UserError(f"{path}: {err}; the checkpoint {trained.path} is not usable") from None
        progress.update(1)


def main(argv: list[str]) -> int:
    """``eventtransact predict ...``; with ``--config`` and no ``--input``, Lightning's predict."""
    if not any(a == "--input" or a.startswith("--input=") for a in argv) and any(
        a in ("--config", "-c") or a.startswith("--config=") for a in argv
    ):
        from eventtransact.commands.lightning import main as lightning_main

        return lightning_main(["predict", *argv])
    args = build_parser().parse_args(argv)
    from eventtransact.deploy.predictions import FORMATS

    to_stdout = args.output == "-"
    fmt = args.out_format or (FORMATS.get(Path(args.output).suffix.lower()) if not to_stdout else "csv")
    if fmt is None:
        raise UserError(f"--output {args.output}: cannot tell the format from the suffix; use .csv or .jsonl, "
                        "or pass --format")
    if not to_stdout:
        checks.output_path(args.output)
    checks.in_range("--clips", args.clips, 1, 1000)
    checks.in_range("--window-ms", args.window_ms, 0, exclusive_low=True)
    checks.in_range("--stride-ms", args.stride_ms, 0, exclusive_low=True)
    if args.stride_ms is not None and args.window_ms is None:
        raise UserError("--stride-ms needs --window-ms")
    if args.sensor_size and min(args.sensor_size) < 1:
        raise UserError(f"--sensor-size must be two positive numbers (width height), got {args.sensor_size}")
    recordings = find_recordings(args.input)
    checks.threads(args.threads)
    trained = checks.load_checkpoint(args.ckpt_path)
    from tqdm.auto import tqdm

    from eventtransact.deploy.predictions import PredictionWriter

    # written next to the output and renamed when every row is there: a failed run leaves no partial file
    partial = Path(f"{args.output}.partial")
    out = sys.stdout if to_stdout else open(partial, "w", newline="")  # noqa: SIM115 - closed below
    args.skipped = []
    done = False
    try:
        with tqdm(total=len(recordings), desc="predicting", unit="rec", disable=args.no_progress,
                  file=sys.stderr) as progress:
            PredictionWriter(out, trained.classes, fmt).write_all(_rows(trained, recordings, args, progress))
        done = len(args.skipped) < len(recordings)
    finally:
        if out is not sys.stdout:
            out.close()
            if done:
                partial.replace(args.output)
            else:
                partial.unlink(missing_ok=True)
    if args.skipped:
        print(f"skipped {len(args.skipped)} of {len(recordings)} recording(s) that could not be read; first: "
              f"{args.skipped[0]}", file=sys.stderr)
    if not done:
        raise UserError(f"no recording could be read ({len(recordings)} tried); nothing was written")
    if not to_stdout:
        n = len(recordings) - len(args.skipped)
        print(f"predictions of {n} recording(s): {args.output}", file=sys.stderr)
    return 0
