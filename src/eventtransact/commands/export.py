"""``eventtransact export --ckpt_path CKPT --format onnx|torchscript --output FILE``."""

from __future__ import annotations

import argparse
from pathlib import Path

from eventtransact.commands import checks
from eventtransact.commands.errors import UserError

FORMATS = ("onnx", "torchscript")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="eventtransact export",
        description="Export a trained model (clip in, logits out, any batch size) and check it against PyTorch; "
        "FILE.json holds what feeding it needs (classes, binning, normalisation, resize, channel layout).",
    )
    parser.add_argument("--ckpt_path", "--ckpt-path", required=True, help="checkpoint written by `eventtransact fit`")
    parser.add_argument("--format", choices=FORMATS, help="default: from the output suffix (.onnx, .pt)")
    parser.add_argument("--output", required=True, help="the exported model file (metadata goes to FILE.json)")
    parser.add_argument("--no-verify", action="store_true", help="skip running the exported model")
    parser.add_argument("--atol", type=float, default=1e-3, help="largest accepted logit difference")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset version")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    return parser


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    from eventtransact.export import export_model, format_of

    fmt = args.format or format_of(args.output)
    if fmt is None:
        raise UserError(f"--output {args.output}: cannot tell the format from the suffix {Path(args.output).suffix!r}; "
                        "use .onnx or .pt, or pass --format onnx|torchscript")
    checks.output_path(args.output)
    checks.in_range("--opset", args.opset, 7, 30)
    checks.threads(args.threads)
    if fmt == "onnx" and not args.no_verify:
        try:
            import onnxruntime  # noqa: F401
        except ImportError:
            raise UserError("verifying an ONNX export needs ONNX Runtime: pip install onnxruntime (or the "
                            "package's 'export' extra), or pass --no-verify") from None
    trained = checks.load_checkpoint(args.ckpt_path)
    print(export_model(trained, fmt, args.output, verify=not args.no_verify, atol=args.atol, opset=args.opset))
    return 0
