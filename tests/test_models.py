"""VTN: shapes, gradients, the Longformer attention pattern, pretrained loading (tiny models only)."""

from __future__ import annotations

import math

import pytest
import timm
import torch
import torch.nn.functional as F
from timm.layers import resample_abs_pos_embed
from timm.models import adapt_input_conv

from eventtransact.models import (
    VTN,
    ClassificationHead,
    LongformerTemporalEncoder,
    ProjectionHead,
    SpatialEncoder,
    VTNOutput,
    longformer_attention_mask,
)
from eventtransact.models.vtn import coordinate_channels
from eventtransact.training.losses import event_contrastive_loss

VIT = "vit_tiny_patch16_224"
IMG = 32


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny models on shared cores: one intra-op thread avoids oversubscription (restored afterwards)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def tiny_vtn(backbone: str = VIT, **kwargs) -> VTN:
    defaults = dict(
        num_classes=5, in_chans=2, img_size=IMG, num_frames=4, temporal_heads=4, attention_window=2
    )
    return VTN(backbone, **{**defaults, **kwargs})


# -------------------------------------------------------------------------------------------- shapes


@pytest.mark.parametrize(("backbone", "embed_dim"), [(VIT, 192), ("resnet18", 512)])
@pytest.mark.parametrize("in_chans", [2, 3])
def test_forward_shapes_and_split(backbone: str, embed_dim: int, in_chans: int) -> None:
    torch.manual_seed(0)
    model = tiny_vtn(backbone, in_chans=in_chans).eval()
    x = torch.randn(2, 3, in_chans, IMG, IMG)  # (B, n, C, H, W), n < num_frames
    with torch.no_grad():
        out = model(x)
        assert isinstance(out, VTNOutput)
        assert model.embed_dim == embed_dim
        assert out.logits.shape == (2, 5)
        assert out.frame_embeddings.shape == (2, 3, embed_dim)
        assert torch.isfinite(out.logits).all() and torch.isfinite(out.frame_embeddings).all()
        # the streaming path: cached per-frame embeddings -> temporal encoder -> head
        frames = model.spatial.forward_frames(x.flatten(0, 1)).unflatten(0, (2, 3))
        torch.testing.assert_close(frames, out.frame_embeddings)
        torch.testing.assert_close(model.forward_head(model.forward_temporal(frames)), out.logits)
        assert model.project(out.frame_embeddings).shape == (2, 3, 128)


def test_coordinate_channels_by_hand() -> None:
    grid = coordinate_channels(torch.zeros(2, 2, 3, 5, dtype=torch.bfloat16))
    assert grid.shape == (2, 2, 3, 5) and grid.dtype == torch.bfloat16
    torch.testing.assert_close(grid[0, 0, 0], torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0], dtype=torch.bfloat16))  # x
    torch.testing.assert_close(grid[1, 1, :, 4], torch.tensor([-1.0, 0.0, 1.0], dtype=torch.bfloat16))  # y
    assert coordinate_channels(torch.zeros(1, 2, 1, 1)).flatten().tolist() == [-1.0, -1.0]  # one pixel: no division by 0


@pytest.mark.parametrize("backbone", [VIT, "resnet18", "event_cnn_s", "event_resnet_s"])
def test_coord_channels_reach_the_backbone(backbone: str) -> None:
    torch.manual_seed(0)
    model = tiny_vtn(backbone, coord_channels=True).eval()
    seen = []
    first = next(m for m in model.spatial.model.modules() if isinstance(m, torch.nn.Conv2d))
    assert first.in_channels == 4
    first.register_forward_hook(lambda _m, inputs, _out: seen.append(inputs[0]))
    clip = torch.rand(2, 4, 2, IMG, IMG)
    out = model(clip)
    assert out.logits.shape == (2, 5) and out.frame_embeddings.shape[:2] == (2, 4)
    frames = seen[0]
    assert frames.shape == (8, 4, IMG, IMG) and torch.equal(frames[:, :2], clip.flatten(0, 1))
    assert torch.equal(frames[:, 2:], coordinate_channels(frames[:, :2]))
    assert VTN(**model.config).spatial.coord_channels  # stored with the model, rebuilt from its config


def test_coord_channels_tell_where_a_pooling_encoder_cannot() -> None:
    """A blob on the left and the same blob on the right: a conv net with global average pooling and no padding
    effects (the blob far from the borders) gives both the same embedding; with the coordinate channels it cannot."""
    torch.manual_seed(0)
    left, right = torch.zeros(1, 2, IMG, IMG), torch.zeros(1, 2, IMG, IMG)
    left[..., 12:16, 8:12] = 1.0
    right[..., 12:16, 20:24] = 1.0
    for coords, differ in ((False, False), (True, True)):
        enc = SpatialEncoder("event_cnn_s", img_size=IMG, coord_channels=coords).eval()
        for m in enc.modules():  # biases of BatchNorm off: empty regions embed as 0, only the blob counts
            if isinstance(m, torch.nn.BatchNorm2d):
                torch.nn.init.zeros_(m.bias)
        with torch.no_grad():
            a, b = enc.forward_frames(left), enc.forward_frames(right)
        assert (not torch.allclose(a, b, atol=1e-6)) == differ


@pytest.mark.parametrize("backbone", [VIT, "event_cnn_s"])
def test_frame_norm_standardises_the_frame_embeddings(backbone: str) -> None:
    """``frame_norm: batch``: E sees each embedding dimension with mean 0 and variance 1 over the batch's frames
    in training; in evaluation a clip's logits do not depend on the other clips of the batch, and the streaming
    split (cached embeddings -> forward_temporal) gives the same logits as forward."""
    torch.manual_seed(0)
    model = tiny_vtn(backbone, frame_norm="batch")
    seen = []
    model.temporal_proj.register_forward_hook(lambda _m, inputs, _out: seen.append(inputs[0]))
    clips = torch.rand(3, 4, 2, IMG, IMG)
    raw = model.forward_features(clips).flatten(0, 1)  # (B * n, D)
    model.train()(clips)
    normed = seen[-1].flatten(0, 1)  # what E got: BatchNorm's initial affine is the identity
    eps = model.frame_norm.norm.eps
    expected = (raw - raw.mean(0)) / (raw.var(0, unbiased=False) + eps).sqrt()
    torch.testing.assert_close(normed, expected, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(normed.mean(0), torch.zeros(model.embed_dim), atol=1e-4, rtol=0)
    model.eval()
    with torch.no_grad():
        together = model(clips).logits
        alone = torch.cat([model(clip[None]).logits for clip in clips])
        torch.testing.assert_close(together, alone, atol=1e-5, rtol=1e-4)
        embeddings = model.forward_features(clips)
        torch.testing.assert_close(model.forward_head(model.forward_temporal(embeddings)), together)
    assert VTN(**model.config).config["frame_norm"] == "batch"  # stored with the model, rebuilt from its config


def test_frame_norm_lets_a_random_vit_fit_a_batch_it_cannot_fit_without() -> None:
    """The failure it mends: a ViT from random weights gives every frame nearly the same embedding (over 99 % of
    their second moment is shared), and the VTN then cannot fit even a few clips told apart only by where a blob
    is; with the embeddings standardised it can."""
    torch.manual_seed(0)
    clips = torch.zeros(4, 4, 2, IMG, IMG)
    for label in range(4):  # class = where the blob is, the same blob in every class
        row, col = divmod(label, 2)
        clips[label, :, :, 4 + 16 * row : 12 + 16 * row, 4 + 16 * col : 12 + 16 * col] = 1.0
    labels = torch.arange(4)
    losses = {}
    for frame_norm in (None, "batch"):
        torch.manual_seed(1)
        model = tiny_vtn(VIT, num_classes=4, frame_norm=frame_norm, dropout=0.0, head_dropout=0.0,
                         backbone_kwargs={"patch_size": 8, "depth": 2})
        opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
        for _ in range(30):
            loss = F.cross_entropy(model(clips).logits, labels)
            opt.zero_grad()
            loss.backward()
            opt.step()
        losses[frame_norm] = loss.item()
    assert losses["batch"] < 0.1 < 0.5 * math.log(4) < losses[None], losses


def test_temporal_pos_std_sets_the_scale_of_the_position_table() -> None:
    torch.manual_seed(0)
    default, wide = tiny_vtn(num_frames=64), tiny_vtn(num_frames=64, temporal_pos_std=1.0, frame_norm="batch")
    assert default.temporal.pos_embed.std().item() == pytest.approx(0.02, rel=0.1)
    assert wide.temporal.pos_embed.std().item() == pytest.approx(0.88, rel=0.1)  # 1.0 truncated at +-2
    assert VTN(**wide.config).temporal.pos_std == 1.0
    with pytest.raises(ValueError, match="pos_std must be > 0"):
        tiny_vtn(temporal_pos_std=0.0)


def test_frame_norm_rejects_unknown_values() -> None:
    with pytest.raises(ValueError, match=r"frame_norm='layer'.*None, 'batch'"):
        tiny_vtn(frame_norm="layer")


def test_bad_input_shapes() -> None:
    model = tiny_vtn().eval()
    with pytest.raises(ValueError, match=r"\(B, n, 2, H, W\)"):
        model(torch.randn(2, 3, IMG, IMG))
    with pytest.raises(ValueError, match=r"\(B, n, 2, H, W\)"):
        model(torch.randn(1, 2, 3, IMG, IMG))
    with pytest.raises(ValueError, match="192"):
        model.forward_temporal(torch.randn(1, 2, 100))


def test_clip_longer_than_max_frames() -> None:
    model = tiny_vtn(num_frames=4)
    with pytest.raises(ValueError, match=r"5 frames.*max_frames=4"):
        model.forward_temporal(torch.randn(1, 5, model.embed_dim))


def test_heads_not_dividing_width_and_temporal_dim() -> None:
    with pytest.raises(ValueError, match=r"512.*temporal_heads=7"):
        tiny_vtn("resnet18", temporal_heads=7)
    with pytest.raises(ValueError, match="not divisible"):
        LongformerTemporalEncoder(30, num_heads=8)
    model = tiny_vtn("resnet18", temporal_heads=7, temporal_dim=56).eval()
    out = model(torch.randn(1, 2, 2, IMG, IMG))
    assert out.logits.shape == (1, 5) and out.frame_embeddings.shape == (1, 2, 512)
    assert model.forward_temporal(out.frame_embeddings).shape == (1, 56)


def test_heads() -> None:
    head = ClassificationHead(192, 7)
    assert [type(m).__name__ for m in head.children()] == ["LayerNorm", "Linear", "GELU", "Dropout", "Linear"]
    assert head.fc1.out_features == 768 and head.drop.p == 0.5
    assert head(torch.randn(3, 192)).shape == (3, 7)
    proj = ProjectionHead(192)
    assert proj.fc1.out_features == 192 and proj.fc2.out_features == 128
    assert proj(torch.randn(2, 4, 192)).shape == (2, 4, 128)
    assert ProjectionHead(192, hidden_dim=512, act="gelu").fc1.out_features == 512
    with pytest.raises(ValueError, match="act"):
        ProjectionHead(8, act="tanh")


def test_constructor_is_introspectable() -> None:
    jsonargparse = pytest.importorskip("jsonargparse")
    parser = jsonargparse.ArgumentParser()
    parser.add_class_arguments(VTN, "model")
    cfg = parser.parse_args(
        ["--model.backbone=resnet18", "--model.attention_window=null", "--model.num_frames=8"]
    )
    assert (
        cfg.model.backbone == "resnet18" and cfg.model.attention_window is None and cfg.model.num_frames == 8
    )


# ----------------------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("backbone", [VIT, "resnet18"])
def test_every_parameter_gets_a_gradient(backbone: str) -> None:
    torch.manual_seed(0)
    model = tiny_vtn(backbone, num_frames=3).train()
    b, n = 2, model.num_frames  # n = max_frames: every positional row is used
    x = torch.randn(b, n, 2, IMG, IMG)
    x_aug = x + 0.1 * torch.randn_like(x)
    out = model(torch.cat([x, x_aug]))  # both views in one pass
    labels = torch.tensor([1, 3])
    z = model.project(out.frame_embeddings)
    loss = F.cross_entropy(out.logits[:b], labels) + event_contrastive_loss(z[:b], z[b:])
    loss.backward()
    for name, p in model.named_parameters():
        assert p.requires_grad, name
        assert p.grad is not None, f"{name} got no gradient"
        assert torch.isfinite(p.grad).all(), f"{name} has a non-finite gradient"
    for name in ("cls_token", "pos_embed"):
        grad = getattr(model.temporal, name).grad
        assert grad.abs().flatten(0, 1).sum(-1).min() > 0, f"a row of temporal.{name} got a zero gradient"


def test_freeze_backbone() -> None:
    model = tiny_vtn("resnet18", freeze_backbone=True).train()
    assert not model.spatial.model.training  # frozen backbone stays in eval mode (BatchNorm statistics fixed)
    assert model.temporal.training
    out = model(torch.randn(2, 2, 2, IMG, IMG))
    loss = out.logits.sum() + model.project(out.frame_embeddings).sum()
    loss.backward()
    for name, p in model.spatial.named_parameters():
        assert not p.requires_grad and p.grad is None, name
    for name, p in model.named_parameters():
        if not name.startswith("spatial."):
            assert p.grad is not None, name


def test_grad_checkpointing_matches() -> None:
    torch.manual_seed(0)
    plain = tiny_vtn(dropout=0.0).eval()
    ckpt = tiny_vtn(dropout=0.0, grad_checkpointing=True)
    ckpt.load_state_dict(plain.state_dict())
    ckpt.eval()
    x = torch.randn(1, 2, 2, IMG, IMG)
    with torch.no_grad():
        torch.testing.assert_close(ckpt(x).logits, plain(x).logits)
    ckpt.train()
    ckpt(x).logits.sum().backward()  # runs with recomputation
    assert all(p.grad is not None for p in ckpt.spatial.parameters())


# --------------------------------------------------------------------------------- attention pattern


@pytest.mark.parametrize("num_frames", range(1, 9))
@pytest.mark.parametrize("window", [2, 4, 6])
def test_mask_builder(num_frames: int, window: int) -> None:
    mask = longformer_attention_mask(num_frames, window)
    assert mask.shape == (num_frames + 1, num_frames + 1) and mask.dtype == torch.bool
    assert mask[0].all() and mask[:, 0].all()  # [CLS] is global both ways
    for i in range(num_frames):
        for j in range(num_frames):
            assert bool(mask[1 + i, 1 + j]) == (abs(i - j) <= window // 2), (i, j)
    assert longformer_attention_mask(num_frames, None).all()


def test_mask_builder_example_and_validation() -> None:
    expected = torch.tensor(
        [
            [1, 1, 1, 1, 1],
            [1, 1, 1, 0, 0],
            [1, 1, 1, 1, 0],
            [1, 0, 1, 1, 1],
            [1, 0, 0, 1, 1],
        ],
        dtype=torch.bool,
    )
    assert torch.equal(longformer_attention_mask(4, 2), expected)
    for bad in (0, 3, -2, 2.0, True):
        with pytest.raises(ValueError, match="attention_window"):
            longformer_attention_mask(4, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="attention_window"):
        LongformerTemporalEncoder(16, num_heads=2, window=5)


def test_mask_is_cached_per_length_and_device() -> None:
    enc = LongformerTemporalEncoder(16, depth=1, num_heads=2, window=2, max_frames=8)
    cpu = torch.device("cpu")
    assert enc.attention_mask(6, cpu) is enc.attention_mask(6, cpu)
    assert enc.attention_mask(6, cpu).shape == (7, 7)
    assert enc.attention_mask(2, cpu) is None  # window covers the whole clip: plain full attention
    assert LongformerTemporalEncoder(16, num_heads=2, window=None).attention_mask(8, cpu) is None


def _strong_encoder(depth: int, n: int, window: int) -> LongformerTemporalEncoder:
    """An encoder whose attention branch is not drowned by the residual (the 0.02-std init is)."""
    enc = LongformerTemporalEncoder(16, depth=depth, num_heads=2, window=window, max_frames=n, dropout=0.0)
    for p in enc.parameters():
        if p.ndim >= 2:
            torch.nn.init.normal_(p, std=0.2)
    return enc.eval()


def test_window_limits_what_a_token_sees() -> None:
    torch.manual_seed(0)
    n, window = 6, 2  # frame i sees frames i-1..i+1 and [CLS]
    enc = _strong_encoder(1, n, window)
    x = torch.randn(1, n, 16)
    with torch.no_grad():
        cls, tokens = enc(x, return_tokens=True)
        for changed in range(n):
            x2 = x.clone()
            x2[0, changed] += torch.randn(16)
            cls2, tokens2 = enc(x2, return_tokens=True)
            assert (cls2 - cls).abs().max() > 1e-3, f"[CLS] does not see frame {changed}"
            for i in range(n):
                frame_out, frame_out2 = tokens[0, 1 + i], tokens2[0, 1 + i]
                if abs(i - changed) <= window // 2:
                    assert (frame_out2 - frame_out).abs().max() > 1e-3, (i, changed)
                else:
                    torch.testing.assert_close(frame_out2, frame_out, atol=1e-6, rtol=0)

        # with two layers the information reaches every token through the global [CLS] token
        enc2 = _strong_encoder(2, n, window)
        x2 = x.clone()
        x2[0, n - 1] += torch.randn(16)  # not a constant shift: LayerNorm would remove that
        first, first2 = enc2(x, return_tokens=True)[1][0, 1], enc2(x2, return_tokens=True)[1][0, 1]
        assert (first2 - first).abs().max() > 1e-3


def test_positions() -> None:
    enc = LongformerTemporalEncoder(16, depth=1, num_heads=2, window=2, max_frames=8, dropout=0.0).eval()
    x = torch.randn(2, 4, 16)
    with torch.no_grad():
        torch.testing.assert_close(enc(x, positions=torch.arange(4)), enc(x))
        torch.testing.assert_close(enc(x, positions=torch.arange(4).expand(2, 4)), enc(x))
        assert not torch.allclose(enc(x, positions=torch.arange(4) + 4), enc(x))
    with pytest.raises(ValueError, match="positions"):
        enc(x, positions=torch.arange(5))
    with pytest.raises(ValueError, match="positions"):
        enc(x, positions=torch.arange(4) + 5)


# ------------------------------------------------------------------------------- pretrained weights


def test_pretrained_vit_3_to_2_channels(tmp_path) -> None:
    source = timm.create_model(VIT, pretrained=False, num_classes=10, in_chans=3, img_size=IMG)
    saved = {k: v.clone() for k, v in source.state_dict().items()}
    path = tmp_path / "vit_rgb.pth"
    torch.save(saved, path)
    enc = SpatialEncoder(VIT, in_chans=2, img_size=IMG, pretrained_path=str(path))
    own = enc.model.state_dict()
    assert own["patch_embed.proj.weight"].shape == (192, 2, 16, 16)
    torch.testing.assert_close(
        own["patch_embed.proj.weight"], adapt_input_conv(2, saved["patch_embed.proj.weight"])
    )
    for key in own:
        if key != "patch_embed.proj.weight":
            assert torch.equal(own[key], saved[key]), key
    report = enc.load_report
    assert report.adapted_keys == ["patch_embed.proj.weight"]
    assert report.missing_keys == [] and report.mismatched_keys == []
    assert set(report.unexpected_keys) == {"head.weight", "head.bias"}


def test_pretrained_pos_embed_resampled_and_safetensors(tmp_path) -> None:
    from safetensors.torch import save_file

    source = timm.create_model(VIT, pretrained=False, num_classes=0, in_chans=2, img_size=IMG)
    saved = {k: v.clone().contiguous() for k, v in source.state_dict().items()}
    path = tmp_path / "vit.safetensors"
    save_file(saved, str(path))
    enc = SpatialEncoder(VIT, in_chans=2, img_size=64, pretrained_path=str(path))
    pos = enc.model.state_dict()["pos_embed"]
    assert pos.shape == (1, 1 + 16, 192)
    torch.testing.assert_close(
        pos, resample_abs_pos_embed(saved["pos_embed"], new_size=[4, 4], num_prefix_tokens=1)
    )
    assert enc.load_report.adapted_keys == ["pos_embed"]
    assert torch.equal(enc.model.state_dict()["blocks.0.attn.qkv.weight"], saved["blocks.0.attn.qkv.weight"])


def test_pretrained_resnet_into_vtn(tmp_path) -> None:
    source = timm.create_model("resnet18", pretrained=False, in_chans=3)
    saved = {k: v.clone() for k, v in source.state_dict().items()}
    path = tmp_path / "resnet18.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in saved.items()}}, path)  # a wrapped checkpoint
    model = tiny_vtn("resnet18", pretrained_path=str(path))
    own = model.spatial.model.state_dict()
    torch.testing.assert_close(own["conv1.weight"], adapt_input_conv(2, saved["conv1.weight"]))
    assert torch.equal(own["layer4.1.conv2.weight"], saved["layer4.1.conv2.weight"])
    assert set(model.spatial.load_report.unexpected_keys) == {"fc.weight", "fc.bias"}


def test_pretrained_from_a_saved_vtn(tmp_path) -> None:
    torch.manual_seed(0)
    trained = tiny_vtn("resnet18")
    path = tmp_path / "vtn.pth"
    torch.save(trained.state_dict(), path)  # keys "spatial.model.*", "temporal.*", "head.*", ...
    enc = SpatialEncoder("resnet18", in_chans=2, img_size=IMG, pretrained_path=str(path))
    for key, value in enc.model.state_dict().items():
        assert torch.equal(value, trained.spatial.model.state_dict()[key]), key
    assert enc.load_report.missing_keys == [] and "temporal.cls_token" in enc.load_report.unexpected_keys


def test_pretrained_missing_file(tmp_path) -> None:
    missing = tmp_path / "nowhere" / "weights.pth"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        tiny_vtn(pretrained_path=str(missing))


def test_event_cnn_encoders_are_timm_models() -> None:
    import timm

    from eventtransact.models import VTN

    enc = timm.create_model("event_cnn_s", num_classes=0, in_chans=2)
    assert enc(torch.zeros(3, 2, 34, 34)).shape == (3, 128)  # pooled features, full resolution first stage
    assert enc.features[0].stride == (1, 1)
    small = timm.create_model("event_cnn_s", num_classes=5, in_chans=2, widths=[8, 16], depth=2)
    assert small(torch.zeros(1, 2, 16, 16)).shape == (1, 5) and small.num_features == 16
    vtn = VTN(backbone="event_cnn_m", num_classes=4, img_size=32, num_frames=3, attention_window=None)
    assert vtn(torch.zeros(2, 3, 2, 32, 32)).logits.shape == (2, 4)
    with pytest.raises(ValueError, match="no published weights"):
        timm.create_model("event_cnn_s", pretrained=True)


def test_event_resnet_adds_its_shortcuts() -> None:
    """``event_resnet_s``: the EventCNN geometry (full-resolution first stage, 2x2 poolings, the same pooled
    widths) with two residual blocks per stage; a block whose body is switched off (its last BatchNorm's scale
    and shift at 0) passes ReLU(shortcut(x)) on: the identity where the width stays, a 1x1 conv where it grows."""
    import timm

    from eventtransact.models import VTN
    from eventtransact.models.encoders import ResidualBlock

    enc = timm.create_model("event_resnet_s", num_classes=0, in_chans=2).eval()
    assert enc(torch.zeros(3, 2, 34, 34)).shape == (3, 128) and enc.num_features == 128
    blocks = [m for m in enc.features if isinstance(m, ResidualBlock)]
    assert [b.body[0].out_channels for b in blocks] == [32, 32, 64, 64, 128, 128]
    assert 0.6e6 < sum(p.numel() for p in enc.parameters()) < 0.8e6
    torch.manual_seed(0)
    x = torch.randn(2, 32, 9, 9)
    same, wider = ResidualBlock(32, 32).eval(), ResidualBlock(32, 64).eval()
    for block in (same, wider):
        torch.nn.init.zeros_(block.body[-1].weight)
        torch.nn.init.zeros_(block.body[-1].bias)
    with torch.no_grad():
        assert torch.equal(same(x), x.relu())
        assert torch.allclose(wider(x), wider.shortcut(x).relu()) and isinstance(wider.shortcut[0], torch.nn.Conv2d)
        torch.nn.init.ones_(same.body[-1].weight)  # the body back on: the output is no longer the shortcut alone
        assert not torch.allclose(same(x), x.relu())
    vtn = VTN(backbone="event_resnet_s", num_classes=10, img_size=34, num_frames=4, attention_window=None,
              backbone_kwargs={"pool": 2}, temporal_dim=64, proj_dim=None)
    assert vtn.embed_dim == 512 and vtn(torch.zeros(2, 4, 2, 34, 34)).logits.shape == (2, 10)


def test_event_cnn_grid_pooling_keeps_where() -> None:
    import timm

    from eventtransact.models import VTN

    enc = timm.create_model("event_cnn_s", num_classes=0, in_chans=2, pool=4, img_size=34).eval()
    assert enc.num_features == 128 * 16
    a, b = torch.zeros(1, 2, 34, 34), torch.zeros(1, 2, 34, 34)
    a[..., 8:12, 8:12] = 1.0  # the same blob, top left and bottom right (both away from the borders)
    b[..., 20:24, 20:24] = 1.0  # shifted by 12 pixels, a multiple of the two 2x2 poolings
    with torch.no_grad():
        fa, fb = enc(a), enc(b)
        assert fa.shape == (1, 2048)
        # pooled to one cell, the two frames give the same features; a 4x4 grid tells them apart
        ga, gb = fa.view(1, 128, 16).sum(-1), fb.view(1, 128, 16).sum(-1)
        assert torch.allclose(ga, gb, atol=1e-5) and not torch.allclose(fa, fb, atol=1e-3)
    with pytest.raises(ValueError, match=r"pool=3 .* got 8x8"):
        timm.create_model("event_cnn_s", num_classes=0, in_chans=2, pool=3, img_size=34)
    with pytest.raises(ValueError, match="positive integer"):
        timm.create_model("event_cnn_s", num_classes=0, in_chans=2, pool=0)
    late = timm.create_model("event_cnn_s", num_classes=0, in_chans=2, pool=3)  # no img_size: checked at the first frame
    with pytest.raises(ValueError, match="pool=3"):
        late(torch.zeros(1, 2, 34, 34))
    vtn = VTN(backbone="event_cnn_s", num_classes=10, img_size=34, num_frames=4, attention_window=None,
              backbone_kwargs={"pool": 2}, temporal_dim=64, proj_dim=None)
    assert vtn.embed_dim == 512 and vtn(torch.zeros(2, 4, 2, 34, 34)).logits.shape == (2, 10)


def test_temporal_shift_moves_channels_between_neighbouring_frames() -> None:
    """TSM's shift by hand: 2 clips of 3 frames, 4 channels, fold 1: channel 0 comes from the frame before,
    channel 1 from the frame after (zeros past a clip's ends, never from the other clip), channels 2-3 stay."""
    from eventtransact.models.encoders import temporal_shift

    x = torch.arange(24.0).reshape(6, 4, 1, 1)
    y = temporal_shift(x, 3, 1).reshape(2, 3, 4)
    assert y[0].tolist() == [[0, 5, 2, 3], [0, 9, 6, 7], [4, 0, 10, 11]]
    assert y[1].tolist() == [[0, 17, 14, 15], [12, 21, 18, 19], [16, 0, 22, 23]]
    with pytest.raises(ValueError, match="whole number of clips"):
        temporal_shift(x, 4, 1)


def test_temporal_shift_encoder_sees_its_neighbours_only_in_clips() -> None:
    """``EventCNN(temporal_shift=...)``: in a VTN a frame's embedding changes with a neighbour's frame (two shifts
    in event_cnn_s: up to two frames away), not with a frame further off; without the shift only the changed
    frame's does. Frames alone are refused (their neighbours are unknown); the fraction is checked."""
    import timm

    from eventtransact.models import VTN

    def changed(shift: float) -> list[bool]:
        torch.manual_seed(0)
        vtn = VTN(backbone="event_cnn_s", num_classes=3, img_size=16, num_frames=5, attention_window=None,
                  temporal_heads=4, backbone_kwargs={"temporal_shift": shift}, proj_dim=None).eval()
        clip = torch.rand(2, 5, 2, 16, 16)
        other = clip.clone()
        other[0, 4] = 0.0  # the last frame of the first clip
        with torch.no_grad():
            diff = (vtn.forward_features(other) - vtn.forward_features(clip)).abs().amax(-1)
        assert torch.all(diff[1] == 0)  # the second clip never sees the first
        return (diff[0] > 0).tolist()

    assert changed(0.0) == [False, False, False, False, True]
    assert changed(0.25) == [False, False, True, True, True]
    enc = timm.create_model("event_cnn_s", num_classes=0, in_chans=2, temporal_shift=0.25)
    assert not enc.frames_independent and timm.create_model("event_cnn_s", num_classes=0).frames_independent
    with pytest.raises(ValueError, match="whole clips"):
        enc(torch.zeros(4, 2, 16, 16))
    with enc.clip_frames(2):
        assert enc(torch.zeros(4, 2, 16, 16)).shape == (4, 128)
    with pytest.raises(ValueError, match="whole clips"):  # the clip length is not kept past the block
        enc(torch.zeros(4, 2, 16, 16))
    with pytest.raises(RuntimeError, match="inside"), enc.clip_frames(2):
        raise RuntimeError("inside")
    with pytest.raises(ValueError, match="whole clips"):  # nor past an error inside it
        enc(torch.zeros(4, 2, 16, 16))
    with enc.clip_frames(2), enc.clip_frames(4):  # nested: the outer length comes back
        pass
    assert {m.n_frames for m in enc._shifts()} == {None}
    res = timm.create_model("event_resnet_s", num_classes=0, temporal_shift=0.25)
    assert len(res._shifts()) == 5 and not res.frames_independent  # every block's body but the first
    for bad, match in (({"temporal_shift": 1.5}, "from 0 to 1"), ({"temporal_shift": 0.01}, "shifts no channel"),
                       ({"temporal_shift": 0.25, "widths": (8,)}, "no convolution to shift")):
        with pytest.raises(ValueError, match=match):
            timm.create_model("event_cnn_s", **bad)


def test_temporal_shift_encoder_takes_the_plain_encoders_weights() -> None:
    """The shift has no weights and its convolutions keep their names: a plain event_cnn_s / event_resnet_s
    state dict loads strictly into the shifted encoder (TSM fine-tuned from a 2D network), which then gives the
    plain encoder's embeddings for the middle of a clip of equal frames (not at its ends, where it reads zeros)."""
    import timm

    for name in ("event_cnn_s", "event_resnet_s"):
        torch.manual_seed(0)
        plain = timm.create_model(name, num_classes=0).eval()
        shifted = timm.create_model(name, num_classes=0, temporal_shift=0.25).eval()
        shifted.load_state_dict(plain.state_dict(), strict=True)
        n = 2 * len(shifted._shifts()) + 1  # the middle frame reads no further than the clip's ends
        frames = torch.rand(1, 2, 16, 16).expand(n, -1, -1, -1)  # one clip of n equal frames
        with torch.no_grad(), shifted.clip_frames(n):
            got = shifted(frames)
            assert torch.allclose(got[n // 2], plain(frames[:1])[0], atol=1e-5)
            assert not torch.allclose(got[0], got[n // 2])  # the first frame reads zeros from before the clip
