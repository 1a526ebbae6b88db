"""The configs work from a clone: no path into the developers' shared folder, every class path importable,
and a config without a data folder says how to give one."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").rglob("*.yaml"))
MODEL_CONFIGS = sorted((ROOT / "configs" / "accuracy_latency" / "models").glob("*.yaml"))


def _class_paths(node) -> list[str]:
    if isinstance(node, dict):
        own = [node["class_path"]] if isinstance(node.get("class_path"), str) else []
        return own + [c for v in node.values() for c in _class_paths(v)]
    if isinstance(node, list):
        return [c for v in node for c in _class_paths(v)]
    return []


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: str(p.relative_to(ROOT / "configs")))
def test_config_stands_alone(path: Path) -> None:
    text = path.read_text()
    assert "shared/" not in text and "DESIGN.md" not in text, f"{path.name} points outside the repository"
    for cp in _class_paths(yaml.safe_load(text) or {}):
        module, _, name = cp.rpartition(".")
        assert hasattr(importlib.import_module(module), name), f"{path.name}: {cp} does not exist"


def test_folder_config_without_root_says_how_to_give_one() -> None:
    from eventtransact.data import EventFolderDataModule

    cfg = yaml.safe_load((ROOT / "configs" / "folder.yaml").read_text())
    init = dict(cfg["data"]["init_args"])
    init.pop("frames"), init.pop("spatial")
    assert "root" not in init
    with pytest.raises(ValueError, match=r"no data folder given: set data\.init_args\.root .*--data\.root PATH"):
        EventFolderDataModule(**init).prepare_data()


@pytest.mark.slow
@pytest.mark.parametrize("model", MODEL_CONFIGS, ids=lambda p: p.stem)
def test_model_configs_compose_with_the_data_configs(model: Path) -> None:
    """Each model of the accuracy-latency benchmark, after each data set's config, is a complete fit config."""
    import subprocess
    import sys

    for data in ("synthetic", "nmnist"):
        proc = subprocess.run([sys.executable, "-m", "eventtransact", "fit", "--config",
                               str(ROOT / "configs" / "accuracy_latency" / f"{data}.yaml"), "--config", str(model),
                               "--print_config"], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        printed = yaml.safe_load(proc.stdout)
        assert printed["model"]["model"]["class_path"] in ("eventtransact.models.VTN",
                                                           "eventtransact.models.VideoClassifier")


def _composed(base: str, added: str, root: Path) -> tuple[dict, dict]:
    """``eventtransact fit --config base --config added --print_config`` (data root ``root``), and ``base`` as read."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "eventtransact", "fit", "--config", str(ROOT / "configs" / base),
                           "--config", str(ROOT / "configs" / added), f"--data.init_args.root={root}",
                           "--print_config"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return yaml.safe_load(proc.stdout), yaml.safe_load((ROOT / "configs" / base).read_text())


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_the_3d_cnn_folder_config_composes_with_the_folder_config(tmp_path) -> None:
    """configs/folder_r3d.yaml after configs/folder.yaml: R3D-18 at 32x32, everything else the folder config's."""
    printed, folder = _composed("folder.yaml", "folder_r3d.yaml", tmp_path)
    assert printed["model"]["model"] == {"class_path": "eventtransact.models.VideoClassifier",
                                         "init_args": printed["model"]["model"]["init_args"]}
    assert printed["model"]["model"]["init_args"]["arch"] == "r3d_18" and printed["model"]["alpha"] == 0.0
    frames = printed["data"]["init_args"]["frames"]
    assert frames["img_size"] == 32 and frames["n_frames"] == folder["data"]["init_args"]["frames"]["n_frames"]
    assert printed["trainer"]["max_epochs"] == folder["trainer"]["max_epochs"]
    assert printed["data"]["init_args"]["spatial"]["scale"] == folder["data"]["init_args"]["spatial"]["scale"]


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_the_3d_cnn_nmnist_config_composes_with_the_nmnist_config(tmp_path) -> None:
    """configs/nmnist_r3d.yaml after configs/nmnist.yaml: R3D-18 fitted in bf16 with the fused AdamW, the N-MNIST
    clips and optimizer settings kept, at the schedule it was measured with (50 epochs, a validation tenth)."""
    printed, nmnist = _composed("nmnist.yaml", "nmnist_r3d.yaml", tmp_path)
    assert printed["model"]["model"]["class_path"] == "eventtransact.models.VideoClassifier"
    assert printed["model"]["model"]["init_args"]["arch"] == "r3d_18" and printed["model"]["alpha"] == 0.0
    assert printed["trainer"]["precision"] == "bf16-mixed"
    assert printed["data"]["init_args"]["frames"] == {**printed["data"]["init_args"]["frames"],
                                                      **nmnist["data"]["init_args"]["frames"]}
    assert nmnist["trainer"]["max_epochs"] == 100 and nmnist["data"]["init_args"]["val_fraction"] == 0.0
    assert printed["trainer"]["max_epochs"] == 50 and printed["trainer"]["limit_val_batches"] == 1.0
    assert printed["data"]["init_args"]["val_fraction"] == 0.1
    assert printed["model"]["label_smoothing"] == nmnist["model"]["label_smoothing"]
    # the one-kernel AdamW, added to the recipe's optimizer, whose settings are kept
    optimizer = printed["model"]["optimizer"]
    assert optimizer["class_path"] == nmnist["model"]["optimizer"]["class_path"] == "torch.optim.AdamW"
    assert optimizer["init_args"] == {**optimizer["init_args"], **nmnist["model"]["optimizer"]["init_args"],
                                      "fused": True}


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_the_pretraining_config_trains_the_folder_configs_vtn_on_the_synthetic_gestures(tmp_path) -> None:
    """configs/pretrain_synthetic.yaml after configs/synthetic.yaml: the VTN of configs/folder.yaml, every argument
    as that config sets it (so that ``--model.init_from`` carries every tensor but the classifier over), its frame
    size and clip length, the synthetic data kept."""
    import subprocess
    import sys

    printed, synthetic = _composed("synthetic.yaml", "pretrain_synthetic.yaml", tmp_path)
    proc = subprocess.run([sys.executable, "-m", "eventtransact", "fit", "--config", str(ROOT / "configs" / "folder.yaml"),
                           f"--data.init_args.root={tmp_path}", "--print_config"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    folder = yaml.safe_load(proc.stdout)
    vtn, want = printed["model"]["model"], folder["model"]["model"]
    assert vtn["class_path"] == want["class_path"] == "eventtransact.models.VTN"
    linked = {"num_classes"}  # from the data module: 7 gestures here, 3 classes there
    assert {k: v for k, v in vtn["init_args"].items() if k not in linked} == \
        {k: v for k, v in want["init_args"].items() if k not in linked}
    frames, want_frames = printed["data"]["init_args"]["frames"], folder["data"]["init_args"]["frames"]
    assert (frames["img_size"], frames["n_frames"]) == (want_frames["img_size"], want_frames["n_frames"])
    assert printed["data"]["class_path"] == synthetic["data"]["class_path"]
    assert printed["model"]["alpha"] == folder["model"]["alpha"] == 0.0
