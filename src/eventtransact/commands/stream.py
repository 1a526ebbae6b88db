"""``eventtransact stream``: online recognition on a recording replayed as a stream, as JSON lines.

Each line is one decision: the stream time ``t_us``, the ``wall_time`` it was made (Unix seconds), its
``lag_ms`` behind the stream (with ``--realtime``; null otherwise), ``label`` (``"none"`` below
``--min-confidence``), ``confidence`` and ``probs`` by class name, ``latency_ms``, and ``skipped``: decisions
left out just before it because a ``--realtime`` replay fell behind (drop to newest: nothing queues).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TextIO

from eventtransact.commands import checks
from eventtransact.commands.errors import UserError

#: The command's default backend: where the CPU (or GPU) computes in bfloat16 natively, ``openvino-bf16`` (a CPU with
#: OpenVINO installed; the fastest one within bf16 rounding of float32 in benchmarks/streaming.py) or ``bf16-weights``;
#: ``torch`` (float32) elsewhere.
DEFAULT_BACKEND = "auto"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="eventtransact stream",
        description=(
            "Replay a recording as an event stream through a trained model and emit a decision every hop: "
            "one JSON line per decision (t_us, wall_time, lag_ms, label, confidence, probs by class, latency_ms, "
            "skipped), then a summary on stderr."
        ),
    )
    parser.add_argument("--ckpt_path", "--ckpt-path", required=True, help="checkpoint written by `eventtransact fit`")
    parser.add_argument("--input", required=True, help="recording in any format `eventtransact describe` reads")
    parser.add_argument("--output", help="write the JSON lines to this file ('-': stdout, the default without --display)")
    parser.add_argument("--display", action="store_true", help="show a live one-line display on stderr")
    parser.add_argument("--hop-ms", type=float,
                        help="time between decisions, a multiple of the model's frame spacing (default: the "
                             "multiple nearest to 100 ms)")
    parser.add_argument("--smooth", type=int, default=1, metavar="K", help="average the last K decisions' probabilities")
    parser.add_argument("--min-confidence", type=float, default=0.0, metavar="P",
                        help="report label 'none' when the top probability is below P (default 0: always a class)")
    parser.add_argument("--no-cache", action="store_true", help="recompute every frame of every clip (no embedding cache)")
    parser.add_argument("--realtime", action="store_true",
                        help="replay at real speed (default: as fast as possible); when processing falls behind, "
                             "only the newest decision is made and the others are counted as skipped")
    parser.add_argument("--speed", type=float, default=1.0, help="with --realtime: replay this many times faster")
    parser.add_argument("--packet-ms", type=float, default=10.0, help="length of the replayed event packets")
    parser.add_argument("--chunk-events", type=int, default=1 << 20, help="events read from the file at a time")
    parser.add_argument("--format", help="file format (default: detected)")
    parser.add_argument("--sensor-size", type=int, nargs=2, metavar=("W", "H"), help="override the sensor size")
    parser.add_argument("--max-gap-ms", type=float, default=1000.0,
                        help="longest stretch without events that is not a gap (0: no gap check)")
    parser.add_argument("--on-gap", choices=("error", "reset"), default="error",
                        help="at an out-of-order event or a gap: stop with an error, or start a new segment")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    parser.add_argument("--backend", choices=("auto", "torch", "bf16", "bf16-weights", "onnx", "openvino", "openvino-bf16"),
                        default=DEFAULT_BACKEND,
                        help="where the model runs: torch (float32, the model as trained), bf16 (bfloat16 autocast), "
                        "bf16-weights (a bfloat16 copy of the model), onnx (ONNX Runtime), openvino or openvino-bf16 "
                        "(OpenVINO in float32 or bfloat16; the openvino extra); default auto: "
                        "openvino-bf16 where the CPU has bfloat16 units and OpenVINO is installed, else bf16-weights "
                        "there, torch elsewhere (the summary names the one used; "
                        "benchmarks/streaming.py compares them)")
    parser.add_argument("--compile", action="store_true",
                        help="compile a torch backend with torch.compile (TorchInductor, weights frozen): seconds of "
                        "compilation before the first decision, faster decisions after")
    parser.add_argument("--summary-json", help="also write the summary as JSON to this file")
    return parser


def _display(d, summary_rtf: float, out: TextIO, min_confidence: float) -> None:
    """Overwrite the live line with decision ``d``."""
    label = d.label if d.confidence >= min_confidence else "none"
    line = (
        f"t={d.t_us / 1e6:9.3f} s  {label:<20.20s} p={d.confidence:.2f}  "
        f"latency {d.latency_ms:6.1f} ms  RTF {summary_rtf:5.2f}  seg {d.segment}"
    )
    out.write("\r" + line)
    out.flush()


def _check(args: argparse.Namespace) -> None:
    """Every argument, before the model is loaded or the recording read."""
    for option in ("output", "summary_json"):
        value = getattr(args, option)
        if value and value != "-":
            checks.output_path(value, "--" + option.replace("_", "-"))
    checks.in_range("--hop-ms", args.hop_ms, 0, exclusive_low=True)
    checks.in_range("--smooth", args.smooth, 1)
    checks.in_range("--min-confidence", args.min_confidence, 0, 1)
    checks.in_range("--speed", args.speed, 0, exclusive_low=True)
    checks.in_range("--packet-ms", args.packet_ms, 0, exclusive_low=True)
    checks.in_range("--chunk-events", args.chunk_events, 1)
    checks.in_range("--max-gap-ms", args.max_gap_ms, 0)
    if args.sensor_size and min(args.sensor_size) < 1:
        raise UserError(f"--sensor-size must be two positive numbers (width height), got {args.sensor_size}")
    checks.threads(args.threads)
    if args.compile and args.backend in ("onnx", "openvino", "openvino-bf16"):
        raise UserError(f"--compile applies to the torch backends (torch, bf16, bf16-weights), not to --backend {args.backend}")


def main(argv: list[str]) -> int:
    """Run the command on ``argv``; returns the exit status."""
    args = build_parser().parse_args(argv)
    _check(args)
    trained = checks.load_checkpoint(args.ckpt_path)
    from eventtransact.streaming.recognizer import StreamingRecognizer
    from eventtransact.streaming.sources import Pacer, iter_packets, open_recording

    source = open_recording(args.input, format=args.format, sensor_size=args.sensor_size,
                            chunk_events=args.chunk_events)
    sensor = source.sensor_size or trained.sensor_size
    if tuple(sensor) != tuple(trained.sensor_size):
        print(f"note: the recording's sensor is {sensor[0]}x{sensor[1]}, the model was trained on "
              f"{trained.sensor_size[0]}x{trained.sensor_size[1]}; frames are resized to its input as in training",
              file=sys.stderr)
    from eventtransact.streaming.backends import why_no_embedding_cache

    why = None if args.no_cache else why_no_embedding_cache(trained.model)
    if why is not None:
        print(f"note: this model ({type(trained.model).__name__}) {why}: every decision runs its whole clip "
              "(as --no-cache)", file=sys.stderr)
    try:
        rec = StreamingRecognizer(
            trained, hop_us=None if args.hop_ms is None else args.hop_ms * 1e3, smooth=args.smooth,
            cache_embeddings=not args.no_cache and why is None, sensor_size=sensor,
            max_gap_us=args.max_gap_ms * 1e3 if args.max_gap_ms > 0 else None, on_gap=args.on_gap,
            backend=args.backend, compile=args.compile,
        )
    except ImportError as err:
        raise UserError(f"--backend {args.backend}: {err}") from None
    try:
        rec.warm_up()
    except Exception as err:  # noqa: BLE001 - a compiler that cannot run here is the user's setting, not a crash
        if not args.compile:
            raise
        raise UserError(f"--compile: torch.compile failed on this machine ({type(err).__name__}: "
                        f"{str(err).splitlines()[0] if str(err) else ''}); run without --compile") from None
    packets = iter_packets(source.chunks(), args.packet_ms * 1e3)
    pacer = Pacer(args.speed) if args.realtime else None
    to_stdout = args.output == "-" or (args.output is None and not args.display)
    out: TextIO | None = sys.stdout if to_stdout else (open(args.output, "w") if args.output else None)  # noqa: SIM115

    def emit(decisions) -> None:
        for d in decisions:
            if out is not None:
                lag = pacer.lag_ms(d.t_us) if pacer is not None else None
                out.write(json.dumps(d.as_dict(min_confidence=args.min_confidence, lag_ms=lag), allow_nan=False) + "\n")
            if args.display:
                _display(d, rec.summary().real_time_factor, sys.stderr, args.min_confidence)

    try:
        if pacer is None:
            for packet in packets:
                emit(rec.feed(packet))
        else:
            for batch in pacer.batches(packets):
                emit(rec.feed_latest(batch))
        emit(rec.finish())
    finally:
        if out is not None and out is not sys.stdout:
            out.close()
        elif out is not None:
            out.flush()
        if args.display:
            sys.stderr.write("\n")
        summary = rec.summary()
        print(f"summary: {summary}", file=sys.stderr)
        if summary.decisions == 0 and summary.stream_s * 1e6 < rec.clip_span_us:
            print(f"note: the recording ({summary.stream_s * 1e3:.0f} ms of events) is shorter than one clip "
                  f"({rec.clip_span_us / 1e3:.0f} ms: {rec.n} frames {rec.spacing / 1e3:g} ms apart, windows of "
                  f"{rec.rho / 1e3:g} ms), so no decision was made", file=sys.stderr)
        if args.summary_json:
            with open(args.summary_json, "w") as f:
                json.dump({"input": str(args.input), "checkpoint": str(args.ckpt_path), **summary.as_dict()}, f,
                          indent=2, allow_nan=False)
    return 0
