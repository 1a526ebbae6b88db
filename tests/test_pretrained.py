"""Pretrained weights are strict: a file that does not fit the backbone is refused (the first-layer channel
adaptation and the classifier head aside) unless ``pretrained_strict: false``; the loading report is printed."""

from __future__ import annotations

import pytest
import timm
import torch

from eventtransact.models import VTN, SpatialEncoder


def _save(model: torch.nn.Module, path) -> dict:
    state = {k: v.clone() for k, v in model.state_dict().items()}
    torch.save(state, path)
    return state


@pytest.fixture(scope="module")
def vit_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "vit_tiny.pth"
    vit = timm.create_model("vit_tiny_patch16_224", pretrained=False, num_classes=10, in_chans=3, img_size=32,
                            patch_size=8, depth=2)
    return path, _save(vit, path)


def test_a_file_of_another_architecture_is_refused(vit_file, capsys):
    path, saved = vit_file
    with pytest.raises(ValueError, match="does not fit") as err:
        SpatialEncoder("resnet18", in_chans=2, img_size=32, pretrained_path=str(path))
    own = timm.create_model("resnet18", pretrained=False, num_classes=0, in_chans=2).state_dict()
    text = str(err.value)
    assert str(path) in text and "pretrained_strict" in text
    assert f"{len(own)} of the model's tensors are missing" in text
    assert f"{len(saved)} tensors in the file are not in the model" in text  # its head is not resnet's fc either


def test_a_vtn_refuses_the_misfit_too(vit_file):
    path, _ = vit_file
    with pytest.raises(ValueError, match="does not fit"):
        VTN("resnet18", num_classes=3, img_size=32, num_frames=4, attention_window=4, temporal_depth=1,
            pretrained_path=str(path))


def test_partial_loading_is_explicit_and_reported(vit_file, capsys):
    path, saved = vit_file
    enc = SpatialEncoder("resnet18", in_chans=2, img_size=32, pretrained_path=str(path), pretrained_strict=False)
    report = enc.load_report
    assert report.loaded == 0 and not report.fits
    assert len(report.missing_keys) == len(enc.model.state_dict())
    assert set(report.unexpected_keys) == set(saved)
    out = capsys.readouterr().out
    assert f"pretrained weights {path}: loaded 0 tensors" in out
    assert f"{len(report.missing_keys)} missing, {len(report.foreign_keys)} unexpected" in out


def test_a_file_missing_one_tensor_is_refused(tmp_path):
    vit = timm.create_model("vit_tiny_patch16_224", pretrained=False, num_classes=0, in_chans=2, img_size=32,
                            patch_size=8, depth=2)
    state = _save(vit, tmp_path / "full.pth")
    del state["blocks.1.mlp.fc2.weight"]
    torch.save(state, tmp_path / "cut.pth")
    kwargs = {"in_chans": 2, "img_size": 32, "model_kwargs": {"patch_size": 8, "depth": 2}}
    with pytest.raises(ValueError, match=r"1 of the model's tensors are missing from the file \(blocks.1.mlp.fc2"):
        SpatialEncoder("vit_tiny_patch16_224", pretrained_path=str(tmp_path / "cut.pth"), **kwargs)
    enc = SpatialEncoder("vit_tiny_patch16_224", pretrained_path=str(tmp_path / "full.pth"), **kwargs)
    assert enc.load_report.fits and enc.load_report.loaded == len(state) + 1


def test_the_known_adaptations_still_load_strictly(vit_file, capsys):
    """RGB -> 2 polarity channels and the classifier head left out: a fit, not a misfit."""
    path, saved = vit_file
    enc = SpatialEncoder("vit_tiny_patch16_224", in_chans=2, img_size=32, pretrained_path=str(path),
                         model_kwargs={"patch_size": 8, "depth": 2})
    report = enc.load_report
    assert report.fits and report.adapted_keys == ["patch_embed.proj.weight"]
    assert set(report.ignored_keys) == {"head.weight", "head.bias"}
    assert "0 missing, 0 unexpected, 0 mismatched" in capsys.readouterr().out
