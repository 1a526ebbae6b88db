"""Export a trained VTN for deployment (ONNX or TorchScript) and run an exported model on recordings.

The exported graph takes a clip ``(B, n, C, H, W)`` float32 (input ``clip``, any batch size ``B``) and
returns logits ``(B, num_classes)`` (output ``logits``). Beside the model file, ``FILE.json`` records what
feeding it needs: the class names, the :class:`~eventtransact.data.transforms.FrameSpec` and the sensor
size. :class:`ExportedModel` reads both and makes clips from a recording exactly as ``eventtransact test``
does (5 uniformly spaced clips, probabilities averaged).

ONNX export uses torch's TorchScript-based exporter (``torch.onnx.export(..., dynamo=False)``), which
needs no extra package; running and verifying the ONNX file needs ``onnxruntime`` (the ``export`` extra), or
OpenVINO for ``ExportedModel(path, runtime="openvino" | "openvino-bf16")`` (the ``openvino`` extra).
TorchScript export traces the model (``torch.jit.trace``).
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from eventtransact.data.transforms import FrameSpec
    from eventtransact.training.checkpoint import TrainedModel

__all__ = ["EXPORT_FORMATS", "ONNX_RUNTIMES", "ExportReport", "ExportVerificationError", "ExportedModel", "export_model", "format_of",
           "metadata_path"]

EXPORT_FORMATS = ("onnx", "torchscript")
#: What runs an exported ONNX file: ONNX Runtime, or OpenVINO on the CPU in float32 or bfloat16 (on CPUs with bf16
#: matrix units; logits differ from float32 by bf16 rounding).
ONNX_RUNTIMES = ("onnxruntime", "openvino", "openvino-bf16")
_SUFFIX_FORMAT = {".onnx": "onnx", ".pt": "torchscript", ".ts": "torchscript", ".torchscript": "torchscript"}
_ORT_HINT = "ONNX Runtime is not installed: pip install onnxruntime (or the package's 'export' extra)"


def format_of(path: str | os.PathLike) -> str | None:
    """The export format a file name's suffix names (``.onnx``; ``.pt``, ``.ts``, ``.torchscript``), else None."""
    return _SUFFIX_FORMAT.get(Path(path).suffix.lower())


def metadata_path(path: str | os.PathLike) -> Path:
    """Where the metadata of the exported model at ``path`` lives: ``path`` + ``.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


class ExportVerificationError(RuntimeError):
    """The exported model did not reproduce the PyTorch model's logits, or could not be run; its files were removed."""


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_model` wrote and how the exported model compares with the PyTorch one.

    ``max_abs_diff``: the largest logit difference over the checked batch sizes (None when not verified);
    ``torch_ms`` / ``exported_ms``: median time of one clip at batch size 1.
    """

    path: str
    format: str
    metadata: str
    input_shape: tuple[int, ...]
    max_abs_diff: float | None = None
    batch_sizes: tuple[int, ...] = ()
    torch_ms: float | None = None
    exported_ms: float | None = None
    runtime: str | None = None  # what ran the exported model (see ONNX_RUNTIMES); None: the format's own

    @property
    def speedup(self) -> float | None:
        """PyTorch's time over the exported model's, both measured at batch size 1 in the same process."""
        if not self.torch_ms or not self.exported_ms:
            return None
        return self.torch_ms / self.exported_ms

    def __str__(self) -> str:
        text = f"exported {self.format} model to {self.path} (metadata {self.metadata}), input {self.input_shape}"
        if self.max_abs_diff is not None:
            text += (
                f"\nverified on random clips, batch sizes {list(self.batch_sizes)}: max |logits difference| "
                f"{self.max_abs_diff:.3g}\none clip: PyTorch {self.torch_ms:.1f} ms, {_runtime_name(self.format, self.runtime)} "
                f"{self.exported_ms:.1f} ms (median): "
                + (f"{self.speedup:.2f}x faster" if self.speedup >= 1 else f"{1 / self.speedup:.2f}x slower")
            )
        return text


def _check_runtime(runtime: str, fmt: str, where: str = "") -> None:
    """Refuse a ``runtime`` that is not one of :data:`ONNX_RUNTIMES`, or one other than the default for a format
    other than ONNX (``where``: the file, as the message's prefix)."""
    if runtime not in ONNX_RUNTIMES:
        raise ValueError(f"runtime must be one of {ONNX_RUNTIMES}, got {runtime!r}")
    if fmt != "onnx" and runtime != "onnxruntime":
        raise ValueError(f"{where}runtime {runtime!r} runs ONNX files; this is a {fmt} file")


def _runtime_name(fmt: str, runtime: str | None = None) -> str:
    if fmt != "onnx":
        return "TorchScript"
    return {"openvino": "OpenVINO", "openvino-bf16": "OpenVINO bf16"}.get(runtime or "", "ONNX Runtime")


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def _channel_order(spec) -> list[str]:
    """What each input channel holds (:attr:`~eventtransact.data.transforms.FrameSpec.time_bins` parts in order)."""
    if spec.time_bins == 1:
        return ["OFF (p=0)", "ON (p=1)"] + (["zeros"] if spec.in_chans == 3 else [])
    return [f"{pol} of part {j + 1}/{spec.time_bins} of the window" for j in range(spec.time_bins)
            for pol in ("OFF (p=0)", "ON (p=1)")]


def _metadata(trained: TrainedModel, fmt: str, shape: tuple[int, ...]) -> dict[str, Any]:
    """Everything a deployment without torch needs to rebuild the input (see :mod:`eventtransact.deploy.numpy_input`)."""
    spec = trained.frames
    width, height = trained.sensor_size
    return {
        "format": fmt,
        "classes": list(trained.classes),
        "frames": asdict(spec),
        "sensor_size": [width, height],
        "input": {"name": "clip", "shape": ["batch", *shape[1:]], "dtype": "float32",
                  "layout": "(batch, n_frames, channels, height, width)", "channels": spec.channels,
                  "channel_order": _channel_order(spec)},
        "output": {"name": "logits", "shape": ["batch", len(trained.classes)],
                   "probabilities": "softmax over classes, averaged over the test clips"},
        "binning": {"n_frames": spec.n_frames, "spacing_us": spec.spacing_us, "rho_us": spec.rho_us,
                    "time_bins": spec.time_bins, "max_events": spec.max_events,
                    "max_events_rule": "null: every event; else a window of n > max_events events counts those at "
                                       "indices floor(i * n / max_events), i = 0 .. max_events - 1, in time order "
                                       "(before the time_bins split)",
                    "window": "[center - rho_us/2, center + rho_us/2), half-open, microseconds",
                    "counts": "events per pixel and polarity, float32", "test_clips": 5,
                    "clip_centers": "n_frames centres spacing_us apart; test_clips clips uniformly spaced from "
                                    "first event + rho_us/2 to last event + 1 - rho_us/2 - (n_frames-1)*spacing_us"},
        "normalization": {"method": spec.normalize, "clip_max": spec.clip_max},
        "denoise_us": trained.denoise_us,
        "resize": {"method": "bilinear", "antialias": True, "align_corners": False,
                   "from": [height, width], "size": spec.img_size},
        "checkpoint": trained.path,
    }


def export_model(
    trained: TrainedModel,
    fmt: str,
    path: str | os.PathLike,
    *,
    verify: bool = True,
    atol: float = 1e-3,
    opset: int = 17,
    seed: int = 0,
    repeats: int = 3,
    runtime: str = "onnxruntime",
) -> ExportReport:
    """Export ``trained.model`` as ``fmt`` (``onnx`` or ``torchscript``) to ``path`` (and ``path.json``).

    With ``verify``, the exported model is run on random clips of batch sizes 1 and 3 (the export traced
    batch size 2) and its logits compared with the PyTorch model's; a difference above ``atol``, or a model
    that cannot be run, raises :class:`ExportVerificationError` after removing the model file and its
    metadata. Both are timed on one clip (median of ``repeats``). ``runtime``: what runs an ONNX export for the
    check (:data:`ONNX_RUNTIMES`; under ``openvino-bf16`` the logits differ by bf16 rounding, so ``atol`` must
    allow it; ``eventtransact export`` then defaults to 0.05).
    """
    import torch

    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format must be one of {EXPORT_FORMATS}, got {fmt!r}")
    _check_runtime(runtime, fmt)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec = trained.frames
    model = trained.model.eval()
    from eventtransact.models.logits import ClipLogits, written_out_attention

    wrapper = ClipLogits(model).eval()
    shape = (2, spec.n_frames, spec.channels, spec.img_size, spec.img_size)
    gen = torch.Generator().manual_seed(seed)
    example = torch.rand(shape, generator=gen)
    with torch.no_grad(), warnings.catch_warnings(), written_out_attention(model):
        warnings.simplefilter("ignore")  # tracer warnings about shape checks turned into constants
        if fmt == "torchscript":
            traced = torch.jit.trace(wrapper, (example,), check_trace=False)
            torch.jit.save(traced, str(path))
        else:
            torch.onnx.export(
                wrapper, (example,), str(path), dynamo=False, input_names=["clip"], output_names=["logits"],
                dynamic_axes={"clip": {0: "batch"}, "logits": {0: "batch"}}, opset_version=opset,
            )
    meta = metadata_path(path)
    meta.write_text(json.dumps(_metadata(trained, fmt, shape), indent=2) + "\n")
    report = ExportReport(str(path), fmt, str(meta), shape)
    if not verify:
        return report
    try:
        report = _verify(model, path, fmt, meta, shape, gen, atol, repeats, runtime)
    except Exception as err:  # an unverified model must not be left as if it were good
        removed = _remove_exported(path)
        raise ExportVerificationError(
            f"{err}\nverification failed: removed {removed} (--no-verify keeps an unverified export)"
        ) from err
    except BaseException:  # interrupted: the model is unverified too
        _remove_exported(path)
        raise
    return report


def _verify(model, path: Path, fmt: str, meta: Path, shape: tuple[int, ...], gen, atol: float,
            repeats: int, runtime: str = "onnxruntime") -> ExportReport:
    """Run the exported file at ``path`` against ``model`` on random clips; raise ``RuntimeError`` above ``atol``."""
    import torch

    exported = ExportedModel(path, runtime=runtime)
    diffs = []
    batch_sizes = (1, 3)
    with torch.no_grad():
        for b in batch_sizes:
            x = torch.rand((b, *shape[1:]), generator=gen)
            ref = model(x).logits.numpy()
            diffs.append(float(np.abs(exported(x.numpy()) - ref).max()))
        one = torch.rand((1, *shape[1:]), generator=gen)
        torch_ms = _median_ms(lambda: model(one), repeats)
    one_np = one.numpy()
    exported_ms = _median_ms(lambda: exported(one_np), repeats)
    diff = max(diffs)
    if not diff <= atol:
        raise RuntimeError(
            f"{path}: the exported {fmt} model's logits ({_runtime_name(fmt, runtime)}) differ from the PyTorch "
            f"model's by up to {diff:.3g} (tolerance atol={atol:g})"
        )
    return ExportReport(str(path), fmt, str(meta), shape, diff, batch_sizes, torch_ms, exported_ms,
                        runtime if fmt == "onnx" else None)


def _remove_exported(path: Path) -> str:
    """Delete an exported model and its metadata; say which files went."""
    gone = []
    for p in (path, metadata_path(path)):
        if p.exists():
            p.unlink()
            gone.append(str(p))
    return " and ".join(gone) or "nothing (no file was written)"


class ExportedModel:
    """An exported VTN with its metadata: ``model(clip)`` gives logits, :meth:`predict_file` a label.

    ``.onnx`` files run with ``runtime``: ONNX Runtime (default), ``openvino`` or ``openvino-bf16`` (OpenVINO
    on the CPU, float32 or bfloat16; see :data:`ONNX_RUNTIMES`); TorchScript files with ``torch.jit.load``. The
    metadata comes from ``path.json`` (see :func:`export_model`).
    """

    def __init__(self, path: str | os.PathLike, *, threads: int | None = None, runtime: str = "onnxruntime") -> None:
        from eventtransact.data.transforms import FrameSpec


        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"exported model not found: {self.path}")
        meta = metadata_path(self.path)
        if not meta.is_file():
            raise FileNotFoundError(f"metadata of the exported model not found: {meta} (written by export_model)")
        self.meta = json.loads(meta.read_text())
        self.format: str = self.meta["format"]
        self.classes: tuple[str, ...] = tuple(self.meta["classes"])
        self.frames: FrameSpec = FrameSpec(**self.meta["frames"])
        self.sensor_size: tuple[int, int] = (int(self.meta["sensor_size"][0]), int(self.meta["sensor_size"][1]))
        self.denoise_us: float | None = self.meta.get("denoise_us")  # absent in files written before the option
        if self.denoise_us is not None:
            from eventtransact.events.filters import check_filter_us

            check_filter_us(self.denoise_us, f"{meta}: denoise_us")
        _check_runtime(runtime, self.format, f"{self.path}: ")
        self.runtime = runtime if self.format == "onnx" else "torch"
        self._request = None
        if self.format == "onnx" and runtime != "onnxruntime":
            from eventtransact.streaming.backends import openvino_compile, openvino_core

            precision = "bf16" if runtime == "openvino-bf16" else "f32"
            self._request = openvino_compile(openvino_core(precision), self.path, precision, threads).create_infer_request()
        elif self.format == "onnx":
            try:
                import onnxruntime as ort
            except ImportError as e:
                raise ImportError(_ORT_HINT) from e
            options = ort.SessionOptions()
            if threads is None:
                import torch

                threads = torch.get_num_threads()
            options.intra_op_num_threads = int(threads)
            self._session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        elif self.format == "torchscript":
            import torch

            if threads is not None:
                torch.set_num_threads(int(threads))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # torch.jit is deprecated in favour of torch.export
                self._module = torch.jit.load(str(self.path), map_location="cpu").eval()
        else:
            raise ValueError(f"{meta}: unknown format {self.format!r}; expected one of {EXPORT_FORMATS}")

    def __call__(self, clip: np.ndarray | torch.Tensor) -> np.ndarray:
        """Logits ``(B, classes)`` of clips ``(B, n, C, H, W)``."""
        x = clip.detach().cpu().numpy() if hasattr(clip, "detach") else np.asarray(clip)
        x = np.ascontiguousarray(x, dtype=np.float32)
        spec = self.frames
        want = (spec.n_frames, spec.channels, spec.img_size, spec.img_size)
        if x.ndim != 5 or x.shape[1:] != want:
            raise ValueError(f"expected clips of shape (B, {', '.join(map(str, want))}), got {x.shape}")
        if self._request is not None:  # OpenVINO
            self._request.infer({0: x})
            return self._request.get_output_tensor(0).data.copy()
        if self.format == "onnx":
            return self._session.run(["logits"], {"clip": x})[0]
        import torch

        with torch.no_grad():
            return self._module(torch.from_numpy(x)).numpy()

    def clips_from_events(self, events: np.ndarray, sensor_size: tuple[int, int], n_clips: int = 5) -> np.ndarray:
        """``n_clips`` uniformly spaced clips ``(n_clips, n, C, H, W)`` of a recording, as at test time."""
        from eventtransact.deploy.inference import recording_clips

        return recording_clips(events, sensor_size, self.frames, n_clips, denoise_us=self.denoise_us).numpy()

    def predict_file(self, path: str | os.PathLike, n_clips: int = 5,
                     allow_other_sensor: bool = False) -> tuple[str, np.ndarray]:
        """The label and class probabilities of the recording at ``path`` (``n_clips`` clips averaged). Another
        sensor size or a recording shorter than a clip is a
        :class:`~eventtransact.deploy.geometry.GeometryWarning`; another aspect ratio a
        :class:`~eventtransact.deploy.geometry.GeometryError` unless ``allow_other_sensor``."""
        from eventtransact.deploy.geometry import warn_geometry
        from eventtransact.deploy.inference import predict_recording
        from eventtransact.events import read_events

        stream = read_events(path)
        warn_geometry(str(path), stream.sensor_size, stream.t_end - stream.t_start, self.sensor_size, self.frames,
                      allow_other_sensor, opt_in="allow_other_sensor=True")
        probs = predict_recording(self, stream.events, stream.sensor_size, self.frames, n_clips,
                                  denoise_us=self.denoise_us)
        return self.classes[int(probs.argmax())], probs
