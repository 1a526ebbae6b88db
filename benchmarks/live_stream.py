"""Live streaming on a shared CPU: decisions per second, lag and real-time factor from a DV network source beside the
file replay, on an otherwise idle machine and beside a competing load, for torch's default threads and one thread.

The model is benchmarks/streaming.py's (a VTN with a ViT-Ti spatial encoder at 128x128, 16 frames 25 ms apart,
random weights; a decision every 100 ms). The recording: the first ``--seconds`` of a real DVS128 recording
(``../shared/data/dvs128_human_actions/alex_walking_for_10secs.aedat``). Per setting:

- ``file``: the recording read in chunks and fed as fast as possible (``eventtransact stream --input FILE``'s path):
  decisions per second, latency, real-time factor (stream time / processing time).
- ``network``: a dv-processing ``NetworkWriter`` in a child process serves the same events at real speed on
  127.0.0.1, and the live path of ``eventtransact stream --input dv://...`` (:func:`run_live`, the reader in its own
  process, drop to newest) recognises them: decisions per second of stream, lag from each packet's arrival to its
  decision (median, p95), skipped decisions, real-time factor, and whether it kept up (nothing skipped, p95 lag
  below the hop).

The competing load (``contention``): one busy process per core (a pure-Python loop each), started before and
stopped after the setting's runs, what a robot's other processes do to the recogniser. The modes run side by side
in one process, each setting's file and network runs one after the other. The machine's load average is written
with the results: on a shared machine "idle" means no load of this benchmark's own.

``--quick``: 2 s of stream, one thread only (a smoke run, about a minute). Full (default): 3 s of stream, torch's
default threads and one thread, idle and under contention, each file replay stopped after 10 s of processing
(about two minutes on the 2-core development machine). Writes
``benchmarks/results/live_stream.json`` (``live_stream-quick.json`` with ``--quick``). Usage:
``python benchmarks/live_stream.py [--quick] [--seconds S] [--threads N ...] [--backend torch]``.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
RECORDING = Path(__file__).resolve().parents[2] / "shared" / "data" / "dvs128_human_actions" / "alex_walking_for_10secs.aedat"


# -- child processes: the server and the competing load ----------------------------------------------


def serve(port: int, npy: str, go: str, speed: float = 1.0) -> None:  # pragma: no cover - a child process
    """Serve ``npy``'s events at ``speed`` times real time in 10 ms packets once a client stays connected and ``go``
    exists, then exit (the server goes away)."""
    import dv_processing as dv

    events = np.load(npy)
    writer = dv.io.NetworkWriter("127.0.0.1", port, dv.io.Stream.EventStream(0, "events", "benchmark", (128, 128)))
    print("up", flush=True)
    since, deadline = None, time.monotonic() + 120
    while time.monotonic() < deadline:
        since = None if writer.getClientCount() == 0 else (since or time.monotonic())
        if since is not None and time.monotonic() - since > 0.2 and Path(go).exists():
            break
        time.sleep(0.005)
    t = events["t"]
    edges = np.arange(int(t[0]) // 10_000 * 10_000, int(t[-1]) + 10_001, 10_000)
    cuts = np.searchsorted(t, edges)
    stores = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):  # built before the clock starts
        store = dv.EventStore()
        for x, y, tt, p in zip(events["x"][a:b].tolist(), events["y"][a:b].tolist(), events["t"][a:b].tolist(),
                               events["p"][a:b].tolist(), strict=True):
            store.push_back(tt, x, y, bool(p))
        stores.append(store)
    wall0, t0 = time.perf_counter(), float(edges[0])
    for store, end in zip(stores, edges[1:], strict=True):
        if store.size():
            writer.writeEvents(store)
        wait = wall0 + (end - t0) / 1e6 / speed - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
    while writer.getQueuedPacketCount() and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(0.3)
    os._exit(0)


def busy() -> None:  # pragma: no cover - a child process
    x = 0
    while True:
        x = (x * 1103515245 + 12345) % 2147483648


class Load:
    """One busy process per core while the block runs (``n = 0``: none)."""

    def __init__(self, n: int) -> None:
        self.n, self.procs = n, []

    def __enter__(self):
        self.procs = [subprocess.Popen([sys.executable, __file__, "--busy"]) for _ in range(self.n)]
        time.sleep(0.5 if self.n else 0)
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
            p.wait(10)


# -- the runs ---------------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_file(trained, backend: str, hop_us: float, path: Path, seconds: float, max_wall_s: float = 10.0) -> dict:
    """The file replay as ``eventtransact stream --input FILE`` runs it (as fast as possible), stopped after
    ``max_wall_s`` of processing (``stream_s`` then says how far it got)."""
    from eventtransact.streaming import StreamingRecognizer, iter_packets, open_recording

    rec = StreamingRecognizer(trained, hop_us=hop_us, sensor_size=(128, 128), backend=backend)
    rec.warm_up()
    t_stop = None
    wall0 = time.perf_counter()
    for packet in iter_packets(open_recording(path).chunks(), 10_000.0):
        if packet.events.shape[0]:
            t_stop = t_stop or float(packet.events["t"][0]) + seconds * 1e6
            if float(packet.events["t"][0]) >= t_stop or time.perf_counter() - wall0 > max_wall_s:
                break
        rec.feed(packet)
    rec.finish()
    s = rec.summary()
    return {"decisions": s.decisions, "decisions_per_s": s.decisions_per_s, "latency_median_ms": s.latency_median_ms,
            "latency_p95_ms": s.latency_p95_ms, "real_time_factor": s.real_time_factor, "stream_s": s.stream_s,
            "skipped": s.skipped}


def run_network(trained, backend: str, hop_us: float, npy: Path, tmp: Path) -> dict:
    """The live path of ``eventtransact stream --input dv://127.0.0.1:PORT`` on a writer serving at real speed."""
    from eventtransact.streaming import StreamingRecognizer
    from eventtransact.streaming.live import DVNetworkSource, LiveRun, run_live

    port, go = free_port(), tmp / f"go-{time.monotonic_ns()}"
    server = subprocess.Popen([sys.executable, __file__, "--serve", str(port), str(npy), str(go)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == "up"
        source = DVNetworkSource("127.0.0.1", port)
        source.open()
        rec = StreamingRecognizer(trained, hop_us=hop_us, sensor_size=source.sensor_size, backend=backend)
        rec.warm_up()
        lags: list[float] = []

        def emit(decisions, lag_ms) -> None:
            lags.extend(x for x in lag_ms if x is not None)

        go.touch()
        wall0 = time.perf_counter()
        stats = run_live(rec, source, emit, LiveRun(idle_timeout_s=3.0))
        wall = time.perf_counter() - wall0
        source.close()
    finally:
        server.kill()
        server.wait(10)
    s = rec.summary()
    hop_ms = hop_us / 1e3
    p95 = float(np.percentile(lags, 95)) if lags else float("nan")
    return {"decisions": s.decisions, "skipped": s.skipped, "decisions_per_s_of_stream": s.decisions / s.stream_s,
            "lag_median_ms": statistics.median(lags) if lags else float("nan"), "lag_p95_ms": p95,
            "latency_median_ms": s.latency_median_ms, "latency_p95_ms": s.latency_p95_ms,
            "real_time_factor": s.real_time_factor, "stream_s": s.stream_s, "wall_s": wall,
            "keeps_up": bool(s.skipped == 0 and p95 < hop_ms), "ended": stats.ended}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--serve":
        serve(int(sys.argv[2]), sys.argv[3], sys.argv[4])
    if len(sys.argv) > 1 and sys.argv[1] == "--busy":
        busy()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 s of stream, one thread: a smoke run")
    parser.add_argument("--seconds", type=float, help="stream seconds per run (default: 3, 2 with --quick)")
    parser.add_argument("--threads", type=int, nargs="+", help="torch thread counts (default: torch's and 1)")
    parser.add_argument("--backend", default="torch", help="the recogniser's backend (default torch)")
    parser.add_argument("--out", help="results file")
    args = parser.parse_args()
    if not RECORDING.is_file():
        sys.exit(f"the recording {RECORDING} is not there (the shared data folder beside the checkout)")
    import importlib.util

    if importlib.util.find_spec("dv_processing") is None:
        print("live_stream.py: dv-processing is not installed (pip install 'eventtransact[live]'); nothing measured")
        return
    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _support import machine_info, write_json
    from eventtransact.events import read_events
    from streaming import build_model

    default_threads = torch.get_num_threads()
    seconds = args.seconds or (2.0 if args.quick else 3.0)
    threads = args.threads or ([1] if args.quick else sorted({default_threads, 1}, reverse=True))
    trained = build_model()
    hop_us = 100_000.0
    events = read_events(RECORDING).events
    events = events[events["t"] < events["t"][0] + seconds * 1e6]
    rows = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        npy = tmp / "events.npy"
        np.save(npy, events)
        for load_name, n_load in (("idle", 0), ("contention", os.cpu_count() or 2)):
            with Load(n_load):
                for n in threads:
                    torch.set_num_threads(n)
                    file = run_file(trained, args.backend, hop_us, RECORDING, seconds)
                    net = run_network(trained, args.backend, hop_us, npy, tmp)
                    for source, r in (("file", file), ("network", net)):
                        rows.append({"load": load_name, "threads": n, "source": source, **r})
                        print(f"{load_name:>10} threads {n} {source:>7}: " + ", ".join(
                            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()), flush=True)
        torch.set_num_threads(default_threads)
    net_rows = {(r["load"], r["threads"]): r for r in rows if r["source"] == "network"}
    kept = sorted(n for (load, n), r in net_rows.items() if load == "contention" and r["keeps_up"])
    under = {n: r for (load, n), r in net_rows.items() if load == "contention"}
    best = max(under, key=lambda n: (under[n]["real_time_factor"], -under[n]["lag_median_ms"])) if under else None
    payload = {"machine": machine_info(), "recording": RECORDING.name, "seconds": seconds, "hop_ms": hop_us / 1e3,
               "backend": args.backend, "torch_default_threads": default_threads,
               "competing_load": f"{os.cpu_count()} busy processes (one per core)", "rows": rows,
               "threads_that_keep_up_under_contention": kept, "best_threads_under_contention": best}
    out = args.out or RESULTS / ("live_stream-quick.json" if args.quick else "live_stream.json")
    print(f"written {write_json(out, payload)}")


if __name__ == "__main__":
    main()
