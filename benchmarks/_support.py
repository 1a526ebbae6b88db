"""What the benchmark scripts share: the machine's description, timing with warm-up and repeats, device
options, autocast and synchronisation, model names, results files, and fit-then-test in child processes.

The scripts import it as ``from _support import ...`` (Python puts a script's own folder first on
``sys.path``); tests put ``benchmarks/`` on the path to do the same.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import platform
import re
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    """What the figures were measured on: CPU, cores, Python, library versions, GPU if any."""
    info = {
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
    }
    import numpy

    info["numpy"] = numpy.__version__
    try:
        import torch

        info["torch"] = torch.__version__
        info["torch_threads"] = torch.get_num_threads()
        if torch.cuda.is_available():
            info["gpu"] = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return info


def time_note(tool: str) -> str:
    """The ``--help`` paragraph that says how long ``tool``'s quick and full modes took, from
    ``benchmarks/results/tool_times.json`` (``python benchmarks/time_tools.py`` measures them)."""
    path = Path(__file__).resolve().parent / "results" / "tool_times.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    modes = data.get("times", {}).get(tool, {})
    parts = []
    for mode in ("quick", "full"):
        r = modes.get(mode)
        if r is None:
            parts.append(f"{mode}: not timed")
        elif r["exit_status"] is None:
            parts.append(f"{mode}: over {r['seconds']:.0f} s (stopped), load average {r['load_average_before'][0]:.1f}")
        else:
            cpu = f" ({r['cpu_seconds']:.0f} CPU s)" if "cpu_seconds" in r else ""
            parts.append(f"{mode}: {r['seconds']:.0f} s{cpu}, load average {r['load_average_before'][0]:.1f} at the "
                         "start" + ("" if r["exit_status"] == 0 else f", exit status {r['exit_status']}"))
    m = data.get("machine", {})
    where = f"{m.get('cpu', 'this machine')} ({m.get('cpu_count', '?')} cores)" if m else "this machine"
    return (f"Time taken (measured by benchmarks/time_tools.py on {where}; the load average says how much else ran): "
            + "; ".join(parts) + ".")


def device_parser(description: str) -> argparse.ArgumentParser:
    """The options every model benchmark shares: ``--device``, ``--precision``, ``--threads``, ``--out``
    and ``--out-dir``; :func:`start_device` applies them."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"], help="bf16 = bf16 autocast")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--out", type=Path, default=None, help="JSON path (default: a name under benchmarks/results)")
    parser.add_argument("--out-dir", type=Path, default=None, help="folder for the default file name")
    return parser


def start_device(parser: argparse.ArgumentParser, args: argparse.Namespace) -> bool:
    """Check ``--device`` and set ``--threads``; whether the run is on CUDA."""
    import torch

    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available")
    if args.threads:
        torch.set_num_threads(args.threads)
    return args.device == "cuda"


def time_call(fn: Callable[[], object], *, warmup: int = 1, repeats: int = 5) -> dict:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times; median/min/max seconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
    }


def ms_stats(stats: dict, key: str) -> dict:
    """:func:`time_call` seconds as milliseconds: ``key`` (the median), ``key_min``, ``key_max``."""
    return {key: 1e3 * stats["median_s"], f"{key}_min": 1e3 * stats["min_s"], f"{key}_max": 1e3 * stats["max_s"]}


def sync(device) -> None:
    """Wait for the device's queued work (CUDA), so a timer measures it; nothing on the CPU."""
    if device.type == "cuda":
        import torch

        torch.cuda.synchronize(device)


def autocast(device, precision: str):
    """bf16 autocast on ``device`` for ``precision == "bf16"``, else a no-op context."""
    if precision == "bf16":
        import torch

        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def split_model_name(name: str) -> tuple[str, int | None]:
    """``<model>[@<frame size>]`` -> (model, size or ``None``); a size that is not a number is a ``ValueError``."""
    base, sep, size = name.partition("@")
    if not base or (sep and not size.isdigit()):
        raise ValueError(f"bad model name {name!r}: expected <model>@<pixels>, e.g. vtn/resnet18@128")
    return base, int(size) if sep else None


REPO = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    """``git ARGS`` in the repository (its stdout stripped), or ``None`` without git or outside a checkout."""
    try:
        proc = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def provenance(machine: dict | None = None) -> dict:
    """What made a results file: the commit (and whether the tree had uncommitted changes), the exact command,
    the machine and its load (the 1, 5 and 15 minute load averages) when the file was written."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    argv = list(sys.argv)
    if argv and Path(argv[0]).is_absolute() and Path(argv[0]).is_relative_to(REPO):
        argv[0] = str(Path(argv[0]).relative_to(REPO))
    return {"commit": _git("rev-parse", "HEAD"), "dirty": None if status is None else bool(status),
            "command": " ".join(["python", *(shlex.quote(a) for a in argv)]),
            "machine": machine or machine_info(), "load_average": list(os.getloadavg()),
            "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def write_json(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` as indented JSON, creating the folder. A payload without ``provenance`` gets this run's
    (:func:`provenance`); one read back from a results file keeps the provenance it has."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if "provenance" not in payload:
        payload = {**payload, "provenance": provenance(payload.get("machine"))}
    path.write_text(json.dumps(payload, indent=2) + "\n")
    return path


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for a single value)."""
    return statistics.mean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def quick_synthetic(root: str | Path) -> list[str]:
    """Overrides that shrink ``configs/synthetic.yaml`` to a fit of seconds (the ``--quick`` modes): one tiny
    recording per class and split at 32x32 under ``root``, four frames, one short epoch."""
    keys = [f"root={root}", "sensor_size=[32, 32]", "train_per_class=1", "val_per_class=1", "test_per_class=1",
            "num_workers=0", "frames.img_size=32", "frames.n_frames=4", "batch_size=4"]
    return [*(f"--data.init_args.{k}" for k in keys), "--trainer.max_epochs=1", "--trainer.enable_progress_bar=false",
            "--trainer.enable_model_summary=false"]


def _cli(args: list[str], cwd: Path | None) -> str:
    """Run ``python -m eventtransact ARGS`` in a child process; its stdout, or an error with its tail."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run([sys.executable, "-m", "eventtransact", *args], cwd=cwd, capture_output=True, text=True,
                          env=env)
    if proc.returncode:
        raise RuntimeError(f"eventtransact {args[0]} failed (exit {proc.returncode}):\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    return proc.stdout


def _option(args: Sequence[str], key: str) -> str | None:
    """The last value of ``--key=V`` or ``--key V`` in ``args``."""
    value = None
    for i, a in enumerate(args):
        if a.startswith(f"--{key}="):
            value = a.split("=", 1)[1]
        elif a == f"--{key}" and i + 1 < len(args):
            value = args[i + 1]
    return value


def logger_folder(args: Sequence[str], cwd: Path | None = None) -> Path:
    """``<save_dir>/<name>`` of the CSV logger a fit with CLI ``args`` logs to: the ``--config`` files in
    order, then ``--trainer.logger.init_args.{save_dir,name}`` overrides (relative to ``cwd``)."""
    import yaml

    logger: dict = {}
    configs = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--config"]
    configs += [a.split("=", 1)[1] for a in args if a.startswith("--config=")]
    for config in configs:
        path = Path(config) if Path(config).is_absolute() or cwd is None else Path(cwd) / config
        section = ((yaml.safe_load(path.read_text()) or {}).get("trainer") or {}).get("logger")
        if isinstance(section, dict):
            logger.update(section.get("init_args") or {})
    for key in ("save_dir", "name"):
        value = _option(args, f"trainer.logger.init_args.{key}")
        if value is not None:
            logger[key] = value
    root = _option(args, "trainer.default_root_dir") or "."
    folder = Path(str(logger.get("save_dir", root))).expanduser() / str(logger.get("name", "lightning_logs"))
    return folder if folder.is_absolute() or cwd is None else Path(cwd) / folder


def _version_folders(folder: Path, since: float, holding: str | None = None) -> list[Path]:
    """``version_N`` folders of ``folder`` (holding the file ``holding``) changed since ``since``, newest last."""
    found = []
    for d in folder.glob("version_*"):
        m = re.fullmatch(r"version_(\d+)", d.name)
        mark = d / holding if holding else d
        if m and mark.exists() and mark.stat().st_mtime >= since:
            found.append((int(m.group(1)), d))
    return [d for _, d in sorted(found)]


def fit_run_folder(folder: Path, since: float) -> Path:
    """The run folder of a fit started at ``since`` logging under ``folder``: what ``folder/LATEST`` names
    (the RunFolder callback writes it when the fit starts), else the newest version folder since then."""
    latest = folder / "LATEST"
    if latest.is_file() and latest.stat().st_mtime >= since:
        run = Path(latest.read_text().strip())
        return run if run.is_absolute() else folder / run
    fresh = _version_folders(folder, since)
    if not fresh:
        raise RuntimeError(f"the fit wrote no run folder under {folder} (no LATEST, no new version_N)")
    return fresh[-1]


def read_confusion(csv_path: str | Path) -> tuple[list[str], list[list[int]]]:
    """Class names and counts (rows = true, columns = predicted) of a test-time ``confusion_matrix.csv``."""
    with Path(csv_path).open(newline="") as f:
        header, *rows = list(csv.reader(f))
    n = len(header) - 1 - (header[-1] == "class accuracy")  # the per-class accuracy column, when written
    return [row[0] for row in rows], [[int(v) for v in row[1 : 1 + n]] for row in rows]


def confusion_accuracy(csv_path: str | Path) -> tuple[float, int]:
    """Accuracy and recording count from a ``confusion_matrix.csv`` written at test time."""
    counts = read_confusion(csv_path)[1]
    total = sum(map(sum, counts))
    correct = sum(counts[i][i] for i in range(len(counts)))
    return (correct / total if total else float("nan")), total


def fit_then_test(args: list[str], *, cwd: Path | None = None, ckpt: str = "best",
                  also: Sequence[str] = ()) -> dict:
    """``eventtransact fit ARGS`` then ``eventtransact test ARGS --ckpt_path RUN/checkpoints/<ckpt>.ckpt``
    in child processes (``ckpt``: ``best``, chosen on validation, or ``last``, the final epoch).

    The fit's run folder is the one its logger folder's ``LATEST`` names, the test's the newest version folder
    holding a new ``test_report.json`` (nothing is read from the commands' output). Returns the run folder,
    the best validation score and epoch (from the checkpoint callback's state),
    the tested checkpoint's epoch, the test figures of the test's ``test_report.json`` (sample accuracy
    and balanced accuracy, and per recording when samples are windows) and the wall time of each command.
    ``also``: other checkpoints (``best``/``last``) of the same run to test, under ``also_<name>``.
    """
    if ckpt not in ("best", "last"):
        raise ValueError(f"ckpt must be 'best' or 'last', got {ckpt!r}")
    t0 = time.perf_counter()
    run_dir = fit_only(args, cwd=cwd)
    fit_s = time.perf_counter() - t0
    from eventtransact.training.checkpoint import read_checkpoint

    tested = run_dir / "checkpoints" / f"{ckpt}.ckpt"
    state = read_checkpoint(tested)
    cb = next(v for k, v in state["callbacks"].items() if k.startswith("ModelCheckpoint"))
    best = read_checkpoint(run_dir / "checkpoints" / "best.ckpt")["epoch"] if ckpt != "best" else state["epoch"]
    out = {"run_dir": str(run_dir), "checkpoint": ckpt, "tested_epoch": int(state["epoch"]), "best_epoch": int(best),
           "val_score": None if cb.get("best_model_score") is None else float(cb["best_model_score"]),
           "monitor": cb.get("monitor"), **evaluate_checkpoint(args, tested, cwd=cwd), "fit_seconds": fit_s}
    for other in also:
        if other != ckpt:
            path = run_dir / "checkpoints" / f"{other}.ckpt"
            out[f"also_{other}"] = {**evaluate_checkpoint(args, path, cwd=cwd),
                                    "tested_epoch": int(read_checkpoint(path)["epoch"])}
    return out


def fit_only(args: list[str], *, cwd: Path | None = None) -> Path:
    """``eventtransact fit ARGS`` in a child process; its run folder (the one its logger folder's ``LATEST`` names)."""
    logs = logger_folder(args, cwd)
    started = time.time() - 1.0  # 1 s of slack for coarse file times
    _cli(["fit", *args], cwd)
    return fit_run_folder(logs, started)


def evaluate_checkpoint(args: list[str], ckpt_path: str | Path, *, cwd: Path | None = None) -> dict:
    """``eventtransact test ARGS --ckpt_path CKPT`` in a child process; the figures of its ``test_report.json``
    (the newest version folder of the logger folder holding a new one)."""
    logs = logger_folder(args, cwd)
    started, t0 = time.time() - 1.0, time.perf_counter()
    _cli(["test", *args, f"--ckpt_path={ckpt_path}"], cwd)
    test_s = time.perf_counter() - t0
    tests = _version_folders(logs, started, holding="test_report.json")
    if not tests:
        raise RuntimeError(f"the test wrote no test_report.json in a new version folder of {logs}")
    report_path = tests[-1] / "test_report.json"
    report = json.loads(report_path.read_text())
    rec = report["recording"]
    return {"test_acc": report["sample"]["acc"], "test_macro_acc": report["sample"]["macro_acc"],
            "test_samples": report["samples"], "test_recordings": report["recordings"],
            "windows": report["windows"], "rec_acc": rec["acc"], "rec_macro_acc": rec["macro_acc"],
            "report": str(report_path), "confusion_csv": str(report_path.parent / "confusion_matrix.csv"),
            "test_seconds": test_s}
