"""Export: TorchScript and ONNX Runtime give the PyTorch model's logits at any batch size, timed; an
exported model predicts a recording as `eventtransact test` does; the `export` command."""

from __future__ import annotations

import importlib.util
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("OMP_NUM_THREADS", "1")
torch.set_num_threads(1)

from eventtransact.data.clips import uniform_clip_centers  # noqa: E402
from eventtransact.data.synthetic_scenes import simulate_gesture  # noqa: E402
from eventtransact.data.transforms import FrameSpec, make_clip  # noqa: E402
from eventtransact.deploy.export import ExportedModel, ExportVerificationError, export_model, metadata_path  # noqa: E402
from eventtransact.models import VTN  # noqa: E402
from eventtransact.training.checkpoint import TrainedModel  # noqa: E402

SPEC = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32)


def _onnxruntime_or_skip():
    return pytest.importorskip("onnxruntime", reason="onnxruntime is not installed (the 'export' extra)")


@pytest.fixture(scope="module")
def trained() -> TrainedModel:
    torch.manual_seed(0)
    model = VTN("vit_tiny_patch16_224", num_classes=3, img_size=32, num_frames=4, attention_window=2,
                backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None).eval()
    return TrainedModel(model, ("a", "b", "c"), SPEC, (32, 32), "<memory>")


def _timed(fn, repeats: int = 3) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_exported_logits_equal_pytorch(trained, tmp_path, fmt):
    if fmt == "onnx":
        _onnxruntime_or_skip()
    path = tmp_path / ("vtn.onnx" if fmt == "onnx" else "vtn.pt")
    report = export_model(trained, fmt, path, repeats=2)
    assert report.max_abs_diff is not None and report.max_abs_diff < 1e-4
    assert report.torch_ms > 0 and report.exported_ms > 0
    assert report.speedup == pytest.approx(report.torch_ms / report.exported_ms)
    assert ("x faster" in str(report)) or ("x slower" in str(report))
    meta = json.loads(metadata_path(path).read_text())
    assert meta["classes"] == ["a", "b", "c"] and meta["input"]["shape"][0] == "batch"
    exported = ExportedModel(path)
    gen = torch.Generator().manual_seed(1)
    for b in (1, 4):  # dynamic batch size (the export traced 2)
        x = torch.rand((b, 4, 2, 32, 32), generator=gen)
        with torch.no_grad():
            ref = trained.model(x).logits.numpy()
        np.testing.assert_allclose(exported(x.numpy()), ref, atol=1e-4, rtol=1e-4)
    x = torch.rand((1, 4, 2, 32, 32), generator=gen)
    with torch.no_grad():
        torch_ms = _timed(lambda: trained.model(x))
    exported_ms = _timed(lambda: exported(x.numpy()))
    print(f"{fmt}: PyTorch {torch_ms:.1f} ms, exported {exported_ms:.1f} ms per clip")
    with pytest.raises(ValueError, match=r"expected clips of shape \(B, 4, 2, 32, 32\)"):
        exported(np.zeros((1, 3, 2, 32, 32), np.float32))


def test_onnx_export_writes_attention_out_and_keeps_the_models_fused_attention(trained, tmp_path):
    """The exported graph computes attention as MatMul, Softmax, MatMul (no fused SDPA pattern that scales q and
    k each); the model in memory keeps its fused attention after the export."""
    _onnxruntime_or_skip()
    onnx = pytest.importorskip("onnx")
    fused = [m for m in trained.model.modules() if hasattr(m, "fused_attn")]
    assert fused and all(m.fused_attn for m in fused)
    path = tmp_path / "vtn.onnx"
    report = export_model(trained, "onnx", path, repeats=1)
    assert all(m.fused_attn for m in fused)
    assert report.max_abs_diff < 1e-4
    spatial = [node.op_type for node in onnx.load(str(path)).graph.node  # the image encoder's attention blocks
               if "/attn/" in node.name and not node.name.startswith("/temporal/")]
    # timm's SDPA export scales q and k by sqrt(scale) each (Sqrt nodes in every block); written out, q alone is scaled
    assert spatial.count("Softmax") == len(fused) and "Sqrt" not in spatial


def test_an_onnx_export_runs_with_openvino(trained, tmp_path):
    """The same ONNX file under OpenVINO: float32 logits equal PyTorch's at any batch size, bfloat16 ones (where the
    CPU has bf16 units) within bf16 rounding; a recording is predicted as with ONNX Runtime."""
    pytest.importorskip("openvino", reason="OpenVINO is not installed (the 'openvino' extra)")
    from eventtransact.streaming.backends import native_bf16

    path = tmp_path / "vtn.onnx"
    export_model(trained, "onnx", path, verify=False)
    gen = torch.Generator().manual_seed(2)
    runtimes = ["openvino"] + (["openvino-bf16"] if native_bf16("cpu") else [])
    for runtime in runtimes:
        exported = ExportedModel(path, runtime=runtime)
        assert exported.runtime == runtime
        for b in (1, 3):
            x = torch.rand((b, 4, 2, 32, 32), generator=gen)
            with torch.no_grad():
                ref = trained.model(x).logits.numpy()
            out = exported(x.numpy())
            assert out.shape == ref.shape
            np.testing.assert_allclose(out, ref, atol=1e-4 if runtime == "openvino" else 5e-2, rtol=0)
    st = simulate_gesture(1, 4, sensor_size=(32, 32), duration_us=2_000_000)
    np.save(tmp_path / "rec.npy", st.events)
    label, probs = ExportedModel(path, runtime="openvino").predict_file(tmp_path / "rec.npy")
    if importlib.util.find_spec("onnxruntime"):
        label_ort, probs_ort = ExportedModel(path).predict_file(tmp_path / "rec.npy")
        assert label == label_ort
        np.testing.assert_allclose(probs, probs_ort, atol=1e-5)


def test_exported_model_runtime_errors(trained, tmp_path):
    path = tmp_path / "vtn.pt"
    export_model(trained, "torchscript", path, verify=False)
    with pytest.raises(ValueError, match="runtime must be one of"):
        ExportedModel(path, runtime="tensorrt")
    with pytest.raises(ValueError, match="runs ONNX files; this is a torchscript file"):
        ExportedModel(path, runtime="openvino")
    assert ExportedModel(path).runtime == "torch"


def test_written_out_attention_is_restored_after_an_error(trained):
    from eventtransact.models.logits import written_out_attention

    fused = [m for m in trained.model.modules() if hasattr(m, "fused_attn")]
    with pytest.raises(RuntimeError, match="boom"), written_out_attention(trained.model):
        assert not any(m.fused_attn for m in fused)
        raise RuntimeError("boom")
    assert all(m.fused_attn for m in fused)


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_a_vtn_with_frame_norm_exports_with_its_statistics(tmp_path, fmt):
    """``frame_norm: batch`` exports as a fixed per-dimension affine map (its running statistics): the exported
    logits equal PyTorch's in evaluation at any batch size."""
    if fmt == "onnx":
        _onnxruntime_or_skip()
    torch.manual_seed(0)
    model = VTN("vit_tiny_patch16_224", num_classes=3, img_size=32, num_frames=4, attention_window=2,
                backbone_kwargs={"patch_size": 8, "depth": 1}, proj_dim=None, frame_norm="batch").eval()
    norm = model.frame_norm.norm
    norm.running_mean.normal_()
    norm.running_var.uniform_(0.5, 2.0)
    trained = TrainedModel(model, ("a", "b", "c"), SPEC, (32, 32), "<memory>")
    path = tmp_path / ("vtn.onnx" if fmt == "onnx" else "vtn.pt")
    report = export_model(trained, fmt, path, repeats=1)
    assert report.max_abs_diff is not None and report.max_abs_diff < 1e-4
    exported = ExportedModel(path)
    for b in (1, 3):
        x = torch.rand((b, 4, 2, 32, 32), generator=torch.Generator().manual_seed(b))
        with torch.no_grad():
            ref = model(x).logits.numpy()
        np.testing.assert_allclose(exported(x.numpy()), ref, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_an_event_cnn_pooled_to_a_grid_exports(tmp_path, fmt):
    """``backbone_kwargs: {pool: 2}`` (features averaged over a 2x2 grid) exports with the same logits."""
    if fmt == "onnx":
        _onnxruntime_or_skip()
    torch.manual_seed(0)
    model = VTN("event_cnn_s", num_classes=3, img_size=32, num_frames=4, attention_window=None,
                backbone_kwargs={"pool": 2, "widths": [8, 16, 16]}, temporal_dim=32, proj_dim=None).eval()
    trained = TrainedModel(model, ("a", "b", "c"), SPEC, (32, 32), "<memory>")
    path = tmp_path / ("vtn.onnx" if fmt == "onnx" else "vtn.pt")
    report = export_model(trained, fmt, path, repeats=1)
    assert report.max_abs_diff is not None and report.max_abs_diff < 1e-4
    x = torch.rand((3, 4, 2, 32, 32), generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        np.testing.assert_allclose(ExportedModel(path)(x.numpy()), model(x).logits.numpy(), atol=1e-4, rtol=1e-4)


def test_exported_model_predicts_a_recording_like_the_test_loop(trained, tmp_path):
    export_model(trained, "torchscript", tmp_path / "vtn.pt", verify=False)
    st = simulate_gesture(1, 4, sensor_size=(32, 32), duration_us=2_000_000)
    np.save(tmp_path / "rec.npy", st.events)
    label, probs = ExportedModel(tmp_path / "vtn.pt").predict_file(tmp_path / "rec.npy")
    centers = uniform_clip_centers(st.t_start, st.t_end, 4, SPEC.spacing_us, SPEC.rho_us, 5)
    clips = torch.stack([make_clip(st.events, (32, 32), c, SPEC) for c in centers])
    with torch.no_grad():
        ref = trained.model(clips).logits.softmax(-1).mean(0).numpy()
    np.testing.assert_allclose(probs, ref, atol=1e-5)
    assert label == trained.classes[int(ref.argmax())]


def test_export_errors(trained, tmp_path):
    with pytest.raises(ValueError, match="format must be one of"):
        export_model(trained, "tflite", tmp_path / "m.tflite")
    with pytest.raises(FileNotFoundError, match="metadata of the exported model not found"):
        (tmp_path / "lonely.pt").write_bytes(b"")
        ExportedModel(tmp_path / "lonely.pt")


def test_a_failed_verification_removes_the_exported_files(trained, tmp_path):
    path = tmp_path / "vtn.pt"
    with pytest.raises(ExportVerificationError, match="verification failed: removed") as err:
        export_model(trained, "torchscript", path, atol=-1.0, repeats=1)  # no difference passes a negative atol
    assert not path.exists() and not metadata_path(path).exists()
    assert str(path) in str(err.value) and str(metadata_path(path)) in str(err.value)


def test_cli_export(tmp_path, capsys):
    from eventtransact.cli import main
    from eventtransact.commands.lightning import run_lightning_cli

    config = Path(__file__).resolve().parents[1] / "configs" / "synthetic.yaml"
    cli = run_lightning_cli([
        "fit", "--config", str(config), f"--data.init_args.root={tmp_path / 'cache'}",
        "--data.init_args.sensor_size=[32, 32]", "--data.init_args.train_per_class=1",
        "--data.init_args.val_per_class=1", "--data.init_args.test_per_class=1",
        "--data.init_args.batch_size=4", "--data.init_args.num_workers=0",
        "--data.init_args.frames.img_size=32", "--data.init_args.frames.n_frames=4",
        "--data.init_args.frames.spacing_us=100000", "--data.init_args.frames.rho_us=50000",
        "--model.model.init_args.backbone=vit_tiny_patch16_224",
        "--model.model.init_args.backbone_kwargs={patch_size: 8, depth: 1}",
        f"--trainer.logger.init_args.save_dir={tmp_path / 'runs'}", "--trainer.max_epochs=1",
        "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1",
        "--trainer.enable_progress_bar=false", "--trainer.enable_model_summary=false",
    ])
    ckpt = cli.trainer.checkpoint_callback.last_model_path
    capsys.readouterr()
    out = tmp_path / "vtn.pt"
    assert main(["export", "--ckpt_path", ckpt, "--format", "torchscript", "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert "max |logits difference|" in text and "TorchScript" in text and "PyTorch" in text
    assert out.is_file() and metadata_path(out).is_file()
    failed = tmp_path / "failed.pt"
    assert main(["export", "--ckpt_path", ckpt, "--output", str(failed), "--atol", "-1"]) == 1
    err = capsys.readouterr().err
    assert "verification failed: removed" in err and str(failed) in err
    assert not failed.exists() and not metadata_path(failed).exists()
    assert main(["export", "--ckpt_path", str(tmp_path / "missing.ckpt"), "--output", str(out)]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["export", "--ckpt_path", ckpt, "--output", str(out), "--runtime", "openvino"]) == 2
    assert "--runtime openvino runs ONNX exports; a torchscript export runs with torch" in capsys.readouterr().err
    if importlib.util.find_spec("openvino"):
        onnx_out = tmp_path / "vtn.onnx"
        assert main(["export", "--ckpt_path", ckpt, "--output", str(onnx_out), "--runtime", "openvino"]) == 0
        assert "OpenVINO" in capsys.readouterr().out


def test_the_export_command_offers_the_runtimes_exported_models_take():
    from eventtransact.commands import export as command
    from eventtransact.deploy import export

    assert command.ONNX_RUNTIMES == export.ONNX_RUNTIMES and command.FORMATS == export.EXPORT_FORMATS


@pytest.mark.parametrize("normalize", ["log1p", "clip", "binary", "active_mean", "none"])
def test_numpy_input_normalises_as_training(normalize):
    """Every normalisation of the NumPy-only input equals the training path's, from the same count frames."""
    from eventtransact.data.transforms import normalize_counts
    from eventtransact.deploy import numpy_input

    rng = np.random.default_rng(1)
    frames = (rng.random((4, 2, 16, 16)) < 0.2) * rng.integers(1, 9, size=(4, 2, 16, 16)).astype(np.float32)
    frames[3] = 0.0
    want = normalize_counts(frames.copy(), normalize, 3.0)
    got = numpy_input.normalize(frames.copy(), {"method": normalize, "clip_max": 3.0})
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_capped_and_density_normalised_frames_export_to_the_numpy_input(tmp_path):
    """``max_events`` and ``active_mean`` are written to FILE.json, and the NumPy-only input rebuilds from it the
    clips of the training path."""
    from eventtransact.data.synthetic_scenes import simulate_gesture
    from eventtransact.data.transforms import FrameSpec
    from eventtransact.deploy import numpy_input
    from eventtransact.deploy.export import export_model
    from eventtransact.deploy.inference import recording_clips
    from eventtransact.models import VTN

    torch.manual_seed(0)
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=150_000, img_size=24, time_bins=2, max_events=40,
                     normalize="active_mean")
    model = VTN("event_cnn_s", num_classes=3, in_chans=spec.channels, img_size=24, num_frames=4, proj_dim=None).eval()
    export_model(TrainedModel(model, ("a", "b", "c"), spec, (32, 32), "<memory>"), "torchscript", tmp_path / "vtn.pt",
                 verify=False)
    meta = json.loads((tmp_path / "vtn.pt.json").read_text())
    assert meta["binning"]["max_events"] == 40 and meta["normalization"]["method"] == "active_mean"
    st = simulate_gesture(1, 4, sensor_size=(32, 32), duration_us=2_000_000)
    clips = recording_clips(st.events, (32, 32), spec, 3).numpy()
    np.testing.assert_allclose(numpy_input.clips(st.events, meta, 3), clips, atol=1e-5)
    uncapped = recording_clips(st.events, (32, 32), FrameSpec(**{**meta["frames"], "max_events": None}), 3).numpy()
    assert not np.allclose(uncapped, clips)  # the cap counted fewer events somewhere


def test_time_bins_export_with_their_channels_and_numpy_input(tmp_path):
    """A model of time-binned frames exports with its channel count and order in FILE.json, and the NumPy-only
    input rebuilds the clips the exported model and the training path make (at 24x24, resized from 32x32)."""
    from eventtransact.data.synthetic_scenes import simulate_gesture
    from eventtransact.data.transforms import FrameSpec
    from eventtransact.deploy import numpy_input
    from eventtransact.deploy.export import ExportedModel, export_model
    from eventtransact.deploy.inference import recording_clips
    from eventtransact.models import VTN

    torch.manual_seed(0)
    spec = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=100_000, img_size=24, time_bins=3)
    model = VTN("event_cnn_s", num_classes=3, in_chans=spec.channels, img_size=24, num_frames=4, proj_dim=None).eval()
    trained = TrainedModel(model, ("a", "b", "c"), spec, (32, 32), "<memory>")
    export_model(trained, "torchscript", tmp_path / "vtn.pt", verify=False)
    meta = json.loads((tmp_path / "vtn.pt.json").read_text())
    assert meta["input"]["channels"] == 6 and meta["binning"]["time_bins"] == 3
    assert meta["input"]["channel_order"][:3] == ["OFF (p=0) of part 1/3 of the window", "ON (p=1) of part 1/3 of "
                                                  "the window", "OFF (p=0) of part 2/3 of the window"]
    st = simulate_gesture(1, 4, sensor_size=(32, 32), duration_us=2_000_000)
    clips = recording_clips(st.events, (32, 32), spec, 3).numpy()
    assert clips.shape == (3, 4, 6, 24, 24)
    np.testing.assert_allclose(numpy_input.clips(st.events, meta, 3), clips, atol=1e-5)
    exported = ExportedModel(tmp_path / "vtn.pt")
    np.testing.assert_allclose(exported.clips_from_events(st.events, (32, 32), 3), clips, atol=1e-5)
    with torch.no_grad():
        want = model(torch.from_numpy(clips)).logits.numpy()
    np.testing.assert_allclose(exported(clips), want, atol=1e-4)
