"""Does a trained VTN read the order of its frames?

For each checkpoint of the accuracy-vs-latency runs on the synthetic gestures (``--runs``: a results name of
``benchmarks/accuracy_latency.py``), it takes the test clips, computes the class probabilities of every clip
as it is and with its frames reversed, and reports the mean L1 change of the probabilities (0: the model
ignores the order; up to 2), the test accuracy both ways, and, at the temporal encoder's input, the mean norm
of a frame's token beside the mean norm of a row of the position table (the only way the order reaches it).
Clockwise and counter-clockwise circles, two of the seven classes, visit the same positions in opposite
orders: a model blind to order cannot tell them apart.

Usage: ``python studies/order_sensitivity.py --runs accuracy_latency accuracy_latency_fn [--models ...]``;
writes ``benchmarks/results/order_sensitivity.json`` (and ``.md``). Seconds per checkpoint, no training.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import _paths  # noqa: F401  (benchmarks/ on sys.path)

from _support import machine_info, write_json

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"


def test_clips(root: Path):
    """The synthetic test set of ``configs/accuracy_latency/synthetic.yaml``: every test clip ``(N, 8, 2, 32, 32)``
    and its label."""
    import torch
    from vit_memorise import synthetic_split

    ds = synthetic_split(root, "test")
    items = [ds[i] for i in range(len(ds))]
    clips = [torch.as_tensor(it["clip"]).reshape(-1, 8, 2, 32, 32) for it in items]  # (k, n, C, H, W) each
    labels = [torch.full((len(c),), int(it["label"])) for c, it in zip(clips, items, strict=True)]
    return torch.cat(clips), torch.cat(labels)


def order_report(ckpt: Path, x, y) -> dict:
    """The probabilities' change when the frames are reversed, accuracy both ways, token and position norms."""
    import torch

    from eventtransact.training.checkpoint import load_trained

    model = load_trained(ckpt).model.eval()
    with torch.no_grad():
        emb = model.forward_features(x)
        forward = model.forward_head(model.forward_temporal(emb)).softmax(-1)
        backward = model.forward_head(model.forward_temporal(emb.flip(1))).softmax(-1)
        tokens = model.temporal_proj(model.frame_norm(emb)) if hasattr(model, "frame_norm") else emb
        pos = model.temporal.pos_embed[0, 1 : x.shape[1] + 1].detach()
    return {"checkpoint": str(ckpt.relative_to(REPO) if ckpt.is_relative_to(REPO) else ckpt),
            "reversal_l1": float((forward - backward).abs().sum(-1).mean()),
            "acc": float((forward.argmax(-1) == y).float().mean()),
            "acc_reversed": float((backward.argmax(-1) == y).float().mean()),
            "token_norm": float(tokens.norm(dim=-1).mean()), "pos_norm": float(pos.norm(dim=-1).mean())}


def markdown(payload: dict) -> str:
    lines = [f"Measured by `{payload['command']}` on {payload['machine']['cpu']}, {payload['date']}: the synthetic "
             f"test set ({payload['clips']} clips of 8 frames, each predicted alone), each checkpoint's last epoch.", "",
             "| model | runs | probability change when the frames are reversed (L1, mean) | test acc % | "
             "test acc %, frames reversed | token norm | position-row norm |", "|---|---:|---:|---:|---:|---:|---:|"]
    for m in payload["models"]:
        lines.append(f"| {m['label']} | {m['runs']} | {m['reversal_l1']:.3f} | {100 * m['acc']:.1f} | "
                     f"{100 * m['acc_reversed']:.1f} | {m['token_norm']:.2f} | {m['pos_norm']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", default=["accuracy_latency"], help="accuracy_latency results names")
    parser.add_argument("--models", nargs="+", default=None, help="only these models (default: every VTN)")
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "accuracy_latency")
    parser.add_argument("--out", type=Path, default=RESULTS / "order_sensitivity.json")
    args = parser.parse_args()
    import torch

    from accuracy_latency import LABELS

    torch.set_num_threads(1)
    x, y = test_clips(REPO / ".cache" / "synthetic")
    found: dict[str, list[dict]] = {}
    for name in args.runs:
        for ckpt in sorted((args.workdir / name).glob("synthetic_vtn_*_s*/version_*/checkpoints/last.ckpt")):
            model = ckpt.parts[-4].removeprefix("synthetic_").rsplit("_s", 1)[0]
            if args.models and model not in args.models:
                continue
            found.setdefault(model, []).append(order_report(ckpt, x, y))
    if not found:
        raise SystemExit(f"no VTN checkpoints under {args.workdir} for {args.runs}")
    models = [{"model": m, "label": LABELS.get(m, m), "runs": len(r),
               **{k: statistics.mean(v[k] for v in r) for k in ("reversal_l1", "acc", "acc_reversed", "token_norm",
                                                                   "pos_norm")}, "per_run": r}
              for m, r in found.items()]
    payload = {"command": "python studies/order_sensitivity.py --runs " + " ".join(args.runs),
               "machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "clips": len(y), "models": models}
    write_json(args.out, payload)
    args.out.with_suffix(".md").write_text(markdown(payload) + "\n")
    print(markdown(payload))
    print(json.dumps({"wrote": str(args.out)}))


if __name__ == "__main__":
    main()
