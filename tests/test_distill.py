"""Knowledge distillation from a trained classifier (``model.distill_from``): the loss, the frozen teacher, the checks
on its classes and clips, and a fit that uses one without keeping it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from eventtransact.data.transforms import FrameSpec
from eventtransact.models import VTN
from eventtransact.training.checkpoint import CheckpointError, load_trained, read_checkpoint
from eventtransact.training.distill import Teacher, frame_differences, load_teacher
from eventtransact.training.losses import distillation_loss, event_contrastive_loss


def _vtn(num_classes: int = 3, seed: int = 0) -> VTN:
    torch.manual_seed(seed)
    return VTN("event_cnn_s", num_classes=num_classes, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
               attention_window=None, head_hidden=16)


def test_the_loss_is_t_squared_times_the_kl_of_the_softened_distributions() -> None:
    s = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 0.0]])
    t = torch.tensor([[0.0, 1.0, 0.0], [3.0, -2.0, 1.0]])
    T = 2.0
    expected = 0.0
    for i in range(2):  # by hand: sum_k p_t log(p_t / p_s), averaged over the batch, times T^2
        p_s = [math.exp(v / T) for v in s[i].tolist()]
        p_t = [math.exp(v / T) for v in t[i].tolist()]
        p_s = [v / sum(p_s) for v in p_s]
        p_t = [v / sum(p_t) for v in p_t]
        expected += sum(a * math.log(a / b) for a, b in zip(p_t, p_s, strict=True)) / 2
    assert distillation_loss(s, t, T).item() == pytest.approx(expected * T * T, rel=1e-6)
    assert distillation_loss(t, t, 3.0).item() == pytest.approx(0.0, abs=1e-7)  # the teacher's own logits: no loss


def test_the_loss_pulls_the_student_towards_the_teacher_and_checks_its_arguments() -> None:
    s = torch.zeros(1, 3, requires_grad=True)
    t = torch.tensor([[4.0, 0.0, 0.0]])
    distillation_loss(s, t, 1.0).backward()
    assert s.grad[0, 0] < 0 < s.grad[0, 1]  # a step against the gradient raises the teacher's class
    # at T = 1 the gradient is softmax(s) - softmax(t), as for a cross-entropy against the teacher's probabilities
    assert torch.allclose(s.grad, (F.softmax(s, -1) - F.softmax(t, -1)).detach(), atol=1e-6)
    with pytest.raises(ValueError, match="temperature must be > 0, got 0"):
        distillation_loss(s, t, 0.0)
    with pytest.raises(ValueError, match=r"student logits \(1, 3\) and teacher logits \(1, 4\) differ"):
        distillation_loss(s, torch.zeros(1, 4), 1.0)


def test_the_teacher_is_frozen_in_eval_mode_and_gives_float_logits() -> None:
    model = _vtn().train()
    teacher = Teacher(model, "bf16")
    clip = torch.rand(2, 4, 2, 16, 16, requires_grad=True)
    logits = teacher(clip)
    assert logits.shape == (2, 3) and logits.dtype == torch.float32 and not logits.requires_grad
    assert not model.training and not any(p.requires_grad for p in model.parameters())
    exact = Teacher(_vtn(), "32")(clip)
    assert torch.allclose(exact, _vtn().eval()(clip).logits, atol=1e-6)
    with torch.autocast("cpu", dtype=torch.bfloat16):  # a bf16-mixed fit: "32" still means float32
        assert torch.allclose(Teacher(_vtn(), "32")(clip), exact, atol=1e-6)
    assert torch.allclose(Teacher(_vtn(), "32")(clip.bfloat16()), _vtn().eval()(clip.bfloat16().float()).logits,
                          atol=1e-6)  # a bf16-true fit's clips meet the float32 teacher
    assert (logits - exact).abs().max() < 0.1  # bf16 rounding of the same model
    with pytest.raises(ValueError, match=r"teacher precision must be one of \['32', 'bf16'\], got '16'"):
        Teacher(model, "16")


def test_frame_differences_name_each_field() -> None:
    a = FrameSpec(n_frames=4, img_size=16)
    assert frame_differences(a, FrameSpec(n_frames=4, img_size=16)) == []
    assert frame_differences(a, FrameSpec(n_frames=4, img_size=32, rho_us=50_000.0)) == [
        "rho_us: teacher 25000.0, student 50000.0", "img_size: teacher 16, student 32"]


def test_module_arguments_are_checked() -> None:
    from eventtransact.training.module import EventTransAct

    with pytest.raises(ValueError, match="distill_weight must be in \\[0, 1\\], got 1.5"):
        EventTransAct(_vtn(), alpha=0.0, distill_weight=1.5)
    with pytest.raises(ValueError, match="distill_temperature must be > 0, got -1"):
        EventTransAct(_vtn(), alpha=0.0, distill_temperature=-1)
    with pytest.raises(ValueError, match="distill_precision must be one of"):
        EventTransAct(_vtn(), alpha=0.0, distill_precision="fp16")


def test_with_l_ec_the_distillation_term_is_kept() -> None:
    """``alpha > 0``: the loss is the distilled classification term plus ``alpha * L_EC``."""
    from eventtransact.training.module import EventTransAct

    def vtn(seed: int) -> VTN:
        torch.manual_seed(seed)
        return VTN("event_cnn_s", num_classes=3, img_size=16, num_frames=4, temporal_depth=1, temporal_heads=2,
                   attention_window=None, head_hidden=16, proj_dim=8)

    clip, y = torch.rand(3, 4, 2, 16, 16), torch.tensor([0, 2, 1])
    batch = {"clip": clip, "twin": torch.rand(3, 4, 2, 16, 16), "label": y}
    losses = {}
    for w in (0.0, 1.0):
        module = EventTransAct(vtn(1), alpha=0.5, distill_weight=w, distill_temperature=2.0).eval()
        module.teacher = Teacher(_vtn(seed=2))
        with pytest.warns(UserWarning, match="self.log"):
            losses[w] = module.training_step(batch, 0)
        logits = module(clip)
        feats = module.model.forward_features(torch.cat([clip, batch["twin"]]))
        z = module.model.project(feats)
        ec = event_contrastive_loss(z[:3], z[3:], tau=module.tau, **module.loss_kwargs)
        cls = F.cross_entropy(logits, y) if w == 0 else distillation_loss(logits, module.teacher(clip), 2.0)
        assert torch.allclose(losses[w], cls + 0.5 * ec, atol=1e-5)
    assert not torch.allclose(losses[0.0], losses[1.0])


def test_the_training_loss_mixes_cross_entropy_and_distillation() -> None:
    from eventtransact.training.module import EventTransAct

    module = EventTransAct(_vtn(seed=1), alpha=0.0, distill_weight=0.25, distill_temperature=3.0)
    module.teacher = Teacher(_vtn(seed=2))
    clip, y = torch.rand(3, 4, 2, 16, 16), torch.tensor([0, 2, 1])
    module.eval()  # no dropout: the two forward passes below agree
    with pytest.warns(UserWarning, match="self.log"):  # no trainer attached: logging is skipped
        loss = module.training_step({"clip": clip, "label": y}, 0)
    logits = module(clip)
    expected = 0.75 * F.cross_entropy(logits, y) + 0.25 * distillation_loss(logits, module.teacher(clip), 3.0)
    assert torch.allclose(loss, expected, atol=1e-6)


@pytest.fixture
def fit_args(tmp_path, synthetic_config, tiny_overrides) -> list[str]:
    return ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--checkpoint.monitor=null",
            "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=1", "--trainer.max_epochs=1",
            "--model.alpha=0"]


@pytest.mark.slow  # 20-40 s: fits (make test-slow)
def test_a_fit_distils_from_a_teacher_without_keeping_it(tmp_path, fit_args, capsys) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    teacher = Path(run_lightning_cli(fit_args).trainer.checkpoint_callback.last_model_path)
    student = run_lightning_cli([*fit_args, "--seed_everything=1", f"--model.distill_from={teacher}",
                                 "--model.distill_weight=0.5", "--model.distill_precision=bf16",
                                 "--trainer.log_every_n_steps=1"])
    assert f"distilling from {teacher} (weight 0.5, temperature 2.0, teacher in bf16)" in capsys.readouterr().out
    assert student.model.teacher is None  # released when the fit ends
    saved = read_checkpoint(student.trainer.checkpoint_callback.last_model_path)
    assert saved["distilled_from"] == {"path": str(teacher), "weight": 0.5, "temperature": 2.0, "precision": "bf16"}
    assert "distill_from" not in saved["hyper_parameters"]
    assert set(saved["state_dict"]) == set(read_checkpoint(teacher)["state_dict"])  # no teacher weights in it
    metrics = Path(student.trainer.logger.log_dir) / "metrics.csv"
    rows = list(csv.DictReader(metrics.open()))
    assert any(r.get("train/loss_kd") for r in rows) and any(r.get("train/teacher_acc") for r in rows)


def test_a_teacher_of_other_clips_or_classes_is_refused(tmp_path, fit_args) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    teacher = Path(run_lightning_cli(fit_args).trainer.checkpoint_callback.last_model_path)
    with pytest.raises(CheckpointError, match=r"teacher's clips differ from the student's \(rho_us: teacher .*, student 12345.0\)"):
        run_lightning_cli([*fit_args, f"--model.distill_from={teacher}", "--data.init_args.frames.rho_us=12345"])
    classes = list(load_trained(teacher).classes)
    with pytest.raises(CheckpointError, match="the teacher was trained on the classes .* the student trains on"):
        load_teacher(teacher, classes[::-1], None)
    assert isinstance(load_teacher(teacher, classes, None), Teacher)


def test_a_missing_teacher_fails_before_the_fit(tmp_path, fit_args) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    with pytest.raises(FileNotFoundError, match="model.distill_from: teacher checkpoint not found: .*nowhere.ckpt"):
        run_lightning_cli([*fit_args, f"--model.distill_from={tmp_path / 'nowhere.ckpt'}"])


@pytest.mark.slow  # about 60 s: two fits and a resume
def test_a_resumed_fit_loads_its_teacher_again(tmp_path, fit_args, capsys) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    teacher = Path(run_lightning_cli(fit_args).trainer.checkpoint_callback.last_model_path)
    args = [*fit_args, f"--model.distill_from={teacher}"]
    first = Path(run_lightning_cli(args).trainer.checkpoint_callback.last_model_path)
    capsys.readouterr()
    resumed = run_lightning_cli([*args, f"--ckpt_path={first}", "--trainer.max_epochs=2",
                                 "--trainer.log_every_n_steps=1"])
    assert f"distilling from {teacher}" in capsys.readouterr().out
    assert read_checkpoint(resumed.trainer.checkpoint_callback.last_model_path)["epoch"] == 1
    rows = list(csv.DictReader((Path(resumed.trainer.logger.log_dir) / "metrics.csv").open()))
    assert any(r.get("train/loss_kd") and r["epoch"] == "1" for r in rows)  # the resumed epoch was distilled too
    with pytest.raises(ValueError, match=f"resumes a checkpoint distilled from {teacher}, but model.distill_from is "
                                         "not given"):
        run_lightning_cli([*fit_args, f"--ckpt_path={first}", "--trainer.max_epochs=2"])
    run_lightning_cli([*fit_args, f"--ckpt_path={first}", "--trainer.max_epochs=2", "--model.distill_weight=0"])


def test_a_teacher_path_with_a_tilde_is_expanded(tmp_path, fit_args, monkeypatch) -> None:
    from eventtransact.commands.lightning import run_lightning_cli

    teacher = Path(run_lightning_cli(fit_args).trainer.checkpoint_callback.last_model_path)
    monkeypatch.setenv("HOME", str(teacher.parent))
    classes = list(load_trained(teacher).classes)
    assert load_teacher(f"~/{teacher.name}", classes, None).path == str(teacher)
