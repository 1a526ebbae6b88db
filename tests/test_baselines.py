"""torchvision video baselines adapted to event clips: shapes, the adapted stem, the layout, parameter counts."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn
from torchvision.models import video as tv_video

from eventtransact.models import BASELINES, VideoBaseline, build_baseline, count_parameters

# a small clip each model takes: (frames, pixels); S3D: 8, its backward crashes in oneDNN at exactly 5 frames
SMALL_CLIP = {"r3d_18": (2, 16), "r2plus1d_18": (2, 16), "s3d": (8, 32), "swin3d_t": (2, 16), "swin3d_b": (4, 32)}


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Small models on shared cores: one intra-op thread avoids oversubscription (restored afterwards)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _stem(model: VideoBaseline) -> nn.Conv3d:
    return next(m for m in model.modules() if isinstance(m, nn.Conv3d))


def _meta(name: str, num_classes: int = 11, in_chans: int = 2) -> VideoBaseline:
    with torch.device("meta"):  # shapes only: no memory, no initialisation cost
        return build_baseline(name, num_classes, in_chans=in_chans)


@pytest.mark.parametrize("name", ["r3d_18", "r2plus1d_18", "s3d", "swin3d_t"])
def test_forward_shape_and_gradients(name):
    torch.manual_seed(0)
    model = build_baseline(name, num_classes=5)
    n, size = SMALL_CLIP[name]
    x = torch.rand(2, n, 2, size, size)  # our layout (B, n, C, H, W)
    logits = model(x)
    assert logits.shape == (2, 5)
    assert torch.isfinite(logits).all()
    logits.square().sum().backward()
    stem = _stem(model)
    assert stem.in_channels == 2
    assert stem.weight.grad is not None and stem.weight.grad.abs().sum() > 0


@pytest.mark.slow
def test_swin3d_b_forward_on_a_tiny_clip():
    torch.manual_seed(0)
    model = build_baseline("swin3d_b", num_classes=11).eval()
    with torch.inference_mode():
        assert model(torch.rand(1, 4, 2, 32, 32)).shape == (1, 11)


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_stem_and_classifier_adapted(name):
    model = _meta(name, num_classes=7)
    stem = _stem(model)
    with torch.device("meta"):
        reference = next(m for m in BASELINES[name][0](weights=None).modules() if isinstance(m, nn.Conv3d))
    assert stem.in_channels == 2
    assert (stem.out_channels, stem.kernel_size, stem.stride, stem.padding) == (
        reference.out_channels, reference.kernel_size, reference.stride, reference.padding
    )
    last = [m for m in model.modules() if isinstance(m, (nn.Linear, nn.Conv3d))][-1]
    assert (last.out_features if isinstance(last, nn.Linear) else last.out_channels) == 7


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_parameter_count_is_torchvision_minus_one_stem_channel(name):
    """Exactly the torchvision model with ``num_classes`` outputs, less one input channel of the stem."""
    with torch.device("meta"):
        reference = BASELINES[name][0](weights=None, num_classes=11)
    stem = next(m for m in reference.modules() if isinstance(m, nn.Conv3d))
    one_channel = stem.out_channels * math.prod(stem.kernel_size)
    assert count_parameters(_meta(name)) == count_parameters(reference) - one_channel


def test_parameter_counts_match_the_papers_scale():
    assert count_parameters(_meta("swin3d_b")) / 1e6 == pytest.approx(88.1, abs=1.0)  # paper Table V: 88.1 M
    assert count_parameters(_meta("r3d_18")) / 1e6 == pytest.approx(33.2, abs=0.2)
    assert count_parameters(_meta("swin3d_t")) / 1e6 == pytest.approx(27.9, abs=0.2)


def test_three_channels_keep_the_original_stem():
    model = _meta("r3d_18", in_chans=3)
    with torch.device("meta"):
        reference = tv_video.r3d_18(weights=None, num_classes=11)
    assert _stem(model).in_channels == 3
    assert count_parameters(model) == count_parameters(reference)


def test_wrapper_moves_time_behind_channels():
    torch.manual_seed(0)
    model = build_baseline("r3d_18", num_classes=3).eval()
    x = torch.rand(1, 5, 2, 16, 16)  # n = 5 != C = 2, so a wrong permutation cannot pass
    with torch.inference_mode():
        assert torch.allclose(model(x), model.model(x.permute(0, 2, 1, 3, 4)))


def test_time_order_matters():
    """The wrapper feeds frames along the model's time axis: reversing them changes the output."""
    torch.manual_seed(0)
    model = build_baseline("r3d_18", num_classes=3).eval()
    x = torch.rand(1, 4, 2, 16, 16)
    x[:, :2] = 0  # an onset: first half empty
    with torch.inference_mode():
        assert not torch.allclose(model(x), model(x.flip(1)))


def test_s3d_global_pool_equals_the_fixed_pool_at_the_native_size():
    feats = torch.rand(1, 1024, 2, 7, 7)  # S3D's features for a 16 x 224 x 224 clip
    assert torch.allclose(nn.AdaptiveAvgPool3d(1)(feats), nn.AvgPool3d((2, 7, 7), stride=1)(feats))


@pytest.mark.parametrize("name", ["r3d_18", "r2plus1d_18", "s3d"])
def test_batch_norm_statistics_follow_a_short_training(name):
    """Evaluation uses BatchNorm's running statistics: after 30 training batches they must have reached the data's
    (torchvision's S3D momentum of 0.001 would leave them near their initial mean 0, and the evaluated model would
    see other activations than the trained one)."""
    torch.manual_seed(0)
    frames, size = SMALL_CLIP[name]
    model = build_baseline(name, 3).train()
    bn = next(m for m in model.modules() if isinstance(m, nn.BatchNorm3d))
    seen = []
    bn.register_forward_hook(lambda _m, inputs, _out: seen.append(inputs[0].mean((0, 2, 3, 4))))
    with torch.no_grad():
        for _ in range(30):
            model(torch.rand(2, frames, 2, size, size) + 2.0)  # positive inputs: the stem's outputs have a mean
    batch_mean = torch.stack(seen).mean(0)
    assert bn.running_mean.norm() > 0.9 * batch_mean.norm()


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown baseline"):
        build_baseline("i3d", 11)
    with pytest.raises(ValueError, match="num_classes"):
        build_baseline("r3d_18", 0)
    model = _meta("r3d_18")
    with pytest.raises(ValueError, match=r"\(B, n, 2, H, W\)"):
        model(torch.zeros(1, 2, 4, 16, 16, device="meta"))  # (B, C, T, H, W): torchvision's layout, not ours


# --------------------------------------------------------------------------------------------------
# a baseline as the model of `eventtransact fit`


def test_video_classifier_checks_its_clip_and_refuses_lec():
    from eventtransact.models import VideoClassifier
    from eventtransact.training.module import EventTransAct

    model = VideoClassifier("r3d_18", num_classes=3, num_frames=2, img_size=16)
    out = model(torch.rand(2, 2, 2, 16, 16))
    assert out.logits.shape == (2, 3) and out.frame_embeddings is None
    assert model.config == {"arch": "r3d_18", "num_classes": 3, "in_chans": 2, "num_frames": 2, "img_size": 16}
    with pytest.raises(ValueError, match="s3d needs clips of at least 6 frames"):
        VideoClassifier("s3d", num_frames=4, img_size=32)
    with pytest.raises(ValueError, match="unknown baseline arch"):
        VideoClassifier("i3d")
    with pytest.raises(ValueError, match="per-frame embeddings"):
        EventTransAct(model, alpha=1.0)
    module = EventTransAct(model, alpha=0.0)
    batch = {"clip": torch.rand(2, 2, 2, 16, 16), "label": torch.tensor([0, 2])}
    loss = module.training_step(batch, 0)
    loss.backward()
    assert loss.item() > 0 and model.net.model.fc.weight.grad is not None


def test_fit_test_and_load_a_baseline_from_its_config(tmp_path, synthetic_config, tiny_overrides, capsys):
    """configs/models/r3d_18.yaml after the data config: fit, test, then load_trained rebuilds it strictly."""
    import subprocess
    import sys

    from eventtransact.models import VideoClassifier
    from eventtransact.streaming import StreamingRecognizer
    from eventtransact.training.checkpoint import load_trained

    repo = synthetic_config.parents[1]
    args = ["--config", str(synthetic_config), "--config", str(repo / "configs" / "accuracy_latency" / "models" / "r3d_18.yaml"),
            *tiny_overrides(tmp_path)]
    env = {**__import__("os").environ, "OMP_NUM_THREADS": "1"}
    for cmd in (["fit", "--trainer.max_epochs=1", "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"],):
        proc = subprocess.run([sys.executable, "-m", "eventtransact", *cmd, *args], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    ckpt = next(tmp_path.rglob("last.ckpt"))
    proc = subprocess.run([sys.executable, "-m", "eventtransact", "test", *args, "--ckpt_path", str(ckpt)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "test/macro_acc" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
    trained = load_trained(ckpt)
    assert isinstance(trained.model, VideoClassifier) and trained.model.config["arch"] == "r3d_18"
    assert trained.model(torch.rand(1, 4, 2, 32, 32)).logits.shape == (1, 7)
    with pytest.raises(ValueError, match="no per-frame embeddings to cache"):
        StreamingRecognizer(trained)
    assert StreamingRecognizer(trained, cache_embeddings=False).backend == "torch"
    # the command turns the cache off for it and says so (no --no-cache needed)
    import numpy as np

    from eventtransact.cli import main
    from eventtransact.data.synthetic_scenes import simulate_gesture

    np.save(tmp_path / "rec.npy", simulate_gesture(0, 7, sensor_size=trained.sensor_size, duration_us=1_500_000).events)
    out = tmp_path / "out.jsonl"
    assert main(["stream", "--ckpt_path", str(ckpt), "--input", str(tmp_path / "rec.npy"), "--output", str(out),
                 "--backend", "torch"]) == 0
    assert "VideoClassifier) has no per-frame embeddings" in capsys.readouterr().err
    assert len(out.read_text().splitlines()) >= 1
