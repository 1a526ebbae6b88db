"""Hostile and broken files: a checkpoint or a split pickle that would run code on load is refused
without running it; a checkpoint lacking what the model needs, or holding NaN weights, is a clear error."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from eventtransact.data.transforms import EventAugment, EventCutMix, FrameSpec, SpatialAugment
from eventtransact.models import VTN
from eventtransact.training.checkpoint import CheckpointError, load_trained, read_checkpoint

CLASSES = ["a", "b", "c"]


class _Payload:
    """Unpickling this creates ``marker``: what a crafted file would do with any code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))  # opening for writing creates the file


def _vtn() -> VTN:
    torch.manual_seed(0)
    return VTN("resnet10t", num_classes=len(CLASSES), img_size=32, num_frames=4, attention_window=4,
               temporal_depth=1, proj_dim=None)


def _checkpoint(frames=None) -> dict:
    """A checkpoint laid out as ``eventtransact fit`` writes it (see a real one's keys)."""
    model = _vtn()
    return {
        "epoch": 0,
        "state_dict": {f"model.{k}": v for k, v in model.state_dict().items()},
        "vtn_config": dict(model.config),
        "hyper_parameters": {"alpha": 1.0, "class_names": None},
        "datamodule_hyper_parameters": {
            "_class_path": "eventtransact.data.SyntheticGesturesDataModule",
            "frames": frames if frames is not None else {"n_frames": 4, "spacing_us": 100000.0,
                                                         "rho_us": 50000.0, "img_size": 32},
        },
        "SyntheticGesturesDataModule": {"classes": list(CLASSES), "sensor_size": [32, 32]},
    }


def test_a_valid_checkpoint_loads(tmp_path):
    path = tmp_path / "ok.ckpt"
    torch.save(_checkpoint(), path)
    trained = load_trained(path)
    assert trained.classes == tuple(CLASSES) and trained.sensor_size == (32, 32)
    assert trained.frames == FrameSpec(n_frames=4, spacing_us=100000.0, rho_us=50000.0, img_size=32)


def test_a_checkpoint_of_a_data_module_made_in_python_loads(tmp_path):
    """``save_hyperparameters`` keeps the dataclasses and a pathlib root: the allow-list admits them."""
    ckpt = _checkpoint(frames=FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32))
    dm_hp = ckpt["datamodule_hyper_parameters"]
    dm_hp.pop("_class_path")
    dm_hp.update(root=Path(tmp_path), twin=EventAugment(), spatial=SpatialAugment(), mix=EventCutMix(prob=0.3))
    torch.save(ckpt, tmp_path / "py.ckpt")
    assert load_trained(tmp_path / "py.ckpt").frames.n_frames == 4
    back = read_checkpoint(tmp_path / "py.ckpt")["datamodule_hyper_parameters"]
    assert back["root"] == Path(tmp_path) and back["mix"] == EventCutMix(prob=0.3)


@pytest.mark.parametrize("where", ["top", "hyper_parameters", "state_dict"])
def test_a_code_payload_in_a_checkpoint_does_not_run(tmp_path, where):
    marker = tmp_path / "ran"
    ckpt = _checkpoint()
    if where == "top":
        ckpt["extra"] = _Payload(marker)
    elif where == "hyper_parameters":
        ckpt["datamodule_hyper_parameters"]["frames"] = _Payload(marker)
    else:
        ckpt["state_dict"]["model.evil"] = _Payload(marker)
    path = tmp_path / "evil.ckpt"
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match="refused to load") as err:
        load_trained(path)
    assert not marker.exists(), "loading the checkpoint ran the payload"
    assert str(path) in str(err.value) and "open" in str(err.value)  # the file and the refused global


@pytest.mark.parametrize("command", ["export", "stream", "show-errors"])
def test_commands_refuse_a_payload_checkpoint(tmp_path, command):
    marker = tmp_path / "ran"
    ckpt = _checkpoint()
    ckpt["extra"] = _Payload(marker)
    path = tmp_path / "evil.ckpt"
    torch.save(ckpt, path)
    rec = tmp_path / "rec.npy"
    cfg = tmp_path / "cfg.yaml"  # exists (the config is resolved first), never read: the checkpoint is refused before
    cfg.write_text("data: {}\n")
    args = {
        "export": ["--ckpt_path", str(path), "--output", str(tmp_path / "m.pt")],
        "stream": ["--ckpt_path", str(path), "--input", str(rec)],
        "show-errors": ["--ckpt_path", str(path), "--config", str(cfg)],
    }[command]
    proc = subprocess.run([sys.executable, "-m", "eventtransact", command, *args], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert not marker.exists(), f"`eventtransact {command}` ran the payload"
    assert proc.returncode != 0
    assert "refused to load" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]


@pytest.mark.parametrize(
    "drop, named",
    [
        (("datamodule_hyper_parameters", "frames"), "frames"),
        (("datamodule_hyper_parameters",), "datamodule_hyper_parameters"),
        (("SyntheticGesturesDataModule", "classes"), "classes"),
        (("SyntheticGesturesDataModule", "sensor_size"), "sensor_size"),
        (("SyntheticGesturesDataModule",), "DataModule"),
        (("state_dict",), "state_dict"),
        (("vtn_config",), "vtn_config"),
    ],
)
def test_a_missing_entry_is_named_not_defaulted(tmp_path, drop, named):
    ckpt = _checkpoint()
    parent = ckpt
    for key in drop[:-1]:
        parent = parent[key]
    del parent[drop[-1]]
    path = tmp_path / "partial.ckpt"
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match=named) as err:
        load_trained(path)
    assert str(path) in str(err.value)


def test_classes_that_do_not_match_the_head_are_an_error(tmp_path):
    ckpt = _checkpoint()
    ckpt["SyntheticGesturesDataModule"]["classes"] = ["only", "two"]
    torch.save(ckpt, tmp_path / "c.ckpt")
    with pytest.raises(CheckpointError, match="2 classes, the model has 3"):
        load_trained(tmp_path / "c.ckpt")


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_weights_are_refused_naming_the_tensor(tmp_path, bad):
    ckpt = _checkpoint()
    name = next(k for k, v in ckpt["state_dict"].items() if v.is_floating_point() and v.numel() > 1)
    ckpt["state_dict"][name] = ckpt["state_dict"][name].clone()
    ckpt["state_dict"][name].view(-1)[1] = bad
    torch.save(ckpt, tmp_path / "nan.ckpt")
    with pytest.raises(CheckpointError, match="non-finite") as err:
        load_trained(tmp_path / "nan.ckpt")
    assert name.removeprefix("model.") in str(err.value)


# -- the N-EPIC-Kitchens split pickles ------------------------------------------------------------


def _nepic_root(tmp_path: Path) -> Path:
    root = tmp_path / "nepic"
    (root / "voxels_xy_3" / "P08_01").mkdir(parents=True)
    return root


def test_a_code_payload_in_a_split_pickle_does_not_run(tmp_path):
    pytest.importorskip("pandas")
    from eventtransact.data.nepic_kitchens import NEPICKitchensDataModule

    root = _nepic_root(tmp_path)
    marker = tmp_path / "ran"
    with open(root / "D1_train.pkl", "wb") as f:
        pickle.dump({"video_id": _Payload(marker)}, f)
    dm = NEPICKitchensDataModule(root=str(root))
    with pytest.raises(ValueError, match="refused") as err:
        dm._table("D1", "train")
    assert not marker.exists(), "reading the split pickle ran the payload"
    assert "D1_train.pkl" in str(err.value) and "open" in str(err.value)


def test_the_real_split_pickles_read_with_the_restricted_unpickler(shared_data):
    pd = pytest.importorskip("pandas")
    from eventtransact.data.nepic_kitchens import read_split_pickle

    folder = shared_data / "n_epic_kitchens_annotations"
    rows = {}
    for path in sorted(folder.glob("D?_*.pkl")):
        df = read_split_pickle(path)
        pd.testing.assert_frame_equal(df, pd.read_pickle(path))
        rows[path.stem] = len(df)
    assert rows == {"D1_train": 1543, "D1_test": 435, "D2_train": 2495, "D2_test": 750,
                    "D3_train": 3897, "D3_test": 974}


def test_a_split_table_written_by_this_pandas_reads_back(tmp_path):
    pd = pytest.importorskip("pandas")
    from eventtransact.data.nepic_kitchens import read_split_pickle

    df = pd.DataFrame({"video_id": ["P08_01", "P08_02"], "narration": ["take cup", "open tap"],
                       "start_frame": [10, 50], "stop_frame": [40, 90], "verb_class": [0, 2]})
    df.to_pickle(tmp_path / "D1_test.pkl")
    pd.testing.assert_frame_equal(read_split_pickle(tmp_path / "D1_test.pkl"), df)
