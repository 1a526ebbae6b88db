"""The GPU self-check's own steps (run by benchmarks/gpu.sh):

* ``train``: the paper's VTN (configs/vtn_vit_b.yaml: ViT-B/16 at 224, n = 16, L_C + L_EC; random
  initialisation, the machine may be offline) trained on the synthetic recordings for ``--steps`` steps in a
  Lightning Trainer; checks that the loss falls (mean of the last fifth of the steps below the first fifth)
  and compares the steady-state clips/s with the model-only estimate of train_throughput.py (``--estimate``).
* ``summary``: gather everything the run wrote (environment, step statuses, latency and throughput rows,
  the training check) into one ``gpu-<device>.json``; rerun after every step, so a cut-short run leaves it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import statistics
import sys
import time
from pathlib import Path

from _support import provenance, write_json

REPO = Path(__file__).resolve().parents[1]


def loss_falls(losses: list[float]) -> dict:
    """First and last fifth of the per-step losses, and whether the loss fell."""
    k = max(1, len(losses) // 5)
    first, last = statistics.mean(losses[:k]), statistics.mean(losses[-k:])
    return {"loss_first": first, "loss_last": last, "loss_falls": bool(len(losses) >= 2 and last < first)}


def estimated_clips_per_s(path: Path | None, backbone: str, img_size: int) -> float | None:
    """The with-L_EC clips/s of ``vtn/<backbone>@<img_size>`` in a train_throughput JSON, None when absent."""
    if path is None or not path.is_file():
        return None
    row = json.loads(path.read_text()).get("results", {}).get(f"vtn/{backbone}@{img_size}", {})
    return row.get("with_ec", {}).get("clips_per_s")


def train(args: argparse.Namespace) -> int:
    import lightning.pytorch as pl
    import torch

    from eventtransact.commands.config import load_data_module
    from eventtransact.models import VTN
    from eventtransact.training.module import EventTransAct

    config = REPO / "configs" / "vtn_vit_b.yaml"
    dm = load_data_module(config, [f"--data.init_args.{o}" for o in args.data] + [
        f"--data.init_args.root={args.data_root}", f"--data.init_args.num_workers={args.workers}",
        f"--data.init_args.batch_size={args.batch_size}", f"--data.init_args.frames.img_size={args.img_size}",
        f"--data.init_args.frames.n_frames={args.frames}"])
    dm.prepare_data()
    dm.setup("fit")
    model = VTN(args.backbone, num_classes=len(dm.classes), img_size=args.img_size, num_frames=args.frames,
                temporal_depth=3, temporal_heads=8 if not args.tiny else 3, proj_dim=128, pretrained=False)
    module = EventTransAct(model, alpha=1.0, tau=0.1, warmup_epochs=0.0)
    stamps: list[float] = []
    losses: list[float] = []

    class Record(pl.Callback):
        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
            loss = outputs["loss"] if isinstance(outputs, dict) else outputs
            losses.append(float(loss))  # synchronises: the stamps are step ends
            stamps.append(time.perf_counter())

    trainer = pl.Trainer(max_steps=args.steps, accelerator=args.device, devices=1, precision=args.precision,
                         logger=False, enable_checkpointing=False, enable_progress_bar=False, callbacks=[Record()],
                         limit_val_batches=0, num_sanity_val_steps=0)
    t0 = time.perf_counter()
    torch.manual_seed(0)
    trainer.fit(module, datamodule=dm)
    wall = time.perf_counter() - t0
    gaps = [b - a for a, b in itertools.pairwise(stamps[len(stamps) // 5 :])]
    step_s = statistics.median(gaps) if gaps else None
    clips_per_s = (args.batch_size / step_s) if step_s else None
    estimate = estimated_clips_per_s(args.estimate, args.backbone, args.img_size)
    ratio = (clips_per_s / estimate) if estimate and clips_per_s else None
    result = {"backbone": args.backbone, "img_size": args.img_size, "frames": args.frames, "batch_size": args.batch_size,
              "precision": args.precision, "steps": len(losses), "wall_s": wall, "step_s": step_s,
              "clips_per_s": clips_per_s, "estimated_clips_per_s": estimate, "speed_vs_estimate": ratio,
              "as_estimated": None if ratio is None else bool(ratio >= args.tolerance), "tolerance": args.tolerance,
              **loss_falls(losses), "losses": losses[:: max(1, len(losses) // 50)]}
    write_json(args.out, result)
    print(json.dumps({k: v for k, v in result.items() if k != "losses"}, indent=2))
    ok = result["loss_falls"] and result["as_estimated"] is not False
    if not result["loss_falls"]:
        print(f"check failed: the loss did not fall ({result['loss_first']:.4f} -> {result['loss_last']:.4f})")
    if result["as_estimated"] is False:
        print(f"check failed: {clips_per_s:.2f} clips/s in the Trainer, {ratio:.2f}x the model-only estimate of "
              f"{estimate:.2f} (below {args.tolerance}: the data path or the Trainer is the bottleneck)")
    return 0 if ok else 1


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-") or "unknown"


def summary(args: argparse.Namespace) -> int:
    out_dir = args.out_dir
    payload: dict = {"device": args.device, "date": time.strftime("%Y-%m-%dT%H:%M:%S"), "results_dir": str(out_dir)}
    env = out_dir / "environment.txt"
    payload["environment"] = env.read_text().splitlines() if env.is_file() else []
    steps = out_dir / "steps.tsv"
    payload["steps"] = [dict(zip(("name", "status", "seconds"), line.split("\t"), strict=False)) for line in
                        (steps.read_text().splitlines() if steps.is_file() else []) if line]
    for p in sorted(out_dir.glob("*.json")):
        try:
            payload[p.stem] = json.loads(p.read_text())
        except json.JSONDecodeError as err:
            payload[p.stem] = {"unreadable": str(err)}
    # complete: every required step ran and exited 0 (an optional step, "optional-...", may be skipped or fail)
    payload["complete"] = bool(payload["steps"]) and all(
        s["status"] == "ok" or s["status"].startswith("optional-") for s in payload["steps"])
    payload["provenance"] = provenance()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(payload, indent=2, default=str) + "\n")
    print(f"summary: {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train the paper's VTN on synthetic recordings; check loss and speed")
    t.add_argument("--device", default="cuda")
    t.add_argument("--precision", default="bf16-mixed")
    t.add_argument("--steps", type=int, default=300)
    t.add_argument("--backbone", default="vit_base_patch16_224")
    t.add_argument("--img-size", type=int, default=224)
    t.add_argument("--frames", type=int, default=16)
    t.add_argument("--batch-size", type=int, default=8)
    t.add_argument("--workers", type=int, default=8)
    t.add_argument("--tiny", action="store_true", help="3 temporal heads (for a tiny backbone)")
    t.add_argument("--data", nargs="*", default=[], help="extra data init_args, e.g. train_per_class=4")
    t.add_argument("--data-root", default=str(REPO / ".cache" / "synthetic"))
    t.add_argument("--estimate", type=Path, default=None, help="train_throughput JSON of the same precision")
    t.add_argument("--tolerance", type=float, default=0.5, help="slowest accepted fraction of the estimated speed")
    t.add_argument("--out", type=Path, required=True)
    s = sub.add_parser("summary", help="gather the run's results into one JSON")
    s.add_argument("--out-dir", type=Path, required=True)
    s.add_argument("--device", required=True)
    s.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    return train(args) if args.command == "train" else summary(args)


if __name__ == "__main__":
    sys.exit(main())
