"""Benchmark scripts: they run, and write well-formed files (not the timings).

The default suite runs each script once as a subprocess with tiny settings, plus in-process checks of
their pieces; the scripts' own ``--quick`` runs and ``gpu.sh --device cpu --quick`` are marked slow.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
STUDIES = ROOT / "studies"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
TINY_LATENCY = ["--models", "vtn/vit_tiny_patch16_224@32", "r3d_18@32", "--frames", "4", "--repeats", "1",
                "--warmup", "0", "--threads", "1"]
TINY_TRAIN = ["--models", "vit_tiny_patch16_224@32", "--frames", "2", "--batch-size", "2", "--steps", "1",
              "--warmup", "0", "--threads", "1"]
LATENCY_ROW_KEYS = {
    "family", "arch", "img_size", "n_frames", "params", "flops", "preprocess_ms", "preprocess_ms_min",
    "preprocess_ms_max", "bin_ms", "forward_ms", "forward_ms_min", "forward_ms_max", "total_ms", "precision",
}


def _load(name: str):
    """A benchmark or study script as a module (they are scripts, not a package; their helpers import as
    ``_support``, from the tools' folder, as when a script runs)."""
    for folder in (STUDIES, BENCH):  # the tools' folder first
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    key = f"_benchmark_{name}"
    if key not in sys.modules:
        path = BENCH / f"{name}.py"
        spec = importlib.util.spec_from_file_location(key, path if path.is_file() else STUDIES / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module  # before executing: dataclasses look their module up
        spec.loader.exec_module(module)
    return sys.modules[key]


def _run(*args: str, timeout: int = 240) -> subprocess.CompletedProcess:
    proc = subprocess.run(list(args), cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def latency_json(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("latency") / "latency-cpu-quick.json"
    _run(sys.executable, str(BENCH / "latency.py"), "--quick", *TINY_LATENCY, "--out", str(out))
    return out


def _check_latency(path: Path, names: list[str]) -> dict:
    payload = json.loads(path.read_text())
    assert {"machine", "settings", "recording", "preprocess", "results", "date"} <= set(payload)
    assert payload["machine"]["cpu"] and payload["machine"]["torch"]
    assert payload["settings"]["device"] == "cpu" and payload["settings"]["batch_size"] == 1
    assert list(payload["results"]) == names
    for name, row in payload["results"].items():
        assert "error" not in row, (name, row)
        assert LATENCY_ROW_KEYS <= set(row), (name, LATENCY_ROW_KEYS - set(row))
        assert row["params"] > 0 and row["flops"] > 0
        assert 0 < row["forward_ms_min"] <= row["forward_ms"] <= row["forward_ms_max"]
        assert row["total_ms"] == pytest.approx(row["preprocess_ms"] + row["forward_ms"])
    md = path.with_suffix(".md").read_text()
    assert md.startswith("# Inference latency on cpu") and all(f"| {n} |" in md for n in names)
    return payload


# --------------------------------------------------------------------------------------------------
# the scripts, as subprocesses


def test_latency_writes_json_and_markdown(latency_json):
    payload = _check_latency(latency_json, ["vtn/vit_tiny_patch16_224@32", "r3d_18@32"])
    assert payload["settings"]["n_frames"] == 4
    assert payload["results"]["r3d_18@32"]["params"] == pytest.approx(33.16e6, rel=1e-3)
    assert payload["settings"]["backends"] == ["fp32", "bf16", "onnx", "openvino-bf16"]  # every backend a column, one run
    for row in payload["results"].values():
        fp32, bf16, onnx, ov = (row["backends"][b] for b in ("fp32", "bf16", "onnx", "openvino-bf16"))
        assert fp32["forward_ms"] == row["forward_ms"] and "max_abs_logit_diff" not in fp32
        assert bf16["forward_ms"] > 0 and bf16["max_abs_logit_diff"] < 0.5  # bf16 rounding
        assert onnx["forward_ms"] > 0 and onnx["max_abs_logit_diff"] < 1e-3  # float32 rounding
        if "error" not in ov:  # OpenVINO not installed, or a CPU without bf16 units: the cell says so
            assert ov["forward_ms"] > 0 and ov["max_abs_logit_diff"] < 0.5
    assert "| bf16 forward ms | onnx forward ms |" in latency_json.with_suffix(".md").read_text()
    assert len(payload["load_average_at_start"]) == 3
    rec = payload["recording"]
    assert rec["events"] > 0 and (rec["decode_ms"] is None or rec["decode_ms"] > 0)


def test_plot_joins_csv_and_json(latency_json, tmp_path):
    acc = tmp_path / "accuracy.csv"
    shutil.copy(BENCH / "accuracy.csv", acc)
    with acc.open("a", newline="") as f:
        csv.writer(f).writerow(["vtn/vit_tiny_patch16_224@32", "50.0", "measured", "synthetic gestures", "", ""])
    out = tmp_path / "plot.png"
    proc = _run(sys.executable, str(BENCH / "plot_accuracy_latency.py"), "--latency", str(latency_json),
                "--accuracy", str(acc), "--out", str(out))
    assert "i3d" in proc.stdout and "not drawn" in proc.stdout  # no latency row for I3D: said so
    assert "(1 points)" in proc.stdout
    import matplotlib.image

    image = matplotlib.image.imread(out)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300


def test_train_throughput_writes_json(tmp_path):
    out = tmp_path / "train_throughput-cpu-quick.json"
    _run(sys.executable, str(BENCH / "train_throughput.py"), "--quick", *TINY_TRAIN, "--out", str(out))
    payload = json.loads(out.read_text())
    assert {"machine", "settings", "results"} <= set(payload)
    row = payload["results"]["vtn/vit_tiny_patch16_224@32"]
    for key in ("with_ec", "without_ec"):
        assert {"step_ms", "clips_per_s", "params", "batch_size"} <= set(row[key]), row[key]
        assert row[key]["clips_per_s"] > 0
    assert row["with_ec"]["params"] > row["without_ec"]["params"]  # the projection head
    assert row["ec_time_factor"] > 0
    assert "| vtn/vit_tiny_patch16_224@32 | 2 |" in out.with_suffix(".md").read_text()


# --------------------------------------------------------------------------------------------------
# pieces, in process


def test_model_names():
    lat = _load("latency")
    spec = lat.parse_model("vtn/vit_base_patch16_224@224")
    assert (spec.family, spec.arch, spec.img_size, spec.name) == ("vtn", "vit_base_patch16_224", 224, "vtn/vit_base_patch16_224@224")
    assert lat.parse_model("swin3d_b").name == "swin3d_b"  # the paper's size needs no suffix
    assert lat.parse_model("swin3d_b@224").name == "swin3d_b"
    assert lat.parse_model("r3d_18@112").img_size == 112
    for bad in ("vtn/resnet18", "i3d", "r3d_18@big"):
        with pytest.raises(ValueError):
            lat.parse_model(bad)
    assert [lat.parse_model(n).name for n in lat.ALL_MODELS] == list(lat.ALL_MODELS)
    tt = _load("train_throughput")
    assert tt.parse_backbone("vtn/vit_small_patch16_224@224") == ("vit_small_patch16_224", 224)
    with pytest.raises(ValueError):
        tt.parse_backbone("vit_small_patch16_224")


def test_flop_count_includes_cpu_attention():
    lat = _load("latency")
    q = torch.rand(2, 3, 10, 8)
    k = torch.rand(2, 3, 12, 8)
    flops = lat.count_flops(lambda: torch.nn.functional.scaled_dot_product_attention(q, k, k))
    assert flops == 2 * (2 * 3 * 10 * 12 * 8) * 2  # q @ k^T and attn @ v, 2 FLOPs per multiply-add
    linear = torch.nn.Linear(16, 4)
    assert lat.count_flops(lambda: linear(torch.rand(5, 16))) == 2 * 5 * 16 * 4


def test_preprocess_simulated_recording_without_data():
    lat = _load("latency")
    stream, info = lat.load_recording(None, repeats=1)
    assert info["decode_ms"] is None and info["events"] == len(stream) > 0
    prep = lat.Preprocess(stream, n_frames=4, img_size=32, device=torch.device("cpu"))
    clip = prep()
    assert clip.shape == (1, 4, 2, 32, 32) and clip.dtype == torch.float32 and clip.sum() > 0
    assert prep.bin_only().shape == (4, 2, 128, 128)


def test_latency_markdown_reports_errors():
    lat = _load("latency")
    payload = {
        "machine": {"cpu": "x", "cpu_count": 2, "torch": "2", "torch_threads": 1},
        "date": "today",
        "settings": {"device": "cpu", "precision": "bf16", "compile": False, "n_frames": 16, "repeats": 3, "warmup": 1},
        "recording": {"source": "simulated", "events": 10, "duration_s": 1.0, "decode_ms": None},
        "results": {"swin3d_b": {"error": "OutOfMemoryError: CUDA out of memory"}},
        "notes": [],
    }
    md = lat.markdown(payload)
    assert "| swin3d_b |" in md and "OutOfMemoryError" in md and "(bf16)" in md


def test_accuracy_csv_holds_the_papers_numbers():
    plot = _load("plot_accuracy_latency")
    rows = plot.read_accuracy(BENCH / "accuracy.csv")
    assert all(r["source"] in plot.SOURCES for r in rows)
    paper = {(r["model"], r["accuracy"]) for r in rows if r["source"] == "paper (reported)"}
    assert {("vtn/vit_base_patch16_224@224", 97.9), ("swin3d_b", 95.7), ("i3d", 84.4)} <= paper
    lat = _load("latency")
    names = set(lat.ALL_MODELS)
    for r in rows:  # every row joins a latency row of the full run, except I3D (no torchvision model)
        assert (r["model"] in names) != (r["model"] == "i3d"), r["model"]


def test_plot_join_and_bad_csv(tmp_path):
    plot = _load("plot_accuracy_latency")
    acc = [
        {"model": "swin3d_b", "accuracy": 95.7, "source": "paper (reported)"},
        {"model": "i3d", "accuracy": 84.4, "source": "paper (reported)"},
        {"model": "r3d_18", "accuracy": 80.0, "source": "measured"},
    ]
    latency = {"results": {"swin3d_b": {"total_ms": 50.0, "forward_ms": 45.0}, "r3d_18": {"error": "boom"}}}
    points, skipped = plot.join(acc, latency, "forward")
    assert [(p["model"], p["latency_ms"]) for p in points] == [("swin3d_b", 45.0)]
    assert [s["model"] for s in skipped] == ["i3d", "r3d_18"]
    out = plot.plot(points, latency, tmp_path / "p.png", skipped=skipped)
    assert out.stat().st_size > 1000
    bad = tmp_path / "bad.csv"
    bad.write_text("model,accuracy,source\nx,90,typed in\n")
    with pytest.raises(ValueError, match="source"):
        plot.read_accuracy(bad)
    bad.write_text("model,acc\nx,90\n")
    with pytest.raises(ValueError, match="missing column"):
        plot.read_accuracy(bad)


# --------------------------------------------------------------------------------------------------
# the full --quick runs (slow on shared cores)


@pytest.mark.slow
def test_latency_quick(tmp_path):
    lat = _load("latency")
    out = tmp_path / "latency-cpu-quick.json"
    _run(sys.executable, str(BENCH / "latency.py"), "--quick", "--out", str(out), timeout=600)
    _check_latency(out, [lat.parse_model(n).name for n in lat.QUICK_MODELS])


@pytest.mark.slow
def test_train_throughput_quick(tmp_path):
    out = tmp_path / "tt.json"
    _run(sys.executable, str(BENCH / "train_throughput.py"), "--quick", "--out", str(out), timeout=600)
    assert len(json.loads(out.read_text())["results"]) == 2


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("timeout") is None, reason="gpu.sh needs coreutils' timeout")
def test_gpu_script_on_cpu(tmp_path):
    out = tmp_path / "gpu"
    _run("bash", str(BENCH / "gpu.sh"), "--device", "cpu", "--quick", "--out", str(out), timeout=900)
    names = {p.name for p in out.iterdir()}
    assert {"latency-cpu-quick.json", "latency-cpu-bf16-quick.json", "train_throughput-cpu-bf16-quick.json",
            "accuracy_latency-cpu-quick.png", "environment.txt", "run.log", "train_check-quick.json", "steps.tsv"} <= names
    _check_latency(out / "latency-cpu-bf16-quick.json", ["vtn/vit_tiny_patch16_224@32", "r3d_18@32"])
    summary = json.loads((tmp_path / "gpu-cpu-quick.json").read_text())  # beside the folder: gpu-<device>.json
    status = {s["name"]: s["status"] for s in summary["steps"]}
    assert status["train the paper's VTN, bf16: loss falls, speed as estimated"] == "ok"
    assert status["DDP launch on one device"] == "ok" and status["latency fp32"] == "ok"
    assert summary["complete"] is True and summary["device"] == "cpu"
    check = summary["train_check-quick"]
    assert check["steps"] == 30 and check["loss_falls"] and check["estimated_clips_per_s"] > 0
    assert isinstance(check["as_estimated"], bool) and summary["latency-cpu-bf16-quick"]["results"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("timeout") is None, reason="gpu.sh needs coreutils' timeout")
def test_gpu_script_leaves_a_summary_when_steps_fail(tmp_path):
    """A run that cannot do its steps (no budget left) still writes the summary, marked incomplete, and fails."""
    out = tmp_path / "gpu"
    proc = subprocess.run(["bash", str(BENCH / "gpu.sh"), "--device", "cpu", "--quick", "--out", str(out)],
                          env={**ENV, "BUDGET_S": "10"}, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and "incomplete steps" in proc.stdout
    summary = json.loads((tmp_path / "gpu-cpu-quick.json").read_text())
    assert summary["complete"] is False and {s["status"] for s in summary["steps"]} <= {"skipped", "optional-skipped"}
    assert len(summary["steps"]) == 8


# --------------------------------------------------------------------------------------------------
# accuracy figures: the fit/test helper, the ablation table, the README blocks


def test_run_folders_are_found_from_the_files(tmp_path):
    support = _load("_support")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("trainer:\n  logger:\n    class_path: CSVLogger\n    init_args: {save_dir: runs, name: demo}\n")
    assert support.logger_folder(["--config", str(cfg)], tmp_path) == tmp_path / "runs" / "demo"
    args = ["--config", str(cfg), "--trainer.logger.init_args.name=x", "--trainer.logger.init_args.save_dir", "/o"]
    assert support.logger_folder(args, tmp_path) == Path("/o/x")
    logs = tmp_path / "runs" / "demo"
    (logs / "version_3").mkdir(parents=True)
    with pytest.raises(RuntimeError, match="no run folder"):
        support.fit_run_folder(logs, since=os.stat(logs / "version_3").st_mtime + 10)
    assert support.fit_run_folder(logs, since=0) == logs / "version_3"  # no LATEST: the newest version folder
    (logs / "version_12").mkdir()
    (logs / "LATEST").write_text(f"{logs / 'version_3'}\n")
    assert support.fit_run_folder(logs, since=0) == logs / "version_3"  # LATEST wins


@pytest.mark.slow
def test_fit_then_test_on_a_tiny_run(tmp_path, synthetic_config, tiny_overrides):
    args = ["--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.max_epochs=1",
            "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"]
    r = _load("_support").fit_then_test(args, cwd=tmp_path, ckpt="last")
    run = Path(r["run_dir"])
    assert run.parent == tmp_path / "runs" / "synthetic" and (run / "checkpoints" / "last.ckpt").is_file()
    assert Path(r["report"]).parent != run and Path(r["report"]).parent.parent == run.parent
    assert r["test_recordings"] == 7 and 0.0 <= r["test_acc"] <= 1.0 and r["tested_epoch"] == 0


def test_confusion_accuracy(tmp_path):
    confusion_accuracy = _load("_support").confusion_accuracy
    path = tmp_path / "confusion_matrix.csv"
    path.write_text("true \\ predicted,a,b,c\na,3,1,0\nb,0,2,0\nc,1,0,3\n")
    acc, n = confusion_accuracy(path)
    assert n == 10 and acc == pytest.approx(0.8)


def _ablation_rows() -> list[dict]:
    rows = []
    for variant, accs in (("recipe", [0.90, 0.92, 0.94]), ("lec_paper", [0.80, 0.81, 0.79])):
        for seed, acc in enumerate(accs):
            rows.append({"variant": variant, "seed": seed, "fold": None, "test_acc": acc, "test_macro_acc": acc - 0.01,
                         "rec_acc": acc, "rec_macro_acc": acc, "windows": False, "tested_epoch": 3,
                         "fit_seconds": 100.0 + seed})
    return rows


def test_summarize_renders_the_accuracy_blocks(tmp_path, monkeypatch):
    summarize = _load("summarize")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    machine = {"cpu": "TestCPU", "cpu_count": 2, "torch": "x"}
    (tmp_path / "demo.json").write_text(json.dumps({
        "machine": machine, "date": "2026-01-01", "fresh_data": True, "fit_seconds": 200.0, "test_seconds": 15.0,
        "total_seconds": 215.0, "val_score": 0.9, "monitor": "val/macro_acc", "best_epoch": 9, "test_acc": 0.95,
        "test_recordings": 4}))
    (tmp_path / "demo_confusion_matrix.csv").write_text("true \\ predicted,a,b,class accuracy\na,2,0,1.0\nb,1,1,0.5\n")
    block = summarize.demo()
    assert "**3 min 35 s** in all" in block and "**test accuracy 95.0 %** on 4" in block
    assert "a 2/2, b 1/2" in block and "validation balanced accuracy 90.0 %" in block
    ab = _load("ablation")
    rows = _ablation_rows()
    payload = {"command": "python benchmarks/nmnist_ablation.py", "machine": machine, "date": "2026-01-01",
               "load_average_at_end": [0.5, 0.4, 0.3], "checkpoint": "best", "rows": rows, "folds": None,
               "summary": ab.summarize(rows, ["recipe", "lec_paper"], "recipe", None)}
    (tmp_path / "nmnist_ablation.json").write_text(json.dumps(payload))
    (tmp_path / "nmnist_ablation.md").write_text("# title\n\nMeasured by ...\n\n" + ab.markdown(payload))
    block = summarize.ablation("nmnist_ablation")
    assert "| recipe | 3 | 92.0 ± 2.0 | 91.0 ± 2.0 |" in block and "Per run" not in block
    assert "| lec_paper | -12.0 [" in block and "load average 0.5" in block
    assert summarize.ablation("missing") is None


def test_summarize_pairs_the_lec_study_by_seed_across_files(tmp_path, monkeypatch):
    summarize = _load("summarize")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)

    def rows(variant, accs, seeds, ratio=None):
        return [{"variant": variant, "seed": s, "test_acc": a, "grad_norms": ratio and {"ratio_ec_to_c": ratio}}
                for s, a in zip(seeds, accs, strict=True)]

    files = {"nmnist_lec_dev": rows("recipe", [0.90, 0.92, 0.94], [0, 1, 2]) + rows("lec_a0.03", [0.80, 0.82, 0.84], [0, 1, 2], 0.5),
             "nmnist_lec_dev_s34": rows("recipe", [0.90, 0.92], [3, 4]) + rows("lec_a0.03", [0.80, 0.82], [3, 4], 0.7),
             "nmnist_lec_more_a": rows("lec_warmup", [0.91, 0.94, 0.95, 0.91, 0.93], range(5), 2.0)
             + rows("lec_short", [0.5, 0.5], [0, 1])}  # fewer than 5 seeds: left out
    for name, rs in files.items():
        (tmp_path / f"{name}.json").write_text(json.dumps({"command": f"run {name}", "rows": rs}))
    block = summarize.nmnist_lec5()
    assert "| recipe (alpha 0) | 5 | 91.6 ± 1.7 |" in block
    assert "| lec_a0.03 | 5 | 81.6 ± 1.7 | -10.0 [-10.0, -10.0] | -10.0, -10.0, -10.0, -10.0, -10.0 | 0.5 |" in block
    assert "| lec_warmup | 5 | 92.8 ± 1.8 | +1.2 [" in block and "lec_short" not in block
    assert "`lec_warmup` against `recipe`: better by 1.2 points" in block
    assert "Variants better than `alpha = 0` by more than their interval: `lec_warmup`." in block
    assert "`run nmnist_lec_more_a`" in block
    (tmp_path / "nmnist_lec_dev_s34.json").unlink()
    assert summarize.nmnist_lec5() is None


def test_summarize_pools_more_seeds_of_a_dev_change(tmp_path, monkeypatch):
    """More seeds of a development change: the recipe's first seeds from one file, the variant's from another,
    the new seeds of both from a third, paired by seed; a seed in two files is refused."""
    summarize = _load("summarize")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    ab = _load("ablation")
    machine = {"cpu": "T", "cpu_count": 2, "torch": "x"}

    def rows(variant, accs, seeds):
        return [{"variant": variant, "seed": s, "fold": None, "test_acc": a, "test_macro_acc": a, "rec_acc": a, "rec_macro_acc": a, "windows": False,
                 "tested_epoch": 3, "fit_seconds": 1.0} for s, a in zip(seeds, accs, strict=True)]

    new = rows("recipe", [0.90, 0.92], [3, 4]) + rows("resnet", [0.91, 0.94], [3, 4])
    payload = {"command": "run more", "machine": machine, "date": "2026-01-01", "checkpoint": "last", "rows": new,
               "folds": None, "summary": ab.summarize(new, ["recipe", "resnet"], "recipe", None)}
    (tmp_path / "more.json").write_text(json.dumps(payload))
    (tmp_path / "more.md").write_text("# more\n\nMeasured by ...\n\n" + ab.markdown(payload))
    (tmp_path / "base.json").write_text(json.dumps({"rows": rows("recipe", [0.95, 0.96, 0.97], [0, 1, 2])}))
    (tmp_path / "first.json").write_text(json.dumps({"rows": rows("resnet", [0.96, 0.97, 0.98], [0, 1, 2])
                                                      + rows("other", [0.1], [0])}))
    block = summarize.nmnist_dev_more_seeds("more", "resnet", first="first", base="base")
    assert "`run more`" in block and "seeds 0, 1, 2, 3, 4" in block
    # recipe 90, 92, 95, 96, 97 (mean 94.0); resnet 91, 94, 96, 97, 98 (mean 95.2): +1.2 on average
    assert "`resnet` against the recipe: 94.0 % -> 95.2 %, paired difference +1.2 points [" in block
    (tmp_path / "first.json").write_text(json.dumps({"rows": rows("resnet", [0.96, 0.5], [0, 3])}))
    with pytest.raises(SystemExit, match=r"more.json and first.json both hold seeds \[3\]"):
        summarize.nmnist_dev_more_seeds("more", "resnet", first="first", base="base")
    # the recipe's new seeds from another file (the variant's run alone): the same pooling
    (tmp_path / "first.json").write_text(json.dumps({"rows": rows("resnet", [0.96, 0.97, 0.98], [0, 1, 2])}))
    alone = [r for r in new if r["variant"] == "resnet"]
    payload.update(rows=alone, summary=ab.summarize(alone, ["resnet"], "resnet", None))
    (tmp_path / "more.json").write_text(json.dumps(payload))
    (tmp_path / "recipe34.json").write_text(json.dumps({"rows": rows("recipe", [0.90, 0.92], [3, 4])}))
    block = summarize.nmnist_dev_more_seeds("more", "resnet", first="first", base="base", recipe_also=("recipe34",))
    assert "`recipe` of `benchmarks/results/base.md` and `benchmarks/results/recipe34.md`" in block
    assert "`resnet` against the recipe: 94.0 % -> 95.2 %, paired difference +1.2 points [" in block
    # the first seeds under another variant name (the same change, run before it had a config of its own)
    (tmp_path / "first.json").write_text(json.dumps({"rows": rows("old_name", [0.96, 0.97, 0.98], [0, 1, 2])}))
    block = summarize.nmnist_dev_more_seeds("more", "resnet", first="first", base="base", recipe_also=("recipe34",),
                                            first_variant="old_name")
    assert "`old_name` of `benchmarks/results/first.md`; seeds 0, 1, 2, 3, 4" in block
    assert "`resnet` against the recipe: 94.0 % -> 95.2 %, paired difference +1.2 points [" in block


def test_summarize_pairs_the_3d_cnns_with_the_nmnist_recipe(tmp_path, monkeypatch):
    """The 3D CNN block: development runs paired by seed with the recipe's final epochs, held-out runs with
    nmnist_final; a model without runs on a split has no row for it."""
    summarize = _load("summarize")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    machine = {"cpu": "T", "cpu_count": 2, "torch": "x"}

    def panel(name, accs, model="r3d_18"):
        rows = [{"dataset": "nmnist", "model": model, "seed": s, "test_acc": a, "fit_seconds": 100.0 + s}
                for s, a in enumerate(accs)]
        (tmp_path / f"{name}.json").write_text(json.dumps({"command": f"run {name}", "machine": machine,
                                                            "date": "2026-01-01", "rows": rows}))

    assert summarize.nmnist_3d() is None  # no development runs yet
    panel("accuracy_latency_nmnist_dev", [0.97, 0.98, 0.99])
    panel("accuracy_latency", [0.96, 0.97, 0.98])
    dev = [{"variant": "epochs50", "seed": s, "test_acc": 0.5, "also_last": {"test_acc": a}}
           for s, a in enumerate([0.96, 0.96, 0.96])] + [{"variant": "recipe", "seed": 0, "test_acc": 0.1}]
    (tmp_path / "nmnist_dev.json").write_text(json.dumps({"rows": dev}))
    (tmp_path / "nmnist_final.json").write_text(json.dumps({"rows": [
        {"seed": s, "test_acc": a} for s, a in enumerate([0.95, 0.95, 0.95, 0.95, 0.95])]}))
    block = summarize.nmnist_3d()
    assert "`run accuracy_latency_nmnist_dev`" in block
    assert "| R3D-18 | development | 3 | 98.0 ± 1.0 | 101 | 96.0 % | +2.0 points [" in block
    assert "| R3D-18 | ids 801-1000 | 3 | 97.0 ± 1.0 | 101 | 95.0 % | +2.0 points [" in block
    panel("accuracy_latency", [0.96, 0.97], model="s3d")  # the held-out panel without R3D-18
    assert "ids 801-1000" not in summarize.nmnist_3d().split("|---|")[-1]


def test_summarize_lec_study_at_the_other_checkpoint_and_against_the_control(tmp_path, monkeypatch):
    summarize = _load("summarize")
    ab = _load("ablation")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    accs = {"no_lec": ([0.90, 0.91, 0.92], [0.95, 0.96, 0.97]), "paper": ([0.95, 0.97, 0.97], [0.96, 0.97, 0.99]),
            "twin_only": ([0.94, 0.95, 0.96], [0.96, 0.96, 0.98])}
    rows = [{"variant": v, "seed": s, "fold": None, "test_acc": b, "test_macro_acc": b, "rec_acc": b, "fit_seconds": 1.0,
             "tested_epoch": 5, "also_last": {"test_acc": la, "tested_epoch": 9}}
            for v, (best, last) in accs.items() for s, b, la in zip(range(3), best, last, strict=True)]
    payload = {"command": "python benchmarks/ablation.py", "machine": {"cpu": "T", "cpu_count": 2, "torch": "x"},
               "date": "2026-01-01", "checkpoint": "best", "rows": rows, "folds": None, "variants": {v: [] for v in accs},
               "summary": ab.summarize(rows, list(accs), "no_lec", None)}
    (tmp_path / "lec.json").write_text(json.dumps(payload))
    (tmp_path / "lec.md").write_text("# lec\n\nMeasured by ...\n\n" + ab.markdown(payload))
    block = summarize.lec_study("lec")
    assert "Tested at the last checkpoint instead, paired by seed against `no_lec`:" in block
    assert "- `paper`: 96.0 % -> 97.3 %, paired difference +1.3 points" in block
    assert "- best checkpoint: 95.0 % -> 96.3 %, paired difference +1.3 points" in block
    assert "- last checkpoint: 96.7 % -> 97.3 %, paired difference +0.7 points" in block
    assert summarize.lec_study("missing") is None


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT.parent / "shared" / "data" / "nmnist_small").is_dir(),
                    reason="../shared/data/nmnist_small (the real N-MNIST samples) is not here")
def test_nmnist_ablation_tiny_run(tmp_path):
    """The ablation script end to end: 2 variants x 1 seed on 3 recordings per digit, 1 epoch."""
    _run(sys.executable, str(STUDIES / "nmnist_ablation.py"), "--seeds", "0", "--variants", "recipe", "lec_paper",
         "--workdir", str(tmp_path / "work"), "--results", str(tmp_path / "results"), "--",
         "--data.init_args.limit_per_class=3", "--trainer.max_epochs=1", "--data.init_args.num_workers=0",
         timeout=600)
    payload = json.loads((tmp_path / "results" / "nmnist_ablation.json").read_text())
    assert [(r["variant"], r["seed"]) for r in payload["rows"]] == [("recipe", 0), ("lec_paper", 0)]
    for r in payload["rows"]:
        assert r["test_recordings"] == 30 and 0.0 <= r["test_acc"] <= 1.0 and r["fit_seconds"] > 0
    md = (tmp_path / "results" / "nmnist_ablation.md").read_text()
    assert "| recipe | 1 |" in md and "| lec_paper | 1 |" in md


# --------------------------------------------------------------------------------------------------
# the generic ablation / cross-validation script


def test_paired_difference_by_hand():
    ab = _load("ablation")
    d = ab.paired_difference([0.90, 0.92, 0.94], [0.91, 0.95, 0.95])  # differences 0.01, 0.03, 0.01
    assert d["mean"] == pytest.approx(0.05 / 3) and d["n"] == 3
    sd = float(np.std([0.01, 0.03, 0.01], ddof=1))
    assert d["sd"] == pytest.approx(sd)
    half = 4.303 * sd / np.sqrt(3)  # t(0.975, 2 df)
    assert d["ci95"] == pytest.approx([0.05 / 3 - half, 0.05 / 3 + half])
    assert np.isnan(ab.paired_difference([0.5], [0.6])["ci95"][0])
    assert ab.parse_variant("no_lec=--model.alpha=0 --x=1") == ("no_lec", ["--model.alpha=0", "--x=1"])
    assert ab.parse_variant("config=") == ("config", [])
    with pytest.raises(Exception, match="NAME=OVERRIDES"):
        ab.parse_variant("oops")


def test_ablation_summary_averages_folds_then_seeds():
    ab = _load("ablation")
    rows = []
    for variant, base in (("a", 0.8), ("b", 0.9)):
        for seed in (0, 1):
            for fold, bump in ((0, 0.0), (1, 0.1)):
                acc = base + bump + 0.02 * seed
                rows.append({"variant": variant, "seed": seed, "fold": fold, "test_acc": acc, "test_macro_acc": acc,
                             "rec_acc": 1.0, "rec_macro_acc": 1.0, "windows": True, "fit_seconds": 10.0,
                             "tested_epoch": 4})
    s = ab.summarize(rows, ["a", "b"], "a", folds=2)
    m, sd = s["variants"]["a"]["test_acc"]
    assert m == pytest.approx(0.86) and sd == pytest.approx(np.std([0.85, 0.87], ddof=1))
    assert s["variants"]["b"]["paired"]["test_acc"]["mean"] == pytest.approx(0.1)
    md = ab.markdown({"summary": s, "rows": rows, "folds": 2})
    assert "| a | 2 | 86.0 ± 1.4 |" in md and "| b | +10.0 [" in md and "mean over folds" in md


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT.parent / "shared" / "data" / "dvs128_human_actions").is_dir(),
                    reason="../shared/data/dvs128_human_actions (real DVS128 recordings) is not here")
def test_ablation_script_crossval_tiny(tmp_path):
    """2 variants x 1 seed x 2 folds of configs/folder.yaml on the real recordings, 1 tiny epoch each."""
    root = ROOT.parent / "shared" / "data" / "dvs128_human_actions"
    _run(sys.executable, str(BENCH / "ablation.py"), "--config", str(ROOT / "configs" / "folder.yaml"),
         "--variant", "a=", "--variant", "b=--model.alpha=0", "--seeds", "0", "--folds", "2", "--checkpoint", "last",
         "--name", "tiny", "--workdir", str(tmp_path / "work"), "--results", str(tmp_path / "results"), "--",
         f"--data.init_args.root={root}", f"--data.init_args.cache_dir={tmp_path / 'cache'}",
         "--data.init_args.class_from=filename", "--data.init_args.classes=[walking,standing_up,clamp]",
         "--trainer.max_epochs=1", "--trainer.limit_train_batches=2", "--data.init_args.num_workers=0",
         "--data.init_args.frames.img_size=32", timeout=900)
    payload = json.loads((tmp_path / "results" / "tiny.json").read_text())
    assert [(r["variant"], r["fold"]) for r in payload["rows"]] == [("a", 0), ("b", 0), ("a", 1), ("b", 1)]
    tested = [r["test_recordings"] for r in payload["rows"] if r["variant"] == "a"]
    assert sum(tested) == 8  # every recording tested once over the folds
    assert all(r["windows"] and 0.0 <= r["rec_acc"] <= 1.0 for r in payload["rows"])
    md = (tmp_path / "results" / "tiny.md").read_text()
    assert "| a | 1 |" in md and "Paired by seed against `a`" in md
    # the other checkpoint of the same runs is tested too (best here, as last was the tested one)
    assert all(r["also_best"]["test_recordings"] == r["test_recordings"] for r in payload["rows"])
    assert "tested with their `best` checkpoint" in md


@pytest.mark.slow
def test_accuracy_latency_quick(tmp_path):
    """Two models trained, tested and timed on tiny synthetic data: the table, the JSON and the plot."""
    _run(sys.executable, str(BENCH / "accuracy_latency.py"), "--quick", "--workdir", str(tmp_path / "work"),
         "--results", str(tmp_path / "results"), timeout=1200)
    payload = json.loads((tmp_path / "results" / "accuracy_latency-quick.json").read_text())
    assert [(r["dataset"], r["model"], r["seed"]) for r in payload["rows"]] == [
        ("synthetic", "vtn_resnet18", 0), ("synthetic", "r3d_18", 0)]
    for p in payload["points"]:
        assert 0 <= p["acc_mean"] <= 100 and p["latency_ms"] > p["fp32_forward_ms"] > 0
        assert p["onnx_forward_ms"] > 0 and isinstance(p["pareto"], bool)
    assert any(p["pareto"] for p in payload["points"])  # the front is never empty
    md = (tmp_path / "results" / "accuracy_latency-quick.md").read_text()
    assert "| synthetic | R3D-18 | 1 |" in md and "load average" in md
    assert (tmp_path / "results" / "accuracy_latency_measured-quick-cpu.png").stat().st_size > 10_000
    # the finished points timed again without training (an idle machine after shared-CPU trainings)
    _run(sys.executable, str(BENCH / "accuracy_latency.py"), "--quick", "--latency-only", "--workdir",
         str(tmp_path / "work"), "--results", str(tmp_path / "results"), timeout=600)
    again = json.loads((tmp_path / "results" / "accuracy_latency-quick.json").read_text())
    assert again["rows"] == payload["rows"] and set(again["latencies"]) == set(payload["latencies"])
    assert again["latency_timed"]["load_average_at_start"] and "timed again" in (
        tmp_path / "results" / "accuracy_latency-quick.md").read_text()
    assert "forward OpenVINO bf16 ms" in md
    # checkpoints deleted: each point is timed on a one-batch fit of its configs, and the table says so
    for ckpt in (tmp_path / "work").rglob("*.ckpt"):
        ckpt.unlink()
    _run(sys.executable, str(BENCH / "accuracy_latency.py"), "--quick", "--latency-only", "--workdir",
         str(tmp_path / "work"), "--results", str(tmp_path / "results"), timeout=900)
    untrained = json.loads((tmp_path / "results" / "accuracy_latency-quick.json").read_text())
    assert untrained["latencies_untrained"] == ["synthetic/r3d_18", "synthetic/vtn_resnet18"]
    assert untrained["rows"] == payload["rows"] and all(v["total_ms"] > 0 for v in untrained["latencies"].values())
    assert "one-batch fit" in (tmp_path / "results" / "accuracy_latency-quick.md").read_text()


def test_pareto_front_of_measured_points():
    al = _load("accuracy_latency")
    rows = [{"dataset": "d", "model": m, "seed": 0, "test_acc": a, "fit_seconds": 1.0}
            for m, a in (("fast", 0.80), ("slow_good", 0.95), ("slow_bad", 0.70))]
    lat = {"d/fast": {"total_ms": 10.0}, "d/slow_good": {"total_ms": 100.0}, "d/slow_bad": {"total_ms": 200.0}}
    front = {p["model"]: p["pareto"] for p in al.summarize(rows, lat)}
    assert front == {"fast": True, "slow_good": True, "slow_bad": False}  # slower and less accurate than both


def test_accuracy_latency_refuses_an_nmnist_root_without_its_tree(tmp_path, capsys):
    """A wrong --nmnist-root is refused before any training, naming the folder (resolved) and what it lacks."""
    al = _load("accuracy_latency")
    (tmp_path / "tree" / "Train").mkdir(parents=True)  # no Test/
    with pytest.raises(SystemExit) as err:
        al.main(["--datasets", "nmnist", "--nmnist-root", str(tmp_path / "tree"), "--results", str(tmp_path)])
    assert err.value.code == 2
    assert f"--nmnist-root {tmp_path / 'tree'}: expected an N-MNIST tree with Train/ and Test/" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.json"))


def test_accuracy_latency_training_precision(tmp_path):
    """Each point says the precision its fits trained at: from the row, else the run folder's config
    (null there is Lightning's float32 default), '-' where neither is left."""
    al = _load("accuracy_latency")
    runs = {}
    for name, value in (("fp32", "null"), ("bf16", "bf16-mixed")):
        runs[name] = tmp_path / name
        runs[name].mkdir()
        (runs[name] / "config.yaml").write_text(f"trainer:\n  precision: {value}\n  max_epochs: 1\n")
    rows = [{"dataset": "d", "model": "a", "seed": 0, "test_acc": 0.5, "fit_seconds": 1.0, "run_dir": str(runs["fp32"])},
            {"dataset": "d", "model": "b", "seed": 0, "test_acc": 0.6, "fit_seconds": 1.0, "run_dir": str(runs["bf16"])},
            {"dataset": "d", "model": "c", "seed": 0, "test_acc": 0.7, "fit_seconds": 1.0,
             "run_dir": str(tmp_path / "deleted")},
            {"dataset": "d", "model": "c", "seed": 1, "test_acc": 0.7, "fit_seconds": 1.0, "precision": "16-mixed"}]
    points = {p["model"]: p["precision"] for p in al.summarize(rows, {})}
    assert points == {"a": "32-true", "b": "bf16-mixed", "c": "16-mixed"}
    assert rows[1]["precision"] == "bf16-mixed" and "precision" not in rows[2]
    md = al.markdown({"machine": {"cpu": "x", "cpu_count": 2, "torch": "t"}, "date": "d", "command": "c",
                      "load_average_at_start": [0.0], "load_average_at_end": [0.0],
                      "points": al.summarize(rows, {"d/a": {"total_ms": 1.0, "fp32_forward_ms": 1.0}})})
    assert "| trained at |" in md and "| bf16-mixed |" in md


def test_accuracy_latency_merge(tmp_path):
    """Runs split over two processes are joined: rows of both, each point's seeds counted, duplicates refused."""
    al = _load("accuracy_latency")

    def results(name, seeds, acc):
        rows = [{"dataset": "d", "model": m, "seed": s, "test_acc": acc, "fit_seconds": 2.0} for s in seeds for m in "ab"]
        payload = {"command": f"cmd {name}", "machine": {"cpu": "x", "cpu_count": 2, "torch": "t"}, "date": "2026-01-01",
                   "load_average_at_start": [0.1], "load_average_at_end": [0.2], "rows": rows,
                   "latencies": {"d/a": {"total_ms": 1.0}, "d/b": {"total_ms": 2.0}}}
        (tmp_path / f"{name}.json").write_text(json.dumps(payload))

    results("one", [0, 1], 0.5)
    results("two", [2], 0.8)
    one = json.loads((tmp_path / "one.json").read_text())
    (tmp_path / "one.json").write_text(json.dumps({**one, "latencies_untrained": ["d/a"]}))
    payload = al.main(["--merge", "one", "two", "--name", "joined", "--results", str(tmp_path)])
    assert payload["latencies_untrained"] == ["d/a"] and "one-batch fit" in (tmp_path / "joined.md").read_text()
    assert [(p["model"], p["seeds"]) for p in payload["points"]] == [("a", 3), ("b", 3)]
    assert payload["seeds"] == [0, 1, 2] and payload["points"][0]["accs"] == pytest.approx([50, 50, 80])
    assert json.loads((tmp_path / "joined.json").read_text())["merged_from"] == ["one.json", "two.json"]
    with pytest.raises(SystemExit, match="in both"):
        al.main(["--merge", "one", "one", "--name", "bad", "--results", str(tmp_path)])
    with pytest.raises(SystemExit, match="--supersede"):  # the error names the way out
        al.main(["--merge", "one", "two", "one", "--name", "bad", "--results", str(tmp_path)])
    results("fixed", [1], 0.9)  # model a and b of seed 1 trained again
    payload = al.main(["--merge", "one", "two", "fixed", "--supersede", "--name", "re", "--results", str(tmp_path)])
    assert payload["points"][0]["accs"] == pytest.approx([50, 90, 80]) and len(payload["rows"]) == 6
    assert payload["superseded"] == ["d/a/1: one.json replaced by fixed.json", "d/b/1: one.json replaced by fixed.json"]
    assert "replaced by a later file's" in (tmp_path / "re.md").read_text()


def test_ablation_verdicts_and_gradient_norms(tmp_path):
    ab = _load("ablation")
    assert ab.verdict({"mean": 0.02, "ci95": [0.01, 0.03]}).startswith("better by 2.0 points")
    assert ab.verdict({"mean": -0.02, "ci95": [-0.03, -0.01]}).startswith("worse by 2.0 points")
    assert "contains 0: no difference shown" in ab.verdict({"mean": 0.01, "ci95": [-0.01, 0.03]})
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("epoch,step,train/loss,train/grad_norm_c,train/grad_norm_ec\n"
                                     "0,9,1.0,2.0,8.0\n0,19,0.9,,\n0,29,0.8,1.0,6.0\n0,39,0.7,3.0,3.0\n")
    g = ab.grad_norms(run)
    assert g == {"c": 2.0, "ec": 6.0, "ratio_ec_to_c": 4.0, "steps": 3}
    (run / "metrics.csv").write_text("epoch,step,train/loss\n0,9,1.0\n")
    assert ab.grad_norms(run) is None and ab.grad_norms(tmp_path / "none") is None


def test_vit_memorise_prior_and_batch_fit():
    vm = _load("vit_memorise")
    assert vm.prior_loss(torch.tensor([0, 0, 1, 1])) == pytest.approx(np.log(2))
    assert vm.prior_loss(torch.tensor([3, 3, 3])) == pytest.approx(0.0)
    x, y = torch.rand(2, 2, 2, 16, 16), torch.tensor([0, 1])
    losses = vm.fit_batch(x, y, "event_cnn_s", {}, 1e-3, 3, seed=0)
    assert len(losses) == 3 and all(np.isfinite(losses))
    assert losses == vm.fit_batch(x, y, "event_cnn_s", {}, 1e-3, 3, seed=0)  # seeded: the same run twice


def test_vit_memorise_input_share():
    vm = _load("vit_memorise")
    same = torch.ones(5, 3)
    assert vm.input_share(same) == pytest.approx(0.0)
    centred = torch.tensor([[1.0, -1.0], [-1.0, 1.0]])  # mean 0: all of it depends on the frame
    assert vm.input_share(centred) == pytest.approx(1.0)
    mixed = torch.tensor([[3.0], [1.0]])  # mean 2, deviations +-1: 2 / (9 + 1)
    assert vm.input_share(mixed) == pytest.approx(0.2)


def test_ablation_merge_joins_parts_of_one_study(tmp_path):
    ab = _load("ablation")
    whole = json.loads((BENCH / "results" / "nmnist_lec_dev.json").read_text())
    for part, seeds in (("a", {0, 1}), ("b", {2})):
        (tmp_path / f"{part}.json").write_text(json.dumps(
            {**whole, "command": f"part {part}", "rows": [r for r in whole["rows"] if r["seed"] in seeds]}))
    ab.merge(tmp_path, "ab", ["a", "b"])
    joined = json.loads((tmp_path / "ab.json").read_text())
    assert len(joined["rows"]) == len(whole["rows"]) and joined["seeds"] == [0, 1, 2]
    assert joined["command"] == "part a + part b" and (tmp_path / "ab.md").is_file()
    assert joined["summary"]["variants"] == json.loads(json.dumps(
        ab.summarize(whole["rows"], list(whole["variants"]), whole["summary"]["baseline"], None)))["variants"]
    with pytest.raises(SystemExit, match="is in both"):
        ab.merge(tmp_path, "aa", ["a", "a"])
    (tmp_path / "c.json").write_text(json.dumps({**whole, "checkpoint": "other", "rows": []}))
    with pytest.raises(SystemExit, match="differ in 'checkpoint'"):
        ab.merge(tmp_path, "ac", ["a", "c"])


def test_ablation_merge_joins_folds_run_apart(tmp_path):
    """A cross-validated study run as two sets of folds is joined into one of all folds; a seed missing a fold
    that another seed has is refused."""
    ab = _load("ablation")
    whole = json.loads((BENCH / "results" / "dvs128_loro_r3d_sim.json").read_text())
    assert whole["folds"] == 8 and not whole.get("only_folds")

    def part(name, folds, seeds=(0, 1, 2)):
        rows = [r for r in whole["rows"] if r["fold"] in folds and r["seed"] in seeds]
        (tmp_path / f"{name}.json").write_text(json.dumps({**whole, "command": f"part {name}", "rows": rows,
                                                           "only_folds": sorted(folds)}))

    part("hard", {1, 6, 7})
    part("rest", {0, 2, 3, 4, 5})
    ab.merge(tmp_path, "all", ["hard", "rest"])
    joined = json.loads((tmp_path / "all.json").read_text())
    assert "only_folds" not in joined and len(joined["rows"]) == len(whole["rows"])
    assert joined["summary"]["variants"] == json.loads(json.dumps(
        ab.summarize(whole["rows"], list(whole["variants"]), whole["summary"]["baseline"], 8)))["variants"]
    part("more", {0, 2})
    ab.merge(tmp_path, "some", ["hard", "more"])  # folds 0, 1, 2, 6 and 7 of every seed: still a subset
    assert json.loads((tmp_path / "some.json").read_text())["only_folds"] == [0, 1, 2, 6, 7]
    part("fewer", {0, 2}, seeds=(0, 1))
    with pytest.raises(SystemExit, match="do not cover the same folds"):  # seed 2 would lack folds 0 and 2
        ab.merge(tmp_path, "uneven", ["hard", "fewer"])
    # a second variant that ran only the hard folds, joined with the first one's other folds: refused
    hard = json.loads((tmp_path / "hard.json").read_text())
    other = [{**r, "variant": "other"} for r in hard["rows"]]
    (tmp_path / "two.json").write_text(json.dumps({**hard, "rows": hard["rows"] + other,
                                                   "variants": {**hard["variants"], "other": ["--x=1"]}}))
    with pytest.raises(SystemExit, match="do not cover the same folds"):
        ab.merge(tmp_path, "mixed", ["two", "rest"])


def test_accuracy_latency_labels_do_not_overlap():
    al = _load("accuracy_latency")
    pts = [{"latency_ms": 15.0, "acc_mean": 65.0, "label": "VTN ResNet-18"},
           {"latency_ms": 17.0, "acc_mean": 64.0, "label": "VTN ResNet-18 + frame norm"},
           {"latency_ms": 18.0, "acc_mean": 64.5, "label": "VTN ResNet-18 + xy"},
           {"latency_ms": 90.0, "acc_mean": 64.0, "label": "far away"}]
    h = al.label_heights(pts, gap=2.0)
    assert h[0] == 65.0 and h[3] == 64.0  # the top one and the one clear of the others stay at their points
    close = sorted(h[:3])
    assert all(b - a >= 2.0 * 0.999 for a, b in zip(close, close[1:], strict=False))  # the texts sharing latency: apart
    assert al.label_heights([pts[0], dict(pts[0])], gap=2.0) == [65.0, 63.0]  # equal points: no endless loop


def test_ablation_only_folds_are_checked_and_named(tmp_path, capsys):
    ab = _load("ablation")
    with pytest.raises(SystemExit):
        ab.main(["--config", str(ROOT / "configs" / "folder.yaml"), "--only-folds", "6"])  # no --folds
    with pytest.raises(SystemExit):
        ab.main(["--config", str(ROOT / "configs" / "folder.yaml"), "--folds", "8", "--only-folds", "8"])
    assert "--only-folds needs --folds K and folds in 0..K-1" in capsys.readouterr().err
    rows = [{"variant": "a", "seed": 0, "fold": f, "test_acc": 0.5, "test_macro_acc": 0.5, "rec_acc": 1.0,
             "rec_macro_acc": 1.0, "windows": True, "fit_seconds": 1.0, "tested_epoch": 0, "grad_norms": None}
            for f in (6, 7)]
    md = ab.markdown({"summary": ab.summarize(rows, ["a"], "a", 8), "rows": rows, "folds": 8, "only_folds": [6, 7]})
    assert "mean over folds 6, 7 of 8 only (not every recording is tested)" in md
    # a merge keeps the subset, and parts of other folds join into their union
    base = {"config": "c", "checkpoint": "last", "folds": 8, "only_folds": [6, 7], "overrides": [],
            "machine": {"cpu": "cpu", "cpu_count": 2, "torch": "t"},
            "date": "d", "variants": {"a": []}, "summary": {"baseline": "a"}}
    (tmp_path / "x.json").write_text(json.dumps({**base, "command": "x", "rows": rows[:1]}))
    (tmp_path / "y.json").write_text(json.dumps({**base, "command": "y", "rows": rows[1:]}))
    (tmp_path / "z.json").write_text(json.dumps({**base, "command": "z", "rows": [{**rows[0], "fold": 1}],
                                                 "only_folds": [1]}))
    ab.merge(tmp_path, "xy", ["x", "y"])
    assert json.loads((tmp_path / "xy.json").read_text())["only_folds"] == [6, 7]
    ab.merge(tmp_path, "xyz", ["x", "y", "z"])
    assert json.loads((tmp_path / "xyz.json").read_text())["only_folds"] == [1, 6, 7]
    assert "mean over folds 1, 6, 7 of 8 only" in (tmp_path / "xyz.md").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(_load("nmnist_ablation").VARIANTS))
def test_nmnist_ablation_variants_compose_with_the_recipe(variant: str) -> None:
    """Every change of studies/nmnist_ablation.py is a valid override of configs/nmnist.yaml (from the repository's root,
    where the benchmark runs its fits)."""
    overrides = _load("nmnist_ablation").VARIANTS[variant]
    proc = subprocess.run([sys.executable, "-m", "eventtransact", "fit", "--config", "configs/nmnist.yaml", *overrides,
                           "--print_config"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    printed = yaml.safe_load(proc.stdout)
    if variant == "pool4":
        vtn = printed["model"]["model"]["init_args"]
        assert vtn["backbone_kwargs"] == {"pool": 4} and vtn["temporal_dim"] == 128 and vtn["proj_dim"] is None
    if variant == "eventdrop":
        aug = printed["data"]["init_args"]["view_aug"]
        assert aug["rho_prob"] == 0 and aug["drop_prob"] == aug["time_drop_prob"] == aug["area_drop_prob"] == 0.3


def test_summarize_dvs128_variant_fold_by_fold(tmp_path, monkeypatch):
    """A leave-one-recording-out variant against the config's runs: every (seed, fold) pair listed for up to two
    seeds, one row per fold (mean ± sd over its seeds, recordings right in k of S) beyond."""
    summarize, ab = _load("summarize"), _load("ablation")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    machine = {"cpu": "T", "cpu_count": 2, "torch": "x"}

    def write(name, variant, accs):  # accs[seed][fold]
        rows = [{"variant": variant, "seed": s, "fold": f, "test_acc": a, "test_macro_acc": a, "rec_acc": float(a > 0.5),
                 "rec_macro_acc": float(a > 0.5), "windows": True, "tested_epoch": 3, "fit_seconds": 10.0}
                for s, by_fold in enumerate(accs) for f, a in enumerate(by_fold)]
        payload = {"command": f"run {name}", "machine": machine, "date": "2026-01-01", "load_average_at_end": [1, 1, 1],
                   "checkpoint": "last", "rows": rows, "folds": 2, "summary": ab.summarize(rows, [variant], variant, 2)}
        (tmp_path / f"{name}.json").write_text(json.dumps(payload))
        (tmp_path / f"{name}.md").write_text("# t\n\nMeasured by ...\n\n" + ab.markdown(payload))

    write("dvs128_loro", "config", [[1.0, 0.2], [0.9, 0.0], [1.0, 0.4]])
    write("dvs128_v", "paper", [[0.8, 0.6], [0.9, 0.0]])
    block = summarize.dvs128_variant("dvs128_v", "paper")
    assert "| 0 | 1 | 20.0 | 60.0 | wrong | right |" in block and "over 4 folds of 2 seeds" in block
    write("dvs128_v", "paper", [[0.8, 0.6], [0.9, 0.0], [1.0, 0.4]])
    block = summarize.dvs128_variant("dvs128_v", "paper")
    assert "| fold | seeds |" in block and "| 0 | 1 |" not in block
    assert "| 1 | 3 | 20.0 ± 20.0 | 33.3 ± 30.6 | 0 of 3 | 1 of 3 |" in block
    assert "over 6 folds of 3 seeds" in block


def test_summarize_at_a_glance(tmp_path, monkeypatch):
    """The overview: a recipe's row against its goal (accuracy and fit budget both), the Eq. 2 rows paired by seed and
    fold; a missing results file leaves its row out, and no file at all leaves the block as it is."""
    summarize, ab = _load("summarize"), _load("ablation")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    assert summarize.at_a_glance() is None

    def write(name, variant, accs, folds=None, fit=100.0):
        rows = [{"variant": variant, "seed": s, "fold": f, "test_acc": a, "test_macro_acc": a, "rec_acc": float(a > 0.5),
                 "rec_macro_acc": float(a > 0.5), "windows": folds is not None, "tested_epoch": 3, "fit_seconds": fit}
                for s, by_fold in enumerate(accs) for f, a in (enumerate(by_fold) if folds else [(None, by_fold)])]
        payload = {"command": f"run {name}", "rows": rows, "folds": folds, "checkpoint": "last",
                   "summary": ab.summarize(rows, [variant], variant, folds)}
        (tmp_path / f"{name}.json").write_text(json.dumps(payload))

    write("nmnist_final", "epochs50", [0.97, 0.98, 0.99])
    write("nmnist_held_r3d", "r3d", [0.98, 0.98, 0.98], fit=1000.0)  # accurate enough, over the 15-minute budget
    write("nmnist_held_r3d_fused", "nmnist_r3d", [0.98, 0.98, 0.98], fit=800.0)
    fused = json.loads((tmp_path / "nmnist_held_r3d_fused.json").read_text())
    fused["rows"][2]["fit_seconds"] = 1000.0  # the mean fit is within the budget, one fit is not: not met
    fused["summary"] = ab.summarize(fused["rows"], ["nmnist_r3d"], "nmnist_r3d", None)
    (tmp_path / "nmnist_held_r3d_fused.json").write_text(json.dumps(fused))
    write("dvs128_loro", "config", [[1.0, 0.2], [0.9, 0.0]], folds=2)
    write("dvs128_lec", "paper", [[0.8, 0.6], [0.9, 0.0]], folds=2)
    block = summarize.at_a_glance()
    assert "| 3 seeds | 98.0 ± 0.0 | >= 97 %, fit <= 15 min | 867 (slowest 1000) | no | `nmnist_held_r3d_fused.json` |" in block
    assert "| 3 seeds | 98.0 ± 1.0 | >= 97 %, fit <= 15 min | 100 (slowest 100) | yes | `nmnist_final.json` |" in block
    assert "| 3 seeds | 98.0 ± 0.0 | >= 97 %, fit <= 15 min | 1000 (slowest 1000) | no | `nmnist_held_r3d.json` |" in block
    assert "| 2 seeds x 2 folds | 52.5 ± 10.6; recordings 50.0 ± 0.0 | >= 90 %" in block
    assert "| 2 seeds x 2 folds | 57.5 | 52.5 | +5.0 [" in block and "`dvs128_lec.json`, `dvs128_loro.json`" in block
    assert "synthetic gestures" not in block  # no synthetic_lec.json and no demo.json
    # more seeds of the fused recipe in a second file: pooled into one row naming both files
    (tmp_path / "nmnist_held_r3d_fused.json").write_text(json.dumps({**fused, "rows": fused["rows"][:2]}))
    write("nmnist_held_r3d_fused_s34", "nmnist_r3d", [0.96, 0.96], fit=700.0)
    with pytest.raises(SystemExit, match="repeat seeds"):  # seeds 0 and 1 in both files
        summarize.at_a_glance()
    more = json.loads((tmp_path / "nmnist_held_r3d_fused_s34.json").read_text())
    more["rows"] = [{**r, "seed": r["seed"] + 3} for r in more["rows"]]
    (tmp_path / "nmnist_held_r3d_fused_s34.json").write_text(json.dumps(more))
    block = summarize.at_a_glance()
    assert ("| 4 seeds | 97.0 ± 1.2 | >= 97 %, fit <= 15 min | 750 (slowest 800) | yes | `nmnist_held_r3d_fused.json`, "
            "`nmnist_held_r3d_fused_s34.json` |") in block


@pytest.mark.parametrize("jobs", [1, 3])
def test_ablation_runs_every_variant_seed_and_fold_once_in_order(tmp_path, monkeypatch, jobs):
    """The runs of a study, one at a time or several at once: each (variant, seed, fold) once, the rows in the
    study's order whatever order they end in, the JSON rewritten after each run; with jobs, each run's children get
    the cores divided among the jobs (unless OMP_NUM_THREADS is set) and the file says so."""
    ab = _load("ablation")
    seen, lock = [], threading.Lock()

    def fake_fit_then_test(args, *, cwd=None, ckpt="best", also=()):
        opts = dict(a.lstrip("-").split("=", 1) for a in args if a.startswith("--") and "=" in a)
        seed, fold = int(opts["seed_everything"]), int(opts["data.init_args.fold"])
        time.sleep(0.05 * ((seed + fold) % 3))  # runs end out of order
        with lock:
            seen.append((opts["trainer.logger.init_args.name"], os.environ.get("OMP_NUM_THREADS")))
        acc = 0.5 + 0.1 * fold + 0.01 * seed + (0.05 if "--model.alpha=1" in args else 0.0)
        return {"run_dir": str(tmp_path / "run"), "test_acc": acc, "test_macro_acc": acc, "rec_acc": acc,
                "rec_macro_acc": acc, "windows": True, "tested_epoch": 1, "fit_seconds": 1.0}

    monkeypatch.setattr(ab, "fit_then_test", fake_fit_then_test)
    monkeypatch.setattr(ab, "grad_norms", lambda run_dir: None)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr(ab.os, "cpu_count", lambda: 6)
    variants = {"config": [], "lec": ["--model.alpha=1"]}
    payload = ab.run_all(ROOT / "configs" / "folder.yaml", variants, [0, 1], 3, "study", [], tmp_path / "w",
                         tmp_path, "last", False, "cmd", jobs=jobs)
    keys = [(r["variant"], r["seed"], r["fold"]) for r in payload["rows"]]
    assert keys == [(v, s, f) for s in (0, 1) for f in range(3) for v in ("config", "lec")]
    assert sorted(tag for tag, _ in seen) == sorted(f"{v}_s{s}_f{f}" for v, s, f in keys)
    assert {threads for _, threads in seen} == ({None} if jobs == 1 else {"2"})
    assert ("jobs" in payload) == (jobs > 1) and payload.get("jobs", {}).get("threads_per_run") in (None, 2)
    assert json.loads((tmp_path / "study.json").read_text())["rows"] == payload["rows"]
    assert payload["summary"]["variants"]["lec"]["paired"]["test_acc"]["mean"] == pytest.approx(0.05)
    with pytest.raises(ValueError, match="jobs must be an integer >= 1"):
        ab.run_all(ROOT / "configs" / "folder.yaml", variants, [0], 3, "x", [], tmp_path, tmp_path, "last", False,
                   "cmd", jobs=0)


def test_ablation_jobs_stop_on_a_failed_run_and_keep_the_finished_ones(tmp_path, monkeypatch):
    ab = _load("ablation")

    def fake_fit_then_test(args, *, cwd=None, ckpt="best", also=()):
        name = next(a.split("=", 1)[1] for a in args if a.startswith("--trainer.logger.init_args.name="))
        if name == "config_s0_f1":
            raise RuntimeError("eventtransact fit failed (exit 1)")
        time.sleep(0.3 if name == "config_s0_f0" else 0.0)  # under way when its neighbour fails
        return {"run_dir": str(tmp_path), "test_acc": 0.5, "test_macro_acc": 0.5, "rec_acc": 0.5,
                "rec_macro_acc": 0.5, "windows": True, "tested_epoch": 1, "fit_seconds": 1.0}

    monkeypatch.setattr(ab, "fit_then_test", fake_fit_then_test)
    monkeypatch.setattr(ab, "grad_norms", lambda run_dir: None)
    with pytest.raises(RuntimeError, match="fit failed"):
        ab.run_all(ROOT / "configs" / "folder.yaml", {"config": []}, [0, 1, 2], 4, "study", [], tmp_path / "w",
                   tmp_path, "last", False, "cmd", jobs=2)
    kept = {(r["seed"], r["fold"]) for r in json.loads((tmp_path / "study.json").read_text())["rows"]}
    assert (0, 0) in kept and (0, 1) not in kept and len(kept) < 11  # the run under way kept, the queued never started


def test_ablation_test_variants_retest_each_run_and_pair_by_run(tmp_path, monkeypatch):
    """--test-variant: every run's tested checkpoint is tested again with the test overrides (e.g. test-time
    augmentation), stored per run and tabled paired by run; --retest adds one to a finished study; files made with
    other test variants are not merged."""
    ab = _load("ablation")
    tested: list[tuple[str, tuple[str, ...]]] = []

    def fake_fit_then_test(args, *, cwd=None, ckpt="best", also=()):
        seed = int(next(a.split("=", 1)[1] for a in args if a.startswith("--seed_everything=")))
        acc = 0.90 + 0.01 * seed
        return {"run_dir": str(tmp_path / f"run{seed}"), "test_acc": acc, "test_macro_acc": acc, "rec_acc": acc,
                "rec_macro_acc": acc, "windows": False, "tested_epoch": 3, "fit_seconds": 1.0}

    def fake_evaluate(args, ckpt_path, *, cwd=None):
        seed = int(next(a.split("=", 1)[1] for a in args if a.startswith("--seed_everything=")))
        gain = 0.02 if any(a.startswith("--model.test_shifts=") for a in args) else 0.0
        tested.append((Path(ckpt_path).name, tuple(a for a in args if a.startswith("--model.test_shifts"))))
        acc = 0.90 + 0.01 * seed + gain + 0.001 * seed
        return {"test_acc": acc, "test_macro_acc": acc, "rec_acc": acc, "rec_macro_acc": acc, "windows": False}

    monkeypatch.setattr(ab, "fit_then_test", fake_fit_then_test)
    monkeypatch.setattr(ab, "evaluate_checkpoint", fake_evaluate)
    monkeypatch.setattr(ab, "grad_norms", lambda run_dir: None)
    tta = {"tta": ["--model.test_shifts=[[0,0],[1,0]]"]}
    payload = ab.run_all(ROOT / "configs" / "nmnist.yaml", {"recipe": []}, [0, 1, 2], None, "study", [], tmp_path / "w",
                         tmp_path, "last", False, "cmd", test_variants=tta)
    assert payload["test_variants"] == tta
    assert tested == [("last.ckpt", ("--model.test_shifts=[[0,0],[1,0]]",))] * 3
    assert [r["test_variants"]["tta"]["test_acc"] for r in payload["rows"]] == pytest.approx([0.92, 0.931, 0.942])
    md = (tmp_path / "study.md").read_text()
    assert "tested again with `tta` (`--model.test_shifts=[[0,0],[1,0]]`" in md
    assert "| recipe | 3 | 91.0 ± 1.0 | 93.1 ± 1.1 | +2.1 [" in md

    # a finished study without it: --retest adds it to every run, once
    plain = ab.run_all(ROOT / "configs" / "nmnist.yaml", {"recipe": []}, [0, 1], None, "plain", [], tmp_path / "w",
                       tmp_path, "last", False, "cmd")
    assert "test_variants" not in plain and "tested again" not in (tmp_path / "plain.md").read_text()
    for r in plain["rows"]:  # the other checkpoint is there, so --retest only adds the test variant
        r["also_best"] = {"test_acc": r["test_acc"], "tested_epoch": 1}
    (tmp_path / "plain.json").write_text(json.dumps(plain))
    monkeypatch.setattr(ab, "read_checkpoint", lambda path: {"epoch": 1})
    tested.clear()
    ab.retest(tmp_path, "plain", tta)
    again = json.loads((tmp_path / "plain.json").read_text())
    assert again["test_variants"] == tta and all("tta" in r["test_variants"] for r in again["rows"]) and len(tested) == 2
    ab.retest(tmp_path, "plain", tta)
    assert len(tested) == 2  # nothing left to test
    with pytest.raises(SystemExit, match="other overrides"):
        ab.retest(tmp_path, "plain", {"tta": ["--model.test_shifts=[[0,0]]"]})
    (tmp_path / "other.json").write_text(json.dumps({**again, "test_variants": {"tta": ["x"]}}))
    with pytest.raises(SystemExit, match="test_variants"):
        ab.merge(tmp_path, "joined", ["plain", "other"])


def test_summarize_fit_alone_names_the_budget_and_the_earlier_run(tmp_path, monkeypatch):
    """A configuration refitted alone: each seed's fit time against the budget (within / over) and its accuracy
    beside the same seed's earlier run; nothing is written without the file."""
    summarize = _load("summarize")
    monkeypatch.setattr(summarize, "RESULTS", tmp_path)
    assert summarize.fit_alone("alone", "new", "before", "old") is None
    machine = {"cpu": "T", "cpu_count": 2, "torch": "x", "torch_threads": 2}
    row = {"fold": None, "test_macro_acc": 0.9, "rec_acc": 0.9, "rec_macro_acc": 0.9, "windows": False, "tested_epoch": 3}
    (tmp_path / "alone.json").write_text(json.dumps({
        "command": "run alone", "machine": machine, "date": "2026-01-01", "load_average_at_end": [1.04, 1, 1],
        "rows": [{**row, "variant": "new", "seed": 1, "test_acc": 0.975, "fit_seconds": 1000.0},
                 {**row, "variant": "new", "seed": 0, "test_acc": 0.97, "fit_seconds": 840.0}]}))
    (tmp_path / "before.json").write_text(json.dumps({"rows": [
        {**row, "variant": "old", "seed": 0, "test_acc": 0.98, "fit_seconds": 1400.0}]}))
    block = summarize.fit_alone("alone", "new", "before", "old")
    assert "`run alone`" in block and "2 torch threads" in block and "load average 1.0" in block
    lines = block.splitlines()[2:]
    assert lines[0] == ("- seed 0: fit 840 s (14.0 min, within the 15-minute budget), test accuracy 97.0 %; the same seed "
                        "in `before.json`: 98.0 %, fit 1400 s.")
    assert lines[1] == "- seed 1: fit 1000 s (16.7 min, over the 15-minute budget), test accuracy 97.5 %."
    assert lines[-1].startswith("Over the 2 seeds: test accuracy 97.")  # mean ± sd, then the slowest fit decides
    assert lines[-1].endswith("fit 840-1000 s (1 of 2 within the 15-minute budget).")


def test_optimizer_step_times_each_adamw_against_the_training_step(tmp_path):
    """The optimizer benchmark: each AdamW implementation's step, its share of the training step and its largest
    parameter difference from the one-at-a-time form (none for that form itself, float rounding for the others);
    an unknown model is refused."""
    bench = _load("optimizer_step")
    row = bench.measure("vtn_event_cnn_s", batch=2, repeats=1)
    assert set(row["adamw"]) == {"for-loop", "foreach", "fused"} and row["forward_backward_ms"] > 0
    assert row["adamw"]["for-loop"]["largest_difference"] == 0.0
    for stats in row["adamw"].values():
        assert 0.0 < stats["share_of_training_step"] < 1.0 and stats["largest_difference"] < 1e-5
    assert bench.largest_difference(bench.build("vtn_event_cnn_s"), {"maximize": True}) > 1e-3  # another update shows
    payload = {"command": "run it", "machine": {"cpu": "T", "cpu_count": 2, "torch": "x"}, "date": "2026-01-01", "repeats": 1,
               "load_average_start": [0.5, 0, 0], "load_average_end": [0.7, 0, 0], "rows": [row]}
    table = bench.markdown(payload)
    assert table.startswith("Measured by `run it` on T (2 cores)") and "load average 0.50 at the start and 0.70" in table
    assert sum(line.startswith("| vtn_event_cnn_s | 0.6 | 2 |") for line in table.splitlines()) == 3
    with pytest.raises(ValueError, match="unknown model 'nope'"):
        bench.build("nope")


#: The measuring tools a user runs (benchmarks/README's list), each with a quick and a full mode.
TOOLS = ("binning", "dataloader", "latency", "streaming", "train_throughput", "optimizer_step", "accuracy_latency",
         "plot_accuracy_latency", "ablation", "reproduce", "demo", "fuzz_readers", "summarize")


@pytest.mark.parametrize("tool", TOOLS)
def test_each_tool_has_a_quick_mode_and_says_how_long_it_takes(tool, monkeypatch, capsys):
    """``--help`` names ``--quick`` and how long the quick and the full mode take on the machine that timed them
    (``benchmarks/time_tools.py``)."""
    monkeypatch.setattr(sys, "argv", [f"{tool}.py", "--help"])
    main = _load(tool).main
    with pytest.raises(SystemExit) as stop:
        main(["--help"]) if "argv" in main.__code__.co_varnames[: main.__code__.co_argcount] else main()
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "--quick" in out, out
    flat = " ".join(out.split())
    assert "Time taken (measured" in flat and "quick:" in flat and "full:" in flat, out


def test_the_gpu_check_has_a_quick_mode_and_says_how_long_it_takes():
    out = _run("bash", str(BENCH / "gpu.sh"), "--help").stdout
    assert "--quick" in out and "quick:" in out and "full:" in out, out
