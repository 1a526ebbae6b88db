"""Training throughput: clips per second of a full training step, with and without L_EC, per backbone.

A step is the LightningModule's own ``training_step`` (outside a Trainer: no logging, no data loading),
``backward`` and an Adam step. With L_EC (alpha = 1): the clip and its twin go through the spatial
encoder together, L_C on the first view, L_EC on the projections of both. Without (alpha = 0): one
view, no projection head. Batches are random tensors already on the device, so the figures are the
model's compute, not the data pipeline. The ratio of the two step times is what L_EC costs.

Backbones are named ``<timm model>@<frame size>``. Writes
``benchmarks/results/train_throughput-<device>[-bf16][-quick].json`` and a Markdown table beside it
(rewritten after every backbone). Usage:
``python benchmarks/train_throughput.py [--device cuda] [--steps 200] [--precision bf16] [--quick]``.
"""

from __future__ import annotations

import gc
import sys
import time
import warnings
from pathlib import Path

import torch

from _support import (
    autocast,
    device_parser,
    machine_info,
    ms_stats,
    split_model_name,
    start_device,
    sync,
    time_call,
    time_note,
    write_json,
)

RESULTS = Path(__file__).resolve().parent / "results"
CUDA_MODELS = (
    "vit_base_patch16_224@224",
    "vit_small_patch16_224@224",
    "vit_tiny_patch16_224@224",
    "resnet18@224",
)
CPU_MODELS = ("vit_small_patch16_224@128", "vit_tiny_patch16_224@128", "resnet18@128")
QUICK_MODELS = ("vit_tiny_patch16_224@64", "resnet18@64")
NUM_CLASSES = 11


def parse_backbone(name: str) -> tuple[str, int]:
    """``<timm model>@<size>`` -> (model, size); a leading ``vtn/`` is accepted."""
    base, size = split_model_name(name.removeprefix("vtn/"))
    if size is None:
        raise ValueError(f"backbone {name!r}: expected <timm model>@<frame size>, e.g. vit_small_patch16_224@224")
    return base, size


def measure(
    backbone: str,
    img_size: int,
    *,
    use_ec: bool,
    batch_size: int,
    n_frames: int,
    device: torch.device,
    precision: str,
    steps: int,
    warmup: int,
) -> dict:
    """Step time and clips/s of one backbone with (``use_ec``) or without L_EC."""
    from eventtransact.models import VTN, count_parameters
    from eventtransact.training.module import EventTransAct, default_optimizer

    torch.manual_seed(0)
    model = VTN(
        backbone, NUM_CLASSES, img_size=img_size, num_frames=n_frames, proj_dim=128 if use_ec else None
    )
    module = EventTransAct(model, alpha=1.0 if use_ec else 0.0).to(device).train()
    optimizer = default_optimizer([p for p in module.parameters() if p.requires_grad])
    shape = (batch_size, n_frames, 2, img_size, img_size)  # (B, n, C, H, W)
    batch = {"clip": torch.rand(shape, device=device), "label": torch.randint(0, NUM_CLASSES, (batch_size,), device=device)}
    if use_ec:
        batch["twin"] = torch.rand(shape, device=device)
    def step() -> None:
        optimizer.zero_grad(set_to_none=True)
        with autocast(device, precision):
            loss = module.training_step(batch, 1)
        loss.backward()
        optimizer.step()
        sync(device)

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    stats = time_call(step, warmup=warmup, repeats=steps)
    row = {
        "params": count_parameters(module.model),
        **ms_stats(stats, "step_ms"),
        "steps": steps,
        "batch_size": batch_size,
        "clips_per_s": batch_size / stats["median_s"],
        "frames_per_s_through_backbone": batch_size * n_frames * (2 if use_ec else 1) / stats["median_s"],
    }
    if device.type == "cuda":
        row["peak_mem_MB"] = torch.cuda.max_memory_allocated(device) / 2**20
    return row


def measure_with_retry(backbone: str, img_size: int, *, batch_size: int, **kw) -> dict:
    """:func:`measure`, halving the batch after an out-of-memory error (down to 1)."""
    while True:
        try:
            return measure(backbone, img_size, batch_size=batch_size, **kw)
        except torch.cuda.OutOfMemoryError:
            gc.collect()
            torch.cuda.empty_cache()
            if batch_size == 1:
                raise
            batch_size //= 2
            print(f"    out of memory: retrying with batch size {batch_size}", file=sys.stderr)


def markdown(payload: dict) -> str:
    s, m = payload["settings"], payload["machine"]
    hw = m.get("gpu") or f"{m['cpu']} ({m['cpu_count']} cores, {m.get('torch_threads')} threads)"
    lines = [
        f"# Training throughput on {s['device']} ({s['precision']})",
        "",
        f"{hw}; torch {m.get('torch')}; {payload['date']}. Clips of {s['n_frames']} frames; median step of "
        f"{s['steps']} after {s['warmup']} warm-up steps; Adam; random input tensors on the device.",
        "With L_EC: both views through the backbone, L_C + L_EC; without: one view, L_C only.",
        "",
        "| backbone | batch | clips/s with L_EC | clips/s without | step ms with | step ms without | L_EC time factor |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in payload["results"].items():
        w, wo = r.get("with_ec", {}), r.get("without_ec", {})
        if "clips_per_s" not in w or "clips_per_s" not in wo:
            err = w.get("error") or wo.get("error") or "incomplete"
            lines.append(f"| {name} | - | - | - | - | - | error: {err[:80]} |")
            continue
        lines.append(
            f"| {name} | {w['batch_size']} | {w['clips_per_s']:.2f} | {wo['clips_per_s']:.2f} | "
            f"{w['step_ms']:.1f} | {wo['step_ms']:.1f} | {r['ec_time_factor']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    parser = device_parser(__doc__)
    parser.epilog = time_note("train_throughput")
    parser.add_argument("--models", nargs="+", default=None, help="backbones <timm model>@<size>")
    parser.add_argument("--frames", type=int, default=16, help="frames per clip (paper: 16)")
    parser.add_argument("--batch-size", type=int, default=None, help="clips per step (default 8 on cuda, 2 on cpu)")
    parser.add_argument("--steps", type=int, default=None, help="timed steps (default 50 on cuda, 5 on cpu)")
    parser.add_argument("--warmup", type=int, default=None, help="untimed steps (default 5 on cuda, 1 on cpu)")
    parser.add_argument("--quick", action="store_true", help=f"a smoke run: {' '.join(QUICK_MODELS)}, 4 frames, 2 steps")
    args = parser.parse_args(argv)
    cuda = start_device(parser, args)
    if args.quick:
        args.models = args.models or list(QUICK_MODELS)
        args.frames = 4 if args.frames == 16 else args.frames
        args.batch_size = args.batch_size or 2
        args.steps = args.steps or 2
        args.warmup = 1 if args.warmup is None else args.warmup
    backbones = [parse_backbone(m) for m in (args.models or (CUDA_MODELS if cuda else CPU_MODELS))]
    batch_size = args.batch_size or (8 if cuda else 2)
    steps = args.steps or (50 if cuda else 5)
    warmup = (5 if cuda else 1) if args.warmup is None else args.warmup
    stem = f"train_throughput-{args.device}" + ("-bf16" if args.precision == "bf16" else "") + ("-quick" if args.quick else "")
    out = args.out or (args.out_dir or RESULTS) / f"{stem}.json"
    device = torch.device(args.device)
    if cuda:
        torch.backends.cudnn.benchmark = True
    warnings.filterwarnings("ignore", message=r".*self\.trainer.* reference is not registered")

    machine = machine_info()
    if cuda:
        machine.update(cuda=torch.version.cuda, cudnn=torch.backends.cudnn.version())
    payload = {
        "what": "training throughput: clips/s of training_step + backward + Adam step, with and without L_EC",
        "machine": machine,
        "date": time.strftime("%Y-%m-%d"),
        "settings": {
            "device": args.device,
            "precision": args.precision,
            "n_frames": args.frames,
            "batch_size": batch_size,
            "steps": steps,
            "warmup": warmup,
            "num_classes": NUM_CLASSES,
            "quick": bool(args.quick),
        },
        "results": {},
        "notes": [
            "clips_per_s counts labelled clips (a clip and its twin count once).",
            "Random weights and inputs; the LightningModule's training_step outside a Trainer (no logging).",
        ],
    }
    print(f"training throughput on {machine.get('gpu') or machine['cpu']} ({args.device}, {args.precision}), "
          f"{args.frames} frames, batch {batch_size}, {steps} steps")
    for backbone, size in backbones:
        name = f"vtn/{backbone}@{size}"
        row: dict = {"backbone": backbone, "img_size": size, "n_frames": args.frames}
        for key, use_ec in (("with_ec", True), ("without_ec", False)):
            try:
                row[key] = measure_with_retry(
                    backbone, size, use_ec=use_ec, batch_size=batch_size, n_frames=args.frames,
                    device=device, precision=args.precision, steps=steps, warmup=warmup,
                )
                r = row[key]
                print(f"  {name:34s} {'with' if use_ec else 'without':7s} L_EC  batch {r['batch_size']:3d}"
                      f"  {r['step_ms']:9.1f} ms/step  {r['clips_per_s']:8.2f} clips/s")
            except Exception as e:  # noqa: BLE001 - keep the other rows
                row[key] = {"error": f"{type(e).__name__}: {e}"}
                print(f"  {name:34s} FAILED: {row[key]['error'][:200]}", file=sys.stderr)
            gc.collect()
            if cuda:
                torch.cuda.empty_cache()
        w, wo = row["with_ec"], row["without_ec"]
        if "step_ms" in w and "step_ms" in wo:
            # per clip, so that a batch halved after running out of memory still compares
            row["ec_time_factor"] = wo["clips_per_s"] / w["clips_per_s"]
        payload["results"][name] = row
        write_json(out, payload)
        out.with_suffix(".md").write_text(markdown(payload))
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return payload


if __name__ == "__main__":
    main()
