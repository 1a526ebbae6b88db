"""The command layer: one error convention (one line, exit 2; --traceback shows more), light --help,
`predict` on real recordings and folders, Lightning's predict writing predictions.csv, checks made before
any work, the export metadata rebuilt with NumPy alone, tonic arrays and transforms, folder data sets."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("OMP_NUM_THREADS", "1")
torch.set_num_threads(1)

from eventtransact.commands import main  # noqa: E402
from eventtransact.events.types import make_events  # noqa: E402

HUMAN = "dvs128_human_actions"


def _err_lines(capsys) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def ckpt128(tmp_path_factory, synthetic_config, tiny_overrides) -> Path:
    """A 1-batch fit of configs/synthetic.yaml on a 128x128 sensor (the real DVS128 recordings fit it)."""
    from eventtransact.commands.lightning import run_lightning_cli

    tmp = tmp_path_factory.mktemp("ckpt128")
    cli = run_lightning_cli(["fit", "--config", str(synthetic_config), *tiny_overrides(tmp), "--data.init_args.sensor_size=[128, 128]",
                             "--data.init_args.duration_us=600000", "--trainer.max_epochs=1",
                             "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"])
    return Path(cli.trainer.checkpoint_callback.last_model_path)


# -- help and usage --------------------------------------------------------------------------------
def test_help_imports_neither_lightning_nor_timm():
    code = ("import sys; from eventtransact.commands import main\n"
            "for argv in ([], ['--help'], ['stream', '--help'], ['export', '--help'], ['predict', '--help'], ['show', '--help']):\n"
            "    try: main(argv)\n"
            "    except SystemExit: pass\n"
            "print('HEAVY', sorted(m for m in ('lightning', 'timm', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300).stdout
    assert "usage: eventtransact COMMAND" in out and "HEAVY []" in out, out[-2000:]


def test_fit_without_arguments_shows_fits_usage(capsys):
    assert main(["fit"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: eventtransact fit --config CFG") and "eventtransact fit --help" in err
    assert main(["nonsense"]) == 2


# -- config and input mistakes: one line, exit 2 ---------------------------------------------------
@pytest.mark.parametrize("override, expected", [
    ("--data.init_args.num_classes=12", "has no option 'num_classes'"),
    ("--model.model.init_args.backbone=resnet_18", "unknown timm model 'resnet_18'"),
    ("--data.init_args.frames.rho_us=0", "rho_us must be > 0 microseconds, got 0.0"),
])
def test_config_mistakes_are_one_line(tmp_path, capsys, override, expected, synthetic_config, tiny_overrides):
    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.fast_dev_run=true", override]
    assert main(args) == 2
    lines = _err_lines(capsys)
    assert len(lines) <= 3 and expected in lines[0] and "Traceback" not in "\n".join(lines), lines
    if "resnet_18" in override:
        assert "did you mean resnet18" in lines[0]
    assert main([*args, "--traceback"]) == 2
    full = _err_lines(capsys)
    assert any(ln.startswith("Traceback") for ln in full) and len(full) > 10


def test_a_missing_data_folder_is_one_line(tmp_path, capsys, monkeypatch):
    folder_cfg = Path(__file__).resolve().parents[1] / "configs" / "folder.yaml"
    args = ["fit", "--config", str(folder_cfg), f"--data.root={tmp_path / 'nowhere'}", "--trainer.fast_dev_run=true",
            f"--trainer.default_root_dir={tmp_path}"]
    assert main(args) == 2
    lines = _err_lines(capsys)
    assert len(lines) <= 3 and "no data at" in lines[0] and str(tmp_path / "nowhere") in lines[0], lines
    monkeypatch.setenv("EVENTTRANSACT_TRACEBACK", "1")
    assert main(args) == 2
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["truncated", "random", "empty", "text"])
@pytest.mark.parametrize("command", ["stream", "export", "predict"])
def test_unreadable_checkpoints_are_one_line(ckpt128, shared_data, tmp_path, capsys, kind, command):
    data = ckpt128.read_bytes()
    bad = tmp_path / f"{kind}.ckpt"
    bad.write_bytes({"truncated": data[: len(data) // 2], "random": np.random.default_rng(0).bytes(4096),
                     "empty": b"", "text": b"model: vtn\nweights: none\n" * 20}[kind])
    rec = str(shared_data / HUMAN / "alex_walking_again.aedat")
    extra = {"stream": ["--input", rec, "--output", str(tmp_path / "o.jsonl")],
             "export": ["--output", str(tmp_path / "m.pt")],
             "predict": ["--input", rec, "--output", str(tmp_path / "p.csv")]}[command]
    assert main([command, "--ckpt_path", str(bad), *extra]) == 2
    lines = _err_lines(capsys)
    assert len(lines) <= 3 and str(bad) in lines[0], lines


@pytest.mark.parametrize("command", ["export", "predict"])
def test_outputs_and_threads_are_checked_before_work(ckpt128, shared_data, tmp_path, capsys, command):
    rec = str(shared_data / HUMAN / "alex_walking_again.aedat")
    inp, name = ([], "x.pt") if command == "export" else (["--input", rec], "x.csv")
    assert main([command, "--ckpt_path", str(ckpt128), *inp, "--output", str(tmp_path / "missing" / name)]) == 2
    lines = _err_lines(capsys)
    assert len(lines) <= 3 and f"the folder {tmp_path / 'missing'} does not exist" in lines[0]
    assert main([command, "--ckpt_path", str(ckpt128), *inp, "--output", str(tmp_path / name), "--threads", "-1"]) == 2
    assert "--threads must be >= 1" in _err_lines(capsys)[0]


# -- predict ----------------------------------------------------------------------------------------
def test_predict_a_real_recording_as_the_test_protocol(ckpt128, shared_data, tmp_path, capsys):
    from eventtransact.data.clips import uniform_clip_centers
    from eventtransact.data.transforms import make_clip
    from eventtransact.events import read_events
    from eventtransact.training.checkpoint import load_trained

    rec = shared_data / HUMAN / "alex_walking_again.aedat"
    out = tmp_path / "preds.jsonl"
    assert main(["predict", "--ckpt_path", str(ckpt128), "--input", str(rec), "--output", str(out), "--no-progress"]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    trained = load_trained(ckpt128)
    assert len(rows) == 1 and list(rows[0]["probs"]) == list(trained.classes)
    st, spec = read_events(rec), trained.frames
    centers = uniform_clip_centers(st.t_start, st.t_end, spec.n_frames, spec.spacing_us, spec.rho_us, 5)
    with torch.no_grad():
        ref = trained.model(torch.stack([make_clip(st.events, st.sensor_size, c, spec) for c in centers])).logits
    ref = ref.softmax(-1).mean(0).numpy()
    np.testing.assert_allclose(list(rows[0]["probs"].values()), ref, atol=1e-5)
    assert rows[0]["predicted"] == trained.classes[int(ref.argmax())]


def test_predict_a_folder_with_windows_as_csv(ckpt128, shared_data, tmp_path, capsys):
    out = tmp_path / "preds.csv"
    folder = shared_data / HUMAN
    n_files = len(list(folder.glob("*.aedat")))
    assert main(["predict", "--ckpt_path", str(ckpt128), "--input", str(folder), "--output", str(out),
                 "--window-ms", "4000", "--stride-ms", "2000", "--clips", "2"]) == 0
    assert "predicting" in capsys.readouterr().err  # the progress bar
    rows = list(csv.DictReader(out.open()))
    names = sorted({r["recording"] for r in rows})
    assert len(names) == n_files >= 2 and all(n.startswith(f"{HUMAN}/") for n in names)
    p_cols = [c for c in rows[0] if c.startswith("p_")]
    for name in names:
        mine = [r for r in rows if r["recording"] == name]
        windows, whole = [r for r in mine if r["window_start_ms"]], [r for r in mine if not r["window_start_ms"]]
        assert len(whole) == 1 and len(windows) >= 2
        assert [float(r["window_start_ms"]) for r in windows] == [2000.0 * j for j in range(len(windows))]
        mean = np.mean([[float(r[c]) for c in p_cols] for r in windows], axis=0)
        np.testing.assert_allclose([float(whole[0][c]) for c in p_cols], mean, atol=2e-6)
        assert whole[0]["predicted"] == p_cols[int(mean.argmax())].removeprefix("p_")


def test_lightning_predict_writes_predictions_csv(ckpt128, tmp_path, capsys, synthetic_config, tiny_overrides):
    args = ["predict", "--config", str(synthetic_config), f"--ckpt_path={ckpt128}", *tiny_overrides(tmp_path),
            "--data.init_args.sensor_size=[128, 128]", "--data.init_args.duration_us=600000"]
    assert main(args) == 0
    found = list(tmp_path.rglob("predictions.csv"))
    assert len(found) == 1 and f"predictions: {found[0]}" in capsys.readouterr().out
    rows = list(csv.DictReader(found[0].open()))
    assert len(rows) == 7 and {r["true"] for r in rows} == {r["predicted"] for r in rows} | {r["true"] for r in rows}
    assert all(abs(sum(float(v) for k, v in r.items() if k.startswith("p_")) - 1) < 1e-4 for r in rows)


# -- export metadata: the input rebuilt with NumPy alone ---------------------------------------------
def test_exported_metadata_rebuilds_the_input_with_numpy_alone(ckpt128, shared_data, tmp_path, capsys):
    from eventtransact.deploy import numpy_input
    from eventtransact.deploy.export import ExportedModel
    from eventtransact.events import read_events

    out = tmp_path / "vtn.pt"
    assert main(["export", "--ckpt_path", str(ckpt128), "--output", str(out), "--no-verify"]) == 0
    meta = json.loads((tmp_path / "vtn.pt.json").read_text())
    for key in ("binning", "normalization", "resize", "classes", "input"):
        assert key in meta
    assert meta["resize"] == {"method": "bilinear", "antialias": True, "align_corners": False, "from": [128, 128],
                              "size": 32}
    st = read_events(shared_data / HUMAN / "alex_walking_again.aedat")
    model = ExportedModel(out)
    x = numpy_input.clips(st.events, meta)
    np.testing.assert_allclose(x, model.clips_from_events(st.events, st.sensor_size), atol=1e-5)
    logits = model(x)
    z = np.exp(logits - logits.max(-1, keepdims=True))
    np.testing.assert_allclose((z / z.sum(-1, keepdims=True)).mean(0), model.predict_file(st.source)[1], atol=1e-5)


# -- tonic ------------------------------------------------------------------------------------------
def test_tonic_arrays_and_transforms():
    tonic = pytest.importorskip("tonic", reason="tonic is an optional extra")

    from eventtransact.data import FrameSpec, SyntheticGesturesDataModule
    from eventtransact.data.synthetic_scenes import simulate_gesture
    from eventtransact.events import EVENT_DTYPE, EventStream, make_events, to_frames

    st = simulate_gesture(1, 2, sensor_size=(32, 32), duration_us=400_000)
    ev = st.events
    for dtype in (tonic.datasets.DVSGesture.dtype, np.dtype([("t", "<u8"), ("p", "?"), ("y", "<u2"), ("x", "<u2")])):
        arr = tonic.io.make_structured_array(*[ev[n] for n in dtype.names], dtype=dtype)
        centers = np.array([100_000.0, 250_000.0])
        np.testing.assert_array_equal(to_frames(arr, (32, 32), centers, 50_000), to_frames(ev, (32, 32), centers, 50_000))
        stream = EventStream(arr, (32, 32))
        assert stream.events.dtype == EVENT_DTYPE and np.array_equal(stream.events, ev)
    seen = []

    def denoise(events: np.ndarray) -> np.ndarray:
        out = tonic.transforms.Denoise(filter_time=5_000)(events)
        seen.append((len(events), len(out)))
        return out

    kw = dict(sensor_size=(32, 32), train_per_class=1, val_per_class=1, test_per_class=1, duration_us=400_000,
              frames=FrameSpec(n_frames=4, spacing_us=50_000, rho_us=50_000, img_size=32), num_workers=0)
    import tempfile

    with tempfile.TemporaryDirectory() as root:
        plain = SyntheticGesturesDataModule(root=root, **kw)
        dm = SyntheticGesturesDataModule(root=root, event_transform=denoise, **kw)
        for m in (plain, dm):
            m.prepare_data()
            m.setup("test")
        a, b = plain.datasets["test"][0]["clip"], dm.datasets["test"][0]["clip"]
    assert seen and seen[0][1] < seen[0][0] and float(b.sum()) < float(a.sum())  # Denoise ran before binning
    assert make_events([0], [0], [0], [True]).dtype == EVENT_DTYPE


# -- folder data sets ---------------------------------------------------------------------------------
def _folder(tmp_path: Path, counts: dict[str, int]) -> Path:
    from eventtransact.data.synthetic_scenes import simulate_gesture

    root = tmp_path / "rec"
    for k, (cls, n) in enumerate(counts.items()):
        (root / cls).mkdir(parents=True)
        for i in range(n):
            np.save(root / cls / f"{i}.npy", simulate_gesture(k, i, sensor_size=(32, 32), duration_us=300_000).events)
    return root


@pytest.mark.parametrize("counts, expected", [
    ({"wave": 3}, "only one class ['wave']"),
    ({"wave": 3, "clap": 3, "empty": 0}, "class(es) ['empty'] have no recordings"),
])
def test_folder_data_set_needs_two_classes_with_recordings(tmp_path, capsys, counts, expected):
    root = _folder(tmp_path, counts)
    cfg = tmp_path / "folder.yaml"
    cfg.write_text(f"data:\n  class_path: eventtransact.data.EventFolderDataModule\n  init_args:\n    root: {root}\n"
                   f"    class_from: folder\n    cache_dir: {tmp_path / 'c'}\n")
    assert main(["cache", "--config", str(cfg), "--no-progress"]) == 2
    lines = _err_lines(capsys)
    assert len(lines) <= 3 and expected in lines[0], lines


def test_describe_summarises_several_recordings(tmp_path, capsys):
    rng = np.random.default_rng(0)
    paths = []
    for i, n in enumerate((1000, 3000, 9000)):  # 1 s each: 1, 3 and 9 k events/s
        ev = make_events(rng.integers(0, 32, n), rng.integers(0, 32, n), np.linspace(0, 1e6, n).astype(np.int64),
                         rng.integers(0, 2, n))
        paths.append(tmp_path / f"r{i}.npz")
        np.savez(paths[-1], events=ev, sensor_size=np.array([32, 32]))
    assert main(["describe", *map(str, paths)]) == 0
    assert "3 recordings: event rate median 3.0 k events/s (min 1.0, max 9.0)" in capsys.readouterr().out
    assert main(["describe", "--json", *map(str, paths)]) == 0
    assert "recordings:" not in capsys.readouterr().out  # JSON lines only


def test_describe_says_what_the_denoise_filter_keeps(tmp_path, capsys):
    """``--denoise-us``: the events a background-activity filter keeps, per file and as rates over the files."""
    from eventtransact.events.filters import background_activity_mask

    rng = np.random.default_rng(1)
    n = 4000  # isolated noise over 64 x 64 and a bar sweeping across it: the filter keeps most of the bar
    noise = make_events(rng.integers(0, 64, n), rng.integers(0, 64, n), np.sort(rng.integers(0, 2_000_000, n)),
                        rng.integers(0, 2, n))
    t = np.arange(0, 2_000_000, 500)
    bar = make_events((t // 31_250) % 64, np.arange(t.size) % 64, t, np.ones(t.size, dtype=np.int64))
    ev = np.sort(np.concatenate([noise, bar]), order="t", kind="stable")
    path = tmp_path / "bar.npz"
    np.savez(path, events=ev, sensor_size=np.array([64, 64]))
    kept = int(background_activity_mask(ev, (64, 64), 5000).sum())
    assert 0 < kept < len(ev)
    assert main(["describe", str(path), "--denoise-us", "5000"]) == 0
    out = capsys.readouterr().out
    duration = (ev["t"][-1] - ev["t"][0]) / 1e6
    assert (f"denoised      {kept:,} events kept by a 5 ms background-activity filter ({100 * kept / len(ev):.1f} %), "
            f"{kept / duration / 1e3:,.1f} k events/s") in out
    assert main(["describe", "--json", str(path), "--denoise-us", "5000"]) == 0
    record = json.loads(capsys.readouterr().out)["denoised"]
    assert record["kept"] == kept and record["filter_us"] == 5000
    assert main(["describe", str(path), str(path), "--denoise-us", "5000"]) == 0
    assert f"after the 5 ms filter: median {kept / duration / 1e3:,.1f}" in capsys.readouterr().out
    assert main(["describe", str(path), "--denoise-us", "0"]) == 2
    assert "--denoise-us must be a number of microseconds >= 1, got 0.0" in capsys.readouterr().err


# -- describe (moved from test_training.py: a bad file is a user error, status 2) -------------------
def test_describe_reports_a_bad_file_in_one_line(tmp_path, capsys):
    bad = tmp_path / "zeros.aedat"
    bad.write_bytes(b"\0" * 100)
    assert main(["describe", str(bad)]) == 2
    lines = _err_lines(capsys)
    assert len(lines) == 1 and "zeros.aedat" in lines[0]
