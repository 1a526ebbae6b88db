"""A new user's first hour, as the user meets it: the packaged configs by name from any folder, the class-folder
layout of configs/folder.yaml, `test` after `fit` on a folder, errors that name the option, no debris left by a
failed command, warnings for recordings of another sensor, quiet commands, and the "your own recordings" walk
(folder layout -> fit -> test -> predict -> stream -> export) from an empty folder outside the checkout."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import lightning.pytorch  # noqa: F401 - imported here, not under a test's captured stderr (its log handler keeps that)
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
HUMAN = "dvs128_human_actions"
#: the 8 DVS128 recordings, two per class folder (walking, standing_up, clamp): class = folder, names say nothing
LAYOUT = {
    "walking": ["alex_walking_again.aedat", "alex_walking_for_10secs.aedat"],
    "standing_up": ["cam255_alex_standing_up.aedat", "cam300_fix_lense_alex_standing_up.aedat"],
    "clamp": ["cam255_right_clamp_test1.aedat", "cam289_right_clamp_test1.aedat"],
}
#: a fit of seconds: 2 steps of a small model at 32x32
TINY_FIT = ["--trainer.max_epochs=1", "--trainer.limit_train_batches=2", "--data.frames.img_size=32",
            "--data.num_workers=0", "--data.batch_size=4", "--trainer.enable_progress_bar=false"]


def _run(*args: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    """``eventtransact ARGS`` as a user types it, in ``cwd``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "default"}
    return subprocess.run([sys.executable, "-m", "eventtransact", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def _files(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


@pytest.fixture
def recordings(shared_data, tmp_path) -> Path:
    """``tmp_path/recordings/<class>/recN.aedat``: the README's layout, links to the real DVS128 recordings."""
    root = tmp_path / "recordings"
    for cls, names in LAYOUT.items():
        (root / cls).mkdir(parents=True)
        for i, name in enumerate(names, 1):
            (root / cls / f"rec{i}.aedat").symlink_to(shared_data / HUMAN / name)
    return root


# -- 3: the configs ship with the package --------------------------------------------------------------------
def test_configs_lists_the_packaged_configs_and_a_name_resolves_from_any_folder(tmp_path):
    proc = _run("configs", cwd=tmp_path, timeout=60)
    assert proc.returncode == 0, proc.stderr
    names = [ln.split()[0] for ln in proc.stdout.splitlines()[1:]]
    assert {"synthetic", "folder", "nmnist", "accuracy_latency/nmnist"} <= set(names), proc.stdout
    assert "Your own recordings" in proc.stdout
    proc = _run("configs", "folder", cwd=tmp_path, timeout=60)
    assert proc.returncode == 0 and "class_from: folder" in proc.stdout
    # a name, the examples' configs/NAME.yaml outside a checkout, and a path all work; a typo gets close names
    for value in ("synthetic", "synthetic.yaml", "configs/synthetic.yaml", str(REPO / "configs" / "synthetic.yaml")):
        proc = _run("fit", "--config", value, "--print_config", cwd=tmp_path, timeout=120)
        assert proc.returncode == 0 and "SyntheticGesturesDataModule" in proc.stdout, (value, proc.stderr[-1500:])
    proc = _run("fit", "--config", "synthtic", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2 and "did you mean synthetic" in proc.stderr and "eventtransact configs" in proc.stderr
    assert _files(tmp_path) == []


def test_the_checkouts_configs_folder_is_the_packaged_one():
    from eventtransact.commands.configs import configs_dir, packaged_configs

    assert (REPO / "configs").resolve() == configs_dir()
    assert (REPO / "configs" / "folder.yaml").is_file() and "synthetic" in packaged_configs()


# -- 1: configs/folder.yaml reads the class-folder layout; the class errors name the other option -------------
def test_folder_config_reads_class_folders_and_the_errors_name_class_from(recordings, tmp_path):
    cache = f"--data.cache_dir={tmp_path / 'cache'}"
    proc = _run("cache", "--config", "folder", f"--data.root={recordings}", cache, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # classes from the file names on a class-folder layout: the error says --data.class_from=folder
    proc = _run("cache", "--config", "folder", f"--data.root={recordings}", cache, "--data.class_from=filename",
                "--data.classes=[walking,standing_up,clamp]", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2 and "match no class pattern" in proc.stderr and "--data.class_from=folder" in proc.stderr
    # recordings straight in root (the DVS128 folder, classes in the names): the error says --data.class_from=filename
    flat = recordings.parent / "flat"
    flat.mkdir()
    for p in sorted(recordings.rglob("*.aedat")):
        (flat / f"{p.parent.name}_{p.name}").symlink_to(p.resolve())
    proc = _run("cache", "--config", "folder", f"--data.root={flat}", cache, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2 and "--data.class_from=filename --data.classes=" in proc.stderr, proc.stderr
    proc = _run("cache", "--config", "folder", f"--data.root={flat}", cache, "--data.class_from=filename",
                "--data.classes=[walking,standing_up,clamp]", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]


# -- 7: a wrong value names its option, an unknown one gets the nearest valid options ------------------------
@pytest.mark.parametrize("override, expected", [
    ("--trainer.max_epochs=three", "--trainer.max_epochs: Expected a <class 'int'>. Got value: three"),
    ("--trainer.max_epohcs=1", "unknown option --trainer.max_epohcs; did you mean --trainer.max_epochs"),
    ("--model.alhpa=1", "unknown option --model.alhpa; did you mean --model.alpha?"),
    ("--data.batch_size=x", "--data.batch_size: Expected a <class 'int'>. Got value: x"),
    ("--data.batch_sise=4", "unknown option --data.batch_sise (SyntheticGesturesDataModule has no option "
                            "'batch_sise'); did you mean --data.batch_size?"),
    ("--data.frames.img_sz=3", "did you mean --data.frames.img_size"),
    ("--model.model.init_args.backbon=x", "unknown option --model.model.backbon (VTN has no option 'backbon'); "
                                          "did you mean --model.model.backbone?"),
])
def test_a_wrong_option_is_named_and_an_unknown_one_gets_the_nearest(tmp_path, capsys, override, expected,
                                                                     synthetic_config, tiny_overrides):
    from eventtransact.commands import main

    assert main(["fit", "--config", "synthetic", *tiny_overrides(tmp_path), "--trainer.fast_dev_run=true",
                 override]) == 2
    err = capsys.readouterr().err
    assert expected in err.splitlines()[0], err
    assert not (tmp_path / "runs").exists()


def test_an_unknown_key_in_a_yaml_config_gets_the_nearest(tmp_path, capsys):
    from eventtransact.commands import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("trainer:\n  max_epohcs: 1\n")
    assert main(["fit", "--config", "synthetic", "--config", str(bad), "--trainer.fast_dev_run=true"]) == 2
    assert "unknown option --trainer.max_epohcs; did you mean --trainer.max_epochs" in capsys.readouterr().err


# -- 5: tonic's transforms as the docs write them, in YAML and on the command line; frames= a dict is checked ------
def test_tonic_transforms_from_yaml_and_the_command_line(recordings, tmp_path):
    import numpy as np
    import tonic.transforms as T

    from eventtransact.commands.config import load_data_module
    from eventtransact.events.io import read_events

    cfg = tmp_path / "denoise.yaml"
    cfg.write_text("data:\n  class_path: eventtransact.data.EventFolderDataModule\n  init_args:\n"
                   "    event_transform:\n      class_path: tonic.transforms.Denoise\n"
                   "      init_args: {filter_time: 10000}\n")
    opts = [f"--data.root={recordings}", f"--data.cache_dir={tmp_path / 'cache'}"]
    from_yaml = load_data_module([REPO / "configs" / "folder.yaml", cfg], opts).event_transform
    from_cli = load_data_module(REPO / "configs" / "folder.yaml",
                                [*opts, "--data.event_transform=tonic.transforms.Denoise(filter_time=10000)"]).event_transform
    assert isinstance(from_yaml, T.Denoise) and isinstance(from_cli, T.Denoise) and from_cli.filter_time == 10000
    events = read_events(str(recordings / "walking" / "rec1.aedat")).events
    want = T.Denoise(filter_time=10000)(events)
    assert 0 < len(want) < len(events) and np.array_equal(from_cli(events), want) and np.array_equal(from_yaml(events), want)
    chain = load_data_module(REPO / "configs" / "folder.yaml", [*opts, "--data.event_transform=[tonic.transforms.Denoise("
                             "filter_time=10000), tonic.transforms.RefractoryPeriod(delta=1000)]"]).event_transform
    assert np.array_equal(chain(events), T.RefractoryPeriod(delta=1000)(want))
    # the command a user types: a sample rendered through the transform; a typo and a foreign name are one line
    out = tmp_path / "sample.png"
    proc = _run("show", "--config", "folder", *opts, "--index", "0", "--out", str(out),
                "--data.event_transform=tonic.transforms.Denoise(filter_time=10000)", cwd=tmp_path)
    assert proc.returncode == 0 and out.is_file(), proc.stderr[-2000:]
    for value, expected in (("tonic.transforms.Denoize(filter_time=1)", "did you mean tonic.transforms.Denoise?"),
                            ("os.system('true')", "'os.system' is not in the modules a config may name")):
        proc = _run("show", "--config", "folder", *opts, "--index", "0", "--out", str(out),
                    f"--data.event_transform={value}", cwd=tmp_path)
        assert proc.returncode == 2 and expected in proc.stderr, proc.stderr


@pytest.mark.slow  # about 80 s: a fit in a child process; the in-process transform tests cover the parsing
def test_fit_takes_a_tonic_transform_on_the_command_line_and_keeps_it_in_the_run_config(recordings, tmp_path):
    proc = _run("fit", "--config", "folder", f"--data.root={recordings}", f"--data.cache_dir={tmp_path / 'cache'}",
                "--data.event_transform=tonic.transforms.Denoise(filter_time=10000)", *TINY_FIT,
                "--trainer.limit_train_batches=1", "--model.model.init_args.head_hidden=16", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    saved = next((tmp_path / "runs" / "folder").glob("version_*/config.yaml")).read_text()
    assert "event_transform: tonic.transforms.Denoise(filter_time=10000)" in saved


def test_frames_given_as_a_dict_from_python_is_checked_when_the_module_is_made(tmp_path):
    from eventtransact.data import EventFolderDataModule
    from eventtransact.data.transforms import FrameSpec

    dm = EventFolderDataModule(root=str(tmp_path), frames={"n_frames": 4, "img_size": 32})
    assert dm.frames == FrameSpec(n_frames=4, img_size=32) and dm.num_frames == 4
    with pytest.raises(ValueError, match=r"frames: FrameSpec has no field 'n_frame'; did you mean n_frames\?"):
        EventFolderDataModule(root=str(tmp_path), frames={"n_frame": 4})
    with pytest.raises(ValueError, match="n_frames must be >= 1"):
        EventFolderDataModule(root=str(tmp_path), frames={"n_frames": 0})
    with pytest.raises(TypeError, match="frames must be a FrameSpec"):
        EventFolderDataModule(root=str(tmp_path), frames=8)


# -- the "your own recordings" walk: layout -> fit -> test -> predict -> stream -> export, outside the checkout -------
def _in_process(*args: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    """``eventtransact ARGS`` run in this process (same output and exit status, no interpreter start-up)."""
    import contextlib
    import io

    from eventtransact.commands import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def _walk(recordings: Path, work: Path, run) -> None:
    work.mkdir()
    fit = run("fit", "--config", "folder", f"--data.root={recordings}", *TINY_FIT, cwd=work)
    assert fit.returncode == 0, fit.stderr[-3000:]
    noise = fit.stdout + fit.stderr
    for quiet in ("SplitWarning", "GPU available", "TPU available", "Total Flops", "dirpath has changed"):
        assert quiet not in noise, quiet
    assert "model: VTN" in fit.stdout
    run_dir = work / "runs" / "folder" / "version_0"
    ckpt = run_dir / "checkpoints" / "last.ckpt"
    assert ckpt.is_file() and (work / "runs" / "folder" / "LATEST").read_text().strip() == str(run_dir)

    # test on the same folder: no test split is configured, so every recording is tested
    test = run("test", "--config", "folder", f"--data.root={recordings}", f"--ckpt_path={ckpt}",
               "--data.frames.img_size=32", "--data.num_workers=0", "--trainer.enable_progress_bar=false", cwd=work)
    assert test.returncode == 0, test.stderr[-3000:]
    assert "testing every recording under" in test.stderr and "dirpath has changed" not in test.stderr
    report = work / "runs" / "folder" / "version_1" / "test_report.json"
    assert report.is_file()

    preds = work / "preds.csv"
    predict = run("predict", f"--ckpt_path={ckpt}", "--input", str(recordings), "--output", str(preds),
                  "--no-progress", cwd=work)
    assert predict.returncode == 0, predict.stderr[-3000:]
    rows = preds.read_text().splitlines()
    assert len(rows) == 1 + 6 and rows[0].startswith("recording,") and "p_walking" in rows[0]
    assert "predictions of 6 recording(s)" in predict.stderr and not Path(f"{preds}.partial").exists()

    decisions = work / "walking.jsonl"
    stream = run("stream", f"--ckpt_path={ckpt}", "--input", str(recordings / "walking" / "rec1.aedat"),
                 "--output", str(decisions), "--backend", "torch", cwd=work)
    assert stream.returncode == 0, stream.stderr[-3000:]
    assert decisions.read_text().count("\n") > 3 and "summary:" in stream.stderr

    model = work / "model.pt"
    export = run("export", f"--ckpt_path={ckpt}", "--format", "torchscript", "--output", str(model), cwd=work)
    assert export.returncode == 0, export.stderr[-3000:]
    assert model.is_file() and Path(f"{model}.json").is_file()
    # nothing else was left in the empty folder
    top = sorted({p.relative_to(work).parts[0] for p in work.rglob("*")})
    assert top == ["model.pt", "model.pt.json", "preds.csv", "runs", "walking.jsonl"], top


def test_your_own_recordings_walk(recordings, tmp_path):
    """The docs' walk with the packaged config, from an empty folder outside the checkout (in this process)."""
    _walk(recordings, tmp_path / "work", _in_process)


@pytest.mark.slow
def test_your_own_recordings_walk_as_typed(recordings, tmp_path):
    """The same walk, each command a new `python -m eventtransact` process."""
    _walk(recordings, tmp_path / "work", _run)


@pytest.fixture(scope="module")
def fitted(shared_data, tmp_path_factory) -> tuple[Path, Path, Path]:
    """(recordings, last.ckpt, the folder it was fitted in): a 2-step fit of configs/folder.yaml."""
    tmp = tmp_path_factory.mktemp("fitted")
    root = tmp / "recordings"
    for cls, names in LAYOUT.items():
        (root / cls).mkdir(parents=True)
        for i, name in enumerate(names, 1):
            (root / cls / f"rec{i}.aedat").symlink_to(shared_data / HUMAN / name)
    proc = _in_process("fit", "--config", "folder", f"--data.root={root}", *TINY_FIT, cwd=tmp)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root, tmp / "runs" / "folder" / "version_0" / "checkpoints" / "last.ckpt", tmp


# -- 4: a failed command leaves nothing behind ----------------------------------------------------------------
def test_a_failed_test_removes_its_run_folder_and_predict_skips_unreadable_files(fitted, tmp_path):
    root, ckpt, _ = fitted
    # a folder the checkpoint's classes do not cover fails after the trainer was made: no version_K is left
    other = tmp_path / "other"
    (other / "walking").mkdir(parents=True)
    (other / "jumping").mkdir()
    (other / "walking" / "a.aedat").symlink_to((root / "walking" / "rec1.aedat").resolve())
    (other / "jumping" / "b.aedat").symlink_to((root / "clamp" / "rec1.aedat").resolve())
    proc = _in_process("test", "--config", "folder", f"--data.root={other}", f"--ckpt_path={ckpt}",
                       "--data.frames.img_size=32", "--data.num_workers=0", cwd=tmp_path)
    assert proc.returncode == 2 and "class folder(s) ['jumping'] are not among the classes" in proc.stderr
    assert not (tmp_path / "runs").exists(), _files(tmp_path)
    # a missing checkpoint: one line, nothing written
    proc = _in_process("fit", "--config", "folder", f"--data.root={root}", "--ckpt_path=nope.ckpt", cwd=tmp_path)
    assert proc.returncode == 2 and "nope.ckpt" in proc.stderr and not (tmp_path / "runs").exists()
    # predict over a folder with unreadable files: they are skipped and counted, the rest written
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "good.aedat").symlink_to((root / "walking" / "rec1.aedat").resolve())
    (bad / "cut.aedat").write_bytes((root / "clamp" / "rec1.aedat").read_bytes()[:300])
    (bad / "junk.aedat").write_text("not events\n")
    out = tmp_path / "bad_preds.csv"
    proc = _in_process("predict", f"--ckpt_path={ckpt}", "--input", str(bad), "--output", str(out), "--no-progress",
                       cwd=tmp_path)
    assert proc.returncode == 0 and "skipped 2 of 3 recording(s) that could not be read" in proc.stderr, proc.stderr
    assert len(out.read_text().splitlines()) == 2 and "bad/good.aedat" in out.read_text()
    # nothing readable: exit 2 and no file at all
    (bad / "good.aedat").unlink()
    out.unlink()
    proc = _in_process("predict", f"--ckpt_path={ckpt}", "--input", str(bad), "--output", str(out), "--no-progress",
                       cwd=tmp_path)
    assert proc.returncode == 2 and "nothing was written" in proc.stderr
    assert not out.exists() and not Path(f"{out}.partial").exists()


# -- 8: another sensor, another aspect ratio, a recording shorter than a clip -----------------------------------
def test_another_sensor_is_a_warning_in_every_path_and_another_aspect_ratio_an_error(fitted, shared_data, tmp_path):
    from eventtransact.deploy.geometry import GeometryError, GeometryWarning

    root, ckpt, _ = fitted
    nmnist = shared_data / "nmnist_small" / "1.bs2"  # 34x34, 0.3 s: the same aspect ratio, shorter than a clip
    dvx = shared_data / "dvxplorer_aedat4" / "test.aedat4"  # 320x240
    proc = _in_process("predict", f"--ckpt_path={ckpt}", "--input", str(nmnist), "--output", str(tmp_path / "n.csv"),
                       "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0
    assert "warning: " in proc.stderr and "sensor 34x34, the model was trained on 128x128" in proc.stderr
    assert "shorter than one clip" in proc.stderr
    proc = _in_process("predict", f"--ckpt_path={ckpt}", "--input", str(dvx), "--output", str(tmp_path / "d.csv"),
                       "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2 and "aspect 1.33" in proc.stderr and "--allow-other-sensor" in proc.stderr
    assert not (tmp_path / "d.csv").exists()
    proc = _in_process("predict", f"--ckpt_path={ckpt}", "--input", str(dvx), "--output", str(tmp_path / "d.csv"),
                       "--no-progress", "--allow-other-sensor", cwd=tmp_path)
    assert proc.returncode == 0 and "not to be trusted" in proc.stderr
    proc = _in_process("stream", f"--ckpt_path={ckpt}", "--input", str(dvx), "--output", str(tmp_path / "s.jsonl"),
                       "--backend", "torch", cwd=tmp_path)
    assert proc.returncode == 2 and "the recording's sensor is 320x240" in proc.stderr
    proc = _in_process("stream", f"--ckpt_path={ckpt}", "--input", str(nmnist), "--output", str(tmp_path / "s.jsonl"),
                       "--backend", "torch", cwd=tmp_path)
    assert proc.returncode == 0 and "warning: the recording's sensor is 34x34" in proc.stderr
    # test on a folder of another sensor: an error naming the option, a warning with it
    folder = tmp_path / "dvx"
    for cls, name in (("walking", "test.aedat4"), ("clamp", "data_sample.aedat4")):
        (folder / cls).mkdir(parents=True)
        (folder / cls / name).symlink_to(shared_data / "dvxplorer_aedat4" / name)
    args = ["test", "--config", "folder", f"--data.root={folder}", f"--ckpt_path={ckpt}", "--data.frames.img_size=32",
            "--data.num_workers=0", "--trainer.enable_progress_bar=false"]
    proc = _in_process(*args, cwd=tmp_path)
    assert proc.returncode == 2 and "--data.allow_other_sensor=true" in proc.stderr and not (tmp_path / "runs").exists()
    with pytest.warns(GeometryWarning, match="shorter than one clip"):
        proc = _in_process(*args, "--data.allow_other_sensor=true", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # the exported model
    from eventtransact.deploy.export import ExportedModel

    model = tmp_path / "model.onnx"
    assert _in_process("export", f"--ckpt_path={ckpt}", "--format", "onnx", "--output", str(model),
                       cwd=tmp_path).returncode == 0
    exported = ExportedModel(model)
    with pytest.warns(GeometryWarning, match="sensor 34x34, the model was trained on 128x128"):
        exported.predict_file(nmnist)
    with pytest.raises(GeometryError, match="allow_other_sensor=True"):
        exported.predict_file(dvx)


# -- 9: quiet and quick --------------------------------------------------------------------------------------
def test_fit_help_is_quick_and_lists_the_data_options_and_short_class_names_resolve(tmp_path, capsys):
    from eventtransact.commands import main

    proc = _run("fit", "--help", cwd=tmp_path, timeout=60)
    assert proc.returncode == 0
    # the short page is made without Lightning (no timing asserted: the machine is shared)
    probe = subprocess.run([sys.executable, "-c", "import sys\nfrom eventtransact.commands.fit_help import fit_help\n"
                            "fit_help('fit')\nprint('lightning' in sys.modules)"], capture_output=True, text=True)
    assert probe.stdout.strip() == "False", probe.stderr
    options = [line.split()[0] for line in proc.stdout.splitlines() if line.startswith("  --")]
    assert "--data.recording" not in options and all(o.startswith(("--data.", "--model.", "--trainer.", "--config",
                                                                     "--ckpt_path", "--seed", "--print_config", "--checkpoint.")) for o in options), options
    for option in ("--data.root", "--data.class_from", "--data.test_all", "--data.frames.n_frames",
                   "--data.event_transform", "--help-all"):
        assert option in proc.stdout, option
    assert len(proc.stdout.splitlines()) < 120
    assert main(["fit", "--data.help", "EventFolderDataModule"]) == 0
    assert "--data.class_from" in capsys.readouterr().out


# -- 10: long steps say what they do; the errors figure counts windows and its title overlaps nothing ------------
def test_show_errors_export_and_stream_say_what_they_do(fitted, tmp_path):
    root, ckpt, _ = fitted
    out = tmp_path / "errors.png"
    proc = _in_process("show-errors", f"--ckpt_path={ckpt}", "--config", "folder", f"--data.root={root}",
                       "--data.num_workers=0", "--data.test_all=true", "--limit", "4", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "testing 4 windows" in proc.stderr and "windows," in proc.stdout and out.is_file()
    proc = _in_process("export", f"--ckpt_path={ckpt}", "--format", "torchscript", "--output",
                       str(tmp_path / "m.pt"), "--no-verify", cwd=tmp_path)
    assert proc.returncode == 0 and "exporting to torchscript" in proc.stderr
    proc = _in_process("stream", f"--ckpt_path={ckpt}", "--input", str(root / "walking" / "rec1.aedat"),
                       "--output", str(tmp_path / "s.jsonl"), "--backend", "torch", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr.index("streaming ") < proc.stderr.index("summary:")


def test_the_errors_figure_title_overlaps_nothing_and_names_its_unit():
    import numpy as np

    from eventtransact.viz import render

    cm = np.array([[40, 2, 3], [5, 30, 5], [4, 6, 30]])
    frames = np.random.default_rng(0).random((8, 2, 32, 32)).astype(np.float32)
    examples = [render.ErrorExample(frames=frames, true="walking", pred="clamp", prob=0.9,
                                    name=f"walking/a_much_longer_recording_name_{i}.aedat@1000ms (clip 1/3)")
                for i in range(3)]
    fig = render.errors_figure(cm, ["walking", "standing_up", "clamp"], examples,
                               title="last.ckpt (3 classes, 8-frame clips)", n_errors=25, unit="windows")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    texts = [t for t in fig.texts if t.get_text()]
    head = next(t for t in texts if "test accuracy" in t.get_text())
    assert "125 windows, 25 misclassified; the 3 most confident at right" in head.get_text()
    box = head.get_window_extent(renderer)
    for other in texts:
        if other is not head:
            assert not box.overlaps(other.get_window_extent(renderer)), other.get_text()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(renderer))


# -- 6: Ctrl-C mid-epoch, then resume: the same steps and the same data order as an uninterrupted fit ---------------
@pytest.mark.parametrize("where", ["after_step", "in_step"])
def test_a_fit_interrupted_mid_epoch_resumes_with_the_same_steps_and_data_order(recordings, tmp_path, monkeypatch,
                                                                                where):
    import torch

    from eventtransact.training.checkpoint import read_checkpoint
    from eventtransact.training.module import EventTransAct

    args = ["fit", "--config", "folder", f"--data.root={recordings}", *TINY_FIT, "--trainer.max_epochs=2",
            "--trainer.limit_train_batches=3", "--data.batch_size=2", "--trainer.log_every_n_steps=1"]
    seen: list[list[int]] = []
    losses: list[tuple[int, float]] = []

    def record(self, outputs, batch, batch_idx):
        seen.append(batch["index"].tolist())
        loss = outputs["loss"] if isinstance(outputs, dict) else outputs
        losses.append((int(self.trainer.global_step), float(loss)))

    def record_then_stop(self, outputs, batch, batch_idx):
        record(self, outputs, batch, batch_idx)
        if self.trainer.global_step == 4:  # Ctrl-C in epoch 1, after its first batch
            raise KeyboardInterrupt

    step = EventTransAct.training_step

    def stop_in_step(self, *a, **k):
        out = step(self, *a, **k)  # the forward pass has drawn its dropout masks
        if self.trainer.global_step == 4:  # Ctrl-C in epoch 1, during its second batch
            raise KeyboardInterrupt
        return out

    for name in ("a", "b"):
        (tmp_path / name).mkdir()
    with monkeypatch.context() as m:
        m.setattr(EventTransAct, "on_train_batch_end", record, raising=False)
        assert _in_process(*args, cwd=tmp_path / "a").returncode == 0
        whole, seen[:] = list(seen), []
        whole_losses, losses[:] = list(losses), []
        if where == "after_step":
            m.setattr(EventTransAct, "on_train_batch_end", record_then_stop, raising=False)
        else:
            m.setattr(EventTransAct, "training_step", stop_in_step)
        cut = _in_process(*args, cwd=tmp_path / "b")
        m.setattr(EventTransAct, "training_step", step)
        assert cut.returncode == 130 and "resume with: " in cut.stdout, cut.stdout[-2000:] + cut.stderr[-2000:]
        last = tmp_path / "b" / "runs" / "folder" / "version_0" / "checkpoints" / "last.ckpt"
        assert read_checkpoint(last, mmap=True)["global_step"] == 4
        m.setattr(EventTransAct, "on_train_batch_end", record, raising=False)
        resumed = _in_process(*args, f"--ckpt_path={last}", cwd=tmp_path / "b")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "not resumable" not in resumed.stderr
    assert len(whole) == 6 and seen == whole, (whole, seen)  # the batches of the interrupted epoch's rest, in order
    # the same losses at the same steps (dropout, stochastic depth draw what the uninterrupted fit drew)
    assert [s for s, _ in losses] == [s for s, _ in whole_losses] == [1, 2, 3, 4, 5, 6], (whole_losses, losses)
    torch.testing.assert_close([v for _, v in losses], [v for _, v in whole_losses], rtol=0, atol=1e-6)

    def logged(d: str) -> dict[int, float]:  # metrics.csv's training loss by logged step
        with (tmp_path / d / "runs" / "folder" / "version_0" / "metrics.csv").open(newline="") as f:
            return {int(r["step"]): float(r["train/loss"]) for r in csv.DictReader(f) if r.get("train/loss")}

    whole_csv, resumed_csv = logged("a"), logged("b")
    if where == "after_step":  # Ctrl-C in on_train_batch_end comes before that step's row (step 3) is logged
        del whole_csv[3]
    assert sorted(resumed_csv) == sorted(whole_csv), (whole_csv, resumed_csv)
    torch.testing.assert_close(resumed_csv, whole_csv, rtol=0, atol=1e-6)
    steps = [read_checkpoint(tmp_path / d / "runs" / "folder" / "version_0" / "checkpoints" / "last.ckpt",
                             mmap=True)["global_step"] for d in ("a", "b")]
    assert steps == [6, 6]


def test_a_resumed_fit_is_quiet(fitted, tmp_path):
    root, ckpt, work = fitted
    proc = _in_process("fit", "--config", "folder", f"--data.root={root}", *TINY_FIT, "--trainer.max_epochs=2",
                       f"--ckpt_path={ckpt}", cwd=work)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for noise in ("exists and is not empty", "not resumable", "GPU available", "SplitWarning", "Total Flops"):
        assert noise not in proc.stderr + proc.stdout, noise
    assert f"run folder: {ckpt.parent.parent}" in proc.stdout
