"""Training: overfitting a few clips, the CLI's fit/test on the synthetic config, and resuming."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from eventtransact.data import FrameSpec, SyntheticGesturesDataModule
from eventtransact.models import VTN
from eventtransact.training.module import EventTransAct
from eventtransact.training.schedules import ramp

REPO = Path(__file__).resolve().parents[1]


def test_overfits_a_batch(tmp_path):
    torch.manual_seed(0)
    dm = SyntheticGesturesDataModule(
        root=str(tmp_path), sensor_size=(32, 32), train_per_class=1, val_per_class=1, test_per_class=1,
        frames=FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32), batch_size=7,
    )
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    model = VTN("vit_tiny_patch16_224", num_classes=7, img_size=32, num_frames=4, attention_window=4,
                backbone_kwargs={"patch_size": 8, "depth": 2}, head_dropout=0.0, dropout=0.0)
    module = EventTransAct(model, alpha=1.0)
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    losses = []
    for step in range(40):
        opt.zero_grad()
        loss = module.training_step(batch, step)
        loss.backward()
        opt.step()
        losses.append(float(loss))
    assert losses[-1] < 0.5 * losses[0]
    module.eval()
    with torch.no_grad():
        pred = module(batch["clip"]).argmax(-1)
    assert torch.equal(pred, batch["label"])


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run([sys.executable, "-m", "eventtransact", *args], cwd=cwd, capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_cli_fit_then_test(tmp_path, synthetic_config, tiny_overrides):
    """A one-batch fit, then `test` on its checkpoint (a fast_dev_run writes none: see test_runs.py)."""
    proc = _cli(["fit", "--config", str(synthetic_config), "--trainer.max_epochs=1", "--trainer.limit_train_batches=1",
                 "--trainer.limit_val_batches=1", *tiny_overrides(tmp_path)], tmp_path)
    assert "run folder:" in proc.stdout
    ckpts = list(tmp_path.rglob("last.ckpt"))
    assert ckpts, proc.stdout[-2000:]
    proc = _cli(["test", "--config", str(synthetic_config), f"--ckpt_path={ckpts[0]}", *tiny_overrides(tmp_path)], tmp_path)
    assert "test/acc" in proc.stdout
    assert list(tmp_path.rglob("confusion_matrix.png")) and list(tmp_path.rglob("confusion_matrix.csv"))
    # a test-time option on the command line holds over the checkpoint's hyperparameters (LightningCLI reads them back)
    before = set(tmp_path.rglob("predictions.csv"))
    _cli(["test", "--config", str(synthetic_config), f"--ckpt_path={ckpts[0]}", "--model.test_shifts=[[0,0],[3,0]]",
          *tiny_overrides(tmp_path)], tmp_path)
    (shifted,) = set(tmp_path.rglob("predictions.csv")) - before
    assert yaml.safe_load((shifted.parent / "config.yaml").read_text())["model"]["test_shifts"] == [[0, 0], [3, 0]]
    assert shifted.read_text() != next(iter(before)).read_text()
    # a checkpoint that holds the option among its hyperparameters (as earlier versions saved it) does not override it
    old = torch.load(ckpts[0], weights_only=False)
    old["hyper_parameters"]["test_shifts"] = None
    torch.save(old, tmp_path / "old.ckpt")
    before = set(tmp_path.rglob("predictions.csv"))
    _cli(["test", "--config", str(synthetic_config), f"--ckpt_path={tmp_path / 'old.ckpt'}",
          "--model.test_shifts=[[0,0],[3,0]]", *tiny_overrides(tmp_path)], tmp_path)
    (again,) = set(tmp_path.rglob("predictions.csv")) - before
    assert yaml.safe_load((again.parent / "config.yaml").read_text())["model"]["test_shifts"] == [[0, 0], [3, 0]]
    assert again.read_text() == shifted.read_text()


def test_cli_fit_with_event_cutmix(tmp_path, synthetic_config, tiny_overrides):
    """``data.mix`` from the command line: a one-batch fit (with L_EC, so both views come from mixed events)."""
    proc = _cli(["fit", "--config", str(synthetic_config), "--trainer.max_epochs=1", "--trainer.limit_train_batches=1",
                 "--trainer.limit_val_batches=1", "--data.init_args.mix={prob: 1.0, area: [0.2, 0.5]}",
                 *tiny_overrides(tmp_path)], tmp_path)
    assert "run folder:" in proc.stdout
    hparams = next(tmp_path.rglob("hparams.yaml")).read_text()
    assert "mix" in hparams and "0.2" in hparams


def test_describe_command(shared_data):
    proc = _cli(["describe", str(shared_data / "dvs128_human_actions" / "alex_walking_again.aedat")], REPO)
    assert "19,182" in proc.stdout and "128 x 128" in proc.stdout


def test_resume_continues_the_same_run(tmp_path, synthetic_config, tiny_overrides):
    """1 epoch + resume to 2 epochs gives the same weights as 2 epochs straight (no dropout), in the same
    run folder, whose metrics.csv keeps the first epoch's rows."""
    from eventtransact.commands.lightning import run_lightning_cli

    common = [
        "--config", str(synthetic_config), *tiny_overrides(tmp_path),
        "--model.model.init_args.dropout=0.0", "--model.model.init_args.head_dropout=0.0",
        "--model.model.init_args.backbone_kwargs={drop_rate: 0.0}",
        "--trainer.limit_val_batches=1",
    ]
    straight = run_lightning_cli(["fit", *common, "--trainer.max_epochs=2",
                                  "--trainer.logger.init_args.name=straight"])
    first = run_lightning_cli(["fit", *common, "--trainer.max_epochs=1", "--trainer.logger.init_args.name=resumed"])
    last = Path(first.trainer.checkpoint_callback.last_model_path)
    first_rows = (last.parent.parent / "metrics.csv").read_text().splitlines()
    resumed = run_lightning_cli(["fit", *common, "--trainer.max_epochs=2", f"--ckpt_path={last}",
                                 "--trainer.logger.init_args.name=resumed"])
    assert resumed.trainer.global_step == straight.trainer.global_step
    assert Path(resumed.trainer.log_dir) == last.parent.parent  # the same run folder
    rows = (last.parent.parent / "metrics.csv").read_text().splitlines()
    assert rows[: len(first_rows)] == first_rows  # every earlier row kept, the resumed epoch appended
    assert rows == (Path(straight.trainer.log_dir) / "metrics.csv").read_text().splitlines()
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=k)


def _logged(metrics_csv: Path, key: str) -> list[float]:
    import csv

    return [float(r[key]) for r in csv.DictReader(metrics_csv.open()) if r.get(key)]


@pytest.mark.slow
def test_ddp_on_two_cpu_processes(tmp_path, synthetic_config, tiny_overrides):
    """Scale-out through Lightning: 2 CPU processes, recordings sharded, metrics reduced over processes.

    7 validation recordings split 4 / 3 over the processes (no padding): the reduced ``val/acc`` and
    ``val/loss`` of a 2-process validation must equal a 1-process validation of the same checkpoint, and so
    must the figures of a 2-process test (7 test recordings, 4 / 3).
    """
    ddp = ["--trainer.strategy=ddp", "--trainer.devices=2", "--trainer.accelerator=cpu"]
    proc = _cli(["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.max_epochs=1", *ddp], tmp_path)
    assert "best checkpoint" in proc.stdout
    assert "GLOBAL_RANK: 1" in proc.stdout + proc.stderr
    best = next(tmp_path.rglob("best.ckpt"))
    fit_csv = best.parent.parent / "metrics.csv"
    fit_val = _logged(fit_csv, "val/acc")
    assert len(fit_val) == 1
    results = {}
    for name, extra in (("one", ["--trainer.devices=1"]), ("two", ddp)):
        save = tmp_path / f"validate_{name}"
        over = [a for a in tiny_overrides(tmp_path) if not a.startswith("--trainer.logger.init_args.save_dir")]
        _cli(["validate", "--config", str(synthetic_config), *over, f"--trainer.logger.init_args.save_dir={save}",
              f"--ckpt_path={best}", *extra], tmp_path)
        csv_path = next(save.rglob("metrics.csv"))
        results[name] = (_logged(csv_path, "val/acc")[0], _logged(csv_path, "val/loss")[0])
    assert results["one"][0] == pytest.approx(results["two"][0], abs=1e-6)
    assert results["one"][1] == pytest.approx(results["two"][1], rel=1e-4)
    assert results["one"][0] == pytest.approx(fit_val[0], abs=1e-6)
    reports = {}
    for name, extra in (("one", ["--trainer.devices=1"]), ("two", ddp)):  # the test: every sample counted once
        save = tmp_path / f"test_{name}"
        over = [a for a in tiny_overrides(tmp_path) if not a.startswith("--trainer.logger.init_args.save_dir")]
        _cli(["test", "--config", str(synthetic_config), *over, f"--trainer.logger.init_args.save_dir={save}",
              f"--ckpt_path={best}", *extra], tmp_path)
        reports[name] = json.loads(next(save.rglob("test_report.json")).read_text())
        reports[name]["logged"] = _logged(next(save.rglob("metrics.csv")), "test/acc")[0]
    one, two = reports["one"], reports["two"]
    # 7 test recordings split 4 / 3 by the data module's ShardSampler: none repeated, none lost
    assert two["samples"] == one["samples"] == 7 and one["repeated_samples"] == two["repeated_samples"] == 0
    assert two["sample"] == one["sample"] and two["logged"] == pytest.approx(one["logged"], abs=1e-6)


@pytest.mark.slow
def test_bf16_and_gradient_accumulation_from_the_config(tmp_path, synthetic_config, tiny_overrides):
    proc = _cli(["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.max_epochs=1",
                 "--trainer.precision=bf16-mixed", "--trainer.accumulate_grad_batches=2"], tmp_path)
    assert "best checkpoint" in proc.stdout


def test_alpha_ramps_over_its_warm_up_epochs():
    assert [ramp(1.0, 2.0, e) for e in (0.0, 0.5, 1.0, 2.0, 7.0)] == [0.0, 0.25, 0.5, 1.0, 1.0]
    assert ramp(0.3, 0.0, 0.0) == 0.3  # no warm-up: the full weight from the first step
    model = VTN("vit_tiny_patch16_224", num_classes=3, img_size=32, num_frames=4, backbone_kwargs={"patch_size": 8,
                "depth": 1})
    module = EventTransAct(model, alpha=1.0, alpha_warmup_epochs=2.0)
    assert module._alpha_now(0) == 0.0  # epoch 0, no trainer: one batch per epoch
    with pytest.raises(ValueError, match="alpha_warmup_epochs"):
        EventTransAct(model, alpha=1.0, alpha_warmup_epochs=-1)


def test_frame_norm_statistics_follow_the_weights(tmp_path):
    """``frame_norm: batch``: the module adds :class:`FrameNormCalibration`, so the checkpoint written at an epoch's
    end holds the plain mean of the frame embeddings under the final weights, not a running average that lags
    behind them (ViT embeddings drift by several standard deviations within an epoch)."""
    import lightning as L

    from eventtransact.training.callbacks import FrameNormCalibration
    from eventtransact.training.checkpoint import load_trained

    torch.manual_seed(0)
    dm = SyntheticGesturesDataModule(
        root=str(tmp_path), sensor_size=(32, 32), train_per_class=2, val_per_class=1, test_per_class=1,
        frames=FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=32), batch_size=7, num_workers=0,
        make_twin=False,
    )
    model = VTN("vit_tiny_patch16_224", num_classes=7, img_size=32, num_frames=4, attention_window=4,
                backbone_kwargs={"patch_size": 8, "depth": 2}, frame_norm="batch")
    module = EventTransAct(model, alpha=0.0, optimizer=lambda p: torch.optim.AdamW(p, lr=1e-2))
    assert [type(c) for c in module.configure_callbacks()] == [FrameNormCalibration]
    trainer = L.Trainer(max_epochs=2, accelerator="cpu", logger=False, enable_progress_bar=False,
                        enable_model_summary=False, default_root_dir=tmp_path, limit_val_batches=0,
                        callbacks=[L.pytorch.callbacks.ModelCheckpoint(dirpath=tmp_path / "ckpt", save_last=True)])
    trainer.fit(module, datamodule=dm)
    norm = model.frame_norm.norm
    assert int(norm.num_batches_tracked) == 2  # recomputed over both training batches after the last step
    dm.setup("fit")
    with torch.no_grad():
        model.eval()
        emb = torch.cat([model.forward_features(b["clip"]).flatten(0, 1) for b in dm.train_dataloader()])
    # the training set's clips are drawn afresh (random windows), so the mean is close, not equal
    spread = emb.std(0)
    assert ((norm.running_mean - emb.mean(0)).abs() / spread).median() < 0.5
    saved = load_trained(tmp_path / "ckpt" / "last.ckpt").model.frame_norm.norm
    torch.testing.assert_close(saved.running_mean, norm.running_mean)
