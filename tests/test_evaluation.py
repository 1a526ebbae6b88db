"""Validation that a constant predictor cannot win: stratified splits, the class-coverage warning,
balanced accuracy, the class-balanced sampler, k-fold assignment and window/recording test figures."""

from __future__ import annotations

import json
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from eventtransact.data import EventFolderDataModule, FrameSpec, Recording
from eventtransact.data.dataset import BalancedEpochSampler
from eventtransact.data.splits import SplitWarning, check_class_coverage, seeded_split, stratified_folds
from eventtransact.training.reports import (
    balanced_accuracy,
    class_accuracies,
    confusion,
    evaluation_report,
    write_report,
)

HUMAN = {"walking": "walking", "standing_up": "standing_up", "clamp": "clamp"}
SMALL = FrameSpec(n_frames=2, spacing_us=200_000, rho_us=100_000, img_size=16)


def human_folder(shared_data: Path, tmp_path: Path, **kw) -> EventFolderDataModule:
    return EventFolderDataModule(
        root=str(shared_data / "dvs128_human_actions"), class_from="filename", classes=list(HUMAN),
        class_patterns=HUMAN, cache_dir=str(tmp_path / "cache"), frames=SMALL, **kw)


def test_balanced_accuracy_by_hand() -> None:
    # true: 4 x class 0, 1 x class 1, 1 x class 2; a constant "0" is right 4 / 6 times
    labels = torch.tensor([0, 0, 0, 0, 1, 2])
    preds = torch.zeros(6, dtype=torch.long)
    cm = confusion(labels, preds, 3)
    assert cm.tolist() == [[4, 0, 0], [1, 0, 0], [1, 0, 0]]
    assert class_accuracies(cm) == [1.0, 0.0, 0.0]
    assert balanced_accuracy(cm) == pytest.approx(1 / 3)  # not 4 / 6
    preds = torch.tensor([0, 0, 1, 1, 1, 2])
    assert balanced_accuracy(confusion(labels, preds, 3)) == pytest.approx((0.5 + 1 + 1) / 3)
    # an absent class is left out of the mean, and reported as None
    assert class_accuracies(confusion(torch.tensor([0, 1]), torch.tensor([0, 0]), 3)) == [1.0, 0.0, None]


def test_first_of_each_keeps_one_row_per_sample() -> None:
    from eventtransact.training.reports import first_of_each

    index = torch.tensor([4, 0, 2, 1, 0, 3, 2])  # 0 and 2 twice, as a distributed sampler pads its shards
    keep = first_of_each(index)
    assert index[keep].tolist() == [0, 1, 2, 3, 4] and keep.tolist() == [1, 3, 2, 5, 0]
    assert first_of_each(torch.tensor([], dtype=torch.long)).tolist() == []


def test_test_figures_count_a_repeated_sample_once(capsys) -> None:
    """Two processes' rows, one sample repeated to pad the shards (as torch's DistributedSampler does): the
    report, the logged figures and the max_events counts hold each sample once."""
    from types import SimpleNamespace

    from eventtransact.models import VTN
    from eventtransact.training.module import EventTransAct

    vtn = VTN(backbone="event_cnn_s", num_classes=3, img_size=16, num_frames=2, attention_window=None, head_hidden=16)
    m = EventTransAct(vtn, alpha=0.0)
    m._trainer = SimpleNamespace(is_global_zero=True, datamodule=None)
    logged = {}
    m.log = lambda name, value, **kw: logged.__setitem__(name, value)
    eye = torch.eye(3)
    # samples 0, 1, 2 with labels 0, 1, 2; predictions right, wrong (class 0), right; sample 0 repeated on rank 1
    rank0 = (torch.tensor([0, 2]), torch.tensor([0, 2]), eye[[0, 2]])
    rank1 = (torch.tensor([1, 0]), torch.tensor([1, 0]), eye[[0, 0]])
    m._test_outputs = [rank0, rank1]
    m._test_capped = [(torch.tensor([10, 30]), torch.tensor([5, 6])),  # row for row with the outputs
                      (torch.tensor([20, 10]), torch.tensor([7, 5]))]
    m.on_test_epoch_end()
    report = m.test_report
    assert report["samples"] == 3 and report["repeated_samples"] == 1
    assert report["sample"]["acc"] == pytest.approx(2 / 3) and logged["test/acc"] == pytest.approx(2 / 3)
    assert logged["test/macro_acc"] == pytest.approx((1 + 0 + 1) / 3)
    assert report["max_events"]["window_events"] == 60 and report["max_events"]["counted_events"] == 18
    assert "1 test samples repeated by the distributed sampler" in capsys.readouterr().out


def test_module_logs_macro_accuracy_like_the_hand_computation() -> None:
    from torchmetrics.classification import MulticlassAccuracy

    labels = torch.tensor([0, 0, 0, 0, 1, 2])
    preds = torch.tensor([0, 0, 1, 1, 1, 2])
    m = MulticlassAccuracy(3, average="macro")  # what EventTransAct logs as val/macro_acc
    assert float(m(preds, labels)) == pytest.approx(balanced_accuracy(confusion(labels, preds, 3)))


def test_stratified_split_puts_every_class_in_validation(shared_data: Path, tmp_path: Path) -> None:
    dm = human_folder(shared_data, tmp_path, val_fraction=0.25, test_fraction=0.25)
    counts = dm.split_class_counts()  # walking 2, standing_up 4, clamp 2 recordings
    assert all(n >= 1 for n in counts["val"]), counts
    assert [a + b + c for a, b, c in zip(counts["train"], counts["val"], counts["test"], strict=True)] == [2, 4, 2]
    # two recordings cannot fill train, val and test: the test split lacks walking and clamp, loudly
    with pytest.warns(SplitWarning, match=r"test split has no sample of class\(es\) \['walking', 'clamp'\]"):
        dm.setup("test")


def test_class_coverage_warning_names_counts_and_remedies() -> None:
    recs = [Recording(None, 1, "a"), Recording(None, 1, "b")]
    with pytest.warns(SplitWarning) as w:
        missing = check_class_coverage("M", "val", recs, ["x", "y", "z"])
    assert missing == ["x", "z"]
    text = next(str(r.message) for r in w if issubclass(r.category, SplitWarning))
    assert "best.ckpt" in text and "x: val 0" in text and "y: val 2" in text and "folds" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_class_coverage("M", "val", recs + [Recording(None, 0, "c"), Recording(None, 2, "d")],
                                    ["x", "y", "z"]) == []


def test_seeded_split_keeps_every_class_in_val_when_possible() -> None:
    groups = {"a": list(range(2)), "b": list(range(10, 13)), "c": list(range(20, 40))}
    s = seeded_split(groups, 0.1, 0.1, seed=3)
    for lo, hi in ((0, 2), (10, 13), (20, 40)):
        assert any(lo <= v < hi for v in s["val"]) and any(lo <= v < hi for v in s["train"])
    assert sorted(s["train"] + s["val"] + s["test"]) == sorted(v for g in groups.values() for v in g)


def test_balanced_sampler_class_frequencies() -> None:
    labels = [0] * 90 + [1] * 9 + [2] * 1
    sampler = BalancedEpochSampler(labels, seed=0)
    draws = Counter()
    for epoch in range(30):
        sampler.set_epoch(epoch)
        items = list(sampler)
        assert len(items) == 100 and all(e == epoch for e, _ in items)
        draws.update(labels[i] for _, i in items)
    freq = np.array([draws[c] for c in range(3)]) / 3000
    assert np.allclose(freq, 1 / 3, atol=0.03), freq  # not 0.9 / 0.09 / 0.01
    sampler.set_epoch(4)
    assert list(sampler) == list(sampler)  # seeded by (seed, epoch)
    # sharded over 2 processes: disjoint halves of the same draw
    a, b = BalancedEpochSampler(labels, 2, 0, seed=0), BalancedEpochSampler(labels, 2, 1, seed=0)
    full = a.draw(0)
    assert [i for _, i in a] == full[0::2].tolist() and [i for _, i in b] == full[1::2].tolist()


def test_balanced_option_of_the_data_module(shared_data: Path, tmp_path: Path) -> None:
    dm = human_folder(shared_data, tmp_path, val_fraction=0.0, test_fraction=0.0, sample_length_ms=2000,
                      sample_stride_ms=1000, balanced=True, make_twin=False, batch_size=4)
    with pytest.warns(SplitWarning):
        dm.setup("fit")
    loader = dm.train_dataloader()
    assert isinstance(loader.sampler, BalancedEpochSampler)
    labels = [dm.datasets["train"].recordings[i].label for _, i in loader.sampler]
    assert len(set(labels)) == 3


def test_fold_assignment_stratified_and_complete() -> None:
    groups = {"a": list(range(7)), "b": list(range(10, 13)), "c": list(range(20, 25))}
    folds = stratified_folds(groups, 3, seed=0)
    every = [v for f in folds for v in f]
    assert sorted(every) == sorted(v for g in groups.values() for v in g) and len(every) == len(set(every))
    assert max(map(len, folds)) - min(map(len, folds)) <= 1
    for lo, hi in ((0, 7), (10, 13), (20, 25)):  # each class spread over the folds
        per = [sum(lo <= v < hi for v in f) for f in folds]
        assert max(per) - min(per) <= 1
    loo = stratified_folds(groups, 15, seed=0)
    assert all(len(f) == 1 for f in loo)
    with pytest.raises(ValueError, match="folds must be between 2 and the number of recordings"):
        stratified_folds(groups, 16, seed=0)


def test_folder_folds_test_every_recording_once(shared_data: Path, tmp_path: Path) -> None:
    seen: list[str] = []
    for fold in range(8):
        dm = human_folder(shared_data, tmp_path, folds=8, fold=fold, val_fraction=0.0)
        test = dm.split_files("test")
        assert len(test) == 1 and not set(test) & set(dm.split_files("train"))
        seen += test
    assert len(seen) == 8 == len(set(seen))
    with pytest.raises(ValueError, match="fold in"):
        human_folder(shared_data, tmp_path, folds=8, fold=8)


def test_report_counts_windows_and_recordings(tmp_path: Path) -> None:
    # recording r1 (class a): windows right, wrong, right; r2 (class b): one window, right
    probs = torch.tensor([[0.9, 0.1], [0.4, 0.6], [0.8, 0.2], [0.3, 0.7]])
    labels = torch.tensor([0, 0, 0, 1])
    rep = evaluation_report(probs, labels, ["r1@0", "r1@1", "r1@2", "r2@0"], ["r1", "r1", "r1", "r2"], ["a", "b"])
    assert rep["windows"] and rep["samples"] == 4 and rep["recordings"] == 2
    assert rep["sample"]["acc"] == pytest.approx(0.75) and rep["recording"]["acc"] == 1.0
    assert rep["sample"]["per_class"] == [pytest.approx(2 / 3), 1.0]
    paths = write_report(rep, tmp_path)
    names = {p.name for p in paths}
    assert {"confusion_matrix.csv", "recording_confusion_matrix.csv", "predictions.csv", "test_report.json"} <= names
    header = (tmp_path / "confusion_matrix.csv").read_text().splitlines()
    assert header[0].endswith("class accuracy") and header[1].endswith("0.6667")
    assert json.loads((tmp_path / "test_report.json").read_text())["recording"]["acc"] == 1.0
    assert len((tmp_path / "predictions.csv").read_text().splitlines()) == 5


def test_grad_norms_of_both_loss_terms_are_logged() -> None:
    from eventtransact.models import VTN
    from eventtransact.training.module import EventTransAct

    vtn = VTN(backbone="event_cnn_s", num_classes=3, img_size=16, num_frames=2, attention_window=None, head_hidden=16)
    m = EventTransAct(vtn, alpha=0.5, grad_norm_every=1)
    logged: dict[str, object] = {}
    m.log = lambda name, value, **kw: logged.__setitem__(name, value)  # outside a Trainer
    gen = torch.Generator().manual_seed(0)
    batch = {"clip": torch.rand(4, 2, 2, 16, 16, generator=gen), "twin": torch.rand(4, 2, 2, 16, 16, generator=gen),
             "label": torch.tensor([0, 1, 2, 0])}
    m.training_step(batch, 0)
    assert float(logged["train/grad_norm_c"]) > 0 and float(logged["train/grad_norm_ec"]) > 0
    logged.clear()
    m.grad_norm_every = 2
    m.training_step(batch, 1)  # not a multiple of 2: no extra backward
    assert "train/loss_ec" in logged and "train/grad_norm_ec" not in logged
    with pytest.raises(ValueError, match="grad_norm_every"):
        EventTransAct(vtn, grad_norm_every=-1)


def test_shifted_views_move_each_clip_by_whole_pixels_with_empty_borders() -> None:
    from eventtransact.deploy.inference import shifted_views

    clips = torch.arange(2 * 3 * 4, dtype=torch.float32).view(1, 1, 1, 2, 3, 4) + 1  # (B, k, n, C, H, W), no zeros
    views = shifted_views(clips, [(0, 0), (1, 0), (-2, 0), (0, 1), (1, -1)])
    assert views.shape == (1, 5, 1, 2, 3, 4)
    x = clips[0, 0, 0]
    assert torch.equal(views[0, 0, 0], x)
    right = views[0, 1, 0]  # dx = 1: column j holds column j - 1, the first column empty
    assert torch.equal(right[..., 1:], x[..., :-1]) and not right[..., 0].any()
    left2 = views[0, 2, 0]
    assert torch.equal(left2[..., :2], x[..., 2:]) and not left2[..., 2:].any()
    down = views[0, 3, 0]  # dy = 1: row i holds row i - 1
    assert torch.equal(down[:, 1:], x[:, :-1]) and not down[:, 0].any()
    diag = views[0, 4, 0]  # dx = 1, dy = -1
    assert torch.equal(diag[:, :-1, 1:], x[:, 1:, :-1]) and not diag[:, -1].any() and not diag[..., 0].any()
    two = torch.stack([clips[:, 0], clips[:, 0] * 2], dim=1)  # k = 2 clips: the views of clip 0, then of clip 1
    assert torch.equal(shifted_views(two, [(0, 0), (1, 0)])[0, 2:], 2 * shifted_views(clips, [(0, 0), (1, 0)])[0])
    with pytest.raises(ValueError, match="out of view"):
        shifted_views(clips, [(4, 0)])


def test_check_shifts_refuses_what_is_not_a_list_of_pixel_offsets() -> None:
    from eventtransact.deploy.inference import check_shifts

    assert check_shifts([[0, 0], [1, -1]]) == [(0, 0), (1, -1)]
    for bad, match in [("01", "list of"), ([[1]], "entry"), ([[0.5, 0]], "entry"), ([[True, 0]], "entry"),
                       ([], "empty"), ([[0, 0], [0, 0]], "repeats")]:
        with pytest.raises(ValueError, match=match):
            check_shifts(bad)


def test_test_shifts_average_the_probabilities_over_the_shifted_clips() -> None:
    """test_shifts: a test batch's probabilities are the mean softmax over every clip moved by every offset;
    validation reads each clip once."""
    from eventtransact.deploy.inference import shifted_views
    from eventtransact.models import VTN
    from eventtransact.training.module import EventTransAct

    torch.manual_seed(0)
    vtn = VTN(backbone="event_cnn_s", num_classes=3, img_size=16, num_frames=2, attention_window=None, head_hidden=16)
    shifts = [[0, 0], [2, 0], [0, -1]]
    m = EventTransAct(vtn, alpha=0.0, test_shifts=shifts).eval()
    clips = torch.rand(2, 1, 2, 2, 16, 16)
    with torch.no_grad():
        got = m.clip_probabilities(clips, m.test_shifts)
        views = shifted_views(clips, [tuple(s) for s in shifts])  # (2, 3, n, C, H, W)
        want = torch.stack([m(views[:, i]).softmax(-1) for i in range(3)], 1).mean(1)
        plain = m.clip_probabilities(clips)
    assert torch.allclose(got, want, atol=1e-6) and not torch.allclose(got, plain, atol=1e-4)
    m.log = lambda *a, **k: None  # outside a Trainer
    m.test_step({"clip": clips, "label": torch.tensor([0, 1]), "index": torch.tensor([0, 1])}, 0)
    assert torch.allclose(m._test_outputs[-1][2], got, atol=1e-6)
    with pytest.raises(ValueError, match="test_shifts"):
        EventTransAct(vtn, alpha=0.0, test_shifts=[[0, 0.5]])


def test_the_test_report_counts_what_max_events_left_out(tmp_path, synthetic_config, tiny_overrides, capsys) -> None:
    """``frames.max_events`` drops events by design; the test says how many, in its output and test_report.json."""
    from eventtransact.commands.lightning import run_lightning_cli

    args = ["--config", str(synthetic_config), *tiny_overrides(tmp_path), "--model.alpha=0",
            "--data.init_args.frames.max_events=5"]
    fit = run_lightning_cli(["fit", *args, "--checkpoint.monitor=null", "--trainer.limit_train_batches=1",
                             "--trainer.limit_val_batches=1", "--trainer.max_epochs=1"])
    capsys.readouterr()
    tested = run_lightning_cli(["test", *args, f"--ckpt_path={fit.trainer.checkpoint_callback.last_model_path}"])
    out = capsys.readouterr().out
    report = json.loads((Path(tested.trainer.log_dir) / "test_report.json").read_text())["max_events"]
    ds = tested.datamodule.datasets["test"]
    events = counted = 0
    for i in range(len(ds)):  # by hand: every test clip's frame windows
        sample = ds[i]
        centers = sample["centers_us"].numpy().reshape(-1)
        ev, _ = ds._events(ds.recordings[i])
        lo, hi = np.ceil(centers - ds.spec.rho_us / 2), np.ceil(centers + ds.spec.rho_us / 2)
        n = [np.count_nonzero((ev["t"] >= a) & (ev["t"] < b)) for a, b in zip(lo, hi, strict=True)]
        events, counted = events + sum(n), counted + sum(min(5, k) for k in n)
    assert report["cap"] == 5 and report["window_events"] == events and report["counted_events"] == counted < events
    assert f"frames.max_events=5: the test frames counted {counted:,} of the {events:,} events" in out
