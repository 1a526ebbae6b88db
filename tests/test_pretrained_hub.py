"""ImageNet weights through timm's hub mechanism (pretrained: true), against a fake local hub cache (no network)."""

from __future__ import annotations

import json
import socket

import pytest
import timm
import torch
from huggingface_hub import constants
from safetensors.torch import save_file
from timm.models import adapt_input_conv

from eventtransact.models import VTN
from eventtransact.models.hub import PretrainedUnavailableError, resolve_pretrained
from eventtransact.models.vtn import SpatialEncoder
from eventtransact.training.callbacks import REPORT_NAME, write_report

COMMIT = "0123456789abcdef0123456789abcdef01234567"


@pytest.fixture
def hub(tmp_path, monkeypatch):
    """An empty hub cache under HF_HOME=tmp, offline; ``hub(repo, state)`` lays out one repository."""
    home = tmp_path / "hf"
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(home / "hub"))  # read at import; set for this process
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)

    def add(repo: str, state: dict[str, torch.Tensor]) -> None:
        folder = home / "hub" / ("models--" + repo.replace("/", "--"))
        (folder / "snapshots" / COMMIT).mkdir(parents=True)
        (folder / "refs").mkdir()
        (folder / "refs" / "main").write_text(COMMIT)
        save_file({k: v.contiguous() for k, v in state.items()}, str(folder / "snapshots" / COMMIT / "model.safetensors"))

    return add


def _imagenet_state(name: str, seed: int = 0) -> dict[str, torch.Tensor]:
    torch.manual_seed(seed)
    return timm.create_model(name, pretrained=False).state_dict()  # 3 channels, 1000 classes, 224 px


def test_resolve_names():
    assert resolve_pretrained("vit_base_patch16_224", True).hub_id == "timm/vit_base_patch16_224.augreg2_in21k_ft_in1k"
    src = resolve_pretrained("vit_base_patch16_224", "timm/vit_base_patch16_224.augreg_in21k@abc")
    assert (src.architecture, src.hub_id, src.revision) == ("vit_base_patch16_224", "timm/vit_base_patch16_224.augreg_in21k", "abc")
    assert resolve_pretrained("resnet10t", "resnet10t.c3_in1k").hub_id == "timm/resnet10t.c3_in1k"
    with pytest.raises(ValueError, match="another architecture"):
        resolve_pretrained("resnet10t", "resnet18.a1_in1k")


def test_resnet_from_hub_cache_adapts_first_conv(hub, tmp_path):
    state = _imagenet_state("resnet10t")
    hub("timm/resnet10t.c3_in1k", state)
    enc = SpatialEncoder("resnet10t", in_chans=2, img_size=64, pretrained=True)
    own = enc.model.state_dict()
    torch.testing.assert_close(own["layer1.0.conv1.weight"], state["layer1.0.conv1.weight"])
    torch.testing.assert_close(own["conv1.0.weight"], adapt_input_conv(2, state["conv1.0.weight"]))
    report = enc.load_report
    assert report.adapted_keys == ["conv1.0.weight"]
    assert set(report.ignored_keys) == {"fc.weight", "fc.bias"} and report.fits
    assert report.loaded == len(own) and not report.missing_keys
    assert report.path.endswith(f"models--timm--resnet10t.c3_in1k/snapshots/{COMMIT}/model.safetensors")
    assert enc.forward_frames(torch.rand(2, 2, 64, 64)).shape == (2, enc.embed_dim)


def test_vtn_vit_from_named_hub_repo_resamples_pos_embed(hub, tmp_path):
    state = _imagenet_state("vit_tiny_patch16_224", seed=1)
    hub("someone/vit-tiny-events", state)
    vtn = VTN("vit_tiny_patch16_224", num_classes=3, img_size=64, num_frames=2, temporal_heads=3, head_hidden=16,
              proj_dim=None, pretrained="someone/vit-tiny-events")
    assert vtn.config["pretrained"] == "someone/vit-tiny-events"
    own = vtn.spatial.model.state_dict()
    torch.testing.assert_close(own["blocks.0.attn.qkv.weight"], state["blocks.0.attn.qkv.weight"])
    assert set(vtn.load_report.adapted_keys) == {"patch_embed.proj.weight", "pos_embed"}
    assert own["pos_embed"].shape == (1, 1 + 4 * 4, 192)
    path = write_report(vtn, tmp_path / "run")
    data = json.loads(path.read_text())
    assert path.name == REPORT_NAME and data["spatial"]["adapted_keys"] == vtn.load_report.adapted_keys
    assert data["spatial"]["fits"] is True


def test_random_weights_write_no_report(tmp_path):
    vtn = VTN("resnet10t", num_classes=3, img_size=32, num_frames=2, temporal_heads=1, head_hidden=8, proj_dim=None)
    assert vtn.load_report is None and write_report(vtn, tmp_path) is None
    assert not (tmp_path / REPORT_NAME).exists()


def test_offline_error_names_file_cache_and_key(hub):
    with pytest.raises(PretrainedUnavailableError) as err:
        SpatialEncoder("resnet10t", in_chans=2, pretrained=True)
    msg = str(err.value)
    assert "https://huggingface.co/timm/resnet10t.c3_in1k/resolve/main/model.safetensors" in msg
    assert f"{constants.HF_HUB_CACHE}/models--timm--resnet10t.c3_in1k/snapshots/<commit>/model.safetensors" in msg
    assert "refs/main" in msg and "pretrained_path" in msg and "model.model.init_args.pretrained" in msg


@pytest.mark.slow  # the hub client retries with back-off for about 50 s before it gives up
def test_unreachable_hub_is_the_same_error(tmp_path, monkeypatch):
    with socket.socket() as s:  # a port nobody listens on: the connection is refused at once
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(constants, "ENDPOINT", f"http://127.0.0.1:{port}")
    monkeypatch.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", f"http://127.0.0.1:{port}" + "/{repo_id}/resolve/{revision}/{filename}")
    monkeypatch.setattr(constants, "HF_HUB_ETAG_TIMEOUT", 2)
    monkeypatch.setattr(constants, "HF_HUB_DOWNLOAD_TIMEOUT", 2)
    with pytest.raises(PretrainedUnavailableError, match="could not be fetched"):
        SpatialEncoder("resnet10t", in_chans=2, pretrained=True)


def test_pretrained_and_path_together_refused(tmp_path):
    with pytest.raises(ValueError, match="both name weights"):
        SpatialEncoder("resnet10t", pretrained=True, pretrained_path=str(tmp_path / "w.pth"))


def test_load_trained_never_fetches(hub, tmp_path):
    """A checkpoint of a pretrained VTN rebuilds offline with an empty hub cache: weights come from it."""
    from eventtransact.training.checkpoint import load_trained

    hub("timm/resnet10t.c3_in1k", _imagenet_state("resnet10t"))
    vtn = VTN("resnet10t", num_classes=2, img_size=32, num_frames=2, temporal_heads=1, head_hidden=8,
              proj_dim=None, pretrained=True)
    ckpt = {"vtn_config": vtn.config, "state_dict": {f"model.{k}": v for k, v in vtn.state_dict().items()},
            "datamodule_hyper_parameters": {"frames": {"n_frames": 2, "img_size": 32}},
            "SyntheticGesturesDataModule": {"classes": ["a", "b"], "sensor_size": [32, 32]}}
    torch.save(ckpt, tmp_path / "m.ckpt")
    import shutil

    shutil.rmtree(constants.HF_HUB_CACHE)  # a fetch would now fail
    trained = load_trained(tmp_path / "m.ckpt")
    assert trained.model.load_report is None
    torch.testing.assert_close(trained.model.spatial.model.state_dict()["conv1.0.weight"],
                               vtn.spatial.model.state_dict()["conv1.0.weight"])


@pytest.mark.parametrize("name", ["dvs_gesture_10", "dvs_gesture_11", "nepic_d1", "nepic_d1_d2", "nepic_d1_d3", "vtn_vit_b"])
def test_paper_configs_use_imagenet_vit_b(name):
    from pathlib import Path

    import yaml

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / f"{name}.yaml").read_text())
    args = cfg["model"]["model"]["init_args"]
    assert args["backbone"] == "vit_base_patch16_224" and args["pretrained"] is True and args["pretrained_path"] is None
