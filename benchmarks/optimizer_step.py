"""What the optimizer costs in a training step: AdamW one parameter at a time, ``foreach`` and ``fused``.

For each model (built as ``eventtransact fit`` builds it, random weights, the N-MNIST clip of
``configs/nmnist.yaml``: 4 frames of 2x34x34, batch 32) it times, in one run: forward and backward under
bf16 autocast (what ``trainer.precision: bf16-mixed`` does on a CPU), and the AdamW step of
``configs/nmnist.yaml`` (lr 2e-3, weight decay 0.05) in torch's three implementations (``for-loop``, one
parameter at a time, is what ``torch.optim.AdamW`` does on CPU tensors unless told otherwise). The step's share
of a training step is what the choice is worth. Each implementation is also run for a few steps from the
same weights on the same gradients as the one-at-a-time form, and the largest parameter difference is
reported (the same update, to float rounding). Writes ``benchmarks/results/optimizer_step-cpu.json`` and a
Markdown table beside it. Usage: ``python benchmarks/optimizer_step.py [--repeats 7] [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

from _support import machine_info, ms_stats, time_call, time_note, write_json

RESULTS = Path(__file__).resolve().parent / "results"
IMPLEMENTATIONS = {"for-loop": {"foreach": False}, "foreach": {"foreach": True}, "fused": {"fused": True}}
ADAMW = {"lr": 2e-3, "weight_decay": 0.05}  # configs/nmnist.yaml
CLIP = (4, 2, 34, 34)  # frames, channels, height, width
NUM_CLASSES = 10


def build(name: str) -> torch.nn.Module:
    """``r3d_18`` (configs/nmnist_r3d.yaml's model) or ``vtn_event_cnn_s`` (configs/nmnist.yaml's), random weights."""
    if name == "r3d_18":
        from eventtransact.models import VideoClassifier

        return VideoClassifier("r3d_18", num_classes=NUM_CLASSES, in_chans=CLIP[1], num_frames=CLIP[0], img_size=CLIP[2])
    if name == "vtn_event_cnn_s":
        from eventtransact.models import VTN

        return VTN(backbone="event_cnn_s", num_classes=NUM_CLASSES, in_chans=CLIP[1], num_frames=CLIP[0],
                   img_size=CLIP[2], temporal_depth=2, temporal_heads=4, attention_window=None, head_hidden=256)
    raise ValueError(f"unknown model {name!r}; expected r3d_18 or vtn_event_cnn_s")


def largest_difference(model: torch.nn.Module, impl: dict, steps: int = 3, seed: int = 0) -> float:
    """Largest absolute parameter difference between AdamW one parameter at a time and ``impl`` after ``steps``
    steps from the same weights on the same random gradients."""
    start = {k: v.clone() for k, v in model.state_dict().items()}
    params = [p for p in model.parameters() if p.requires_grad]
    gen = torch.Generator().manual_seed(seed)
    grads = [[torch.randn(p.shape, generator=gen) for p in params] for _ in range(steps)]
    after = []
    for kw in ({"foreach": False}, impl):
        model.load_state_dict(start)
        opt = torch.optim.AdamW(params, **ADAMW, **kw)
        for step in grads:
            for p, g in zip(params, step, strict=True):
                p.grad = g.clone()
            opt.step()
        after.append([p.detach().clone() for p in params])
    model.load_state_dict(start)
    return max((a - b).abs().max().item() for a, b in zip(*after, strict=True))


def measure(name: str, batch: int, repeats: int) -> dict:
    """Forward + backward and each AdamW step of model ``name`` at ``batch`` clips, medians in ms."""
    torch.manual_seed(0)
    model = build(name).train()
    x = torch.randn(batch, *CLIP)
    y = torch.randint(0, NUM_CLASSES, (batch,))
    params = [p for p in model.parameters() if p.requires_grad]

    def forward_backward() -> None:
        model.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            logits = model(x).logits
        torch.nn.functional.cross_entropy(logits.float(), y).backward()

    row = {"model": name, "params_m": sum(p.numel() for p in params) / 1e6, "batch": batch,
           **ms_stats(time_call(forward_backward, warmup=2, repeats=repeats), "forward_backward_ms"), "adamw": {}}
    forward_backward()  # gradients for the optimizer steps below
    for label, kw in IMPLEMENTATIONS.items():
        opt = torch.optim.AdamW(params, **ADAMW, **kw)
        stats = ms_stats(time_call(opt.step, warmup=2, repeats=repeats), "step_ms")
        stats["share_of_training_step"] = stats["step_ms"] / (stats["step_ms"] + row["forward_backward_ms"])
        stats["largest_difference"] = largest_difference(model, kw)
        row["adamw"][label] = stats
        print(f"{name}: AdamW {label} {stats['step_ms']:.1f} ms a step "
              f"({100 * stats['share_of_training_step']:.0f} % of the training step)", flush=True)
    return row


def markdown(payload: dict) -> str:
    """The results as a Markdown table."""
    m = payload["machine"]
    lines = [f"Measured by `{payload['command']}` on {m['cpu']} ({m['cpu_count']} cores), torch {m['torch']}, "
             f"{payload['date']}, load average {payload['load_average_start'][0]:.2f} at the start and "
             f"{payload['load_average_end'][0]:.2f} at the end; medians of {payload['repeats']} after warm-up.", "",
             "| model | params (M) | batch | forward + backward, bf16 autocast ms | AdamW | step ms | share of the training "
             "step | largest parameter difference from for-loop |", "|---|---:|---:|---:|---|---:|---:|---:|"]
    for r in payload["rows"]:
        for label, s in r["adamw"].items():
            lines.append(f"| {r['model']} | {r['params_m']:.1f} | {r['batch']} | {r['forward_backward_ms']:.0f} | {label} | "
                         f"{s['step_ms']:.1f} | {100 * s['share_of_training_step']:.0f} % | {s['largest_difference']:.1e} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.epilog = time_note("optimizer_step")
    parser.add_argument("--models", nargs="+", default=None, help="default r3d_18 vtn_event_cnn_s (quick: the second)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--quick", action="store_true", help="vtn_event_cnn_s only, batch 2, 2 repeats, written to "
                        "*-quick.json")
    parser.add_argument("--out-dir", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.quick:
        args.batch, args.repeats = 2, 2
    args.models = args.models or (["vtn_event_cnn_s"] if args.quick else ["r3d_18", "vtn_event_cnn_s"])
    if args.batch < 1 or args.repeats < 1:
        parser.error(f"--batch and --repeats must be >= 1, got {args.batch} and {args.repeats}")
    load_start = os.getloadavg()
    rows = [measure(name, args.batch, args.repeats) for name in args.models]
    payload = {"command": " ".join(["python benchmarks/optimizer_step.py", *(sys.argv[1:] if argv is None else argv)]),
               "machine": {**machine_info(), "torch_threads": torch.get_num_threads()},
               "date": time.strftime("%Y-%m-%d"), "load_average_start": load_start, "load_average_end": os.getloadavg(),
               "repeats": args.repeats, "rows": rows}
    stem = "optimizer_step-cpu" + ("-quick" if args.quick else "")
    write_json(args.out_dir / f"{stem}.json", payload)
    (args.out_dir / f"{stem}.md").write_text(markdown(payload))
    print(f"wrote {args.out_dir / stem}.json")


if __name__ == "__main__":
    main()
