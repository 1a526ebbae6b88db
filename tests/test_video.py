"""Videos to recordings: decoding, crops and resizing (events/video.py), cutting a simulated stream into
recordings, ``eventtransact simulate`` and the folder module's ``extra_train_root``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eventtransact.commands import main as cli_main
from eventtransact.data import EventFolderDataModule
from eventtransact.events import read_events
from eventtransact.events.simulate import SimulatorConfig
from eventtransact.events.types import EventStream, make_events
from eventtransact.events.video import (
    Crop,
    calibrate_threshold,
    cut_segments,
    median_segment_rate,
    read_video,
    segment_starts,
    simulate_video,
)

QUIET = SimulatorConfig(noise_rate_hz=0.0, hot_pixel_fraction=0.0)


def _cv2():
    return pytest.importorskip("cv2", reason="OpenCV (cv2) is optional; install opencv-python-headless to run")


def write_video(path: Path, n: int = 20, size: tuple[int, int] = (80, 60), fps: float = 20.0) -> Path:
    """A bright square moving right on a dark background, as an MJPG AVI."""
    cv2 = _cv2()
    w, h = size
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert out.isOpened()
    for i in range(n):
        frame = np.full((h, w, 3), 20, np.uint8)
        x = 5 + 2 * i
        frame[20:40, x:x + 15] = 230
        out.write(frame)
    out.release()
    return path


def test_read_video_crops_and_resizes(tmp_path: Path) -> None:
    video = write_video(tmp_path / "square.avi")
    whole, part = read_video(video, [Crop(0, 0, 80, 60), Crop(10, 10, 40, 40)], None)
    assert whole.frames.shape == (20, 60, 80) and whole.frames.dtype == np.uint8
    assert part.frames.shape == (20, 40, 40) and whole.fps == pytest.approx(20.0)
    assert np.array_equal(part.frames, whole.frames[:, 10:50, 10:50])
    (small,) = read_video(video, [Crop(10, 10, 40, 40)], (20, 10), fps=50.0, max_frames=7)
    assert small.frames.shape == (7, 10, 20) and small.fps == 50.0 and small.frame_size == (80, 60)
    assert abs(float(small.frames.mean()) - float(part.frames[:7].mean())) < 3  # area averaging keeps the mean


def test_read_video_errors_name_the_file(tmp_path: Path) -> None:
    video = write_video(tmp_path / "square.avi")
    with pytest.raises(ValueError, match=r"square.avi: crop .* outside the 80x60 frames"):
        read_video(video, [Crop(50, 0, 40, 10)])
    with pytest.raises(ValueError, match="w, h >= 1"):
        read_video(video, [Crop(0, 0, 0, 10)])
    with pytest.raises(FileNotFoundError, match="video not found"):
        read_video(tmp_path / "none.avi")
    with pytest.raises(ValueError, match=r"square.avi: more than 0.0 GiB of frames after 2 frames \(4,800 bytes"):
        read_video(video, max_bytes=3 * 80 * 60 - 1)
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video" * 10)
    with pytest.raises(ValueError, match="junk.avi"):
        read_video(junk)


def test_cut_segments_whole_and_rezeroed() -> None:
    t = np.arange(0, 1_000_000, 1000)
    stream = EventStream(make_events(t % 8, t % 4, t, t % 2), (8, 4), "s", {"frame_t_us": (0.0, 999_000.0)})
    parts = list(cut_segments(stream, 250_000, 250_000))
    assert [t0 for t0, _ in parts] == [0, 250_000, 500_000]  # the last segment would end after the stream
    assert all(len(p) == 250 and p.events["t"][0] == 0 and p.events["t"][-1] == 249_000 for _, p in parts)
    assert np.array_equal(parts[1][1].events["x"], stream.events["x"][250:500])
    assert parts[1][1].meta["frame_t_us"] == (0.0, 250_000.0)  # re-zeroed: a segment can be cut again
    assert [t0 for t0, _ in cut_segments(parts[1][1], 100_000, 100_000)] == [0, 100_000]
    overlapping = [t0 for t0, _ in cut_segments(stream, 500_000, 100_000)]
    assert overlapping == [0, 100_000, 200_000, 300_000, 400_000]
    assert segment_starts(0, 1_000_000, 500_000, 500_000) == [0, 500_000]  # the last one ends exactly at the end
    with pytest.raises(ValueError, match=">= 1 us"):
        segment_starts(0, 10, 0, 1)


def test_cut_segments_of_a_read_recording_start_at_its_first_event() -> None:
    t = np.arange(1_000_000_000, 1_003_000_000, 1000)  # 3 s of events starting 1000 s into the clock
    stream = EventStream(make_events(t % 8, t % 4, t, t % 2), (8, 4), "file")
    parts = list(cut_segments(stream, 1_000_000, 1_000_000))
    assert [t0 for t0, _ in parts] == [1_000_000_000, 1_001_000_000]  # the third would end 1 ms after the last event
    assert all(len(p) == 1000 for _, p in parts)
    assert list(cut_segments(EventStream(stream.events[:0], (8, 4), "empty"), 10, 10)) == []


def test_simulated_square_moves_right(tmp_path: Path) -> None:
    (part,) = read_video(write_video(tmp_path / "square.avi"), [Crop(0, 10, 80, 40)])
    ev = simulate_video(part, config=QUIET).events
    assert len(ev) > 500
    early, late = ev[ev["t"] < 300_000], ev[ev["t"] > 600_000]
    assert late["x"].mean() > early["x"].mean() + 10  # the square moved 2 px a frame
    on = ev[ev["p"] == 1]
    assert on["x"].mean() > ev[ev["p"] == 0]["x"].mean()  # its leading edge brightens, its trailing edge darkens


def test_simulate_command_writes_readable_recordings(tmp_path: Path, capsys) -> None:
    video = write_video(tmp_path / "square.avi", n=40)
    out = tmp_path / "sim"
    argv = ["simulate", str(video), "--out", str(out), "--prefix", "walking_sim", "--crop", "0", "0", "60", "50",
            "--crop", "20", "0", "60", "50", "--size", "40", "20", "--clip-s", "0.5", "--stride-s", "0.25",
            "--seed", "3"]
    assert cli_main(argv) == 0
    manifest = json.loads((out / "walking_sim.simulate.json").read_text())
    files = sorted(p.name for p in out.glob("*.npz"))
    assert files == sorted(r["file"] for r in manifest["recordings"]) and len(files) == 2 * 6  # 1.95 s: 6 starts
    assert "walking_sim_crop1_0000250ms.npz" in files  # named by the start in whole milliseconds
    assert manifest["crops"][1] == {"x": 20, "y": 0, "w": 60, "h": 50} and manifest["seed"] == 3
    assert len(manifest["md5"]) == 32 and manifest["fps"] == pytest.approx(20.0)
    rec = read_events(out / files[0])
    assert rec.sensor_size == (40, 20) and len(rec) == manifest["recordings"][0]["events"]
    assert rec.events["x"].max() < 40 and rec.events["y"].max() < 20 and rec.events["x"].max() >= 20
    assert 0 <= rec.events["t"].min() and rec.events["t"].max() < 500_000
    assert "crop 1" in capsys.readouterr().out
    # the same seed gives the same recordings; existing files are kept unless --overwrite
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert "13 file(s) of this run exist already" in err and "pass --overwrite" in err
    before = (out / files[0]).read_bytes()
    assert cli_main([*argv, "--overwrite"]) == 0 and (out / files[0]).read_bytes() == before
    # another video (prefix) into the same folder keeps the first one's manifest and says what else is there
    capsys.readouterr()
    assert cli_main(["simulate", str(video), "--out", str(out), "--prefix", "walking_sim2", "--clip-s", "1"]) == 0
    assert (out / "walking_sim.simulate.json").is_file() and (out / "walking_sim2.simulate.json").is_file()
    # a shorter clip for the first prefix leaves its earlier files behind: named in a note
    assert cli_main([*argv[:-6], "--clip-s", "1", "--stride-s", "1", "--seed", "3", "--overwrite"]) == 0
    assert "other file(s) with the prefix 'walking_sim'" in capsys.readouterr().out


def test_calibrated_threshold_hits_the_target_rate(tmp_path: Path) -> None:
    parts = read_video(write_video(tmp_path / "square.avi", n=40), [Crop(0, 0, 60, 50)], (40, 20))
    config = SimulatorConfig(noise_rate_hz=1.0, hot_pixel_fraction=0.0)
    kw = {"seed": 1, "length_us": 500_000, "stride_us": 250_000}
    rate = {c: median_segment_rate(parts, SimulatorConfig(contrast_threshold=c, noise_rate_hz=1.0,
                                                          hot_pixel_fraction=0.0), **kw) for c in (0.1, 0.4)}
    assert rate[0.1] > rate[0.4] > 40 * 20 * 1.0 * 0.5  # denser at the lower threshold; above the noise alone
    target = (rate[0.1] + rate[0.4]) / 2
    cal = calibrate_threshold(parts, target, config=config, **kw)
    assert 0.1 < cal.contrast_threshold < 0.4 and cal.target_rate_hz == target
    assert abs(cal.median_rate_hz - target) <= 0.02 * target
    # the rate it reports is the rate the chosen threshold gives
    chosen = SimulatorConfig(contrast_threshold=cal.contrast_threshold, noise_rate_hz=1.0, hot_pixel_fraction=0.0)
    assert median_segment_rate(parts, chosen, **kw) == pytest.approx(cal.median_rate_hz)
    assert cal.converged
    with pytest.raises(ValueError, match=r"out of reach: contrast thresholds 0.02 to 4 give .*lower noise_rate_hz \(1\)"):
        calibrate_threshold(parts, 1.0, config=config, **kw)  # below what the noise alone gives
    with pytest.raises(ValueError, match="even the lowest threshold gives fewer events"):
        calibrate_threshold(parts, 1e9, config=config, **kw)
    steps = []
    cal = calibrate_threshold(parts, target, config=config, **kw, max_steps=3, rel_tol=1e-9,
                              progress=lambda c, r: steps.append((c, r)))
    assert len(steps) == cal.steps == 3 and not cal.converged  # the closest of the 3 thresholds tried
    assert (cal.contrast_threshold, cal.median_rate_hz) == min(steps, key=lambda cr: abs(cr[1] - target))
    with pytest.raises(ValueError, match="positive number of events per second"):
        calibrate_threshold(parts, float("nan"), config=config, **kw)


def test_simulate_command_target_rate(tmp_path: Path, capsys) -> None:
    video = write_video(tmp_path / "square.avi", n=40)
    base = ["simulate", str(video), "--out", str(tmp_path / "sim"), "--size", "40", "20", "--clip-s", "0.5",
            "--noise-rate-hz", "1"]
    assert cli_main([*base, "--contrast-threshold", "0.2"]) == 0
    at_02 = json.loads((tmp_path / "sim" / "sim.simulate.json").read_text())
    rate_02 = float(np.median([r["events"] / 0.5 for r in at_02["recordings"]]))
    assert at_02["calibration"] is None
    assert cli_main([*base, "--target-rate-hz", f"{rate_02 * 0.8:.0f}", "--overwrite"]) == 0
    assert "contrast threshold" in capsys.readouterr().out
    manifest = json.loads((tmp_path / "sim" / "sim.simulate.json").read_text())
    cal = manifest["calibration"]
    assert manifest["config"]["contrast_threshold"] == cal["contrast_threshold"] > 0.2
    rates = [r["events"] / 0.5 for r in manifest["recordings"]]
    assert float(np.median(rates)) == pytest.approx(cal["median_rate_hz"])
    assert cli_main([*base, "--target-rate-hz", "5", "--overwrite"]) == 2
    assert "--target-rate-hz: a median rate of 5 ev/s is out of reach" in capsys.readouterr().err
    assert cli_main([*base, "--target-rate-hz", "5", "--contrast-threshold", "0.3"]) == 2  # one or the other


@pytest.mark.parametrize(("extra", "message"), [
    (["--stride-s", "1"], "--stride-s needs --clip-s"),
    (["--clip-s", "60"], "shorter than --clip-s"),
    (["--clip-s", "0"], "--clip-s must be a finite number of seconds >= 0.001"),
    (["--clip-s", "inf"], "--clip-s must be a finite number of seconds >= 0.001"),
    (["--clip-s", "0.5", "--stride-s", "0.0005"], "--stride-s must be a finite number of seconds >= 0.001"),
    (["--clip-s", "0.1", "--stride-s", "0.0015"], "--stride-s must be a whole number of milliseconds"),
    (["--prefix", "a/b"], "plain file-name prefix"),
    (["--crop", "70", "0", "20", "20"], "outside the 80x60 frames"),
    (["--contrast-threshold", "-1"], "contrast_threshold"),
])
def test_simulate_command_bad_arguments(tmp_path: Path, capsys, extra: list[str], message: str) -> None:
    video = write_video(tmp_path / "square.avi")
    assert cli_main(["simulate", str(video), "--out", str(tmp_path / "o"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_simulate_command_missing_video(tmp_path: Path, capsys) -> None:
    assert cli_main(["simulate", str(tmp_path / "none.mp4"), "--out", str(tmp_path / "o")]) == 2
    assert "video not found" in capsys.readouterr().err


def test_real_video_crop(shared_data: Path, tmp_path: Path) -> None:
    _cv2()
    video = shared_data / "video_for_simulation" / "vtest.avi"
    if not video.is_file():
        pytest.skip(f"real video not found at {video}")
    (part,) = read_video(video, [Crop(300, 100, 384, 384)], (128, 128), max_frames=21)
    assert part.frames.shape == (21, 128, 128) and part.frame_size == (768, 576) and part.fps == pytest.approx(10.0)
    stream = simulate_video(part, seed=0)
    (t0, first), (t1, _) = list(cut_segments(stream, 1_000_000, 1_000_000))
    assert (t0, t1) == (0, 1_000_000) and first.sensor_size == (128, 128)
    assert len(first) > 10_000  # pedestrians walking: far more than the noise (0.3 Hz x 16k pixels)


# ---------------------------------------------------------------------------------- extra training recordings


def _recording(path: Path, seed: int, size: int = 32) -> None:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, 3_000_000, 400))
    np.savez(path, events=make_events(rng.integers(0, size, 400), rng.integers(0, size, 400), t,
                                      rng.integers(0, 2, 400)), sensor_size=np.array([size, size]))


def _tree(root: Path, counts: dict[str, int], seed: int = 0) -> Path:
    for c, n in counts.items():
        (root / c).mkdir(parents=True)
        for i in range(n):
            _recording(root / c / f"{c}_{i}.npz", seed + 100 * len(c) + i)
    return root


def test_extra_training_recordings_join_training_only(tmp_path: Path, capsys) -> None:
    root = _tree(tmp_path / "real", {"a": 3, "b": 3})
    extra = _tree(tmp_path / "sim", {"a": 4})
    common = dict(root=str(root), cache_dir=None, extra_train_root=str(extra), sample_length_ms=1000)
    for fold in range(3):
        dm = EventFolderDataModule(folds=3, fold=fold, val_fraction=0.0, **common)
        train, test = dm.split_files("train"), dm.split_files("test")
        assert sum(f.startswith("extra_train:") for f in train) == 4
        assert test and not any(f.startswith("extra_train:") for f in test)
        assert dm.split_class_counts()["train"] == [2 + 4, 2]
    printed = capsys.readouterr().out
    assert "4 extra training recording(s)" in printed and "(a 4, b 0), in training only" in printed
    dm = EventFolderDataModule(val_fraction=0.34, test_fraction=0.34, **common)
    assert not any(f.startswith("extra_train:") for s in ("val", "test") for f in dm.split_files(s))
    recs = dm.recordings("train")
    extra_recs = [r for r in recs if r.name.startswith("extra_train:")]
    assert len({r.group for r in extra_recs}) == 4 and len(extra_recs) >= 4 * 2  # windows of 1 s
    assert {r.label for r in extra_recs} == {0}
    # test_all on a new folder ignores the extra folder
    dm = EventFolderDataModule(test_all=True, **common)
    assert dm.split_files("train") == [] and not any(f.startswith("extra_train:") for f in dm.split_files("test"))


def test_extra_training_folder_errors(tmp_path: Path) -> None:
    root = _tree(tmp_path / "real", {"a": 2, "b": 2})
    with pytest.raises(FileNotFoundError, match="extra_train_root: folder not found"):
        EventFolderDataModule(root=str(root), cache_dir=None, extra_train_root=str(tmp_path / "none")).split_files("train")
    _tree(root / "a" / "more", {"a": 1})
    with pytest.raises(ValueError, match="overlaps the data folder"):
        EventFolderDataModule(root=str(root), cache_dir=None, extra_train_root=str(root / "a" / "more")).split_files("train")
    inner = _tree(tmp_path / "outer" / "inner", {"a": 2, "b": 2})
    _tree(tmp_path / "outer", {"a": 1})
    with pytest.raises(ValueError, match="overlaps the data folder"):
        EventFolderDataModule(root=str(inner), cache_dir=None, extra_train_root=str(tmp_path / "outer")).split_files("train")
    other = _tree(tmp_path / "other", {"c": 1})
    with pytest.raises(ValueError, match=r"class folder\(s\) \['c'\] are not among the classes"):
        EventFolderDataModule(root=str(root), cache_dir=None, extra_train_root=str(other)).split_files("train")
    odd = tmp_path / "odd"
    odd.mkdir()
    _recording(odd / "a_x.npz", 0, size=64)
    dm = EventFolderDataModule(root=str(root), cache_dir=None, class_from="filename", classes=["a", "b"],
                               extra_train_root=str(odd))
    assert dm.sensor_size == (32, 32)  # the data folder's
    with pytest.raises(ValueError, match=r"sensor size mismatch: .*a_x.npz \(extra_train_root\) is 64x64"):
        dm.split_files("train")
    dm = EventFolderDataModule(root=str(root), cache_dir=None, class_from="filename", classes=["a", "b"],
                               extra_train_root=str(odd), folds=2)
    with pytest.raises(ValueError, match="sensor size mismatch"):
        dm.prepare_data()


def test_extra_recordings_are_not_validated_on_by_the_fallback(tmp_path: Path) -> None:
    root = _tree(tmp_path / "real", {"a": 2, "b": 2})
    extra = _tree(tmp_path / "sim", {"a": 3})
    dm = EventFolderDataModule(root=str(root), cache_dir=None, extra_train_root=str(extra), val_fraction=0.0,
                               test_fraction=0.0)
    with pytest.warns(UserWarning, match="no validation split"):
        val = dm.recordings("val")
    assert sorted(r.name for r in val) == sorted(dm.split_files("train")[:4])  # the folder's 4, none extra
    assert len(dm.recordings("train")) == 7


def test_testing_does_not_need_the_extra_folder(tmp_path: Path, capsys) -> None:
    root = _tree(tmp_path / "real", {"a": 2, "b": 2})
    extra = _tree(tmp_path / "sim", {"a": 1})
    common = dict(root=str(root), extra_train_root=str(extra), folds=2, fold=0, val_fraction=0.0,
                  cache_dir=str(tmp_path / "cache"))
    dm = EventFolderDataModule(**common)
    dm.prepare_data()  # decodes the extra recordings too, assigns nothing, reports nothing
    assert len(list((tmp_path / "cache").rglob("*.npy"))) == 4 + 1
    assert dm._extra_items is None and "extra training" not in capsys.readouterr().out
    assert "extra_train:a/a_0.npz" in dm.split_files("train")
    assert capsys.readouterr().out.count("1 extra training recording(s)") == 1
    dm.split_files("train")
    assert "extra training" not in capsys.readouterr().out  # reported once
    # the extra folder moved away: testing still works, fitting names the folder
    extra.rename(tmp_path / "moved")
    dm = EventFolderDataModule(**common)
    dm.prepare_data()
    dm.setup("test")
    assert len(dm.datasets["test"]) == 2
    with pytest.raises(FileNotFoundError, match="extra_train_root: folder not found"):
        dm.setup("fit")
