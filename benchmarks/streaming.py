"""Streaming recogniser speed on the real DVS128 recordings, with and without the embedding cache.

The configuration of the issue: a VTN with a ViT-Ti spatial encoder at 128x128, ``n = 16`` frames 25 ms
apart (window 25 ms), a decision every 100 ms (4 new frames each), random weights (speed does not depend
on them). Every recording of ``../shared/data/dvs128_human_actions/`` (jAER AEDAT 2.0, read in chunks) is
cut into 10 ms packets once and fed to both recognisers side by side in one process, cache first, then
recompute, recording by recording. Per mode: decisions per second, median and p95 latency per decision,
real-time factor (stream time / processing time) and whether it keeps up (RTF > 1 and the steady-state
p95 latency, without each recording's first decision, below the hop); the speed-up of the cache; and the largest difference between the two modes' probabilities.

Writes ``benchmarks/results/streaming.json`` (``streaming-quick.json`` with ``--quick``: the first 2.5 s of
one recording, a smoke run of well under a minute). Usage:
``python benchmarks/streaming.py [--quick] [--threads N] [--hop-ms 100]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from _support import machine_info, write_json
from eventtransact.checkpoint import TrainedModel
from eventtransact.data.transforms import FrameSpec
from eventtransact.models import VTN
from eventtransact.streaming import StreamingRecognizer, iter_packets, open_recording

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


def run_mode(trained: TrainedModel, packets: list, hop_us: float, cache: bool) -> tuple[dict, list]:
    rec = StreamingRecognizer(trained, hop_us=hop_us, cache_embeddings=cache)
    rec.warm_up()
    decisions = list(rec.run(packets))
    return rec.summary().as_dict(), decisions


def aggregate(rows: list[dict], latencies: list[list[float]], hop_ms: float) -> dict:
    """Totals over the recordings. ``steady``: without each recording's first decision (with the cache it
    embeds a whole clip once; later ones embed only the hop's new frames)."""
    stream_s = sum(r["stream_s"] for r in rows)
    proc_s = sum(r["processing_s"] for r in rows)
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
        "keeps_up_in_real_time": bool(rtf > 1.0 and p95_steady < hop_ms),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="first 2.5 s of one recording (a smoke run)")
    parser.add_argument("--hop-ms", type=float, default=100.0)
    parser.add_argument("--packet-ms", type=float, default=10.0)
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    out = args.out or RESULTS / ("streaming-quick.json" if args.quick else "streaming.json")
    files = sorted(args.data.glob("*.aedat"))
    if not files:
        raise SystemExit(f"no .aedat recordings in {args.data} (the DVS128 recordings beside the checkout)")
    if args.quick:
        files = [args.data / "alex_walking_for_10secs.aedat"] if (args.data / "alex_walking_for_10secs.aedat").is_file() else files[:1]
    max_s = 2.5 if args.quick else None
    trained = build_model()
    hop_us = args.hop_ms * 1e3

    # warm-up: the numba kernel, torch's first calls
    warm = packets_of(files[0], args.packet_ms * 1e3, 0.6)
    for cache in (True, False):
        run_mode(trained, warm, hop_us, cache)

    per_file, lat = [], {True: [], False: []}
    rows = {True: [], False: []}
    max_diff = 0.0
    for path in files:
        packets = packets_of(path, args.packet_ms * 1e3, max_s)
        entry = {"file": path.name, "events": int(sum(p.events.shape[0] for p in packets))}
        results = {}
        for cache in (True, False):
            summary, decisions = run_mode(trained, packets, hop_us, cache)
            results[cache] = decisions
            rows[cache].append(summary)
            lat[cache].append([d.latency_ms for d in decisions])
            entry["cache" if cache else "recompute"] = {
                k: summary[k] for k in ("decisions", "stream_s", "processing_s", "latency_median_ms",
                                        "latency_p95_ms", "real_time_factor")
            }
        a = np.array([d.probs for d in results[True]])
        b = np.array([d.probs for d in results[False]])
        entry["max_prob_diff"] = float(np.abs(a - b).max()) if a.size else 0.0
        max_diff = max(max_diff, entry["max_prob_diff"])
        per_file.append(entry)
        c, r = entry["cache"], entry["recompute"]
        print(f"{path.name}: {entry['events']:,} events, {c['stream_s']:.1f} s; cache {c['latency_median_ms']:.1f} ms "
              f"(RTF {c['real_time_factor']:.2f}), recompute {r['latency_median_ms']:.1f} ms "
              f"(RTF {r['real_time_factor']:.2f})", flush=True)

    cache_agg = aggregate(rows[True], lat[True], args.hop_ms)
    full_agg = aggregate(rows[False], lat[False], args.hop_ms)
    spec = trained.frames
    payload = {
        "benchmark": "streaming recogniser on the DVS128 recordings",
        "machine": machine_info(),
        "config": {
            "backbone": "vit_tiny_patch16_224", "img_size": spec.img_size, "n_frames": spec.n_frames,
            "spacing_us": spec.spacing_us, "rho_us": spec.rho_us, "hop_ms": args.hop_ms,
            "packet_ms": args.packet_ms, "new_frames_per_decision": int(round(hop_us / spec.spacing_us)),
            "weights": "random", "sensor_size": [128, 128], "quick": args.quick,
            "max_stream_s_per_file": max_s,
        },
        "cache": cache_agg,
        "recompute": full_agg,
        "speedup_median_latency": full_agg["latency_median_ms"] / cache_agg["latency_median_ms"],
        "speedup_real_time_factor": cache_agg["real_time_factor"] / full_agg["real_time_factor"],
        "max_prob_diff_cache_vs_recompute": max_diff,
        "files": per_file,
        "measured_at": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    write_json(out, payload)
    print(f"cache: median {cache_agg['latency_median_ms']:.1f} ms, p95 {cache_agg['latency_p95_ms']:.1f} ms, "
          f"RTF {cache_agg['real_time_factor']:.2f}; recompute: median {full_agg['latency_median_ms']:.1f} ms, "
          f"p95 {full_agg['latency_p95_ms']:.1f} ms, RTF {full_agg['real_time_factor']:.2f}; "
          f"speed-up {payload['speedup_median_latency']:.2f}x -> {out}")


if __name__ == "__main__":
    main()
