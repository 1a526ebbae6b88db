"""Binning speed: ``to_frames`` against tonic's ``ToFrame`` and the naive reference, side by side.

A 1 s stream (10 M events by default) into 16 frames, the serial and the multi-threaded kernel (on one
and on two threads), and a streaming-sized packet (10 ms, 3,000 events, into 1 and 2 frames; the cost
of one call, the per-call overhead included). Writes ``benchmarks/results/binning.json``.
Usage: ``python benchmarks/binning.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import time
import tracemalloc
from pathlib import Path

import numba
import numpy as np

from _support import machine_info, time_call, time_note, write_json
from eventtransact.events import make_events, to_frames, to_frames_reference, uniform_centers

RESULTS = Path(__file__).resolve().parent / "results"


def dvs_stream(rng: np.random.Generator, n: int, duration_us: int, size: int) -> np.ndarray:
    """A DVS-like stream: events clustered around a moving blob plus uniform noise, sorted by t."""
    t = np.sort(rng.integers(0, duration_us, n))
    cx = 64 + 40 * np.sin(2 * np.pi * t / 5e5)
    x = np.clip(np.round(cx + rng.normal(0, 12, n)), 0, size - 1)
    y = np.clip(np.round(64 + rng.normal(0, 20, n)), 0, size - 1)
    return make_events(x, y, t, rng.integers(0, 2, n))


def with_threads(threads: int, fn):
    """``fn`` run with ``numba.set_num_threads(threads)`` (restored after)."""

    def run():
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            return fn()
        finally:
            numba.set_num_threads(before)

    return run


def per_call(fn, calls: int, repeats: int) -> dict:
    """Median seconds of one call of ``fn``, timed over loops of ``calls`` calls."""

    def loop():
        for _ in range(calls):
            fn()

    r = time_call(loop, warmup=1, repeats=repeats)
    return {k: (v / calls if k.endswith("_s") else v) for k, v in r.items()} | {"calls_per_repeat": calls}


def small_packet(tonic, size: int, repeats: int) -> dict:
    """A 10 ms packet of 3,000 events into 1 and 2 frames (streaming), and one event (the per-call cost)."""
    rng = np.random.default_rng(1)
    ev = dvs_stream(rng, 3000, 10_000, size)
    sensor = (size, size)
    rows = {}
    for n_frames in (1, 2):
        centers, window = uniform_centers(0, 10_000, n_frames)
        tf = tonic.transforms.ToFrame(sensor_size=(*sensor, 2), n_time_bins=n_frames)
        r = per_call(lambda c=centers, w=window: to_frames(ev, sensor, c, w), 2000, repeats)
        tonic_r = per_call(lambda tf=tf: tf(ev), 200, max(1, repeats // 2))
        r["M_events_per_s"] = ev.shape[0] / r["median_s"] / 1e6
        r["us_per_call"] = 1e6 * r["median_s"]
        r["tonic_us_per_call"] = 1e6 * tonic_r["median_s"]
        r["speedup_vs_tonic"] = tonic_r["median_s"] / r["median_s"]
        rows[f"3,000 events into {n_frames} frame{'s' if n_frames > 1 else ''} of 2x{size}x{size}"] = r
    one = ev[:1]
    r = per_call(lambda: to_frames(one, sensor, [5000.0], 10_000.0), 5000, repeats)
    r["us_per_call"] = 1e6 * r["median_s"]
    rows[f"1 event into 1 frame (per-call overhead, 2x{size}x{size} zeroed)"] = r
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.epilog = time_note("binning")
    parser.add_argument("--events", type=int, default=10_000_000)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="1 M events, 3 repeats (a smoke run)")
    parser.add_argument("--out", type=Path, default=RESULTS / "binning.json")
    args = parser.parse_args()
    load_at_start = list(os.getloadavg())
    if args.quick:
        args.events, args.repeats = 1_000_000, 3
        if args.out == RESULTS / "binning.json":
            args.out = RESULTS / "binning-quick.json"

    import tonic

    rng = np.random.default_rng(0)
    n, size = args.events, (args.size, args.size)
    ev = dvs_stream(rng, n, 1_000_000, args.size)  # 1 s
    t = ev["t"]
    # The same windows as tonic's ToFrame(n_time_bins): width (t_last - t_first) // n from t_first.
    tonic_window = (int(t[-1]) - int(t[0])) // args.frames
    centers, window = uniform_centers(int(t[0]), int(t[0]) + tonic_window * args.frames, args.frames)

    ours = to_frames(ev, size, centers, window)
    tonic_frames = tonic.transforms.ToFrame(sensor_size=(*size, 2), n_time_bins=args.frames)(ev)
    exact_vs_tonic = bool(np.array_equal(ours, tonic_frames.astype(np.float32)))

    rows = {}
    rows["to_frames (serial)"] = time_call(lambda: to_frames(ev, size, centers, window, parallel=False), repeats=args.repeats)
    rows["to_frames (parallel)"] = time_call(lambda: to_frames(ev, size, centers, window, parallel=True), repeats=args.repeats)
    rows["to_frames (default)"] = time_call(lambda: to_frames(ev, size, centers, window), repeats=args.repeats)
    threads = numba.get_num_threads()
    for k in sorted({1, min(2, threads)}):
        rows[f"to_frames (parallel, {k} thread{'s' if k > 1 else ''})"] = time_call(
            with_threads(k, lambda: to_frames(ev, size, centers, window, parallel=True)), repeats=args.repeats
        )
    tonic_tf = tonic.transforms.ToFrame(sensor_size=(*size, 2), n_time_bins=args.frames)
    rows["tonic ToFrame(n_time_bins)"] = time_call(lambda: tonic_tf(ev), warmup=1, repeats=max(1, args.repeats // 2))
    rows["naive reference (np.add.at)"] = time_call(
        lambda: to_frames_reference(ev, size, centers, window), warmup=0, repeats=1
    )
    base = rows["tonic ToFrame(n_time_bins)"]["median_s"]
    for r in rows.values():
        r["M_events_per_s"] = n / r["median_s"] / 1e6
        r["speedup_vs_tonic"] = base / r["median_s"]

    packet = small_packet(tonic, args.size, args.repeats)

    tracemalloc.start()
    to_frames(ev, size, centers, window)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    payload = {
        "what": f"{n:,} events into {args.frames} frames of 2x{args.size}x{args.size}, medians of {args.repeats} runs",
        "machine": machine_info(),
        "date": time.strftime("%Y-%m-%d"),
        "load_average_at_start": load_at_start,
        "load_average_at_end": list(os.getloadavg()),
        "exact_vs_tonic": exact_vs_tonic,
        "events_bytes": int(ev.nbytes),
        "to_frames_peak_extra_bytes": int(peak),
        "frames_bytes": int(ours.nbytes),
        "numba_threads": threads,
        "numba_threading_layer": numba.threading_layer(),
        "results": rows,
        "small_packet": packet,
    }
    write_json(args.out, payload)
    print(f"{payload['what']} on {payload['machine']['cpu']} ({payload['machine']['cpu_count']} cores)")
    for name, r in rows.items():
        print(f"  {name:32s} {1e3 * r['median_s']:9.1f} ms  {r['M_events_per_s']:8.1f} M ev/s  x{r['speedup_vs_tonic']:.1f} vs tonic")
    print(f"  exact vs tonic: {exact_vs_tonic}; peak extra memory {peak / 1e6:.1f} MB (events {ev.nbytes / 1e6:.0f} MB)")
    print("small packet (10 ms, streaming), one call:")
    for name, r in packet.items():
        extra = f"  {r['M_events_per_s']:8.1f} M ev/s  x{r['speedup_vs_tonic']:.1f} vs tonic" if "M_events_per_s" in r else ""
        print(f"  {name:60s} {r['us_per_call']:8.2f} us{extra}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
