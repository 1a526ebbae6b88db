"""Can a spatial encoder trained from random weights fit a handful of event clips at all?

The VTN with a ViT-Ti spatial encoder (patches of 4 at 32x32) stays at chance on the synthetic gestures
(``benchmarks/accuracy_latency.py``), while ResNet and event-CNN encoders learn. This script separates
optimisation from generalisation: it trains each encoder on ``--clips`` fixed clips of the synthetic
training set (one batch, no augmentation beyond the data module's, dropout on as in training) for
``--steps`` AdamW steps and reports the final cross-entropy beside the loss of the best constant prediction
(the label prior): an encoder that cannot go below the prior cannot fit even its training batch
(``below_prior``: the final loss under 0.9 times the prior's).

Variants: ``vit`` (timm ``vit_tiny_patch16_224`` with ``patch_size: 4``) at several learning rates,
``vit_pre_norm`` (the same with timm's ``pre_norm: true``, a LayerNorm on the patch tokens before the
blocks, as CLIP's ViTs), ``vit_frame_norm`` (the VTN's ``frame_norm: batch``: the frame embeddings standardised
over the batch's frames before the temporal encoder), ``event_cnn_s`` and ``resnet18`` (the controls). For each encoder it also reports, at
initialisation, how much of the frame embeddings depends on the frame (``input_share_at_init``: the variance
over the clips' frames as a share of the embeddings' second moment). Random weights only (nothing is downloaded).

Usage: ``python studies/vit_memorise.py [--steps 80] [--clips 8]``; writes
``benchmarks/results/vit_memorise.json``. Minutes on one CPU thread.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter
from pathlib import Path

import _paths  # noqa: F401  (benchmarks/ on sys.path)
import torch

from _support import machine_info, write_json

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

#: (name, backbone, backbone_kwargs, learning rate, other VTN arguments)
VARIANTS = (
    ("vit lr 1e-3", "vit_tiny_patch16_224", {"patch_size": 4}, 1e-3, {}),
    ("vit lr 1e-4", "vit_tiny_patch16_224", {"patch_size": 4}, 1e-4, {}),
    ("vit_pre_norm lr 1e-3", "vit_tiny_patch16_224", {"patch_size": 4, "pre_norm": True}, 1e-3, {}),
    ("vit_frame_norm lr 1e-3", "vit_tiny_patch16_224", {"patch_size": 4}, 1e-3, {"frame_norm": "batch"}),
    ("event_cnn_s lr 1e-3", "event_cnn_s", {}, 1e-3, {}),
    ("resnet18 lr 1e-3", "resnet18", {}, 1e-3, {}),
)


def synthetic_split(root: Path, split: str):
    """The ``split`` ("train", "val" or "test") of the synthetic data set of ``configs/accuracy_latency/synthetic.yaml``
    (8 frames of 32x32; recordings made under ``root`` on first use)."""
    from eventtransact.data import SyntheticGesturesDataModule
    from eventtransact.data.transforms import FrameSpec

    dm = SyntheticGesturesDataModule(
        root=str(root), sensor_size=(64, 64), train_per_class=30, val_per_class=6, test_per_class=15, batch_size=8,
        num_workers=0, frames=FrameSpec(n_frames=8, spacing_us=100_000, rho_us=100_000, img_size=32, in_chans=2,
                                        normalize="log1p"))
    dm.setup("fit" if split in ("train", "val") else "test")
    return dm.datasets[split]


def training_clips(root: Path, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` clips (spread over the classes) of the synthetic training set of
    ``configs/accuracy_latency/synthetic.yaml`` (8 frames of 32x32), and their labels."""
    ds = synthetic_split(root, "train")
    step = max(1, len(ds) // n)
    items = [ds[i] for i in range(0, step * n, step)]
    return (torch.stack([torch.as_tensor(it["clip"]) for it in items]),
            torch.tensor([int(it["label"]) for it in items]))


def prior_loss(y: torch.Tensor) -> float:
    """Cross-entropy of the best constant prediction (the labels' entropy)."""
    counts = Counter(y.tolist())
    return -sum(c / len(y) * math.log(c / len(y)) for c in counts.values())


def input_share(embeddings: torch.Tensor) -> float:
    """How much of the frame embeddings ``(N, D)`` depends on the frame: the variance over the frames (summed over
    the dimensions) as a share of their second moment. Near 0: every frame gets nearly the same embedding."""
    centred = embeddings - embeddings.mean(0)
    return float(centred.pow(2).sum() / embeddings.pow(2).sum().clamp_min(1e-30))


def build(backbone: str, kwargs: dict, x: torch.Tensor, num_classes: int, seed: int, **vtn: object):
    """The VTN of this benchmark (small temporal part, full attention) with random weights from ``seed``; ``vtn``:
    other VTN arguments (e.g. ``frame_norm``)."""
    from eventtransact.models import VTN

    torch.manual_seed(seed)
    return VTN(backbone, num_classes=num_classes, img_size=x.shape[-1], num_frames=x.shape[1], temporal_depth=2,
               temporal_heads=4, attention_window=None, head_hidden=256, backbone_kwargs=kwargs, **vtn)


def fit_batch(x: torch.Tensor, y: torch.Tensor, backbone: str, kwargs: dict, lr: float, steps: int,
              seed: int, num_classes: int | None = 7, model: torch.nn.Module | None = None) -> list[float]:
    """AdamW on the one batch ``(x, y)`` (``num_classes`` outputs; None: the labels' largest + 1); the loss
    after every step. ``model``: the VTN :func:`build` made with ``seed`` (built here when None)."""
    if model is None:
        model = build(backbone, kwargs, x, int(y.max()) + 1 if num_classes is None else num_classes, seed)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        loss = torch.nn.functional.cross_entropy(model(x).logits, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--clips", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "vit_memorise")
    parser.add_argument("--out", type=Path, default=RESULTS / "vit_memorise.json")
    args = parser.parse_args()
    x, y = training_clips(args.workdir / "synthetic", args.clips)
    prior = prior_loss(y)
    print(f"{args.clips} clips {tuple(x.shape)}, {100 * float((x != 0).float().mean()):.0f} % non-zero; "
          f"label-prior loss {prior:.3f}", flush=True)
    rows = []
    for name, backbone, kwargs, lr, vtn in VARIANTS:
        model = build(backbone, kwargs, x, 7, args.seed, **vtn).eval()
        with torch.no_grad():
            share = input_share(model.forward_features(x).flatten(0, 1))
        start = time.perf_counter()
        losses = fit_batch(x, y, backbone, kwargs, lr, args.steps, args.seed, model=model)
        rows.append({"variant": name, "backbone": backbone, "backbone_kwargs": kwargs, "vtn_kwargs": vtn, "lr": lr,
                     "final_loss": losses[-1], "min_loss": min(losses), "below_prior": losses[-1] < 0.9 * prior,
                     "input_share_at_init": share,
                     "losses": losses, "seconds": time.perf_counter() - start})
        print(f"{name:24s} final loss {losses[-1]:.3f} (min {min(losses):.3f}; prior {prior:.3f}); frame-dependent "
              f"share of the embeddings at init {100 * share:.2f} %", flush=True)
    write_json(args.out, {"what": f"one batch of {args.clips} synthetic clips, {args.steps} AdamW steps from random "
                                  "weights; final cross-entropy against the label prior's",
                          "machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "steps": args.steps,
                          "clips": args.clips, "seed": args.seed, "prior_loss": prior, "rows": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
