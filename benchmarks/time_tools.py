"""How long each measuring tool takes: its quick mode and its full mode, one tool at a time, wall time.

Each run goes under a time limit with its outputs in a temporary folder (nothing in ``benchmarks/results/`` but
the timings); the load average before and after it and the CPU seconds it used (its own and its children's) are
recorded beside it, since the machine may be shared: wall time under load is longer than on an idle machine.
Writes ``benchmarks/results/tool_times.json``, merged with the timings already there (``--modes quick`` now,
``--modes full`` later), which every tool's ``--help`` quotes. Usage:
``python benchmarks/time_tools.py [--modes quick full] [--tools binning streaming ...] [--limit-s 900]``.

The tools whose full mode is a training study (``ablation``, ``accuracy_latency``, ``reproduce``) or needs a GPU
(``gpu.sh``) are timed in their quick mode only; their full mode's length is set by the study.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
OUT = RESULTS / "tool_times.json"


def commands(tmp: Path) -> dict[str, dict[str, list[str] | None]]:
    """Per tool, the command of each mode (``None``: not timed here), outputs under ``tmp``."""
    py, b = sys.executable, str(REPO / "benchmarks")
    lat = str(tmp / "latency-cpu-quick.json")
    return {
        "binning": {"quick": [py, f"{b}/binning.py", "--quick", "--out", str(tmp / "b.json")],
                    "full": [py, f"{b}/binning.py", "--out", str(tmp / "b.json")]},
        "dataloader": {"quick": [py, f"{b}/dataloader.py", "--quick", "--out", str(tmp / "d.json")],
                       "full": [py, f"{b}/dataloader.py", "--out", str(tmp / "d.json")]},
        "latency": {"quick": [py, f"{b}/latency.py", "--quick", "--device", "cpu", "--out", lat],
                    "full": [py, f"{b}/latency.py", "--device", "cpu", "--compile", "--out", str(tmp / "l.json")]},
        "plot_accuracy_latency": {"quick": [py, f"{b}/plot_accuracy_latency.py", "--latency", lat, "--out",
                                            str(tmp / "p.png")],
                                  "full": [py, f"{b}/plot_accuracy_latency.py", "--latency",
                                           str(RESULTS / "latency-cpu.json"), "--out", str(tmp / "p.png")]},
        "streaming": {"quick": [py, f"{b}/streaming.py", "--quick", "--out", str(tmp / "s.json")],
                      "full": [py, f"{b}/streaming.py", "--out", str(tmp / "s.json")]},
        "train_throughput": {"quick": [py, f"{b}/train_throughput.py", "--quick", "--device", "cpu", "--out",
                                       str(tmp / "t.json")],
                             "full": [py, f"{b}/train_throughput.py", "--device", "cpu", "--out", str(tmp / "t.json")]},
        "optimizer_step": {"quick": [py, f"{b}/optimizer_step.py", "--quick", "--out-dir", str(tmp)],
                           "full": [py, f"{b}/optimizer_step.py", "--out-dir", str(tmp)]},
        "demo": {"quick": [py, f"{b}/demo.py", "--quick", "--out", str(tmp / "demo-quick.json")],
                 "full": [py, f"{b}/demo.py", "--out", str(tmp / "demo.json")]},
        "fuzz_readers": {"quick": [py, f"{b}/fuzz_readers.py", "--quick", "--out-dir", str(tmp)],
                         "full": [py, f"{b}/fuzz_readers.py", "--out-dir", str(tmp)]},
        "summarize": {"quick": [py, f"{b}/summarize.py", "--quick"], "full": [py, f"{b}/summarize.py", "--quick"]},
        "ablation": {"quick": [py, f"{b}/ablation.py", "--quick", "--workdir", str(tmp / "runs"), "--results", str(tmp)],
                     "full": None},
        "accuracy_latency": {"quick": [py, f"{b}/accuracy_latency.py", "--quick", "--workdir", str(tmp / "runs"),
                                       "--results", str(tmp)], "full": None},
        "reproduce": {"quick": None, "full": None},  # needs the paper's data sets
        "gpu.sh": {"quick": ["bash", f"{b}/gpu.sh", "--device", "cpu", "--quick", "--out", str(tmp / "gpu")],
                   "full": None},
    }


def time_one(cmd: list[str], limit_s: float) -> dict:
    """Run ``cmd`` under ``limit_s``; its wall seconds, exit status and the load average around it."""
    before = list(os.getloadavg())
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=limit_s,
                              env={**os.environ, "MPLBACKEND": "Agg"})
        rc, tail = proc.returncode, (proc.stdout + proc.stderr)[-400:]
    except subprocess.TimeoutExpired:
        rc, tail = None, f"stopped at the {limit_s:.0f} s limit"
    now = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (now.ru_utime - used.ru_utime) + (now.ru_stime - used.ru_stime)
    return {"seconds": time.perf_counter() - t0, "cpu_seconds": cpu, "exit_status": rc, "load_average_before": before,
            "load_average_after": list(os.getloadavg()), "date": time.strftime("%Y-%m-%d %H:%M"),
            "output_tail": tail if rc else ""}


def main(argv: list[str] | None = None) -> dict:
    from _support import machine_info, write_json

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--modes", nargs="+", choices=["quick", "full"], default=["quick", "full"])
    parser.add_argument("--tools", nargs="+", default=None, help="only these tools (default: every one)")
    parser.add_argument("--limit-s", type=float, default=900.0, help="time limit of one run")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    import json

    payload = json.loads(args.out.read_text()) if args.out.is_file() else {"times": {}}
    payload.pop("provenance", None)  # this run's
    with tempfile.TemporaryDirectory() as tmp:
        table = commands(Path(tmp))
        for tool in args.tools or list(table):
            for mode in args.modes:
                cmd = table[tool][mode]
                if cmd is None:
                    continue
                print(f"{tool} {mode}: {' '.join(cmd)}", flush=True)
                shown = " ".join(["python", *cmd[1:]] if cmd[0] == sys.executable else cmd)
                row = {**time_one(cmd, args.limit_s), "command": shown.replace(tmp, "TMP").replace(f"{REPO}/", "")}
                payload["times"].setdefault(tool, {})[mode] = row
                print(f"  {row['seconds']:.0f} s, exit {row['exit_status']}, load {row['load_average_before'][0]:.1f}"
                      f" -> {row['load_average_after'][0]:.1f}", flush=True)
                payload.update(machine=machine_info(), what="wall time of each tool's quick and full mode")
                write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
