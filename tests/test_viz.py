"""Pictures: colours of event frames, sizes of the figures and GIFs the commands write, empty windows,
and the commands on a synthetic recording, a real file, a tiny synthetic config and a tiny checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from eventtransact.commands import main as cli_main
from eventtransact.commands.config import load_data_module, split_data_args
from eventtransact.data.synthetic_scenes import simulate_gesture
from eventtransact.events import make_events
from eventtransact.viz import render
from eventtransact.viz.windows import frame_windows, span_labels


def show_main(argv: list[str]) -> int:
    return cli_main(["show", *argv])


def show_clip_main(argv: list[str]) -> int:
    return cli_main(["show-clip", *argv])


def show_errors_main(argv: list[str]) -> int:
    return cli_main(["show-errors", *argv])

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "synthetic.yaml"
BG = tuple(int(round(255 * v)) for v in render.BACKGROUND)


def _png_size(path: Path) -> tuple[int, int]:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        return im.size


def _gif_frames(path: Path) -> list[np.ndarray]:
    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a"), f"{path} is not a GIF"
    out = []
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
    return out


def _grid_px(n: int, hw: tuple[int, int], ncols: int | None = None, dpi: int = render.DPI) -> tuple[int, int]:
    lay = render.grid_layout(n, hw, ncols)
    return round(lay.width * dpi), round(lay.height * dpi)


@pytest.fixture(scope="module")
def tiny_cache(tmp_path_factory) -> Path:
    """One folder for the tiny synthetic data set, shared by the tests of this module (simulated once)."""
    return tmp_path_factory.mktemp("tiny")


@pytest.fixture(scope="module")
def synthetic_file(tmp_path_factory) -> Path:
    """A 0.6 s synthetic recording on a 64 x 48 sensor, saved as a structured .npy."""
    stream = simulate_gesture(2, seed=1, sensor_size=(64, 48), duration_us=600_000)
    path = tmp_path_factory.mktemp("rec") / "clockwise.npy"
    np.save(path, stream.events)
    return path


# -- pure rendering --------------------------------------------------------------------------------
def test_colours_of_a_frame():
    frame = np.zeros((2, 3, 4), np.float32)
    frame[1, 0, 0] = 5  # ON
    frame[0, 1, 1] = 5  # OFF
    frame[1, 2, 2] = 1  # one ON event: visible, fainter
    rgb = render.frame_to_rgb(frame, vmax=5)
    assert rgb.shape == (3, 4, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[0, 0], np.round(255 * render.ON_COLOR))
    np.testing.assert_array_equal(rgb[1, 1], np.round(255 * render.OFF_COLOR))
    assert tuple(rgb[0, 3]) == BG  # no event: background
    on, bg = rgb[2, 2].astype(int), np.array(BG)
    assert np.abs(on - bg).sum() > 60 and np.abs(on - rgb[0, 0].astype(int)).sum() > 10
    # ON reads lighter and OFF darker than the background, also in greyscale
    lum = (rgb.astype(float) * [0.299, 0.587, 0.114]).sum(-1)
    assert lum[0, 0] > lum[0, 3] + 40 > lum[1, 1] + 80


def test_empty_frames_are_background():
    frames = np.zeros((3, 2, 8, 8), np.float32)
    assert render.auto_vmax(frames) == 1.0
    rgb = render.frames_to_rgb(frames)
    assert (rgb == np.array(BG, np.uint8)).all()


def test_frame_windows_and_labels():
    centers, window = frame_windows(1_000, 11_000, 5)
    assert window == 2_000 and np.allclose(centers, [2_000, 4_000, 6_000, 8_000, 10_000])
    centers, window = frame_windows(0, 10**6, 3, window_ms=5, spacing_ms=25, start_ms=100)
    assert window == 5_000 and np.allclose(centers, [102_500, 127_500, 152_500])
    assert span_labels(centers, window, 0) == ["100–105 ms", "125–130 ms", "150–155 ms"]
    _, window = frame_windows(0, 1, 4, start_ms=50)  # starts past the end: 1 ms windows, no error
    assert window == 1_000
    with pytest.raises(ValueError, match="--frames"):
        frame_windows(0, 10, 0)


def test_data_arguments(tmp_path):
    own, data = split_data_args(["--index", "3", "--data.root", "/x", "--data.frames.n_frames=4", "--out", "a.png"])
    assert own == ["--index", "3", "--out", "a.png"] and data == ["--data.root", "/x", "--data.frames.n_frames=4"]
    # parsed by jsonargparse, as `fit` parses them: with or without init_args, values typed by the signature
    dm = load_data_module(CONFIG, [f"--data.root={tmp_path}", "--data.frames.n_frames=4",
                                   "--data.init_args.sensor_size=[32, 32]", "--data.init_args.batch_size", "3"])
    assert dm.root == tmp_path and dm.frames.n_frames == 4 and dm.sensor_size == (32, 32) and dm.batch_size == 3
    with pytest.raises(ValueError, match="num_classes' is not accepted"):
        load_data_module(CONFIG, ["--data.init_args.num_classes=12"])
    with pytest.raises(ValueError, match="rho_us must be > 0"):
        load_data_module(CONFIG, ["--data.frames.rho_us=0"])


def test_grid_figure_labels_every_frame_and_has_the_planned_size():
    frames = np.zeros((5, 2, 16, 32), np.float32)
    frames[0, 1, 3, 4] = 2
    fig = render.grid_figure(frames, [f"f{k}" for k in range(5)], title="t")
    assert [ax.get_xlabel() for ax in fig.axes] == [f"f{k}" for k in range(5)]
    lay = render.grid_layout(5, (16, 32))
    assert (lay.rows, lay.cols) == (1, 5) and render.figure_pixels(fig) == _grid_px(5, (16, 32))
    assert [(g.rows, g.cols) for g in map(lambda n: render.grid_layout(n, (8, 8)), (8, 12, 13))] == [
        (2, 4), (2, 6), (3, 5)]


# -- show FILE -------------------------------------------------------------------------------------
def test_show_synthetic_recording_png_and_gif(synthetic_file, tmp_path):
    png = tmp_path / "rec.png"
    assert show_main([str(synthetic_file), "--out", str(png), "--frames", "8"]) == 0
    assert _png_size(png) == _grid_px(8, (48, 64))  # 8 frames: 2 rows of 4
    gif = tmp_path / "rec.gif"
    assert show_main([str(synthetic_file), "--out", str(gif), "--frames", "5", "--window-ms", "20"]) == 0
    frames = _gif_frames(gif)
    up = -(-256 // 64)  # enlarged to >= 256 px on the long side
    assert len(frames) == 5 and frames[0].shape == (48 * up + render.gif_strip_px(64 * up), 64 * up, 3)


def test_empty_window_renders_as_an_empty_labelled_frame(synthetic_file, tmp_path):
    # windows 2-3 lie past the end of the 0.6 s recording
    gif = tmp_path / "late.gif"
    assert show_main([str(synthetic_file), "--out", str(gif), "--frames", "4", "--window-ms", "200",
                      "--start-ms", "300"]) == 0
    frames = _gif_frames(gif)
    h = 48 * 4
    assert not (frames[0][:h] == BG).all(axis=-1).all()  # events in the first window
    for f in frames[2:]:
        assert (f[:h] == BG).all()  # the picture is plain background...
        assert (f[h:] < 100).all(axis=-1).any()  # ...with its time written under it
    png = tmp_path / "late.png"
    assert show_main([str(synthetic_file), "--out", str(png), "--frames", "4", "--window-ms", "200",
                      "--start-ms", "300"]) == 0
    assert _png_size(png) == _grid_px(4, (48, 64))
    # a recording with no events at all
    empty = tmp_path / "empty.npy"
    np.save(empty, make_events([], [], [], []))
    assert show_main([str(empty), "--sensor-size", "16", "16", "--out", str(tmp_path / "e.png"), "--frames", "3"]) == 0
    assert _png_size(tmp_path / "e.png") == _grid_px(3, (16, 16))


def test_show_real_recording(shared_data, tmp_path):
    path = shared_data / "dvs128_human_actions" / "alex_walking_again.aedat"
    png = tmp_path / "walk.png"
    assert show_main([str(path), "--out", str(png), "--window-ms", "50", "--spacing-ms", "400"]) == 0
    assert _png_size(png) == _grid_px(12, (128, 128))
    gif = tmp_path / "walk.gif"
    assert show_main([str(path), "--out", str(gif), "--frames", "6", "--window-ms", "30"]) == 0
    frames = _gif_frames(gif)
    assert len(frames) == 6 and frames[0].shape == (256 + render.gif_strip_px(256), 256, 3)


def test_show_reports_bad_input(tmp_path, capsys):
    assert show_main([str(tmp_path / "missing.aedat")]) == 2
    assert "missing.aedat" in capsys.readouterr().err
    assert show_main(["--config", str(CONFIG)]) == 2
    assert "--index" in capsys.readouterr().err


@pytest.mark.parametrize("option, value, expected", [
    ("--frames", "0", "--frames must be >= 1 and <= 500, got 0"),
    ("--frames", "100000", "--frames must be >= 1 and <= 500, got 100000"),
    ("--dpi", "0", "--dpi must be >= 10 and <= 1200, got 0"),
    ("--ncols", "0", "--ncols must be >= 1 and <= 500, got 0"),
])
def test_show_checks_picture_options(synthetic_file, tmp_path, capsys, option, value, expected):
    """Zero used to become the default silently, and 100000 frames was a 12 GiB MemoryError."""
    out = tmp_path / "x.png"
    assert show_main([str(synthetic_file), "--out", str(out), option, value]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.splitlines()) <= 3
    assert not out.exists()


# -- data modules: show --config, show-clip, show-errors -------------------------------------------
def test_show_sample_of_a_data_module(tiny_cache, tmp_path, tiny_data):
    out = tmp_path / "sample.png"
    assert show_main(["--config", str(CONFIG), "--index", "2", "--split", "test", "--out", str(out), "--frames", "6",
                      *tiny_data(tiny_cache)]) == 0
    assert _png_size(out) == _grid_px(6, (32, 32))


def test_show_clip_with_its_twin(tiny_cache, tmp_path, tiny_data):
    out = tmp_path / "clip.png"
    assert show_clip_main(["--config", str(CONFIG), "--index", "1", "--epoch", "3", "--out", str(out),
                           *tiny_data(tiny_cache)]) == 0
    lay = render.twin_layout(4, (32, 32))
    assert _png_size(out) == (round(lay.width * render.DPI), round(lay.height * render.DPI))
    gif = tmp_path / "clip.gif"
    assert show_clip_main(["--config", str(CONFIG), "--index", "1", "--out", str(gif), *tiny_data(tiny_cache)]) == 0
    frames = _gif_frames(gif)
    w = 32 + 2 + 32  # the view, a 2-pixel gap, the twin
    up = -(-512 // w)  # enlarged to >= 512 px wide
    assert len(frames) == 4 and frames[0].shape == (32 * up + render.gif_strip_px(w * up), w * up, 3)
    # time-binned frames (8 channels) are drawn as their OFF/ON sums, the same picture as without bins
    binned = tmp_path / "binned.png"
    assert show_clip_main(["--config", str(CONFIG), "--index", "1", "--epoch", "3", "--out", str(binned),
                           *tiny_data(tiny_cache), "--data.frames.time_bins=4", "--data.frames.normalize=none"]) == 0
    plain = tmp_path / "plain.png"
    assert show_clip_main(["--config", str(CONFIG), "--index", "1", "--epoch", "3", "--out", str(plain),
                           *tiny_data(tiny_cache), "--data.frames.normalize=none"]) == 0
    assert _png_size(binned) == _png_size(plain)
    a, b = (np.asarray(Image.open(p).convert("RGB"), dtype=float) for p in (binned, plain))
    assert np.abs(a - b).mean() < 1.0  # resized counts add up: only rounding differs


def test_show_errors_on_a_tiny_checkpoint(tiny_cache, tmp_path, monkeypatch, tiny_overrides, tiny_data):
    from eventtransact.commands.lightning import run_lightning_cli

    monkeypatch.chdir(tmp_path)
    run_lightning_cli(["fit", "--config", str(CONFIG), "--trainer.max_epochs=1", "--trainer.limit_train_batches=1",
                       "--trainer.limit_val_batches=1", *tiny_overrides(tiny_cache),
                       "--data.init_args.duration_us=600000"])
    ckpt = next(tiny_cache.rglob("last.ckpt"))
    out = tmp_path / "errors.png"
    assert show_errors_main(["--ckpt_path", str(ckpt), "--config", str(CONFIG), "--max-clips", "3",
                             "--out", str(out), *tiny_data(tiny_cache)]) == 0
    rows = (tmp_path / "errors.csv").read_text().splitlines()
    n_err = len(rows) - 1
    assert rows[0].startswith("index,name,true,predicted")
    w, h, _ = render.errors_figsize(7, min(3, n_err), 4)
    assert _png_size(out) == (round(w * render.DPI), round(h * render.DPI))


def test_time_binned_frames_are_pictured_as_their_summed_polarities():
    from eventtransact.viz.render import polarity_frames

    rng = np.random.default_rng(0)
    parts = rng.random((3, 4, 2, 5, 6)).astype(np.float32)  # 3 frames, 4 time bins, OFF/ON
    np.testing.assert_allclose(polarity_frames(parts.reshape(3, 8, 5, 6)), parts.sum(1), rtol=1e-6)
    two = rng.random((3, 2, 5, 6))
    assert np.array_equal(polarity_frames(two), two)
    three = rng.random((3, 3, 5, 6))
    assert np.array_equal(polarity_frames(three), three[:, :2])
