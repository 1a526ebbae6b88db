"""``eventtransact export --ckpt_path CKPT --format onnx|torchscript --output FILE``."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from eventtransact.commands import checks
from eventtransact.commands.errors import UserError

FORMATS = ("onnx", "torchscript")
ONNX_RUNTIMES = ("onnxruntime", "openvino", "openvino-bf16")  # eventtransact.deploy.export.ONNX_RUNTIMES (not imported: fast --help)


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
    parser.add_argument("--atol", type=float, help="largest accepted logit difference (default: 1e-3; 0.05 "
                        "with --runtime openvino-bf16, whose logits differ by bf16 rounding)")
    parser.add_argument("--runtime", choices=ONNX_RUNTIMES, default="onnxruntime",
                        help="what runs an ONNX export for the check and its timing: ONNX Runtime (default) or "
                        "OpenVINO in float32 or bfloat16 (the 'openvino' extra; bf16 on CPUs with bf16 units)")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset version")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    return parser


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    from eventtransact.deploy.export import export_model, format_of

    fmt = args.format or format_of(args.output)
    if fmt is None:
        raise UserError(f"--output {args.output}: cannot tell the format from the suffix {Path(args.output).suffix!r}; "
                        "use .onnx or .pt, or pass --format onnx|torchscript")
    checks.output_path(args.output)
    checks.in_range("--opset", args.opset, 7, 30)
    checks.threads(args.threads)
    if args.runtime != "onnxruntime" and fmt != "onnx":
        raise UserError(f"--runtime {args.runtime} runs ONNX exports; a {fmt} export runs with torch")
    if fmt == "onnx" and not args.no_verify:
        needed = ("onnxruntime", "ONNX Runtime: pip install onnxruntime (or the package's 'export' extra)") \
            if args.runtime == "onnxruntime" else ("openvino", "OpenVINO: pip install openvino (or the package's "
                                                  "'openvino' extra)")
        if importlib.util.find_spec(needed[0]) is None:
            raise UserError(f"verifying an ONNX export with --runtime {args.runtime} needs {needed[1]}, "
                            "or pass --no-verify")
    atol = args.atol if args.atol is not None else (0.05 if args.runtime == "openvino-bf16" else 1e-3)
    print(f"loading {args.ckpt_path}", file=sys.stderr, flush=True)
    trained = checks.load_checkpoint(args.ckpt_path)
    then = "" if args.no_verify else ", then checking it on random clips and timing it"
    print(f"exporting to {fmt} ({args.output}){then} ...", file=sys.stderr, flush=True)
    if args.runtime == "openvino-bf16" and not args.no_verify:
        from eventtransact.streaming.backends import native_bf16

        if not native_bf16("cpu"):
            raise UserError("--runtime openvino-bf16 needs a CPU with bfloat16 units (AMX or AVX-512 BF16); "
                            "use --runtime openvino (float32) here")
    print(export_model(trained, fmt, args.output, verify=not args.no_verify, atol=atol, opset=args.opset,
                       runtime=args.runtime))
    return 0
