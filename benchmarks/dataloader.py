"""Data-path speed: clips per second of the training data loader (cached decode, clip sampling,
binning both views, augmentation, resizing) with 0, 1 and 2 workers, against the training step of the
same config's VTN and of a ViT-Ti VTN on the same frames (timm ``vit_tiny_patch16_224`` with its patch
size set to an eighth of the frame, so a grid of 8x8 tokens per frame: the cost of ViT-Ti/16 at 128x128).
Writes ``benchmarks/results/dataloader.json``.

Usage: ``python benchmarks/dataloader.py [--quick]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from _support import machine_info, time_call, time_note, write_json
from eventtransact.commands.config import load_data_module

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
SHARED = REPO.parent / "shared" / "data"


def loader_rate(dm, workers: int, batches: int) -> float:
    """Clips per second drawn from the training loader (the first batch, worker start-up, not timed)."""
    dm.num_workers = workers
    it = iter(dm.train_dataloader())
    next(it)
    t0 = time.perf_counter()
    n = 0
    for _ in range(batches):
        try:
            batch = next(it)
        except StopIteration:
            it = iter(dm.train_dataloader())
            batch = next(it)
        n += batch["clip"].shape[0]
    return n / (time.perf_counter() - t0)


def step_rate(dm, model_cfg: dict, steps: int) -> float:
    """Clips per second of a full training step (both views, L_C + L_EC, backward, AdamW)."""
    from eventtransact.models import VTN
    from eventtransact.training.module import EventTransAct

    init = dict(model_cfg.get("init_args", {}))
    init.update(num_classes=dm.num_classes, num_frames=dm.num_frames, img_size=dm.img_size, in_chans=dm.in_chans)
    module = EventTransAct(VTN(**init), alpha=1.0)
    opt = torch.optim.AdamW(module.parameters(), lr=1e-4)
    dm.num_workers = 0
    batch = next(iter(dm.train_dataloader()))

    def step() -> None:
        opt.zero_grad()
        module.training_step(batch, 1).backward()
        opt.step()

    return batch["clip"].shape[0] / time_call(step, warmup=1, repeats=steps)["median_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.epilog = time_note("dataloader")
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="few batches, synthetic only (a smoke run)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    if args.quick:
        args.batches, args.steps = 3, 1
    out = args.out or RESULTS / ("dataloader-quick.json" if args.quick else "dataloader.json")
    from omegaconf import OmegaConf

    tmp = Path(tempfile.mkdtemp(prefix="eventtransact-dl-"))
    setups = [("synthetic", REPO / "configs" / "synthetic.yaml", [f"--data.root={REPO / '.cache' / 'synthetic'}"])]
    if not args.quick and (SHARED / "nmnist_small").is_dir():
        from eventtransact.data.nmnist import nmnist_tree_from_list

        nm = SHARED / "nmnist_small"
        nmnist_tree_from_list(nm, nm / "train1K.txt", tmp / "nmnist", split="Train")
        nmnist_tree_from_list(nm, nm / "train1K.txt", tmp / "nmnist", split="Test", ids=list(range(1, 101)))
        setups.append(("nmnist", REPO / "configs" / "nmnist.yaml", [f"--data.root={tmp / 'nmnist'}",
                                                                     f"--data.cache_dir={tmp / 'cache'}"]))
    if args.quick:
        setups[0][2].extend(["--data.train_per_class=2", "--data.val_per_class=1", "--data.test_per_class=1",
                             "--data.batch_size=4"])
    rows = {}
    for name, config, overrides in setups:
        dm = load_data_module(config, overrides)
        dm.prepare_data()
        dm.setup("fit")
        if hasattr(dm, "cache_dir") and dm.cache_dir is not None:
            from eventtransact.data.cache import fill_cache

            fill_cache(dm.recordings("train"), progress=False)
        model_cfg = OmegaConf.to_container(OmegaConf.load(config), resolve=True)["model"]["model"]
        row = {"batch_size": dm.batch_size, "frames": dm.frames.__dict__, "sensor_size": list(dm.sensor_size)}
        for workers in (0, 1, 2):
            row[f"loader_clips_per_s_{workers}_workers"] = loader_rate(dm, workers, args.batches)
        row["train_step_clips_per_s"] = step_rate(dm, model_cfg, args.steps)
        row["backbone"] = model_cfg["init_args"]["backbone"]
        row["one_worker_keeps_up"] = row["loader_clips_per_s_1_workers"] > row["train_step_clips_per_s"]
        vit = {"init_args": {**model_cfg["init_args"], "backbone": "vit_tiny_patch16_224",
                             "backbone_kwargs": {"patch_size": max(1, dm.img_size // 8)}}}
        row["vit_tiny_patch_size"] = max(1, dm.img_size // 8)
        row["vit_tiny_step_clips_per_s"] = step_rate(dm, vit, args.steps)
        row["one_worker_keeps_up_vit_tiny"] = row["loader_clips_per_s_1_workers"] > row["vit_tiny_step_clips_per_s"]
        rows[name] = row
        print(f"{name}: loader " + ", ".join(f"{w} workers {row[f'loader_clips_per_s_{w}_workers']:.1f}" for w in (0, 1, 2))
              + f" clips/s; training step {row['train_step_clips_per_s']:.1f} clips/s ({row['backbone']}), "
              f"{row['vit_tiny_step_clips_per_s']:.1f} clips/s (ViT-Ti)")
    payload = {
        "what": "clips/s of the training data path (both views) vs the training step of the same config",
        "machine": machine_info(),
        "date": time.strftime("%Y-%m-%d"),
        "results": rows,
    }
    write_json(out, payload)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
