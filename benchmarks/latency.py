"""Inference latency, the paper's protocol: input preprocessing + forward of one clip at batch size 1.

For each model: the time to turn raw events into the model's input clip (slice the clip's time span,
bin into frames, normalise, resize, copy to the device; decoding the file is timed once, separately),
the forward time of that clip at batch size 1 on each backend (``torch.inference_mode`` float32, bf16
autocast, ONNX Runtime, optionally ``torch.compile``), each after warm-up and over repeats (median, min,
max), with the parameter count
and the FLOPs of one forward (``torch.utils.flop_counter.FlopCounterMode``; a multiply-add is 2 FLOPs).
All models run in one process on one clip, so the ratios hold.

Models are named ``vtn/<timm backbone>@<size>`` (a VTN: timm spatial encoder, 3-layer Longformer
temporal encoder, head; no projection head, it is not used at inference) or a torchvision video model
(``r3d_18``, ``r2plus1d_18``, ``s3d``, ``swin3d_t``, ``swin3d_b``; ``@<size>`` optional, default 224),
random weights, adapted to 2-channel event frames.

Writes ``benchmarks/results/latency-<device>[-quick].json`` and a Markdown table beside it (rewritten
after every model, so an interrupted run keeps what it measured), with the load average at the start and end.
Usage: ``python benchmarks/latency.py [--device cuda] [--backends fp32 bf16 onnx openvino-bf16] [--compile] [--quick]``.
"""

from __future__ import annotations

import gc
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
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
from eventtransact.models.logits import ClipLogits, written_out_attention

RESULTS = Path(__file__).resolve().parent / "results"
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
#: The densest of the real DVS128 recordings beside the checkout (jAER AEDAT 2.0, 337 k events, 13.6 s).
DEFAULT_RECORDING = SHARED_DATA / "dvs128_human_actions" / "cam289_right_clamp_test1.aedat"

#: The paper's model (first), the smaller VTN backbones at 224 and 128, and the torchvision baselines.
ALL_MODELS = (
    "vtn/vit_base_patch16_224@224",
    "vtn/vit_small_patch16_224@224",
    "vtn/vit_small_patch16_224@128",
    "vtn/vit_tiny_patch16_224@224",
    "vtn/vit_tiny_patch16_224@128",
    "vtn/resnet18@224",
    "vtn/resnet18@128",
    "r3d_18",
    "r2plus1d_18",
    "s3d",
    "swin3d_t",
    "swin3d_b",
)
#: ``--quick``: small models at 64 px, one of each kind.
QUICK_MODELS = ("vtn/vit_tiny_patch16_224@64", "r3d_18@64")
#: The backends of ``--quick`` without ``--models`` or ``--backends``: the reference and one exported runtime.
QUICK_BACKENDS = ("fp32", "onnx")
BASELINE_SIZE = 224
NUM_CLASSES = 11  # DVS128 Gesture, 11 classes (the paper's backbone table)


@dataclass(frozen=True)
class ModelSpec:
    """A row: ``name`` as written in the results, ``family`` ``vtn`` or ``baseline``, ``arch`` the timm or
    torchvision model name, ``img_size`` the frame size."""

    name: str
    family: str
    arch: str
    img_size: int


def parse_model(name: str) -> ModelSpec:
    """``vtn/<timm name>@<size>`` or ``<torchvision video model>[@<size>]`` -> :class:`ModelSpec`."""
    from eventtransact.models import BASELINES

    base, size = split_model_name(name)
    if base.startswith("vtn/"):
        if size is None:
            raise ValueError(f"a VTN row needs its frame size: {name!r} -> e.g. {base}@224")
        return ModelSpec(name, "vtn", base[len("vtn/") :], size)
    if base in BASELINES:
        img = size if size is not None else BASELINE_SIZE
        return ModelSpec(base if img == BASELINE_SIZE else f"{base}@{img}", "baseline", base, img)
    raise ValueError(f"unknown model {name!r}: use vtn/<timm backbone>@<size> or one of {sorted(BASELINES)}")


def build_model(spec: ModelSpec, n_frames: int, in_chans: int = 2) -> torch.nn.Module:
    """The inference model of a row (random weights)."""
    from eventtransact.models import VTN, build_baseline

    if spec.family == "vtn":
        return VTN(spec.arch, NUM_CLASSES, in_chans=in_chans, img_size=spec.img_size, num_frames=n_frames, proj_dim=None)
    return build_baseline(spec.arch, NUM_CLASSES, in_chans=in_chans)


def _cpu_sdpa_flops(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    """FLOPs of the CPU flash-attention kernel (torch's counter only knows the CUDA kernels)."""
    b, h, s_q, d = query_shape
    s_k, d_v = key_shape[2], value_shape[3]
    return 2 * b * h * s_q * s_k * d + 2 * b * h * s_q * s_k * d_v


def count_flops(fn) -> int:
    """FLOPs (2 per multiply-add) of the matmuls, convolutions and attention that ``fn()`` runs."""
    from torch.utils.flop_counter import FlopCounterMode

    mapping = {}
    cpu_flash = getattr(torch.ops.aten, "_scaled_dot_product_flash_attention_for_cpu", None)
    if cpu_flash is not None:
        mapping[cpu_flash] = _cpu_sdpa_flops
    with FlopCounterMode(display=False, custom_mapping=mapping) as counter:
        fn()
    return int(counter.get_total_flops())


# --------------------------------------------------------------------------------------------------
# the recording and the preprocessing of one clip


def load_recording(path: Path | None, repeats: int) -> tuple[object, dict]:
    """The event stream the clip is cut from, and how it was obtained (decode time when read from a file)."""
    from eventtransact.data.synthetic_scenes import simulate_gesture
    from eventtransact.events import read_events

    if path is not None and path.is_file():
        stream = read_events(path)
        decode = time_call(lambda: read_events(path), warmup=1, repeats=repeats)
        info = {
            "source": str(path.relative_to(SHARED_DATA.parents[1]) if path.is_relative_to(SHARED_DATA.parents[1]) else path),
            "format": stream.meta.get("format"),
            "decode_ms": 1e3 * decode["median_s"],
            "decode_ms_min": 1e3 * decode["min_s"],
            "decode_ms_max": 1e3 * decode["max_s"],
            "decode_M_events_per_s": len(stream) / decode["median_s"] / 1e6,
        }
    else:
        if path is not None:
            print(f"note: {path} not found; using a simulated recording (no decode time)", file=sys.stderr)
        stream = simulate_gesture(2, seed=0, sensor_size=(128, 128), duration_us=2_000_000)
        info = {"source": "simulated: simulate_gesture(label=2, seed=0, 128x128, 2 s)", "format": None, "decode_ms": None}
    info.update(
        events=len(stream),
        duration_s=stream.duration_us / 1e6,
        sensor_size=list(stream.sensor_size),
    )
    return stream, info


class Preprocess:
    """Raw events -> the model's input clip ``(1, n, C, S, S)`` on the device, the path of a test clip.

    The centred clip of the recording (``uniform_clip_centers`` with one clip): slice its time span
    (``searchsorted``), bin (``to_frames``), normalise (log1p) and resize (``make_clip``), copy to the device.
    """

    def __init__(self, stream, n_frames: int, img_size: int, device: torch.device) -> None:
        from eventtransact.data.clips import uniform_clip_centers
        from eventtransact.data.transforms import FrameSpec

        self.stream = stream
        self.spec = FrameSpec(n_frames=n_frames, img_size=img_size, in_chans=2)
        self.device = device
        self.centers = uniform_clip_centers(
            stream.t_start, stream.t_end, n_frames, self.spec.spacing_us, self.spec.rho_us, 1
        )[0]
        self.lo = float(np.ceil(self.centers[0] - self.spec.rho_us / 2))
        self.hi = float(np.ceil(self.centers[-1] + self.spec.rho_us / 2))

    def slice(self) -> np.ndarray:
        a, b = np.searchsorted(self.stream.events["t"], [self.lo, self.hi])
        return self.stream.events[a:b]

    def bin_only(self) -> np.ndarray:
        from eventtransact.events import to_frames

        return to_frames(self.slice(), self.stream.sensor_size, self.centers, self.spec.rho_us)

    def __call__(self) -> torch.Tensor:
        from eventtransact.data.transforms import make_clip

        clip = make_clip(self.slice(), self.stream.sensor_size, self.centers, self.spec)
        clip = clip.unsqueeze(0).to(self.device)  # (1, n, C, S, S)
        sync(self.device)
        return clip


def measure_preprocess(prep: Preprocess, repeats: int) -> dict:
    out = ms_stats(time_call(prep, warmup=2, repeats=repeats), "preprocess_ms")
    out.update(ms_stats(time_call(prep.bin_only, warmup=2, repeats=repeats), "bin_ms"))
    out["clip_events"] = int(prep.slice().shape[0])
    out["clip_span_ms"] = (prep.hi - prep.lo) / 1e3
    return out


# --------------------------------------------------------------------------------------------------
# one model


#: The backends a row can be timed on: PyTorch float32 and bf16 autocast, ONNX Runtime (CPU, float32),
#: OpenVINO (CPU; bfloat16 where the CPU has bf16 units) and ``torch.compile`` (float32; compile time in
#: ``first_call_ms``).
BACKENDS = ("fp32", "bf16", "onnx", "openvino-bf16", "compile")


def _logits(out) -> torch.Tensor:
    return getattr(out, "logits", out).float()


def backend_forward(model: torch.nn.Module, clip: torch.Tensor, backend: str, device: torch.device, folder: Path):
    """A function running one forward of ``clip`` on ``backend`` and returning float32 logits on the CPU."""
    if backend in ("fp32", "bf16", "compile"):
        fwd = torch.compile(model) if backend == "compile" else model
        precision = "bf16" if backend == "bf16" else "fp32"

        def run() -> torch.Tensor:
            with torch.inference_mode(), autocast(device, precision):
                out = _logits(fwd(clip))
            sync(device)
            return out.cpu()

        return run
    if backend not in ("onnx", "openvino-bf16"):
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    import warnings

    if device.type != "cpu":
        raise ValueError(f"the {backend} column is measured on the CPU only")
    path = folder / "model.onnx"

    with torch.no_grad(), warnings.catch_warnings(), written_out_attention(model):
        warnings.simplefilter("ignore")
        torch.onnx.export(ClipLogits(model).eval(), (clip,), str(path), dynamo=False, input_names=["clip"],
                          output_names=["logits"], opset_version=17)
    x = clip.cpu().numpy()
    if backend == "openvino-bf16":
        from eventtransact.streaming.backends import openvino_core, openvino_request

        request = openvino_request(openvino_core("bf16"), path, "bf16")

        def run_ov() -> torch.Tensor:
            request.infer({0: x})
            return torch.from_numpy(request.get_output_tensor(0).data.copy())

        return run_ov
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = torch.get_num_threads()
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    return lambda: torch.from_numpy(session.run(None, {"clip": x})[0])


def measure_model(
    spec: ModelSpec, clip: torch.Tensor, *, device: torch.device, backends: Sequence[str], warmup: int, repeats: int
) -> dict:
    """Parameters, FLOPs and the forward time of one clip on each backend (side by side, one process); the
    first backend's time is ``forward_ms``; each other one's largest logit difference from the first."""
    import tempfile

    from eventtransact.models import count_parameters

    torch.manual_seed(0)
    model = build_model(spec, n_frames=clip.shape[1]).to(device).eval()
    row: dict = {"family": spec.family, "arch": spec.arch, "img_size": spec.img_size, "n_frames": int(clip.shape[1])}
    row["params"] = count_parameters(model)
    row["params_M"] = row["params"] / 1e6

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    with torch.inference_mode():
        row["flops"] = count_flops(lambda: model(clip))  # eager, also the first warm-up call
    row["gflops"] = row["flops"] / 1e9
    row["backends"] = {}
    reference = None
    with tempfile.TemporaryDirectory(prefix="latency-") as tmp:
        for backend in backends:
            try:
                t0 = time.perf_counter()
                run = backend_forward(model, clip, backend, device, Path(tmp))
                out = run()  # compilation, export/session set-up, cuDNN autotuning
                b = {"first_call_ms": 1e3 * (time.perf_counter() - t0)}
                b.update(ms_stats(time_call(run, warmup=max(0, warmup - 1), repeats=repeats), "forward_ms"))
                if reference is None:
                    reference = out
                else:
                    b["max_abs_logit_diff"] = float((out - reference).abs().max())
            except Exception as e:  # noqa: BLE001 - a backend that cannot run this model is a row entry, not a crash
                b = {"error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"[:300]}
            row["backends"][backend] = b
    first = row["backends"][backends[0]]
    if "error" in first:
        raise RuntimeError(f"{backends[0]}: {first['error']}")
    row.update({k: first[k] for k in ("first_call_ms", "forward_ms", "forward_ms_min", "forward_ms_max")})
    if device.type == "cuda":
        row["peak_mem_MB"] = torch.cuda.max_memory_allocated(device) / 2**20
    row["precision"] = backends[0]
    row["repeats"] = repeats
    return row


# --------------------------------------------------------------------------------------------------
# output


def _fmt(v: float | None, digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}f}" if v < 1000 else f"{v:,.0f}"


def markdown(payload: dict) -> str:
    """The results as a Markdown table with the machine and the settings."""
    s, m, rec = payload["settings"], payload["machine"], payload["recording"]
    backends = s.get("backends") or [s.get("precision", "fp32")]
    hw = m.get("gpu") or f"{m['cpu']} ({m['cpu_count']} cores, {m.get('torch_threads')} threads)"
    lines = [
        f"# Inference latency on {s['device']} ({', '.join(backends)})",
        "",
        f"{hw}; torch {m.get('torch')}; {payload['date']}; load average {_load(payload)}. One clip of "
        f"{s['n_frames']} frames at batch size 1; median of {s['repeats']} runs after {s['warmup']} warm-up runs, "
        "every backend of a row in the same process one after the other. `max diff`: the largest logit "
        f"difference from {backends[0]}; `fails`: the backend cannot run that model (the error is in the JSON).",
        f"Clip from {rec['source']} ({rec['events']:,} events, {rec['duration_s']:.1f} s); "
        + (
            f"decoding the whole file: {rec['decode_ms']:.1f} ms ({rec['decode_M_events_per_s']:.1f} M events/s), not included below."
            if rec.get("decode_ms") is not None
            else "no decoding (simulated events)."
        ),
        "Preprocessing = slice + bin + log1p + resize + copy to the device; GFLOPs = 1e9 FLOPs per clip "
        "(a multiply-add is 2 FLOPs); total = preprocessing + forward medians.",
        "",
        "| model | params (M) | GFLOPs | preprocess ms | " + " | ".join(f"{b} forward ms" for b in backends)
        + " | total ms (fastest) |",
        "|---|---:|---:|---:|" + "---:|" * len(backends) + "---:|",
    ]
    for name, r in payload["results"].items():
        if "error" in r:
            lines.append(f"| {name} | - | - | - | error: {r['error'][:80]} |" + " - |" * len(backends))
            continue
        cells = []
        for b in backends:
            v = r.get("backends", {}).get(b, {})
            if "forward_ms" in v:
                diff = f" (max diff {v['max_abs_logit_diff']:.1g})" if v.get("max_abs_logit_diff") is not None else ""
                cells.append(f"{_fmt(v['forward_ms'])}{diff}")
            else:
                cells.append("fails" if "error" in v else "-")
        fastest = min((v["forward_ms"] for v in r.get("backends", {}).values() if "forward_ms" in v),
                      default=r["forward_ms"])
        lines.append(
            f"| {name} | {r['params_M']:.1f} | {_fmt(r['gflops'])} | {r['preprocess_ms']:.2f} | "
            + " | ".join(cells) + f" | {_fmt(r['preprocess_ms'] + fastest)} |"
        )
    if payload.get("notes"):
        lines += ["", *[f"- {n}" for n in payload["notes"]]]
    return "\n".join(lines) + "\n"


def _load(payload: dict) -> str:
    start, end = payload.get("load_average_at_start"), payload.get("load_average_at_end")
    if not start:
        return "not recorded"
    return f"{start[0]:.2f} at the start" + (f", {end[0]:.2f} at the end" if end else "")


def default_out(device: str, quick: bool) -> Path:
    return RESULTS / (f"latency-{device}" + ("-quick" if quick else "") + ".json")


def main(argv: list[str] | None = None) -> dict:
    parser = device_parser(__doc__)
    parser.epilog = time_note("latency")
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=None,
                        help="columns, the first is the reference (default: fp32 bf16 onnx on cpu, fp32 bf16 on cuda)")
    parser.add_argument("--compile", action="store_true", help="add a torch.compile column (compile time in first_call_ms)")
    parser.add_argument("--models", nargs="+", default=None, help=f"rows to measure (default: {' '.join(ALL_MODELS)})")
    parser.add_argument("--frames", type=int, default=16, help="frames per clip (paper: 16)")
    parser.add_argument("--repeats", type=int, default=None, help="timed forward runs (default 20 on cuda, 5 on cpu)")
    parser.add_argument("--warmup", type=int, default=None, help="untimed forward runs (default 5 on cuda, 2 on cpu)")
    parser.add_argument("--recording", type=Path, default=DEFAULT_RECORDING, help="event file the clip is cut from")
    parser.add_argument("--quick", action="store_true", help=f"a smoke run: {' '.join(QUICK_MODELS)}, 8 frames, 3 repeats, "
                        f"backends {' '.join(QUICK_BACKENDS)}")
    args = parser.parse_args(argv)
    cuda = start_device(parser, args)
    quick_set = args.quick and not args.models  # the quick models, on the quick backends
    if args.quick:
        args.models = args.models or list(QUICK_MODELS)
        args.frames = 8 if args.frames == 16 else args.frames
        args.repeats = args.repeats or 3
        args.warmup = 1 if args.warmup is None else args.warmup
    models = [parse_model(m) for m in (args.models or ALL_MODELS)]
    repeats = args.repeats or (20 if cuda else 5)
    warmup = (5 if cuda else 2) if args.warmup is None else args.warmup
    if args.precision != "fp32" and args.backends is None:
        parser.error("every backend is a column here: use --backends bf16 ... (the first is the reference)")
    backends = list(args.backends or (["fp32", "bf16"] if cuda else list(QUICK_BACKENDS) if quick_set
                                      else ["fp32", "bf16", "onnx", "openvino-bf16"]))
    if args.compile and "compile" not in backends:
        backends.append("compile")
    out = args.out or default_out(args.device, args.quick)
    if args.out is None and args.out_dir is not None:
        out = args.out_dir / out.name
    device = torch.device(args.device)
    if cuda:
        torch.backends.cudnn.benchmark = True  # autotuned in the warm-up

    stream, recording = load_recording(args.recording, repeats=3 if args.quick else 10)
    machine = machine_info()
    if cuda:
        machine.update(cuda=torch.version.cuda, cudnn=torch.backends.cudnn.version())
    machine["float32_matmul_precision"] = torch.get_float32_matmul_precision()
    payload = {
        "what": "inference latency: preprocessing + forward of one clip at batch size 1",
        "machine": machine,
        "date": time.strftime("%Y-%m-%d"),
        "settings": {
            "device": args.device,
            "backends": backends,
            "n_frames": args.frames,
            "batch_size": 1,
            "repeats": repeats,
            "warmup": warmup,
            "num_classes": NUM_CLASSES,
            "quick": bool(args.quick),
        },
        "load_average_at_start": list(os.getloadavg()),
        "recording": recording,
        "preprocess": {},
        "results": {},
        "notes": [
            "Random weights (latency does not depend on them). VTN rows: no projection head (training only).",
            "FLOPs from torch.utils.flop_counter.FlopCounterMode: matmuls, convolutions, attention; "
            "elementwise ops, norms and pooling are not counted.",
            "S3D's fixed 2x7x7 average pool is a global one (identical at 16x224x224).",
        ],
    }
    print(
        f"latency on {machine.get('gpu') or machine['cpu']} ({args.device}, {', '.join(backends)}); clip of "
        f"{args.frames} frames from {recording['source']}"
    )
    preps: dict[int, tuple[Preprocess, dict]] = {}
    for spec in models:
        if spec.img_size not in preps:
            prep = Preprocess(stream, args.frames, spec.img_size, device)
            stats = measure_preprocess(prep, repeats=max(10, 2 * repeats))
            preps[spec.img_size] = (prep, stats)
            payload["preprocess"][str(spec.img_size)] = stats
        prep, pstats = preps[spec.img_size]
        clip = prep()
        try:
            row = measure_model(spec, clip, device=device, backends=backends, warmup=warmup, repeats=repeats)
            row.update({k: pstats[k] for k in ("preprocess_ms", "preprocess_ms_min", "preprocess_ms_max", "bin_ms")})
            row["total_ms"] = row["preprocess_ms"] + row["forward_ms"]
            print(
                f"  {spec.name:34s} {row['params_M']:7.1f} M {row['gflops']:9.1f} GFLOPs  preprocess {row['preprocess_ms']:7.2f} ms"
                "  " + "  ".join(f"{b} {v['forward_ms']:.1f} ms" if "forward_ms" in v else f"{b} fails"
                                 for b, v in row["backends"].items())
            )
        except Exception as e:  # noqa: BLE001 - one failing model (e.g. out of memory) must not lose the others
            row = {"family": spec.family, "arch": spec.arch, "img_size": spec.img_size, "error": f"{type(e).__name__}: {e}"}
            print(f"  {spec.name:34s} FAILED: {row['error'][:200]}", file=sys.stderr)
        payload["results"][spec.name] = row
        payload["load_average_at_end"] = list(os.getloadavg())
        gc.collect()
        if cuda:
            torch.cuda.empty_cache()
        write_json(out, payload)
        out.with_suffix(".md").write_text(markdown(payload))
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return payload


if __name__ == "__main__":
    main()
