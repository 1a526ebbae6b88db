"""Streaming recogniser speed on the real DVS128 recordings: every backend, with and without the cache.

The configuration: a VTN with a ViT-Ti spatial encoder at 128x128, ``n = 16`` frames 25 ms apart (window
25 ms), a decision every 100 ms (4 new frames each, embedded as one batch), random weights (speed does not
depend on them). Every recording of ``../shared/data/dvs128_human_actions/`` (jAER AEDAT 2.0, read in
chunks) is cut into 10 ms packets once and fed to every mode side by side in one process, recording by
recording: the backends ``torch`` (float32), ``bf16`` (autocast), ``bf16-weights`` (a bfloat16 copy of the
model), ``onnx`` (ONNX Runtime), ``openvino`` and ``openvino-bf16`` (OpenVINO in float32 / bfloat16; the encoder compiled for the
clip's and the hop's frame counts, ``-dynamic``: once for any count; ``-2streams``: the hop's frames in 2 parts
embedded at once, each on one of the 2 threads) with the embedding cache, ONNX Runtime and torch on one thread, and torch recomputing every clip. Per mode:
decisions per second, median and p95 latency per decision, real-time factor (stream time / processing
time), whether it keeps up (RTF > 1 and the steady-state p95 latency, without each recording's first
decision, below the hop), the processing time per decision inside the backend's calls (``model_ms``) and
outside them (``other_ms``: packet checks, binning, bookkeeping) and the largest probability difference from
``torch``. ``fastest_exact_enough``
names the fastest cached mode within ``EXACT_ENOUGH`` of torch's probabilities.

Full mode (the default, what ``make bench`` runs): the modes of ``FULL_MODES`` on the first ``--seconds`` (3) of
every recording; ``--all-modes`` adds the others (one thread, bf16 autocast, the OpenVINO variants),
``--compile`` the ``torch.compile`` modes (minutes of compilation each on a 2-core CPU), and ``--whole`` feeds
whole recordings (the earlier protocol, 25 minutes and more on a shared 2-core CPU). ``--quick``: ``torch`` and ``torch-recompute`` on
the first 2.5 s of one recording, a smoke run. Writes ``benchmarks/results/streaming.json``
(``streaming-quick.json`` with ``--quick``). Usage:
``python benchmarks/streaming.py [--quick] [--compile] [--whole] [--threads N] [--hop-ms 100] [--modes torch onnx ...]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from _support import machine_info, time_note, write_json
from eventtransact.data.transforms import FrameSpec
from eventtransact.models import VTN
from eventtransact.streaming import StreamingRecognizer, iter_packets, open_recording
from eventtransact.streaming.backends import Backend, make_backend, resolve_backend
from eventtransact.training.checkpoint import TrainedModel

RESULTS = Path(__file__).resolve().parent / "results"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "dvs128_human_actions"


def build_model(seed: int = 0) -> TrainedModel:
    """ViT-Ti VTN at 128x128, n = 16, 11 classes (DVS Gesture's count), random weights."""
    torch.manual_seed(seed)
    model = VTN("vit_tiny_patch16_224", num_classes=11, img_size=128, num_frames=16, proj_dim=None).eval()
    spec = FrameSpec(n_frames=16, spacing_us=25_000, rho_us=25_000, img_size=128)
    return TrainedModel(model, tuple(f"class_{i}" for i in range(11)), spec, (128, 128), "<random weights>")


def packets_of(path: Path, packet_us: float, max_s: float | None) -> list:
    packets = list(iter_packets(open_recording(path).chunks(), packet_us))
    if max_s is None:
        return packets
    t0 = next(float(p.events["t"][0]) for p in packets if p.events.shape[0])
    return [p for p in packets if p.t_end_us <= t0 + max_s * 1e6]


#: (name, backend, embedding cache, threads or None for torch's default); "+compile": torch.compile
MODES = (
    ("torch", "torch", True, None),
    ("bf16", "bf16", True, None),
    ("bf16-weights", "bf16-weights", True, None),
    ("torch+compile", "torch+compile", True, None),
    ("bf16-weights+compile", "bf16-weights+compile", True, None),
    ("onnx", "onnx", True, None),
    ("onnx-1thread", "onnx", True, 1),
    ("openvino", "openvino", True, None),
    ("openvino-bf16", "openvino-bf16", True, None),
    ("openvino-bf16-dynamic", "openvino-bf16", True, None),
    ("openvino-bf16-2streams", "openvino-bf16", True, None),
    ("torch-1thread", "torch", True, 1),
    ("torch-recompute", "torch", False, None),
)
#: The modes of the full run: the reference, each runtime's best form, and the cache's counterpart.
FULL_MODES = ("torch", "bf16-weights", "onnx", "openvino", "openvino-bf16", "torch-recompute")
#: The modes of ``--quick``: the reference and the cache's counterpart (no export or compilation).
QUICK_MODES = ("torch", "torch-recompute")
#: The largest probability difference from ``torch`` that still counts as the same predictions (float32
#: rounding of another runtime); bf16 is reported beside it and is not the default unless it stays within.
EXACT_ENOUGH = 1e-4
#: Within bf16 rounding of float32 (well under bfloat16's relative step 2^-8): what ``stream``'s default may differ by.
BF16_ROUNDING = 1e-3
#: A live DVS stream on a 2-core CPU: fifteen times faster than real time, p95 latency per decision below this.
TARGET_RTF, TARGET_P95_MS = 15.0, 20.0


def run_mode(trained: TrainedModel, hop_us: float, engine: Backend, cache: bool, packets: list,
             threads: int | None) -> tuple[dict, list]:
    """A fresh recogniser on ``engine`` (shared, so ONNX export happens once) fed ``packets``."""
    default = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        rec = StreamingRecognizer(trained, hop_us=hop_us, cache_embeddings=cache, backend=engine)
        rec.warm_up()
        decisions = list(rec.run(packets))
    finally:
        torch.set_num_threads(default)
    return rec.summary().as_dict(), decisions


def aggregate(rows: list[dict], latencies: list[list[float]], hop_ms: float) -> dict:
    """Totals over the recordings. ``steady``: without each recording's first decision (with the cache it
    embeds a whole clip once; later ones embed only the hop's new frames)."""
    stream_s = sum(r["stream_s"] for r in rows)
    proc_s = sum(r["processing_s"] for r in rows)
    model_s = sum(r["model_s"] for r in rows)
    decisions = sum(r["decisions"] for r in rows)
    every = [v for lat in latencies for v in lat]
    steady = [v for lat in latencies for v in lat[1:]] or every
    rtf = stream_s / proc_s
    p95_steady = float(np.percentile(steady, 95))
    return {
        "decisions": decisions,
        "stream_s": stream_s,
        "processing_s": proc_s,
        "decisions_per_s": decisions / proc_s,
        "latency_median_ms": statistics.median(every),
        "latency_p95_ms": float(np.percentile(every, 95)),
        "latency_max_ms": max(every),
        "latency_median_ms_steady": statistics.median(steady),
        "latency_p95_ms_steady": p95_steady,
        "real_time_factor": rtf,
        "model_ms_per_decision": 1e3 * model_s / decisions,
        "other_ms_per_decision": 1e3 * (proc_s - model_s) / decisions,
        "keeps_up_in_real_time": bool(rtf > 1.0 and p95_steady < hop_ms),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.epilog = time_note("streaming")
    parser.add_argument("--quick", action="store_true", help=f"{', '.join(QUICK_MODES)} on the first 2.5 s of one "
                        "recording (a smoke run)")
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds of each recording fed in full mode")
    parser.add_argument("--all-modes", action="store_true", help="every uncompiled mode, not only FULL_MODES")
    parser.add_argument("--whole", action="store_true", help="whole recordings (instead of --seconds of each)")
    parser.add_argument("--compile", action="store_true", help="the torch.compile modes too (minutes each to compile)")
    parser.add_argument("--hop-ms", type=float, default=100.0)
    parser.add_argument("--packet-ms", type=float, default=10.0)
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's; 1 when the load average at the "
                        "start exceeds the cores)")
    parser.add_argument("--modes", nargs="+", choices=[m[0] for m in MODES], help="only these modes")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    load_at_start = list(os.getloadavg())
    shared = args.threads is None and load_at_start[0] > (os.cpu_count() or 1)
    if shared:  # other work holds the cores: torch's thread pool then waits on its own threads (several times slower)
        args.threads = 1
        print(f"load average {load_at_start[0]:.1f} over {os.cpu_count()} cores: torch on 1 thread (--threads N to choose)")
    if args.threads:
        torch.set_num_threads(args.threads)
    out = args.out or RESULTS / ("streaming-quick.json" if args.quick else "streaming.json")
    files = sorted(args.data.glob("*.aedat"))
    if not files:
        raise SystemExit(f"no .aedat recordings in {args.data} (the DVS128 recordings beside the checkout)")
    if args.quick:
        files = [args.data / "alex_walking_for_10secs.aedat"] if (args.data / "alex_walking_for_10secs.aedat").is_file() else files[:1]
    max_s = 2.5 if args.quick else None if args.whole else args.seconds
    trained = build_model()
    hop_us = args.hop_ms * 1e3
    chosen = args.modes or (QUICK_MODES if args.quick else
                            [m[0] for m in MODES if (args.all_modes or m[0] in FULL_MODES or "+compile" in m[0])
                             and (args.compile or "+compile" not in m[0])])
    modes = [m for m in MODES if m[0] in chosen]
    recs = {}
    for name, backend, _cache, threads in modes:
        try:
            spec = trained.frames
            base, compiled = backend.removesuffix("+compile"), backend.endswith("+compile")
            if name.endswith(("-dynamic", "-2streams")):  # compiled once for any frame count / the frames in 2 parts
                from eventtransact.streaming.backends import OpenVinoBackend

                recs[name] = OpenVinoBackend(trained.model, n_frames=spec.n_frames, in_chans=spec.in_chans,
                                             img_size=spec.img_size, precision="bf16", threads=threads,
                                             static=name.endswith("-2streams"), streams=2 if name.endswith("-2streams") else 1)
                continue
            recs[name] = make_backend(base, trained.model, torch.device("cpu"), n_frames=spec.n_frames,
                                      in_chans=spec.in_chans, img_size=spec.img_size, threads=threads, compile=compiled)
        except (ImportError, ValueError) as err:  # a runtime not installed, or bf16 on a CPU without it
            print(f"{name}: skipped ({err})")
    if "onnx" in {m[1] for m in modes} and not any(m[1] == "onnx" for m in modes if m[0] in recs):
        print("note: ONNX Runtime is not installed; the onnx rows are missing")
    modes = [m for m in modes if m[0] in recs]

    warm = packets_of(files[0], args.packet_ms * 1e3, 0.6)  # the numba kernel, each runtime's first calls
    for name, _, cache, threads in modes:
        run_mode(trained, hop_us, recs[name], cache, warm, threads)

    per_file = []
    rows: dict[str, list] = {m[0]: [] for m in modes}
    lat: dict[str, list] = {m[0]: [] for m in modes}
    diffs: dict[str, float] = {m[0]: 0.0 for m in modes}
    for path in files:
        packets = packets_of(path, args.packet_ms * 1e3, max_s)
        entry = {"file": path.name, "events": int(sum(p.events.shape[0] for p in packets))}
        probs = {}
        for name, _, cache, threads in modes:  # side by side, recording by recording
            summary, decisions = run_mode(trained, hop_us, recs[name], cache, packets, threads)
            probs[name] = np.array([d.probs for d in decisions])
            rows[name].append(summary)
            lat[name].append([d.latency_ms for d in decisions])
            entry[name] = {k: summary[k] for k in ("decisions", "stream_s", "processing_s", "latency_median_ms",
                                                   "latency_p95_ms", "real_time_factor")}
        ref = probs[modes[0][0]]
        for name in probs:
            d = float(np.abs(probs[name] - ref).max()) if ref.size else 0.0
            entry[name]["max_prob_diff"] = d
            diffs[name] = max(diffs[name], d)
        per_file.append(entry)
        print(f"{path.name}: {entry['events']:,} events, {entry[modes[0][0]]['stream_s']:.1f} s; " + ", ".join(
            f"{n} {entry[n]['latency_median_ms']:.1f} ms (RTF {entry[n]['real_time_factor']:.1f})" for n in probs),
            flush=True)

    agg = {name: {**aggregate(rows[name], lat[name], args.hop_ms), "backend": backend, "cache": cache,
                  "threads": threads or torch.get_num_threads(), "max_prob_diff_vs_torch": diffs[name]}
           for name, backend, cache, threads in modes}
    exact = [n for n in agg if agg[n]["max_prob_diff_vs_torch"] <= EXACT_ENOUGH and agg[n]["cache"]]
    fastest = max(exact, key=lambda n: agg[n]["real_time_factor"]) if exact else None
    cached = [n for n in agg if agg[n]["cache"]]
    # the command's default: no compilation (seconds before the first decision), within bf16 rounding
    plain = [n for n in cached if agg[n]["max_prob_diff_vs_torch"] <= BF16_ROUNDING and "+compile" not in n
             and agg[n]["threads"] == torch.get_num_threads()]
    within_bf16 = max(plain, key=lambda n: agg[n]["real_time_factor"]) if plain else None
    overall = max(cached, key=lambda n: agg[n]["real_time_factor"]) if cached else None
    spec = trained.frames
    payload = {
        "benchmark": "streaming recogniser on the DVS128 recordings, every backend side by side",
        "machine": machine_info(),
        "load_average_at_start": load_at_start,
        "config": {
            "backbone": "vit_tiny_patch16_224", "img_size": spec.img_size, "n_frames": spec.n_frames,
            "spacing_us": spec.spacing_us, "rho_us": spec.rho_us, "hop_ms": args.hop_ms,
            "packet_ms": args.packet_ms, "new_frames_per_decision": int(round(hop_us / spec.spacing_us)),
            "weights": "random", "sensor_size": [128, 128], "quick": args.quick, "compile": args.compile,
            "all_modes": args.all_modes, "threads_one_because_shared": shared,
            "max_stream_s_per_file": max_s, "exact_enough": EXACT_ENOUGH, "bf16_rounding": BF16_ROUNDING,
        },
        "modes": agg,
        "fastest_exact_enough": fastest,
        "fastest_within_bf16_rounding": within_bf16,
        "stream_default": resolve_backend("auto", "cpu"),
        "fastest": overall,
        "target": {"real_time_factor": TARGET_RTF, "p95_ms": TARGET_P95_MS,
                   "met_by": [n for n in agg if agg[n]["real_time_factor"] >= TARGET_RTF
                              and agg[n]["latency_p95_ms_steady"] < TARGET_P95_MS]},
        "files": per_file,
        "measured_at": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if "torch" in agg and "torch-recompute" in agg:
        payload["cache_speedup_median_latency"] = (agg["torch-recompute"]["latency_median_ms"]
                                                   / agg["torch"]["latency_median_ms"])
    write_json(out, payload)
    for name, a in agg.items():
        print(f"{name:16s} median {a['latency_median_ms']:6.1f} ms  p95 {a['latency_p95_ms_steady']:6.1f} ms (steady)  "
              f"RTF {a['real_time_factor']:6.2f}  max |dp| vs torch {a['max_prob_diff_vs_torch']:.2g}")
    print(f"fastest within {EXACT_ENOUGH:g} of torch's probabilities: {fastest}; within bf16 rounding "
          f"({BF16_ROUNDING:g}), not compiled: {within_bf16}; fastest of all: {overall}; "
          f"RTF >= {TARGET_RTF:g} with p95 < {TARGET_P95_MS:g} ms: {payload['target']['met_by'] or 'none'} -> {out}")

if __name__ == "__main__":
    main()
