"""A non-VTN reference on N-MNIST: a 3-layer CNN on the whole recording summed into one frame.

Each recording becomes one ``log1p`` count image ``(2, 34, 34)`` (the project's ``to_frames`` with one
window over the whole recording); a CNN (32-64-128 channels, batch norm, max pooling, global average
pooling) trains for 40 epochs with random shifts of up to 3 pixels and label smoothing 0.1. Trained on
N-MNIST training ids 1-800 of ``../shared/data/nmnist_small`` and tested on ids 801-1000 (the split of
``benchmarks/nmnist_ablation.py``). ``--split`` also trains on the VTN recipe's training split only
(the 639 recordings left after its validation hold-out) and reports both the validation and the
held-out accuracy, to show whether the validation/test gap is the model's or the data's.

Usage: ``python studies/nmnist_baseline.py [--seeds 0 1 2] [--epochs 40] [--split]``; writes
``benchmarks/results/nmnist_baseline.json``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import _paths  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from _support import machine_info, mean_sd, write_json

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "nmnist_small"
RESULTS = REPO / "benchmarks" / "results"


def summed_images(paths: list[str]) -> torch.Tensor:
    """``(N, 2, 34, 34)`` ``log1p`` counts of each whole recording."""
    from eventtransact.events import read_events, to_frames

    out = []
    for p in paths:
        s = read_events(p, format="nmnist", sensor_size=(34, 34))
        c = np.array([(s.t_start + s.t_end + 1) / 2.0])
        out.append(np.log1p(to_frames(s.events, (34, 34), c, float(s.t_end - s.t_start + 2))[0]))
    return torch.from_numpy(np.stack(out)).float()


def cnn(n_classes: int = 10) -> nn.Module:
    """Three conv-BN-ReLU blocks (32, 64, 128 channels), max pooling between them, global average pooling."""
    def block(i: int, o: int) -> list[nn.Module]:
        return [nn.Conv2d(i, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True)]

    return nn.Sequential(*block(2, 32), nn.MaxPool2d(2), *block(32, 64), nn.MaxPool2d(2), *block(64, 128),
                         nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(128, n_classes))


def shift(x: torch.Tensor, gen: torch.Generator, max_px: int = 3) -> torch.Tensor:
    """Shift each image by a random integer offset in [-max_px, max_px]^2 (zeros come in)."""
    B = x.shape[0]
    padded = F.pad(x, (max_px,) * 4)
    dx, dy = (torch.randint(0, 2 * max_px + 1, (2, B), generator=gen)).tolist()
    H, W = x.shape[-2:]
    return torch.stack([padded[i, :, dy[i] : dy[i] + H, dx[i] : dx[i] + W] for i in range(B)])


def train_and_eval(x: torch.Tensor, y: torch.Tensor, evals: dict[str, tuple[torch.Tensor, torch.Tensor]], seed: int,
                   epochs: int, batch: int = 32) -> dict:
    """Train the CNN on ``(x, y)`` (AdamW 3e-3, cosine), then the accuracy on each of ``evals``."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    model = cnn()
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=5e-4)
    steps = epochs * -(-len(x) // batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=3e-3, total_steps=steps)
    t0 = time.perf_counter()
    for _ in range(epochs):
        model.train()
        for idx in torch.randperm(len(x), generator=gen).split(batch):
            loss = F.cross_entropy(model(shift(x[idx], gen)), y[idx], label_smoothing=0.1)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
    fit_s = time.perf_counter() - t0
    model.eval()
    with torch.no_grad():
        accs = {k: float((model(ex).argmax(1) == ey).float().mean()) for k, (ex, ey) in evals.items()}
    return {"seed": seed, "fit_seconds": fit_s, **{f"{k}_acc": v for k, v in accs.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--split", action="store_true", help="also train on the VTN recipe's 639-recording split")
    parser.add_argument("--out", type=Path, default=RESULTS / "nmnist_baseline.json")
    args = parser.parse_args()
    if not SHARED.is_dir():
        raise SystemExit(f"N-MNIST subset not found at {SHARED} (this benchmark reads ../shared/data)")
    torch.set_num_threads(max(1, torch.get_num_threads()))
    rows = [ln.split() for ln in (SHARED / "train1K.txt").read_text().splitlines()[1:] if ln.strip()]
    ids, labels = np.array([int(r[0]) for r in rows]), np.array([int(r[1]) for r in rows])
    x = summed_images([str(SHARED / f"{i}.bs2") for i in ids])
    y = torch.from_numpy(labels).long()
    train, test = ids <= 800, ids > 800
    runs = {"ids_1_800": [train_and_eval(x[train], y[train], {"test": (x[test], y[test])}, s, args.epochs)
                          for s in args.seeds]}
    if args.split:
        from eventtransact.data.splits import seeded_split

        groups: dict[str, list[int]] = {}
        for k in np.flatnonzero(train):
            groups.setdefault(str(labels[k]), []).append(int(k))
        sp = seeded_split(groups, 0.2, 0.0, 0)  # the data module's split of the VTN recipe (split_seed 0)
        tr, va = np.array(sp["train"]), np.array(sp["val"])
        runs["recipe_split"] = [
            train_and_eval(x[tr], y[tr], {"val": (x[va], y[va]), "test": (x[test], y[test])}, s, args.epochs)
            for s in args.seeds]
    summary = {}
    for name, rs in runs.items():
        summary[name] = {k: mean_sd([100 * r[k] for r in rs]) for k in rs[0] if k.endswith("_acc")}
        summary[name]["fit_seconds"] = statistics.mean(r["fit_seconds"] for r in rs)
        print(name, {k: (f"{v[0]:.1f} ± {v[1]:.1f}" if isinstance(v, tuple) else f"{v:.0f} s") for k, v in
                     summary[name].items()}, flush=True)
    import os

    write_json(args.out, {"machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "load_average": os.getloadavg(),
                          "epochs": args.epochs, "seeds": args.seeds, "runs": runs, "summary": summary})


if __name__ == "__main__":
    main()
