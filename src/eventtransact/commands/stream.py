"""``eventtransact stream``: online recognition on a recording replayed as a stream, or on a live source (a DV
network stream ``dv://HOST:PORT``, an attached camera ``camera[:NAME]``; the ``live`` extra), as JSON lines.

Each line is one decision: the stream time ``t_us``, the ``wall_time`` it was made (Unix seconds), its
``lag_ms`` behind the stream (with ``--realtime``: behind the replay's clock; live: since the packet that completed
it arrived; null otherwise), ``label`` (``"none"`` below ``--min-confidence``), ``confidence`` and ``probs`` by
class name, ``latency_ms``, and ``skipped``: decisions left out just before it because processing fell behind
(drop to newest: nothing queues). ``--view`` shows each decision's newest frame with its label in a window,
``--video out.mp4`` writes the same pictures to a file.

Exit statuses: 0 done (a recording replayed), 2 a usage error or a live source that is not there, 3 a live stream
that ended (the server went away, the camera was unplugged, no events for ``--idle-timeout``), 4 a live stream that
broke (a bad packet with ``--on-gap error``, data that is not a DV stream), 130/143 Ctrl-C/SIGTERM (after the summary).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from typing import TextIO

from eventtransact.commands import checks
from eventtransact.commands.errors import EXIT_SIGINT, EXIT_SIGTERM, UserError

#: The command's default backend: where the CPU (or GPU) computes in bfloat16 natively, ``openvino-bf16`` (a CPU with
#: OpenVINO installed; the fastest one within bf16 rounding of float32 in benchmarks/streaming.py) or ``bf16-weights``;
#: ``torch`` (float32) elsewhere.
DEFAULT_BACKEND = "auto"
#: torch threads of a live source when --threads is not given. A live recogniser shares its CPU with the robot's
#: other processes: on the 2-core development machine, idle and beside one busy process per core
#: (benchmarks/live_stream.py, benchmarks/results/live_stream.json), one thread gave more decisions per second and
#: a higher real-time factor than torch's default (one per core) in every setting, for the file replay and the
#: network source alike. --threads N overrides it.
LIVE_DEFAULT_THREADS = 1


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
    parser.add_argument("--input", required=True,
                        help="recording in any format `eventtransact describe` reads, or a live source: "
                             "dv://HOST:PORT (a DV network event stream: DV's network output, dv-processing's "
                             "NetworkWriter), camera (the first attached event camera) or camera:NAME (by serial "
                             "number); live sources need the live extra (dv-processing)")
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
    parser.add_argument("--allow-other-sensor", action="store_true",
                        help="run on a sensor of another aspect ratio than the training sensor's (an error otherwise)")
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
    view = parser.add_argument_group("view (the video extra: OpenCV)")
    view.add_argument("--view", action="store_true",
                      help="show each decision's newest frame with its label and confidence in a window (OpenCV with "
                           "GUI support and a display; q or Esc ends the stream)")
    view.add_argument("--video", metavar="OUT.mp4", help="write the same pictures to a video (.mp4 or .avi), one per "
                                                         "decision, playing at the stream's speed (headless)")
    view.add_argument("--view-scale", type=int, metavar="N", help="magnify the model's frame N times (default: to "
                                                                  "about 384 pixels)")
    live = parser.add_argument_group("live sources (dv://HOST:PORT, camera)")
    live.add_argument("--reconnect", type=float, metavar="S",
                      help="when the stream ends or stops, reconnect every S seconds (a new segment starts) instead of "
                           "ending with exit status 3")
    live.add_argument("--idle-timeout", type=float, default=10.0, metavar="S",
                      help="a stream without events for S seconds has stopped (default 10)")
    live.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                      help="wait this long for a server's DV stream header (default 5)")
    live.add_argument("--max-packet-events", type=int, default=10_000_000, metavar="N",
                      help="a packet of more events breaks the stream (follows --on-gap; default 10,000,000)")
    live.add_argument("--max-backlog-events", type=int, default=2_000_000, metavar="N",
                      help="the most events taken at once when the model falls behind; older ones are dropped and a "
                           "new segment starts (bounded memory; default 2,000,000)")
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


def _check(args: argparse.Namespace, live: bool) -> None:
    """Every argument, before the model is loaded or the recording read."""
    if live and args.realtime:
        raise UserError("--realtime paces a recording; a live source runs on its own clock (drop it)")
    if args.video:
        checks.output_path(args.video, "--video", (".mp4", ".avi"))
    checks.in_range("--view-scale", args.view_scale, 1, 64)
    checks.in_range("--reconnect", args.reconnect, 0, exclusive_low=True)
    checks.in_range("--idle-timeout", args.idle_timeout, 0, exclusive_low=True)
    checks.in_range("--connect-timeout", args.connect_timeout, 0, exclusive_low=True)
    checks.in_range("--max-packet-events", args.max_packet_events, 1)
    checks.in_range("--max-backlog-events", args.max_backlog_events, 1)
    if args.view or args.video:
        from eventtransact.streaming.view import ViewError, check_view

        try:
            check_view(window=args.view)
        except ViewError as err:
            raise UserError(str(err)) from None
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


def _open_live(args: argparse.Namespace):
    """The live source, opened (its sensor size known); one line and exit 2 when it is not there."""
    from eventtransact.streaming.live import NoSource, open_live

    try:
        source = open_live(args.input, connect_timeout_s=args.connect_timeout, max_packet_events=args.max_packet_events)
        source.open()
    except NoSource as err:
        raise UserError(str(err)) from None
    return source


def main(argv: list[str]) -> int:
    """Run the command on ``argv``; returns the exit status."""
    from eventtransact.streaming.live import is_live

    args = build_parser().parse_args(argv)
    live = is_live(args.input)
    _check(args, live)
    if live and args.threads is None:
        checks.threads(min(LIVE_DEFAULT_THREADS, os.cpu_count() or 1))
    trained = checks.load_checkpoint(args.ckpt_path)
    from eventtransact.streaming.backends import why_no_embedding_cache
    from eventtransact.streaming.recognizer import StreamingRecognizer
    from eventtransact.streaming.sources import Pacer, iter_packets, open_recording

    why = None if args.no_cache else why_no_embedding_cache(trained.model)

    def recognizer(sensor, backend):
        """The recogniser for ``sensor``, warmed up (a second one shares the first one's backend)."""
        try:
            rec = StreamingRecognizer(
                trained, hop_us=None if args.hop_ms is None else args.hop_ms * 1e3, smooth=args.smooth,
                cache_embeddings=not args.no_cache and why is None, sensor_size=sensor,
                max_gap_us=args.max_gap_ms * 1e3 if args.max_gap_ms > 0 else None, on_gap=args.on_gap,
                backend=backend, compile=args.compile and isinstance(backend, str),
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
        return rec

    rec = None
    if live:  # the model is loaded and warmed up before the source opens: a live stream does not wait for it
        given = tuple(args.sensor_size) if args.sensor_size else tuple(trained.sensor_size)
        rec = recognizer(given, args.backend)
        source = _open_live(args)
        stated = source.sensor_size
        what = "stream"
    else:
        source = open_recording(args.input, format=args.format, sensor_size=args.sensor_size,
                                chunk_events=args.chunk_events)
        stated = source.sensor_size
        what = "recording"
    sensor = tuple(args.sensor_size) if args.sensor_size else tuple(stated or trained.sensor_size)
    from eventtransact.deploy.geometry import geometry_problems

    try:
        for message in geometry_problems(f"the {what}", sensor, None, trained.sensor_size, None,
                                         args.allow_other_sensor):
            print(f"warning: {message}", file=sys.stderr)
    except ValueError:
        if live:
            source.close()
        raise
    if why is not None:
        print(f"note: this model ({type(trained.model).__name__}) {why}: every decision runs its whole clip "
              "(as --no-cache)", file=sys.stderr)
    if rec is None or rec.sensor_size != sensor:
        try:
            rec = recognizer(sensor, args.backend if rec is None else rec.engine)
        except BaseException:
            if live:
                source.close()
            raise
    view = None
    if args.view or args.video:
        from eventtransact.streaming.view import FrameView, ViewError

        try:
            view = FrameView(rec, window=args.view, video=args.video, scale=args.view_scale,
                             min_confidence=args.min_confidence)
        except ViewError as err:
            raise UserError(str(err)) from None
    pacer = Pacer(args.speed) if args.realtime and not live else None
    to_stdout = args.output == "-" or (args.output is None and not args.display)
    out: TextIO | None = sys.stdout if to_stdout else (open(args.output, "w") if args.output else None)  # noqa: SIM115

    def emit(decisions, lags=None) -> None:
        for i, d in enumerate(decisions):
            if out is not None:
                lag = lags[i] if lags is not None else (pacer.lag_ms(d.t_us) if pacer is not None else None)
                out.write(json.dumps(d.as_dict(min_confidence=args.min_confidence, lag_ms=lag), allow_nan=False) + "\n")
            if args.display:
                _display(d, rec.summary().real_time_factor, sys.stderr, args.min_confidence)
        if view is not None and decisions:
            view.show(decisions)
        if live and out is not None:
            out.flush()  # a live consumer reads each decision as it is made

    if not live and not args.display:  # a status line: the summary comes when the recording is done
        where = "stdout" if to_stdout else (args.output or "nowhere (--display off)")
        print(f"streaming {args.input} through the model, decisions to {where}; the summary follows at the end",
              file=sys.stderr, flush=True)
    stats = None
    code = 0
    try:
        if live:
            stats, code = _run_live(args, rec, source, emit, view)
        else:
            packets = iter_packets(source.chunks(), args.packet_ms * 1e3)
            if pacer is None:
                for packet in packets:
                    emit(rec.feed(packet))
                    if view is not None and view.closed_by_user:
                        break
            else:
                for batch in pacer.batches(packets):
                    emit(rec.feed_latest(batch))
                    if view is not None and view.closed_by_user:
                        break
            emit(rec.finish())
    finally:
        if view is not None:
            view.close()
        if out is not None and out is not sys.stdout:
            out.close()
        elif out is not None:
            out.flush()
        if args.display:
            sys.stderr.write("\n")
        summary = rec.summary()
        print(f"summary: {summary}", file=sys.stderr)
        if stats is not None:
            extra = [f"{stats.packets:,} packets"]
            if stats.discarded_at_start:
                extra.append(f"{stats.discarded_at_start:,} events that arrived while the model loaded not used")
            if stats.dropped_events:
                extra.append(f"{stats.dropped_events:,} events dropped to keep memory bounded")
            if stats.bad_packets:
                extra.append(f"{stats.bad_packets} bad packets dropped")
            if stats.reconnects:
                extra.append(f"{stats.reconnects} reconnects")
            print(f"live: {stats.source}{f' ({stats.camera})' if stats.camera else ''}: {', '.join(extra)}; ended: "
                  f"{stats.ended} (exit status {code})", file=sys.stderr)
        if view is not None and args.video:
            print(f"video: {view.pictures} pictures written to {args.video}", file=sys.stderr)
        if summary.decisions == 0 and summary.stream_s * 1e6 < rec.clip_span_us:
            print(f"warning: the {what} ({summary.stream_s * 1e3:.0f} ms of events) is shorter than one clip "
                  f"({rec.clip_span_us / 1e3:.0f} ms: {rec.n} frames {rec.spacing / 1e3:g} ms apart, windows of "
                  f"{rec.rho / 1e3:g} ms), so no decision was made", file=sys.stderr)
        if args.summary_json:
            with open(args.summary_json, "w") as f:
                extra = {} if stats is None else {"live": stats.as_dict()}
                json.dump({"input": str(args.input), "checkpoint": str(args.ckpt_path), **summary.as_dict(), **extra}, f,
                          indent=2, allow_nan=False)
    return code


def _run_live(args: argparse.Namespace, rec, source, emit, view):
    """The live loop under SIGINT/SIGTERM handlers that end it cleanly; returns (stats, exit status)."""
    from eventtransact.streaming.live import LiveRun, run_live

    size = f"{source.sensor_size[0]}x{source.sensor_size[1]} sensor" if source.sensor_size else "sensor size not stated"
    print(f"live: reading {source.name}{f' ({source.camera_name})' if source.camera_name else ''}, {size}; "
          "Ctrl-C ends with the summary", file=sys.stderr)
    stop: list[int] = []

    def handler(signum, _frame) -> None:
        stop.append(signum)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        settings = LiveRun(on_gap=args.on_gap, reconnect_s=args.reconnect, idle_timeout_s=args.idle_timeout,
                           max_backlog_events=args.max_backlog_events, log=sys.stderr)
        stats = run_live(rec, source, emit, settings,
                         should_stop=lambda: bool(stop) or (view is not None and view.closed_by_user))
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        source.close()
    if stop:
        stats.ended = "interrupted (SIGINT)" if stop[0] == signal.SIGINT else "terminated (SIGTERM)"
        stats.exit_code = EXIT_SIGINT if stop[0] == signal.SIGINT else EXIT_SIGTERM
    elif view is not None and view.closed_by_user:
        stats.ended = "the view was closed"
    if stats.exit_code in (3, 4):
        print(f"live: {stats.ended}", file=sys.stderr)
    return stats, stats.exit_code
