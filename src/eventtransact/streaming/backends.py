"""Where a recogniser's model runs: PyTorch in float32, PyTorch under bfloat16 autocast, ONNX Runtime or OpenVINO.

A backend offers the three computations the streaming recogniser needs, all on float32 tensors in and out:

* ``embed(frames (m, C, H, W)) -> (m, D)``: the spatial encoder on the new frames of a hop (one batch);
* ``classify(embeddings (1, n, D)) -> logits (1, K)``: the temporal transformer and the head;
* ``clip(clip (1, n, C, H, W)) -> logits (1, K)``: the whole model (the recogniser without its cache).

``torch`` is the model as trained. ``bf16`` runs the same modules under ``torch.autocast(dtype=bfloat16)``
(on CPUs with bf16 matrix units a ViT runs 2-7x faster; outputs differ by bf16 rounding). ``bf16-weights``
runs a bfloat16 copy of the model (weights, activations, LayerNorm and softmax in bfloat16): no weight is
cast at each call, which is what autocast spends most of its time on with a small encoder and a few frames;
its outputs differ from float32 a little more than autocast's. ``onnx`` exports
the two parts once (the whole clip alone where the encoder's frames are not independent) (float32, torch's TorchScript-based exporter, into a temporary folder) and runs them
with ONNX Runtime (needs ``onnxruntime``, the ``export`` extra); outputs equal PyTorch's to float32
rounding. ``openvino`` and ``openvino-bf16`` compile the same exported parts with OpenVINO (the ``openvino``
extra) in float32 or, on CPUs with bf16 matrix units, in bfloat16. ``benchmarks/streaming.py`` measures all of them side by side.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from eventtransact.models.logits import ClipLogits, written_out_attention

__all__ = ["BACKENDS", "Backend", "OnnxBackend", "OpenVinoBackend", "TorchBackend", "make_backend", "native_bf16", "resolve_backend"]

BACKENDS = ("torch", "bf16", "bf16-weights", "onnx", "openvino", "openvino-bf16")
#: ``auto`` (``eventtransact stream``'s default): where the device computes in bfloat16 natively, ``openvino-bf16`` on a
#: CPU with OpenVINO installed (the fastest backend within bf16 rounding of float32 in ``benchmarks/streaming.py``)
#: and ``bf16-weights`` otherwise; ``torch`` elsewhere.
AUTO = "auto"
_ORT_HINT = "the onnx backend needs ONNX Runtime: pip install onnxruntime (or the package's 'export' extra)"
_OV_HINT = "the openvino backends need OpenVINO: pip install openvino (or the package's 'openvino' extra)"


class Backend:
    """The interface (see the module docstring); :class:`TorchBackend` and :class:`OnnxBackend` implement it."""

    name: str = ""

    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def classify(self, embeddings: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def clip(self, clip: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError


class TorchBackend(Backend):
    """The VTN's own modules; ``bf16`` wraps each call in bfloat16 autocast, ``weights="bf16"`` runs a
    bfloat16 copy of the model instead (the trained model is left as it is). Outputs are float32.

    ``compile``: the three computations compiled by ``torch.compile`` (TorchInductor) with its *freezing*
    (weights folded in as constants, oneDNN-prepacked on CPUs): each new input shape compiles once (seconds;
    :meth:`StreamingRecognizer.warm_up` does the hop's), later calls reuse it. The weights must not change
    afterwards (inference only).
    """

    def __init__(self, model: nn.Module, device: torch.device, *, bf16: bool = False, weights: str = "fp32",
                 compile: bool = False) -> None:
        if weights not in ("fp32", "bf16"):
            raise ValueError(f"weights must be 'fp32' or 'bf16', got {weights!r}")
        self.device = torch.device(device)
        self.bf16 = bool(bf16) and weights == "fp32"
        self.dtype = torch.bfloat16 if weights == "bf16" else torch.float32
        self.model = (copy.deepcopy(model).to(self.dtype) if weights == "bf16" else model).eval()
        self.compiled = bool(compile)
        parts = (_Embed(self.model), _Classify(self.model), ClipLogits(self.model))
        if self.compiled:
            parts = tuple(torch.compile(p, dynamic=False) for p in parts)
        self._embed, self._classify, self._clip = parts
        self.name = ("bf16-weights" if weights == "bf16" else "bf16" if bf16 else "torch") + ("+compile" if compile else "")

    def _run(self, part: nn.Module, x: torch.Tensor) -> torch.Tensor:
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16), _freezing(self.compiled):
            return part(x.to(self.device, self.dtype)).float()

    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        return self._run(self._embed, frames)

    def classify(self, embeddings: torch.Tensor) -> torch.Tensor:
        return self._run(self._classify, embeddings)

    def clip(self, clip: torch.Tensor) -> torch.Tensor:
        return self._run(self._clip, clip)


def _freezing(on: bool):
    """TorchInductor's freezing for the compilations started inside (a no-op context when ``on`` is False)."""
    if not on:
        return contextlib.nullcontext()
    import torch._inductor.config as inductor_config

    return inductor_config.patch(freezing=True)


class _Embed(nn.Module):
    def __init__(self, vtn: nn.Module) -> None:
        super().__init__()
        self.vtn = vtn

    def forward(self, frames: torch.Tensor) -> torch.Tensor:  # (m, C, H, W) -> (m, D)
        return self.vtn.spatial.forward_frames(frames)


class _Classify(nn.Module):
    def __init__(self, vtn: nn.Module) -> None:
        super().__init__()
        self.vtn = vtn

    def forward(self, embeddings: torch.Tensor) -> torch.Tensor:  # (1, n, D) -> (1, K)
        return self.vtn.forward_head(self.vtn.forward_temporal(embeddings))


def why_no_embedding_cache(model: nn.Module) -> str | None:
    """Why ``model``'s frame embeddings cannot be computed once and reused by later clips (completing
    ``"<ModelClass> ..."``), or None where they can: a VTN whose encoder embeds each frame alone."""
    spatial = getattr(model, "spatial", None)
    if spatial is None:
        return "has no per-frame embeddings to cache"
    if not spatial.frames_independent:
        return ("mixes neighbouring frames in its spatial encoder (temporal shift), so a frame's embedding changes "
                "with its clip")
    return None


def _export_parts(model: nn.Module, folder: Path, *, n_frames: int, in_chans: int, img_size: int,
                  opset: int = 17) -> dict[str, Path]:
    """The model as ONNX files in ``folder``: ``clip`` (the whole model) and, for a VTN whose encoder embeds each
    frame alone, ``embed`` (the spatial encoder, dynamic batch) and ``classify`` (the temporal part and head); float32, input ``x``, output ``y``.
    timm's attention is exported written out (:func:`~eventtransact.models.logits.written_out_attention`)."""
    model = model.eval()
    parts = {"clip": (ClipLogits(model), torch.zeros(1, n_frames, in_chans, img_size, img_size), None)}
    if why_no_embedding_cache(model) is None:  # a VTN: its parts, for the embedding cache
        frames = torch.zeros(2, in_chans, img_size, img_size)
        with torch.no_grad():
            dim = int(model.spatial.forward_frames(frames[:1]).shape[-1])
        parts["embed"] = (_Embed(model), frames, {"x": {0: "m"}, "y": {0: "m"}})
        parts["classify"] = (_Classify(model), torch.zeros(1, n_frames, dim), None)
    paths = {}
    for name, (module, example, axes) in parts.items():
        paths[name] = folder / f"{name}.onnx"
        with torch.no_grad(), warnings.catch_warnings(), written_out_attention(model):
            warnings.simplefilter("ignore")  # tracer warnings about shape checks turned into constants
            torch.onnx.export(module.eval(), (example,), str(paths[name]), dynamo=False, input_names=["x"],
                              output_names=["y"], dynamic_axes=axes, opset_version=opset)
    return paths


class _ExportedBackend(Backend):
    """The three computations as exported ONNX parts run by some runtime (:meth:`_run` per part)."""

    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        self._check_part("embed")
        return self._run("embed", frames)

    def classify(self, embeddings: torch.Tensor) -> torch.Tensor:
        self._check_part("classify")
        return self._run("classify", embeddings)

    def _check_part(self, name: str) -> None:
        if name not in self._paths:
            raise ValueError(f"this model was exported as a whole clip only (it has no per-frame embeddings: a 3D "
                             f"CNN, or an encoder that mixes neighbouring frames), so it has no {name!r} part: "
                             "call clip() (a recogniser with cache_embeddings=False)")

    def clip(self, clip: torch.Tensor) -> torch.Tensor:
        return self._run("clip", clip)

    def _run(self, name: str, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError


class OnnxBackend(_ExportedBackend):
    """The spatial encoder and the temporal part exported to ONNX once and run with ONNX Runtime.

    ``n_frames``, ``in_chans`` and ``img_size`` fix the exported shapes (the encoder's batch stays
    dynamic); ``threads``: ONNX Runtime's intra-op threads (default: ``torch.get_num_threads()``).
    """

    name = "onnx"

    def __init__(self, model: nn.Module, *, n_frames: int, in_chans: int, img_size: int,
                 threads: int | None = None, opset: int = 17) -> None:
        try:
            import onnxruntime as ort
        except ImportError as err:
            raise ImportError(_ORT_HINT) from err
        self._dir = tempfile.TemporaryDirectory(prefix="eventtransact-onnx-")
        self._paths = paths = _export_parts(model, Path(self._dir.name), n_frames=n_frames, in_chans=in_chans,
                                            img_size=img_size, opset=opset)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads or torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self._sessions = {name: ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
                          for name, path in paths.items()}

    def _run(self, name: str, x: torch.Tensor) -> torch.Tensor:
        out = self._sessions[name].run(None, {"x": x.detach().to("cpu", torch.float32).contiguous().numpy()})[0]
        return torch.from_numpy(out)


def openvino_core(precision: str = "f32"):
    """An OpenVINO ``Core`` that can run ``precision`` (``f32``, or ``bf16`` on a CPU with bf16 units: AMX or
    AVX-512 BF16, refused elsewhere, where OpenVINO would silently compute in float32)."""
    if precision not in ("f32", "bf16"):
        raise ValueError(f"precision must be 'f32' or 'bf16', got {precision!r}")
    try:
        import openvino as ov
    except ImportError as err:
        raise ImportError(_OV_HINT) from err
    core = ov.Core()
    if precision == "bf16" and "BF16" not in core.get_property("CPU", "OPTIMIZATION_CAPABILITIES"):
        raise ValueError("the openvino-bf16 backend needs a CPU with bfloat16 units (AMX or AVX-512 BF16); "
                         "use openvino (float32) here")
    return core


def _check_streams(streams: int, threads: int) -> None:
    if isinstance(streams, bool) or not isinstance(streams, int) or not 1 <= streams <= threads:
        raise ValueError(f"streams must be an integer from 1 to the {threads} inference threads, got {streams!r}")


def openvino_compile(core, path: Path, precision: str, threads: int | None = None, shape: list[int] | None = None,
                     streams: int = 1):
    """The ONNX file ``path`` compiled by ``core`` for the CPU at ``precision`` on ``threads`` threads (default
    ``torch.get_num_threads()``); ``shape``: its input fixed to that shape (static) instead of the file's.
    ``streams = 1``: tuned for latency, one request using every thread; ``streams > 1``: that many requests run
    at once, the threads shared among them (frames in parallel rather than each operation over the threads)."""
    threads = int(threads or torch.get_num_threads())
    _check_streams(streams, threads)
    model = core.read_model(str(path))
    if shape is not None:
        model.reshape(shape)
    config = {"INFERENCE_PRECISION_HINT": precision, "INFERENCE_NUM_THREADS": threads}
    config.update({"PERFORMANCE_HINT": "LATENCY"} if streams == 1 else
                  {"PERFORMANCE_HINT": "THROUGHPUT", "NUM_STREAMS": streams})
    return core.compile_model(model, "CPU", config)


def openvino_request(core, path: Path, precision: str, threads: int | None = None, shape: list[int] | None = None):
    """An inference request of :func:`openvino_compile` (one stream: tuned for latency)."""
    return openvino_compile(core, path, precision, threads, shape).create_infer_request()


class OpenVinoBackend(_ExportedBackend):
    """The same exported parts compiled by OpenVINO for the CPU (needs ``openvino``, the ``openvino`` extra).

    ``precision``: ``f32`` (outputs equal PyTorch's to float32 rounding) or ``bf16`` (OpenVINO's bfloat16
    inference on CPUs with bf16 matrix units: AMX or AVX-512 BF16; outputs differ by bf16 rounding; refused
    elsewhere, where OpenVINO would silently compute in float32). Tuned for latency (one request at a time);
    ``threads``: its inference threads (default: ``torch.get_num_threads()``). ``streams``: the encoder's frames are
    cut into this many parts embedded at once, each on its share of the threads (default 1: one request over all
    the threads; a frame's embedding does not depend on it; on the 2-core CPU of ``benchmarks/streaming.py`` 2
    streams embedded a hop's 4 frames faster alone, but were not faster in the stream). ``static``: the encoder is
    compiled for each part size it meets (:meth:`StreamingRecognizer.warm_up` does a clip's and a hop's; the
    recogniser then cuts other frame counts into hop-sized chunks, as for a compiled torch backend) instead of once
    for any size.
    """

    def __init__(self, model: nn.Module, *, n_frames: int, in_chans: int, img_size: int, precision: str = "f32",
                 threads: int | None = None, static: bool = True, streams: int = 1, opset: int = 17) -> None:
        self._core = openvino_core(precision)
        self._precision, self._threads = precision, int(threads or torch.get_num_threads())
        self.streams = streams
        _check_streams(self.streams, self._threads)
        self.name = "openvino" + ("-bf16" if precision == "bf16" else "")
        self.compiled = bool(static)  # the recogniser keeps the encoder to the shapes warm_up compiled
        self._dir = tempfile.TemporaryDirectory(prefix="eventtransact-openvino-")
        self._paths = _export_parts(model, Path(self._dir.name), n_frames=n_frames, in_chans=in_chans,
                                    img_size=img_size, opset=opset)
        self._requests = {name: openvino_request(self._core, path, precision, self._threads)
                          for name, path in self._paths.items() if name != "embed"}
        self._embed_compiled: dict[int | None, object] = {}  # by part size (None: any size)
        self._embed_requests: dict[tuple[int | None, int], object] = {}  # by (part size, part index)
        if not static and "embed" in self._paths:  # a VTN: its encoder compiled once for any frame count
            self._embed_compiled[None] = self._compile_embed(None)

    def _compile_embed(self, shape: list[int] | None):
        return openvino_compile(self._core, self._paths["embed"], self._precision, self._threads, shape, self.streams)

    def _embed_request(self, x: np.ndarray, part: int):
        size = int(x.shape[0]) if self.compiled else None
        if size not in self._embed_compiled:  # a new part size: compiled once (warm_up does the stream's two)
            self._embed_compiled[size] = self._compile_embed(list(x.shape))
        if (size, part) not in self._embed_requests:
            self._embed_requests[size, part] = self._embed_compiled[size].create_infer_request()
        return self._embed_requests[size, part]

    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        self._check_part("embed")
        x = frames.detach().to("cpu", torch.float32).contiguous().numpy()
        parts = np.array_split(x, min(self.streams, max(1, x.shape[0])))
        requests = [self._embed_request(p, i) for i, p in enumerate(parts)]
        if len(requests) == 1:  # one request: run it in this thread
            requests[0].infer({0: x})
            return torch.from_numpy(requests[0].get_output_tensor(0).data.copy())
        for request, p in zip(requests, parts, strict=True):
            request.start_async({0: np.ascontiguousarray(p)})
        for request in requests:
            request.wait()
        return torch.from_numpy(np.concatenate([r.get_output_tensor(0).data for r in requests]))

    def _run(self, name: str, x: torch.Tensor) -> torch.Tensor:
        request = self._requests[name]
        request.infer({0: x.detach().to("cpu", torch.float32).contiguous().numpy()})
        return torch.from_numpy(request.get_output_tensor(0).data.copy())


def native_bf16(device: torch.device | str) -> bool:
    """Whether ``device`` has bfloat16 arithmetic units: a CPU with AVX-512 BF16 or AMX, a CUDA GPU of compute
    capability 8 or later (Ampere+). Elsewhere bfloat16 is emulated and slower than float32."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.get_device_capability(device)[0] >= 8
    if device.type != "cpu":
        return False
    try:
        return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    except AttributeError:  # an older torch without the queries
        return False


def resolve_backend(name: str, device: torch.device | str) -> str:
    """``name`` with ``auto`` replaced by the backend it stands for on ``device`` (see :data:`AUTO`)."""
    if name != AUTO:
        return name
    if not native_bf16(device):
        return "torch"
    if torch.device(device).type == "cpu" and importlib.util.find_spec("openvino") is not None:
        return "openvino-bf16"
    return "bf16-weights"


def make_backend(name: str, model: nn.Module, device: torch.device, *, n_frames: int, in_chans: int,
                 img_size: int, threads: int | None = None, compile: bool = False,
                 streams: int | None = None) -> Backend:
    """The backend called ``name`` (one of :data:`BACKENDS`, or ``auto``: see :data:`AUTO`) for ``model`` on
    ``device``; ``compile``: the torch backends compiled with ``torch.compile`` (see :class:`TorchBackend`);
    ``streams``: the OpenVINO encoder's parallel parts (see :class:`OpenVinoBackend`; other backends refuse it)."""
    name = resolve_backend(name, device)
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS} or {AUTO!r}, got {name!r}")
    if streams is not None and name not in ("openvino", "openvino-bf16"):
        raise ValueError(f"streams applies to the OpenVINO backends (openvino, openvino-bf16), not to {name}")
    if name in ("onnx", "openvino", "openvino-bf16"):
        if compile:
            raise ValueError(f"compile applies to the torch backends (torch, bf16, bf16-weights), not to {name}")
        if torch.device(device).type != "cpu":
            raise ValueError(f"the {name} backend runs on the CPU here; got device {device} (use torch or bf16)")
        if name == "onnx":
            return OnnxBackend(model, n_frames=n_frames, in_chans=in_chans, img_size=img_size, threads=threads)
        return OpenVinoBackend(model, n_frames=n_frames, in_chans=in_chans, img_size=img_size, threads=threads,
                               precision="bf16" if name == "openvino-bf16" else "f32", streams=streams or 1)
    if name == "bf16-weights":
        return TorchBackend(model, device, weights="bf16", compile=compile)
    return TorchBackend(model, device, bf16=name == "bf16", compile=compile)
