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
from eventtransact.events.video import Crop, cut_segments, read_video, simulate_video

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
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video" * 10)
    with pytest.raises(ValueError, match="junk.avi"):
        read_video(junk)


def test_cut_segments_whole_and_rezeroed() -> None:
    t = np.arange(0, 1_000_000, 1000)
    stream = EventStream(make_events(t % 8, t % 4, t, t % 2), (8, 4), "s", {"frame_t_us": (0.0, 999_000.0)})
    parts = cut_segments(stream, 250_000, 250_000)
    assert [t0 for t0, _ in parts] == [0, 250_000, 500_000]  # the last segment would end after the stream
    assert all(len(p) == 250 and p.events["t"][0] == 0 and p.events["t"][-1] == 249_000 for _, p in parts)
    assert np.array_equal(parts[1][1].events["x"], stream.events["x"][250:500])
    overlapping = cut_segments(stream, 500_000, 100_000)
    assert [t0 for t0, _ in overlapping] == [0, 100_000, 200_000, 300_000, 400_000]
    with pytest.raises(ValueError, match="> 0"):
        cut_segments(stream, 0, 1)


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
    argv = ["simulate", str(video), "--out", str(out), "--prefix", "walking_sim", "--crop", "0", "0", "60", "60",
            "--crop", "20", "0", "60", "60", "--size", "32", "32", "--clip-s", "0.5", "--stride-s", "0.5",
            "--seed", "3"]
    assert cli_main(argv) == 0
    manifest = json.loads((out / "simulate.json").read_text())
    files = sorted(p.name for p in out.glob("*.npz"))
    assert files == sorted(r["file"] for r in manifest["recordings"]) and len(files) == 2 * 3
    assert manifest["crops"][1] == {"x": 20, "y": 0, "w": 60, "h": 60} and manifest["seed"] == 3
    assert len(manifest["md5"]) == 32 and manifest["fps"] == pytest.approx(20.0)
    rec = read_events(out / files[0])
    assert rec.sensor_size == (32, 32) and len(rec) == manifest["recordings"][0]["events"]
    assert 0 <= rec.events["t"].min() and rec.events["t"].max() < 500_000
    assert "crop 1" in capsys.readouterr().out
    # the same seed gives the same recordings; an existing file is kept unless --overwrite
    assert cli_main(argv) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    before = (out / files[0]).read_bytes()
    assert cli_main([*argv, "--overwrite"]) == 0 and (out / files[0]).read_bytes() == before


@pytest.mark.parametrize(("extra", "message"), [
    (["--stride-s", "1"], "--stride-s needs --clip-s"),
    (["--clip-s", "60"], "shorter than --clip-s"),
    (["--clip-s", "0"], "--clip-s must be > 0"),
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
    (t0, first), (t1, _) = cut_segments(stream, 1_000_000, 1_000_000)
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
    with pytest.raises(ValueError, match="overlaps the data folder"):
        EventFolderDataModule(root=str(root / "a"), classes=["more"], cache_dir=None,
                              extra_train_root=str(root)).split_files("train")
    other = _tree(tmp_path / "other", {"c": 1})
    with pytest.raises(ValueError, match=r"class folder\(s\) \['c'\] are not among the classes"):
        EventFolderDataModule(root=str(root), cache_dir=None, extra_train_root=str(other)).split_files("train")
    odd = tmp_path / "odd"
    odd.mkdir()
    _recording(odd / "a_x.npz", 0, size=64)
    dm = EventFolderDataModule(root=str(root), cache_dir=None, class_from="filename", classes=["a", "b"],
                               extra_train_root=str(odd))
    with pytest.raises(ValueError, match="sensor size mismatch"):
        _ = dm.sensor_size
