"""Accuracy against latency with both axes measured: every model trained, tested and timed here.

For each data set (``configs/accuracy_latency/<data set>.yaml``: one budget and recipe for every model) and
each model (``configs/accuracy_latency/models/<model>.yaml``: VTNs with ViT-Ti/S and ResNet-18 spatial
encoders; R3D-18, R(2+1)D-18, S3D and Video Swin-T adapted to 2 channels), for every seed:
``eventtransact fit --config DATA --config MODEL`` then ``test`` on the best checkpoint (the test clip
protocol of the data module: 5 clips per recording, probabilities averaged). Latency, the paper's protocol
on the trained model at its own input size: preprocessing (slice, bin, normalise, resize one clip from a
test recording) + forward of that clip at batch size 1, float32 PyTorch and ONNX Runtime (on CUDA: float32
and bf16 autocast), medians after warm-up (the first trained seed's model; ``--latency-only``: the lowest seed
whose checkpoint is still there; latency does not depend on the weights).

Each point is rerun alone with its two configs. Writes ``benchmarks/results/accuracy_latency.json`` and
``.md`` (rewritten after every run) and ``accuracy_latency_measured-cpu.png``: one panel per data set,
measured points filled with the spread over seeds as error bars, the Pareto front (no other point both
faster and more accurate), and a panel of the paper's reported DVS128 accuracies (hollow) at the latencies
``benchmarks/latency.py`` measured here at the paper's size, when its results file is there.

Data: the synthetic gestures (generated) and N-MNIST (the 1000 training recordings of
``../shared/data/nmnist_small``: Train = ids 1-800, Test = ids 801-1000; or ``--nmnist-root``).
Usage: ``python benchmarks/accuracy_latency.py [--datasets synthetic nmnist] [--models ...] [--seeds 0 1 2]
[--resume] [--quick]`` (``--quick``: tiny synthetic data, 2 models, 1 seed, 1 epoch: checks the script).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shlex
import statistics
import sys
import time
from pathlib import Path

from _support import (
    fit_only,
    fit_then_test,
    machine_info,
    mean_sd,
    ms_stats,
    time_call,
    time_note,
    write_json,
)

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "accuracy_latency"
RESULTS = REPO / "benchmarks" / "results"
DATASETS = ("synthetic", "nmnist")
MODELS = ("vtn_vit_tiny_patch16_224", "vtn_vit_small_patch16_224", "vtn_resnet18", "vtn_resnet18_coords",
          "vtn_resnet18_fn", "vtn_resnet18_fn_pos", "vtn_vit_tiny_fn", "vtn_vit_small_fn", "vtn_event_cnn_s",
          "r3d_18", "r2plus1d_18", "s3d", "swin3d_t")
QUICK_MODELS = ("vtn_resnet18", "r3d_18")
PAPER_FRAMES, PAPER_SIZE = 16, 224
QUICK_DATA = ["--data.init_args.sensor_size=[32,32]", "--data.init_args.train_per_class=2",
              "--data.init_args.val_per_class=1", "--data.init_args.test_per_class=1", "--data.init_args.num_workers=0",
              "--data.init_args.batch_size=4", "--trainer.max_epochs=1", "--trainer.limit_train_batches=2",
              "--trainer.limit_val_batches=1"]
LABELS = {"vtn_vit_tiny_patch16_224": "VTN ViT-Ti", "vtn_vit_small_patch16_224": "VTN ViT-S",
          "vtn_resnet18": "VTN ResNet-18", "vtn_resnet18_coords": "VTN ResNet-18 + xy",
          "vtn_resnet18_fn": "VTN ResNet-18 + frame norm",
          "vtn_resnet18_fn_pos": "VTN ResNet-18 + frame norm + order", "vtn_vit_tiny_fn": "VTN ViT-Ti + frame norm",
          "vtn_vit_small_fn": "VTN ViT-S + frame norm",
          "vtn_event_cnn_s": "VTN event CNN-S",
          "r3d_18": "R3D-18", "r2plus1d_18": "R(2+1)D-18", "s3d": "S3D", "swin3d_t": "Video Swin-T"}


def _module(name: str):
    """A sibling benchmark script as a module (this folder is on ``sys.path``, as for ``_support``)."""
    return importlib.import_module(name)


# --------------------------------------------------------------------------------------------------
# latency of a trained model

CPU_BACKENDS = ("fp32", "onnx", "openvino-bf16")  # benchmarks/latency.py's backends, timed side by side


def measure_latency(ckpt: str | Path, recording: str | Path, repeats: int = 10, warmup: int = 3,
                    device: str = "cpu") -> dict:
    """Preprocessing + forward of one clip at batch size 1 on the trained model of ``ckpt`` (float32
    PyTorch; on the CPU also ONNX Runtime and OpenVINO bf16 where they run; bf16 autocast on CUDA); the clip
    is the centred one of ``recording``."""
    import tempfile

    import numpy as np
    import torch

    from eventtransact.data.clips import uniform_clip_centers
    from eventtransact.data.transforms import make_clip
    from eventtransact.events import read_events
    from eventtransact.training.checkpoint import load_trained

    latency = _module("latency")
    trained = load_trained(ckpt)
    spec, stream = trained.frames, read_events(recording)
    centers = uniform_clip_centers(stream.t_start, stream.t_end, spec.n_frames, spec.spacing_us, spec.rho_us, 1)[0]
    lo, hi = centers[0] - spec.rho_us / 2, centers[-1] + spec.rho_us / 2

    def preprocess() -> torch.Tensor:
        a, b = np.searchsorted(stream.events["t"], [lo, hi])
        return make_clip(stream.events[a:b], stream.sensor_size, centers, spec).unsqueeze(0)

    out = ms_stats(time_call(preprocess, warmup=warmup, repeats=max(10, repeats)), "preprocess_ms")
    dev = torch.device(device)
    clip, model = preprocess().to(dev), trained.model.to(dev)
    with tempfile.TemporaryDirectory(prefix="acc-lat-") as tmp:
        for backend in CPU_BACKENDS if dev.type == "cpu" else ("fp32", "bf16"):
            try:
                run = latency.backend_forward(model, clip, backend, dev, Path(tmp))
                out.update({f"{backend}_{k}": v for k, v in
                            ms_stats(time_call(run, warmup=warmup, repeats=repeats), "forward_ms").items()})
            except Exception as e:  # noqa: BLE001 - a backend that cannot run a model is recorded, not fatal
                out[f"{backend}_error"] = f"{type(e).__name__}: {e}"[:300]
    out["total_ms"] = out["preprocess_ms"] + out["fp32_forward_ms"]
    out["params_M"] = sum(p.numel() for p in trained.model.parameters()) / 1e6
    out["input"] = [spec.n_frames, spec.in_chans, spec.img_size, spec.img_size]
    out["device"] = device
    return out


def point_args(dataset: str, model: str, seed: int, save_dir: Path, tag: str, root_args: list[str], *,
               quick: bool = False, device: str = "cpu", paper: bool = False) -> list[str]:
    """The ``eventtransact fit``/``test`` options of one point: its two configs, its run folder ``save_dir/tag``,
    its seed and data (``root_args``), and the options of ``--quick``, ``--device`` and ``--paper-size``."""
    return ["--config", str(CONFIGS / f"{dataset}.yaml"), "--config", str(CONFIGS / "models" / f"{model}.yaml"),
            f"--trainer.logger.init_args.save_dir={save_dir}", f"--trainer.logger.init_args.name={tag}",
            "--trainer.enable_progress_bar=false", f"--seed_everything={seed}", *root_args,
            *(QUICK_DATA if quick else []), *(["--trainer.accelerator=gpu"] if device == "cuda" else []),
            *(paper_size(dataset, model) if paper else [])]


def root_options(dataset: str, root: Path, workdir: Path) -> list[str]:
    """The data options of ``dataset`` read from ``root`` (N-MNIST's event cache under ``workdir``)."""
    return [f"--data.init_args.root={root}", *([f"--data.init_args.cache_dir={workdir / 'cache'}"]
                                                if dataset == "nmnist" else [])]


TIMING_FIT = ["--trainer.max_epochs=1", "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"]


def paper_size(dataset: str, model: str) -> list[str]:
    """Overrides for the paper's input (16 frames of 224x224; ViT patches of 16): the data set's frame spacing
    and window scaled so that a clip spans the same time as with its own frame count."""
    import yaml

    frames = yaml.safe_load((CONFIGS / f"{dataset}.yaml").read_text())["data"]["init_args"]["frames"]
    k = frames["n_frames"] / PAPER_FRAMES
    out = [f"--data.init_args.frames.n_frames={PAPER_FRAMES}", f"--data.init_args.frames.img_size={PAPER_SIZE}",
           f"--data.init_args.frames.spacing_us={frames['spacing_us'] * k:g}",
           f"--data.init_args.frames.rho_us={frames['rho_us'] * k:g}"]
    if model.startswith("vtn_vit"):
        out.append("--model.model.init_args.backbone_kwargs={patch_size: 16}")
    return out


# --------------------------------------------------------------------------------------------------
# tables and the plot


def training_precision(row: dict) -> str | None:
    """The Lightning precision a run trained at: the row's record, else its run folder's ``config.yaml``
    (``null`` there is Lightning's default, ``32-true``); None where neither is left."""
    if row.get("precision"):
        return row["precision"]
    config = Path(row["run_dir"]) / "config.yaml" if row.get("run_dir") else None
    if config is None or not config.is_file():
        return None
    import yaml

    value = (yaml.safe_load(config.read_text()).get("trainer") or {}).get("precision")
    return str(value) if value is not None else "32-true"


def summarize(rows: list[dict], latencies: dict) -> list[dict]:
    """One point per (data set, model): test accuracy mean and sd over seeds, latency, training precision,
    Pareto flag. Each row gets its ``precision`` (:func:`training_precision`) where it is known."""
    points = []
    for r in rows:
        if (precision := training_precision(r)) is not None:
            r["precision"] = precision
    for key in dict.fromkeys((r["dataset"], r["model"]) for r in rows):
        accs = [100 * r["test_acc"] for r in rows if (r["dataset"], r["model"]) == key]
        precisions = sorted({r["precision"] for r in rows if (r["dataset"], r["model"]) == key and "precision" in r})
        mean, sd = mean_sd(accs)
        lat = latencies.get(f"{key[0]}/{key[1]}", {})
        points.append({"dataset": key[0], "model": key[1], "label": LABELS.get(key[1], key[1]), "seeds": len(accs),
                       "acc_mean": mean, "acc_sd": sd, "accs": accs, "latency_ms": lat.get("total_ms"),
                       "fp32_forward_ms": lat.get("fp32_forward_ms"), "onnx_forward_ms": lat.get("onnx_forward_ms"),
                       "bf16_forward_ms": lat.get("bf16_forward_ms"),
                       "openvino_bf16_forward_ms": lat.get("openvino-bf16_forward_ms"),
                       "params_M": lat.get("params_M"), "precision": "/".join(precisions) or None,
                       "fit_s_mean": statistics.mean(r["fit_seconds"] for r in rows if (r["dataset"], r["model"]) == key)})
    for p in points:
        rivals = [q for q in points if q["dataset"] == p["dataset"] and q is not p and q["latency_ms"] is not None]
        p["pareto"] = p["latency_ms"] is not None and not any(
            q["latency_ms"] <= p["latency_ms"] and q["acc_mean"] >= p["acc_mean"]
            and (q["latency_ms"] < p["latency_ms"] or q["acc_mean"] > p["acc_mean"]) for q in rivals)
    return points


def markdown(payload: dict) -> str:
    m, dev = payload["machine"], payload.get("device", "cpu")
    second = "onnx" if dev == "cpu" else "bf16"
    lines = [
        "# Accuracy and latency, both measured",
        "",
        f"{m['cpu']} ({m['cpu_count']} cores), torch {m['torch']}, {payload['date']}; load average "
        f"{payload['load_average_at_start'][0]:.2f} at the start, {payload['load_average_at_end'][0]:.2f} at the end. "
        f"Command: `{payload['command']}`. Test accuracy: mean ± sd over the seeds (best checkpoint on validation); "
        f"latency: preprocessing + float32 forward of one clip, batch size 1, median, on the {dev.upper()}; "
        f"{'ONNX Runtime and OpenVINO bf16 (exported ONNX, bf16 matrix units; `-` where the CPU has none)' if dev == 'cpu' else 'bf16 autocast'} beside it. "
        "Pareto: no other model of the data set is both faster and more accurate.",
        *([f"Latencies timed again by `--latency-only` on {t['date']}, load average {t['load_average_at_start'][0]:.2f} "
           f"at its start, {t['load_average_at_end'][0]:.2f} at its end (the trainings had shared the CPU)."]
          if (t := payload.get("latency_timed")) else []),
        *([f"Timed on a one-batch fit of the point's configs (its trained checkpoints were deleted; the latency does "
           f"not depend on the weights): {', '.join(payload['latencies_untrained'])}."]
          if payload.get("latencies_untrained") else []),
        *([f"Runs replaced by a later file's (`--supersede`): {'; '.join(payload['superseded'])}."]
          if payload.get("superseded") else []),
        "",
        "Trained at: the Lightning precision of the fits (`32-true`: float32; `bf16-mixed`: bf16 autocast, set by a "
        "data set's config for speed); the latency columns time the float32 model either way.",
        "",
        f"| data set | model | seeds | test accuracy % | latency ms | forward fp32 ms | forward {second.upper()} ms | "
        + ("forward OpenVINO bf16 ms | " if dev == "cpu" else "") + "params (M) | trained at | fit s | Pareto |",
        "|---|---|---:|---:|---:|---:|---:|" + ("---:|" if dev == "cpu" else "") + "---:|---|---:|:---:|",
    ]

    def f(v, d=1):
        return "-" if v is None else f"{v:.{d}f}"

    for p in payload["points"]:
        lines.append(f"| {p['dataset']} | {p['label']} | {p['seeds']} | {p['acc_mean']:.1f} ± {p['acc_sd']:.1f} | "
                     f"{f(p['latency_ms'])} | {f(p['fp32_forward_ms'])} | {f(p.get(f'{second}_forward_ms'))} | "
                     + (f"{f(p.get('openvino_bf16_forward_ms'))} | " if dev == "cpu" else "") +
                     f"{f(p['params_M'])} | {p.get('precision') or '-'} | {p['fit_s_mean']:.0f} | "
                     f"{'yes' if p['pareto'] else ''} |")
    return "\n".join(lines) + "\n"


def paper_points(latency_json: Path) -> list[dict]:
    """The paper's reported DVS128 accuracies at the latencies measured here (``benchmarks/latency.py``)."""
    if not latency_json.is_file():
        return []
    plot = _module("plot_accuracy_latency")
    rows = [r for r in plot.read_accuracy(plot.ACCURACY_CSV) if r["source"] == "paper (reported)"
            and "DVS128" in (r.get("dataset") or "")]
    return plot.join(rows, json.loads(latency_json.read_text()))[0]


def label_heights(points: list[dict], gap: float, char_decades: float = 0.012) -> list[float]:
    """The accuracy at which each point's label (written to the right of its marker) is drawn: its own, moved down
    where a label placed before it (from the top) would overlap it, i.e. their texts share some latency (a label
    is ``char_decades`` of a decade long per character) and lie less than ``gap`` apart."""
    import math

    order = sorted(range(len(points)), key=lambda i: -points[i]["acc_mean"])
    placed: list[tuple[float, float, float]] = []  # (start, end in log10 latency, label height)
    heights = [0.0] * len(points)
    for i in order:
        p = points[i]
        x0 = math.log10(p["latency_ms"])
        x1 = x0 + char_decades * len(p["label"])
        h = p["acc_mean"]
        moved = True
        while moved:
            moved = False
            for a, b, ph in placed:
                if a < x1 and x0 < b and abs(h - ph) < 0.999 * gap:  # (a label put at ph - gap is clear of ph)
                    h, moved = ph - gap, True
        placed.append((x0, x1, h))
        heights[i] = h
    return heights


def draw(points: list[dict], paper: list[dict], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import math

    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    datasets = list(dict.fromkeys(p["dataset"] for p in points))
    panels = datasets + (["DVS128 Gesture (paper, reported)"] if paper else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), dpi=120, squeeze=False)
    for ax, name in zip(axes[0], panels, strict=True):
        if name in datasets:
            pts = [p for p in points if p["dataset"] == name and p["latency_ms"] is not None]
            span = max((p["acc_mean"] + p["acc_sd"] for p in pts), default=1) - min(
                (p["acc_mean"] - p["acc_sd"] for p in pts), default=0)
            for p, h in zip(pts, label_heights(pts, gap=0.05 * span), strict=True):
                ax.errorbar(p["latency_ms"], p["acc_mean"], yerr=p["acc_sd"], fmt="o", ms=7, capsize=3,
                            color="tab:red" if p["pareto"] else "tab:blue")
                moved = abs(h - p["acc_mean"]) > 1e-9
                ax.annotate(p["label"], (p["latency_ms"], p["acc_mean"]), xytext=(p["latency_ms"] * 1.06, h),
                            textcoords="data", fontsize=7.5, va="center",
                            arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.5"} if moved else None)
            front = sorted((p for p in pts if p["pareto"]), key=lambda p: p["latency_ms"])
            if len(front) > 1:
                ax.plot([p["latency_ms"] for p in front], [p["acc_mean"] for p in front], "--", color="tab:red",
                        lw=1, label="Pareto front")
                ax.legend(fontsize=7.5, loc="lower right")
            ax.set_title(f"{name}: measured (mean ± sd over seeds)", fontsize=9)
        else:
            for p in paper:
                ax.scatter(p["latency_ms"], p["accuracy"], marker="s", s=60, facecolors="none", edgecolors="0.3")
                ax.annotate(p.get("label") or p["model"], (p["latency_ms"], p["accuracy"]), xytext=(6, -3),
                            textcoords="offset points", fontsize=7.5)
            ax.set_title("paper's accuracy (reported), latency measured here at 224 px", fontsize=9)
        ax.set_xscale("log")
        lo, hi = ax.get_xlim()
        lo, hi = lo / 1.5, hi * 2.5  # room for the labels on the right
        ax.set_xlim(lo, hi)
        # decade labels only, unless no power of 10 lies inside the range: then label the minor ticks (2, 3, ... x 10^k)
        has_decade = math.floor(math.log10(hi)) > math.floor(math.log10(lo))
        ax.xaxis.set_minor_formatter(NullFormatter() if has_decade else FuncFormatter(lambda v, _pos: f"{v:g}"))
        ax.set_xlabel("preprocessing + forward, one clip, batch 1 (ms, log)")
        ax.set_ylabel("test accuracy (%)")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


# --------------------------------------------------------------------------------------------------
# the run


def test_recording(dataset: str, root: Path) -> Path:
    """A test recording of ``dataset`` under ``root``: N-MNIST's first ``Test`` file, or the first of the
    synthetic data set's generated recordings (event arrays in its cache folder)."""
    pattern = "Test/*/*" if dataset == "nmnist" else "*/*.npy"
    found = sorted(p for p in root.glob(pattern) if p.suffix.lower() in (".npy", ".bin", ".bs2"))
    if not found:
        raise RuntimeError(f"no {dataset} test recording under {root} ({pattern})")
    return found[0]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.epilog = time_note("accuracy_latency")
    parser.add_argument("--datasets", nargs="+", choices=DATASETS, default=None)
    parser.add_argument("--models", nargs="+", choices=MODELS, default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="default 0 1 2 (0 with --quick)")
    parser.add_argument("--nmnist-root", type=Path, default=None, help="an N-MNIST tree (default: ../shared's subset)")
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "accuracy_latency")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--name", default=None, help="results name (default accuracy_latency[-paper][-cuda][-quick])")
    parser.add_argument("--resume", action="store_true", help="keep the finished runs of the same command")
    parser.add_argument("--quick", action="store_true", help="tiny synthetic data, 2 models, 1 seed, 1 epoch")
    parser.add_argument("--latency-only", action="store_true",
                        help="train nothing: time every finished point of the results file again (run it on an idle "
                             "machine when the trainings shared the CPU) and redraw")
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu",
                        help="train and time on this device (cuda: Lightning's gpu accelerator; no ONNX column)")
    parser.add_argument("--paper-size", action="store_true",
                        help="the paper's input: 16 frames of 224x224 (a GPU's job), each clip spanning the same time")
    parser.add_argument("--merge", nargs="+", default=None, metavar="NAME",
                        help="train nothing: join the results files NAME.json (runs split over processes or machines) "
                             "into --name's file")
    parser.add_argument("--supersede", action="store_true",
                        help="with --merge: a run in a later file replaces the same (data set, model, seed) of an "
                             "earlier one (a model trained again after a fix); the replaced runs are listed")
    args = parser.parse_args(argv)
    # the fits run from the repository's root: paths given relative to where this was called must not move
    args.workdir, args.results = args.workdir.resolve(), args.results.resolve()
    args.nmnist_root = args.nmnist_root.resolve() if args.nmnist_root else None
    if args.nmnist_root and not args.merge and not all((args.nmnist_root / s).is_dir() for s in ("Train", "Test")):
        parser.error(f"--nmnist-root {args.nmnist_root}: expected an N-MNIST tree with Train/ and Test/ folders there")
    if args.supersede and not args.merge:
        parser.error("--supersede goes with --merge")
    if args.merge:
        out_json = args.results / f"{args.name or 'accuracy_latency'}.json"
        payload = merge([args.results / f"{n}.json" for n in args.merge], out_json, supersede=args.supersede)
        return finish(payload, args.results, out_json.stem, out_json)
    datasets = args.datasets or (["synthetic"] if args.quick else list(DATASETS))
    models = args.models or list(QUICK_MODELS if args.quick else MODELS)
    seeds = args.seeds if args.seeds is not None else ([0] if args.quick else [0, 1, 2])
    name = args.name or ("accuracy_latency" + ("-paper" if args.paper_size else "") + ("-cuda" if args.device == "cuda" else "")
                         + ("-quick" if args.quick else ""))
    out_json = args.results / f"{name}.json"
    command = "python benchmarks/accuracy_latency.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])
                                                                   if a != "--resume")
    rows: list[dict] = []
    latencies: dict[str, dict] = {}
    if args.resume and out_json.is_file():
        old = json.loads(out_json.read_text())
        if old.get("command") != command:
            raise SystemExit(f"--resume: {out_json} was made by `{old.get('command')}`, not `{command}`")
        rows, latencies = old["rows"], old["latencies"]
    done = {(r["dataset"], r["model"], r["seed"]) for r in rows}
    load_start = list(os.getloadavg())
    data_root = {"synthetic": args.workdir / ("synthetic-quick" if args.quick else "synthetic")}
    if args.latency_only:
        if "nmnist" in datasets:
            data_root["nmnist"] = args.nmnist_root or _module("nmnist_ablation").make_tree(args.workdir / "N-MNIST")
        payload = retime(out_json, data_root, args.workdir, quick=args.quick, device=args.device)
        return finish(payload, args.results, name, out_json)
    if "nmnist" in datasets:
        data_root["nmnist"] = args.nmnist_root or _module("nmnist_ablation").make_tree(args.workdir / "N-MNIST")
    roots = {d: root_options(d, r, args.workdir) for d, r in data_root.items()}
    payload: dict = {}
    for dataset in datasets:
        for seed in seeds:
            for model in models:
                if (dataset, model, seed) in done:
                    continue
                tag = f"{dataset}_{model}_s{seed}"
                fit_args = point_args(dataset, model, seed, args.workdir / name, tag, roots[dataset], quick=args.quick,
                                      device=args.device, paper=args.paper_size)
                run = {"dataset": dataset, "model": model, "seed": seed, **fit_then_test(fit_args, cwd=REPO)}
                rows.append(run)
                key = f"{dataset}/{model}"
                if key not in latencies:
                    ckpt = Path(run["run_dir"]) / "checkpoints" / "best.ckpt"
                    latencies[key] = measure_latency(ckpt, test_recording(dataset, data_root[dataset]), repeats=3 if args.quick else 10,
                                                     warmup=1 if args.quick else 3, device=args.device)
                print(f"{tag}: test {100 * run['test_acc']:.1f} %, fit {run['fit_seconds']:.0f} s, latency "
                      f"{latencies[key]['total_ms']:.1f} ms", flush=True)
                payload = {"command": command, "machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "device": args.device,
                           "load_average_at_start": load_start, "load_average_at_end": list(os.getloadavg()),
                           "datasets": datasets, "models": models, "seeds": seeds, "rows": rows,
                           "latencies": latencies, "points": summarize(rows, latencies)}
                write_json(out_json, payload)
                out_json.with_suffix(".md").write_text(markdown(payload))
    if not payload:
        payload = json.loads(out_json.read_text())
    return finish(payload, args.results, name, out_json)


def merge(files: list[Path], out_json: Path, supersede: bool = False) -> dict:
    """The rows of several results files of this script in one (a (data set, model, seed) run may appear
    once only, or with ``supersede`` the run of the later file replaces the earlier one's, listed under
    ``superseded``; each point's latency from the first file that timed it, files timed again by
    ``--latency-only`` first), written to ``out_json``. Files of different devices, CPUs or input sizes are refused."""
    payloads = [json.loads(f.read_text()) for f in files]
    for what, get in (("device", lambda p: p.get("device", "cpu")), ("CPU", lambda p: p["machine"]["cpu"]),
                      ("command options", lambda p: ("--paper-size" in p["command"], "--quick" in p["command"]))):
        found = {str(get(p)) for p in payloads}
        if len(found) > 1:
            raise SystemExit(f"--merge: the files differ in their {what} ({', '.join(sorted(found))}); "
                             "only runs of one setting on one kind of machine are one plot")
    payloads_files = sorted(zip(files, payloads, strict=True), key=lambda fp: "latency_timed" not in fp[1])
    by_key, latencies, seen, superseded = {}, {}, {}, []
    for f, pay in zip(files, payloads, strict=True):
        for r in pay["rows"]:
            key = (r["dataset"], r["model"], r["seed"])
            if key in seen:
                if not supersede or seen[key] == f:
                    raise SystemExit(f"--merge: {key} is in both {seen[key]} and {f}"
                                     + ("" if supersede else " (--supersede: the later file's run replaces it)"))
                superseded.append(f"{'/'.join(map(str, key))}: {seen[key].name} replaced by {f.name}")
            seen[key] = f
            by_key[key] = r
    rows = list(by_key.values())
    untrained = set()
    for _f, pay in payloads_files:  # files timed again on an idle machine first
        for k, v in pay["latencies"].items():
            if k not in latencies and k in pay.get("latencies_untrained", []):
                untrained.add(k)
            latencies.setdefault(k, v)
    rows.sort(key=lambda r: (r["dataset"], r["seed"]))
    payload = {"command": " + ".join(p["command"] for p in payloads), "machine": payloads[0]["machine"],
               "device": payloads[0].get("device", "cpu"),
               "date": max(p["date"] for p in payloads), "merged_from": [str(f.name) for f in files],
               **({"superseded": superseded} if superseded else {}),
               **({"latencies_untrained": sorted(untrained)} if untrained else {}),
               **({"latency_timed": timed[0]} if (timed := [p["latency_timed"] for _f, p in payloads_files
                                                              if "latency_timed" in p]) else {}),
               "load_average_at_start": payloads[0]["load_average_at_start"],
               "load_average_at_end": payloads[-1]["load_average_at_end"],
               "datasets": list(dict.fromkeys(r["dataset"] for r in rows)),
               "models": list(dict.fromkeys(r["model"] for r in rows)),
               "seeds": sorted({r["seed"] for r in rows}), "rows": rows, "latencies": latencies,
               "points": summarize(rows, latencies)}
    write_json(out_json, payload)
    out_json.with_suffix(".md").write_text(markdown(payload))
    return payload


def retime(out_json: Path, data_root: dict[str, Path], workdir: Path, *, quick: bool = False,
           device: str = "cpu") -> dict:
    """Every point of ``out_json`` timed again on the checkpoint of its lowest seed that is still there, with the
    load average around the timing; the file is rewritten. The latency does not depend on the weights: a point
    whose checkpoints are all gone is timed on a one-batch fit of its two configs (under ``workdir/timing``; its
    checkpoints are deleted after the timing)."""
    if not out_json.is_file():
        raise SystemExit(f"--latency-only: no results file {out_json}; run the trainings first")
    payload = json.loads(out_json.read_text())
    missing = sorted({r["dataset"] for r in payload["rows"]} - set(data_root))
    if missing:
        raise SystemExit(f"--latency-only: {out_json} holds {', '.join(missing)} runs; pass --datasets with them "
                         f"(and --nmnist-root where the N-MNIST tree is elsewhere)")
    payload["device"] = device
    load_start = list(os.getloadavg())
    for key in dict.fromkeys(f"{r['dataset']}/{r['model']}" for r in payload["rows"]):
        found = sorted((r["seed"], str(Path(r["run_dir"]) / "checkpoints" / "best.ckpt"), r["dataset"])
                       for r in payload["rows"] if f"{r['dataset']}/{r['model']}" == key
                       and (Path(r["run_dir"]) / "checkpoints" / "best.ckpt").is_file())
        if found:
            _, ckpt, dataset = found[0]
            payload["latencies_untrained"] = [k for k in payload.get("latencies_untrained", []) if k != key]
        else:
            dataset, model = key.split("/")
            tag = f"{dataset}_{model}_timing"
            fit_args = point_args(dataset, model, 0, workdir / "timing", tag, root_options(dataset, data_root[dataset], workdir),
                                  quick=quick, device=device, paper="--paper-size" in payload["command"])
            print(f"{key}: no checkpoint left in its run folders; timing a one-batch fit of its configs", flush=True)
            ckpt = str(fit_only([*fit_args, *TIMING_FIT], cwd=REPO) / "checkpoints" / "best.ckpt")
            payload["latencies_untrained"] = sorted({*payload.get("latencies_untrained", []), key})
        payload["latencies"][key] = measure_latency(ckpt, test_recording(dataset, data_root[dataset]),
                                                    repeats=3 if quick else 10, warmup=1 if quick else 3,
                                                    device=device)
        if not found:  # the one-batch fit's weights served the timing only
            for leftover in Path(ckpt).parent.glob("*.ckpt"):
                leftover.unlink()
        print(f"{key}: {payload['latencies'][key]['total_ms']:.1f} ms", flush=True)
    payload["latency_timed"] = {"date": time.strftime("%Y-%m-%d %H:%M"), "load_average_at_start": load_start,
                                "load_average_at_end": list(os.getloadavg()), "machine": machine_info()}
    payload["points"] = summarize(payload["rows"], payload["latencies"])
    write_json(out_json, payload)
    out_json.with_suffix(".md").write_text(markdown(payload))
    return payload


def finish(payload: dict, results: Path, name: str, out_json: Path) -> dict:
    """Draw the plot of ``payload`` and print its table."""
    device = payload.get("device", "cpu")
    png = results / f"{name.replace('accuracy_latency', 'accuracy_latency_measured').replace('-cuda', '')}-{device}.png"
    paper = results / f"latency-{device}.json"
    draw(payload["points"], paper_points(paper if paper.is_file() else results / "latency-cpu.json"), png,
         f"{payload['machine']['cpu']}, {payload['date']}; {len(payload['seeds'])} seed(s) per point")
    print(markdown(payload) + f"\nwrote {out_json}, {out_json.with_suffix('.md')} and {png}")
    return payload


if __name__ == "__main__":
    main()
