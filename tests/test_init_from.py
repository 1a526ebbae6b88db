"""Starting a fit from a trained model (``model.init_from``): what is carried over, what is left out and why, and
the files refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from eventtransact.models import VTN, VideoClassifier
from eventtransact.training.checkpoint import (
    CheckpointError,
    classifier_keys,
    init_from_checkpoint,
    read_checkpoint,
)


def _vtn(num_classes: int = 3, seed: int = 0) -> VTN:
    torch.manual_seed(seed)
    return VTN("event_cnn_s", num_classes=num_classes, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
               attention_window=None, head_hidden=16)


def _save(path: Path, model: torch.nn.Module, classes: list[str] | None) -> Path:
    ckpt = {"state_dict": {f"model.{k}": v for k, v in model.state_dict().items()}, "epoch": 3}
    if classes is not None:
        ckpt["EventFolderDataModule"] = {"classes": classes, "sensor_size": [16, 16]}
    torch.save(ckpt, path)
    return path


def _same(a: torch.nn.Module, b: torch.nn.Module, keys: list[str]) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return all(torch.equal(sa[k], sb[k]) for k in keys)


def test_classifier_keys_name_the_layer_that_gives_the_logits() -> None:
    assert classifier_keys(_vtn(num_classes=5)) == ["head.fc2.weight", "head.fc2.bias"]
    torch.manual_seed(0)  # a projection head as wide as the classes is not taken for the classifier
    vtn = VTN("event_cnn_s", num_classes=8, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
              attention_window=None, head_hidden=16, proj_dim=8)
    assert classifier_keys(vtn) == ["head.fc2.weight", "head.fc2.bias"]
    for arch, layer in (("r3d_18", "fc"), ("r2plus1d_18", "fc"), ("s3d", "classifier.1"), ("swin3d_t", "head")):
        model = VideoClassifier(arch, num_classes=4, num_frames=8, img_size=32)
        keys = classifier_keys(model)
        assert keys == [f"net.model.{layer}.weight", f"net.model.{layer}.bias"], arch
        assert model.state_dict()[keys[0]].shape[0] == 4  # its outputs are the classes
    with pytest.raises(ValueError, match="does not name its classifier"):
        classifier_keys(torch.nn.Linear(2, 3))


def test_the_same_classes_carry_over_every_tensor(tmp_path: Path) -> None:
    source, target = _vtn(seed=0), _vtn(seed=1)
    path = _save(tmp_path / "a.ckpt", source, ["walking", "standing_up", "clamp"])
    report = init_from_checkpoint(target, path, ["walking", "standing_up", "clamp"])
    keys = list(target.state_dict())
    assert report.loaded == report.total == len(keys) and report.classes_match
    assert not (report.classifier or report.new or report.mismatched or report.unused)
    assert _same(source, target, keys)


@pytest.mark.parametrize(("classes", "file_classes"), [
    (["a", "b", "c"], ["c", "b", "a"]),  # the same names in another order
    (["a", "b", "c"], None),  # the file does not say which classes it learnt
    (None, ["a", "b", "c"]),  # the new model's classes are not known
])
def test_other_classes_leave_the_classifier_fresh(tmp_path: Path, classes, file_classes) -> None:
    source, target = _vtn(seed=0), _vtn(seed=1)
    fresh = {k: v.clone() for k, v in target.state_dict().items()}
    report = init_from_checkpoint(target, _save(tmp_path / "a.ckpt", source, file_classes), classes)
    head = ["head.fc2.weight", "head.fc2.bias"]
    assert report.classifier == head and report.loaded == report.total - 2 and not report.classes_match
    rest = [k for k in fresh if k not in head]
    assert _same(source, target, rest)
    assert all(torch.equal(target.state_dict()[k], fresh[k]) for k in head)
    why = "the file records no classes" if file_classes is None else "trained on other classes"
    assert f"the classifier left out ({why})" in str(report)


def test_another_number_of_classes_and_excluded_keys(tmp_path: Path) -> None:
    source, target = _vtn(num_classes=7, seed=0), _vtn(num_classes=3, seed=1)
    path = _save(tmp_path / "a.ckpt", source, [str(i) for i in range(7)])
    report = init_from_checkpoint(target, path, ["x", "y", "z"], exclude=["temporal.*"])
    assert report.classifier == ["head.fc2.weight", "head.fc2.bias"] and not report.mismatched
    assert report.excluded and all(k.startswith("temporal.") for k in report.excluded)
    assert report.loaded == report.total - 2 - len(report.excluded)
    assert _same(source, target, [k for k in target.state_dict() if k.startswith("spatial.")])
    assert not _same(source, target, report.excluded)
    assert report.unused == 0  # the file's 7-class layer has a place (left out), nothing is foreign


def test_a_tensor_of_another_shape_is_reported_not_loaded(tmp_path: Path) -> None:
    source = _vtn(seed=0)
    torch.manual_seed(1)
    target = VTN("event_cnn_s", num_classes=3, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
                 attention_window=None, head_hidden=32)  # a wider hidden layer of the head
    report = init_from_checkpoint(target, _save(tmp_path / "a.ckpt", source, ["a", "b", "c"]), ["a", "b", "c"])
    assert any(m.startswith("head.fc1.weight: file (16, ") for m in report.mismatched)
    assert report.loaded + len(report.mismatched) == report.total
    assert "another shape" in str(report)


def test_refused_files(tmp_path: Path) -> None:
    target = _vtn()
    r3d = VideoClassifier("r3d_18", num_classes=3, num_frames=2, img_size=16)
    with pytest.raises(CheckpointError, match=r"only 0 % of the VTN's parameters fit it \(0 of"):
        init_from_checkpoint(target, _save(tmp_path / "r3d.ckpt", r3d, ["a", "b", "c"]), ["a", "b", "c"])
    torch.manual_seed(0)  # another encoder: a few small tensors of the heads match by name and shape, no more
    other = VTN("resnet10t", num_classes=3, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
                attention_window=None, head_hidden=16)
    with pytest.raises(CheckpointError, match="a checkpoint of another architecture"):
        init_from_checkpoint(target, _save(tmp_path / "other.ckpt", other, ["a", "b", "c"]), ["a", "b", "c"])
    bad = _vtn(seed=2)
    with torch.no_grad():
        bad.head.fc1.weight[0, 0] = float("nan")
    with pytest.raises(CheckpointError, match="non-finite"):
        init_from_checkpoint(target, _save(tmp_path / "nan.ckpt", bad, None), None)
    with pytest.raises(ValueError, match="init_exclude pattern 'tempral.\\*' matches no tensor"):
        init_from_checkpoint(target, tmp_path / "r3d.ckpt", None, exclude=["tempral.*"])
    with pytest.raises(FileNotFoundError):
        init_from_checkpoint(target, tmp_path / "missing.ckpt", None)
    torch.save({"optimizer": {"lr": 1.0}}, tmp_path / "opt.ckpt")
    with pytest.raises(CheckpointError, match="neither a checkpoint .* holds no tensors"):
        init_from_checkpoint(target, tmp_path / "opt.ckpt", None)


@pytest.mark.parametrize("wrap", [
    lambda sd: sd,  # the model's state dict
    lambda sd: {f"model.{k}": v for k, v in sd.items()},  # the Lightning module's
    lambda sd: {"state_dict": sd, "epoch": 1},  # under 'state_dict', no prefix
])
def test_a_plain_state_dict_is_read_too(tmp_path: Path, wrap) -> None:
    source, target = _vtn(seed=0), _vtn(seed=1)
    torch.save(wrap(source.state_dict()), tmp_path / "weights.pt")
    report = init_from_checkpoint(target, tmp_path / "weights.pt", ["a", "b", "c"])
    assert report.classifier and report.loaded == report.total - 2 and report.file_classes is None
    assert _same(source, target, [k for k in target.state_dict() if not k.startswith("head.fc2.")])


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_a_fit_starts_from_a_trained_checkpoint_and_records_it(tmp_path, synthetic_config, tiny_overrides, capsys):
    """The second fit starts from the first one's final weights (the same classes: every tensor), says so, stores the
    report in its checkpoints, and does not ask for the file again when its checkpoint is tested."""
    from eventtransact.commands.lightning import run_lightning_cli

    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--checkpoint.monitor=null",
            "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1", "--trainer.max_epochs=1"]
    first = run_lightning_cli(args)
    source = Path(first.trainer.checkpoint_callback.last_model_path)
    copy = tmp_path / "start.ckpt"
    copy.write_bytes(source.read_bytes())
    capsys.readouterr()
    # learning rate 0: the parameters stay where the file put them (batch-norm statistics still move)
    second = run_lightning_cli([*args, f"--model.init_from={copy}", "--model.optimizer.init_args.lr=0"])
    out = capsys.readouterr().out
    total = len(second.model.model.state_dict())
    assert f"initialised from {copy}: {total} of {total} tensors loaded" in out
    start = read_checkpoint(copy)["state_dict"]
    assert all(torch.equal(v, start[f"model.{k}"]) for k, v in second.model.model.named_parameters())
    saved = read_checkpoint(second.trainer.checkpoint_callback.last_model_path)
    assert saved["init_from"]["path"] == str(copy.resolve()) and saved["init_from"]["loaded"] == total
    assert "init_from" not in saved["hyper_parameters"]
    copy.unlink()  # a test of the new checkpoint does not need the file it started from, even when named again
    tested = run_lightning_cli(["test", "--config", str(synthetic_config), *tiny_overrides(tmp_path),
                                f"--ckpt_path={second.trainer.checkpoint_callback.last_model_path}",
                                f"--model.init_from={copy}", "--trainer.limit_test_batches=1"])
    assert tested.model.init_report is not None and tested.model.init_report.path == str(copy.resolve())


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_a_resumed_fit_keeps_its_own_weights_and_the_record(tmp_path, synthetic_config, tiny_overrides, capsys):
    """``fit --ckpt_path`` with ``init_from`` (as the printed resume command has it) restores the run's own weights,
    reads nothing else and keeps the first fit's record."""
    from eventtransact.commands.lightning import run_lightning_cli

    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--checkpoint.monitor=null",
            "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1", "--trainer.max_epochs=1"]
    start = Path(run_lightning_cli(args).trainer.checkpoint_callback.last_model_path)
    other = Path(run_lightning_cli([*args, "--seed_everything=1"]).trainer.checkpoint_callback.last_model_path)
    frozen = [*args, "--model.optimizer.init_args.lr=0"]
    run = Path(run_lightning_cli([*frozen, f"--model.init_from={start}"]).trainer.checkpoint_callback.last_model_path)
    capsys.readouterr()
    resumed = run_lightning_cli([*frozen, f"--model.init_from={other}", f"--ckpt_path={run}",
                                 "--trainer.max_epochs=2"])
    assert "initialised from" not in capsys.readouterr().out
    first = read_checkpoint(start)["state_dict"]
    assert all(torch.equal(v, first[f"model.{k}"]) for k, v in resumed.model.model.named_parameters())
    saved = read_checkpoint(resumed.trainer.checkpoint_callback.last_model_path)
    assert saved["epoch"] == 1 and saved["init_from"]["path"] == str(start.resolve())


def test_a_missing_init_from_fails_before_the_fit(tmp_path, synthetic_config, tiny_overrides) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    with pytest.raises(FileNotFoundError, match="model.init_from: checkpoint not found: .*nowhere.ckpt"):
        run_lightning_cli(["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path),
                           f"--model.init_from={tmp_path / 'nowhere.ckpt'}", "--trainer.fast_dev_run=true"])


def test_an_exclude_pattern_that_matches_nothing_fails_when_the_module_is_built() -> None:
    from eventtransact.training.module import EventTransAct

    with pytest.raises(ValueError, match="init_exclude pattern 'tempral.\\*' matches no tensor of the VTN"):
        EventTransAct(_vtn(), alpha=0.0, init_exclude=["tempral.*"])
    assert EventTransAct(_vtn(), alpha=0.0, init_exclude=["temporal.*"]).init_exclude == ["temporal.*"]
