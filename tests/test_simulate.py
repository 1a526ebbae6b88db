"""The DVS simulator: determinism, sensor behaviour, class-specific motion, video to events."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from eventtransact.data.synthetic_scenes import GESTURE_CLASSES, simulate_gesture
from eventtransact.events import (
    EventStream,
    SimulatorConfig,
    validate_events,
    video_to_events,
)
from eventtransact.events.simulate import _refractory

VIDEO = Path(__file__).resolve().parents[2] / "shared" / "data" / "video_for_simulation" / "vtest.avi"
QUIET = SimulatorConfig(noise_rate_hz=0.0, hot_pixel_fraction=0.0)  # signal events only
SMALL = (64, 64)
LABEL = {name: i for i, name in enumerate(GESTURE_CLASSES)}


def _gesture(name: str, seed: int, **kw) -> EventStream:
    kw.setdefault("sensor_size", SMALL)
    kw.setdefault("duration_us", 1_000_000)
    return simulate_gesture(LABEL[name], seed, **kw)


def _centroid_track(stream: EventStream, bin_us: int = 20_000) -> tuple[np.ndarray, np.ndarray]:
    """Mean (x, y) of the events in each time bin holding enough events."""
    ev = stream.events
    b = ev["t"] // bin_us
    n = int(b.max()) + 1
    count = np.bincount(b, minlength=n)
    ok = count > 20
    return np.bincount(b, ev["x"], n)[ok] / count[ok], np.bincount(b, ev["y"], n)[ok] / count[ok]


# ------------------------------------------------------------------------------------------------ API


def test_classes_and_meta():
    assert len(GESTURE_CLASSES) == 7 and len(set(GESTURE_CLASSES)) == 7 and GESTURE_CLASSES[-1] == "other"
    s = _gesture("clockwise", 3)
    assert isinstance(s, EventStream) and s.sensor_size == SMALL
    m = s.meta
    assert (m["label"], m["class_name"], m["seed"]) == (LABEL["clockwise"], "clockwise", 3)
    assert m["n_signal"] + m["n_noise"] + m["n_hot_pixel"] == len(s)
    assert m["n_signal"] > 0 and m["n_noise"] > 0 and m["n_hot_pixel"] > 0
    assert m["config"] == dataclasses.asdict(SimulatorConfig())
    assert m["n_rendered_frames"] > 100


def test_default_duration_is_random_between_1_and_3_s():
    durations = [
        simulate_gesture(LABEL["up_down"], seed, sensor_size=(32, 32)).meta["duration_us"]
        for seed in range(6)
    ]
    assert all(1_000_000 <= d <= 3_000_000 for d in durations)
    assert len(set(durations)) == 6


# ---------------------------------------------------------------------------------------- determinism


def test_same_label_and_seed_give_identical_recordings():
    a, b = _gesture("left_wave", 11), _gesture("left_wave", 11)
    assert np.array_equal(a.events, b.events)
    assert a.meta == b.meta
    gen = simulate_gesture(0, np.random.default_rng(5), sensor_size=SMALL, duration_us=300_000)
    again = simulate_gesture(0, np.random.default_rng(5), sensor_size=SMALL, duration_us=300_000)
    assert np.array_equal(gen.events, again.events)


def test_different_seeds_or_labels_differ():
    a = _gesture("left_wave", 11)
    assert not np.array_equal(a.events, _gesture("left_wave", 12).events)
    assert a.meta["motion"] != _gesture("left_wave", 12).meta["motion"]
    assert a.meta["look"] != _gesture("right_wave", 11).meta["look"]  # labels do not share a scene


# ---------------------------------------------------------------------------------------------- sanity


@pytest.fixture(scope="module")
def recordings_128() -> list[EventStream]:
    return [
        simulate_gesture(LABEL[name], seed, sensor_size=(128, 128), duration_us=1_000_000)
        for name, seed in (("right_wave", 0), ("counter_clockwise", 1), ("push_pull", 2), ("other", 3))
    ]


def test_events_valid_sorted_and_inside_sensor(recordings_128):
    for s in recordings_128:
        ev = s.events
        validate_events(ev, s.sensor_size)  # raises on any fault
        assert np.all(np.diff(ev["t"]) >= 0)
        assert ev["x"].min() >= 0 and ev["x"].max() < 128 and ev["y"].min() >= 0 and ev["y"].max() < 128
        assert ev["t"].min() >= 0 and ev["t"].max() <= 1_000_000


def test_polarity_balance_and_event_rate(recordings_128):
    for s in recordings_128:
        on = float(s.events["p"].mean())
        assert 0.3 < on < 0.7, (s.meta["class_name"], on)
        rate = len(s) / (s.meta["duration_us"] * 1e-6)
        assert 10_000 < rate < 500_000, (s.meta["class_name"], rate)  # documented: ~30 k - 230 k at 128x128
    assert np.median([len(s) for s in recordings_128]) > 40_000


def test_timestamps_are_interpolated_not_on_the_frame_grid(recordings_128):
    t = recordings_128[1].events["t"]
    assert np.mean(t % 100 != 0) > 0.9  # frames lie on a 100 us grid
    assert np.unique(t).size > 0.3 * t.size


def test_refractory_period_holds_for_signal_events():
    def min_gap_same_pixel(ev: np.ndarray) -> int:
        order = np.lexsort((ev["t"], ev["y"], ev["x"]))
        x, y, t = ev["x"][order], ev["y"][order], ev["t"][order]
        same = (x[1:] == x[:-1]) & (y[1:] == y[:-1])
        assert same.any()
        return int(np.diff(t)[same].min())

    default = _gesture("right_wave", 4, config=QUIET)
    assert min_gap_same_pixel(default.events) >= QUIET.refractory_us
    s = _gesture("right_wave", 4, config=dataclasses.replace(QUIET, refractory_us=3000))
    assert min_gap_same_pixel(s.events) >= 3000
    assert s.meta["n_refractory_suppressed"] > 0
    free = _gesture("right_wave", 4, config=dataclasses.replace(QUIET, refractory_us=0))
    assert free.meta["n_refractory_suppressed"] == 0
    assert len(free) == len(s) + s.meta["n_refractory_suppressed"]
    assert min_gap_same_pixel(free.events) < 3000


def test_refractory_filter_matches_a_naive_loop():
    rng = np.random.default_rng(0)
    pixel = rng.integers(0, 5, 400)
    t = np.sort(rng.integers(0, 20_000, 400))
    keep = _refractory(pixel, t, 300)
    last: dict[int, int] = {}
    expected = np.zeros(400, dtype=bool)
    for i, (px, ti) in enumerate(zip(pixel.tolist(), t.tolist(), strict=True)):
        if px not in last or ti - last[px] >= 300:
            expected[i] = True
            last[px] = ti
    assert np.array_equal(keep, expected)


def test_noise_and_hot_pixels():
    s = _gesture("push_pull", 5, sensor_size=(128, 128))
    m = s.meta
    n_pix = 128 * 128
    expected = SimulatorConfig().noise_rate_hz * n_pix * 1.0
    assert abs(m["n_noise"] - expected) < 6 * np.sqrt(expected)
    hot = m["hot_pixels"]
    assert len(hot) == round(SimulatorConfig().hot_pixel_fraction * n_pix)
    counts = np.bincount(s.events["y"].astype(np.int64) * 128 + s.events["x"], minlength=n_pix)
    for x, y in hot:
        assert counts[y * 128 + x] > 50  # ~200 Hz for 1 s, against ~0.3 Hz background
    none = _gesture("push_pull", 5, config=QUIET)
    assert none.meta["n_noise"] == none.meta["n_hot_pixel"] == 0 and none.meta["hot_pixels"] == []


def test_smaller_sensors():
    for size in ((34, 34), (48, 32)):
        s = simulate_gesture(LABEL["clockwise"], 0, sensor_size=size, duration_us=500_000)
        assert s.sensor_size == size and len(s) > 500
        assert s.events["x"].max() < size[0] and s.events["y"].max() < size[1]


# ---------------------------------------------------------------------------- class-specific motion

SEEDS = range(6)


def test_left_and_right_waves_happen_on_their_side():
    left = [float(_gesture("left_wave", s).events["x"].mean()) for s in SEEDS]
    right = [float(_gesture("right_wave", s).events["x"].mean()) for s in SEEDS]
    assert max(left) < SMALL[0] / 2 < min(right)


def test_circles_turn_in_their_direction():
    def turning(stream: EventStream) -> float:
        cx, cy = _centroid_track(stream)
        dx, dy = cx - cx.mean(), cy - cy.mean()
        return float(np.sum(dx[:-1] * np.diff(dy) - dy[:-1] * np.diff(dx)))  # > 0: clockwise with y down

    cw = [turning(_gesture("clockwise", s)) for s in SEEDS]
    ccw = [turning(_gesture("counter_clockwise", s)) for s in SEEDS]
    assert sum(v > 0 for v in cw) >= 5 and sum(v < 0 for v in ccw) >= 5
    assert np.median(cw) > 0 > np.median(ccw)


def test_up_down_moves_vertically_and_waves_horizontally():
    def spread(name: str) -> list[tuple[float, float]]:
        out = []
        for s in SEEDS:
            cx, cy = _centroid_track(_gesture(name, s))
            out.append((float(np.var(cx)), float(np.var(cy))))
        return out

    assert sum(vy > 2 * vx for vx, vy in spread("up_down")) >= 5
    assert sum(vx > 2 * vy for vx, vy in spread("left_wave")) >= 5
    assert sum(vx > 2 * vy for vx, vy in spread("right_wave")) >= 5


def test_push_pull_stays_in_place_while_other_wanders():
    def travel(name: str) -> float:
        cx, cy = _centroid_track(_gesture(name, 0))
        return float(np.var(cx) + np.var(cy))

    assert travel("push_pull") < 0.3 * travel("other")


# ----------------------------------------------------------------------------------- video to events


def _moving_square(n_frames: int = 12, width: int = 40, height: int = 24) -> np.ndarray:
    frames = np.full((n_frames, height, width), 0.2, dtype=np.float32)
    for i in range(n_frames):
        frames[i, 8:16, 5 + i : 13 + i] = 0.8  # 8x8 square, one pixel to the right per frame
    return frames


def test_video_square_moving_right_gives_on_at_leading_and_off_at_trailing_edge():
    frames = _moving_square()
    s = video_to_events(frames, fps=100.0, config=QUIET, seed=1)
    ev = s.events
    assert s.sensor_size == (40, 24) and len(s) > 0
    assert set(np.unique(ev["y"])) <= set(range(8, 16))
    interval = (ev["t"] - 1) // 10_000  # frame interval (i, i + 1] of each event, 10 ms apart
    lead = 13 + interval  # column that turns bright between frames i and i + 1
    trail = 5 + interval  # column that turns dark
    on, off = ev["p"] == 1, ev["p"] == 0
    assert on.any() and off.any()
    assert np.array_equal(ev["x"][on], lead[on])
    assert np.array_equal(ev["x"][off], trail[off])
    # log(0.81 / 0.21) / 0.2 = 6.7 thresholds per switched pixel, spread over the interval
    per_pixel = np.bincount(ev["y"][on].astype(np.int64) * 40 + ev["x"][on])
    assert set(np.unique(per_pixel[per_pixel > 0])) <= {6, 7}
    assert np.unique(ev["t"] % 10_000).size > 5


def test_video_matches_a_naive_per_pixel_esim():
    rng = np.random.default_rng(3)
    frames = rng.uniform(0.05, 1.0, size=(8, 3, 4)).astype(np.float32)
    cfg = SimulatorConfig(threshold_mismatch=0.0, refractory_us=0, noise_rate_hz=0.0, hot_pixel_fraction=0.0)
    t_us = np.array([0, 900, 2100, 3000, 4700, 5000, 6600, 9000], dtype=np.float64)
    got = video_to_events(frames, timestamps_us=t_us, config=cfg).events
    logs = np.log(frames.astype(np.float64) + cfg.log_eps)
    c = cfg.contrast_threshold
    expected = []
    for y in range(3):
        for x in range(4):
            ref = logs[0, y, x]
            for k in range(1, 8):
                l0, l1 = logs[k - 1, y, x], logs[k, y, x]
                while l1 - ref >= c or ref - l1 >= c:
                    up = l1 > ref
                    ref += c if up else -c
                    t = t_us[k - 1] + (ref - l0) / (l1 - l0) * (t_us[k] - t_us[k - 1])
                    expected.append((x, y, t, int(up)))
    assert len(got) == len(expected)
    exp = sorted(expected, key=lambda e: (e[0], e[1], e[2]))
    order = np.lexsort((got["t"], got["y"], got["x"]))
    g = got[order]
    assert [(int(a), int(b), int(p)) for a, b, p in zip(g["x"], g["y"], g["p"], strict=True)] == [
        (e[0], e[1], e[3]) for e in exp
    ]
    assert np.all(np.abs(g["t"] - np.floor([e[2] for e in exp])) <= 1)


def test_video_formats_agree():
    frames = _moving_square()
    gray = video_to_events(frames, fps=100.0, config=QUIET).events
    u8 = video_to_events(np.round(frames * 255).astype(np.uint8), fps=100.0, config=QUIET).events
    rgb = video_to_events(np.repeat(frames[..., None], 3, axis=-1), fps=100.0, config=QUIET).events
    ts = video_to_events(frames, timestamps_us=np.arange(12) * 10_000.0, config=QUIET).events
    assert np.array_equal(gray, rgb) and np.array_equal(gray, ts)
    assert abs(len(u8) - len(gray)) <= 0.05 * len(gray)


def test_real_video_to_events():
    cv2 = pytest.importorskip("cv2", reason="OpenCV (cv2) is optional; install opencv-python-headless to run")
    if not VIDEO.is_file():
        pytest.skip(f"real video not found at {VIDEO}")
    cap = cv2.VideoCapture(str(VIDEO))
    frames = []
    while len(frames) < 30:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == 30, f"could not decode 30 frames from {VIDEO}"
    s = video_to_events(np.stack(frames), fps=10.0, color_order="bgr", source=str(VIDEO))
    assert s.sensor_size == (768, 576)
    validate_events(s.events, s.sensor_size)
    assert s.meta["n_signal"] > 10_000
    assert 0.2 < float(s.events["p"].mean()) < 0.8
    assert s.events["t"].max() <= 2_900_000


# ------------------------------------------------------------------------------------- bad parameters


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("contrast_threshold", -0.1),
        ("contrast_threshold", float("nan")),
        ("threshold_mismatch", 0.9),
        ("refractory_us", -5),
        ("refractory_us", 2.5),
        ("noise_rate_hz", -1.0),
        ("hot_pixel_fraction", 1.5),
        ("hot_pixel_rate_hz", -3.0),
        ("log_eps", 0.0),
    ],
)
def test_bad_config_raises_naming_field_and_value(field, value):
    with pytest.raises(ValueError, match=field) as err:
        SimulatorConfig(**{field: value})
    assert repr(value) in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"label": 7}, "7"),
        ({"label": -1}, "-1"),
        ({"label": True}, "True"),
        ({"seed": -3}, "-3"),
        ({"sensor_size": (8, 8)}, "(8, 8)"),
        ({"sensor_size": (64,)}, "(64,)"),
        ({"duration_us": 0}, "duration_us"),
        ({"max_shift_px": 0.0}, "max_shift_px"),
        ({"time_step_us": 1}, "time_step_us"),
    ],
)
def test_bad_gesture_arguments_raise(kwargs, needle):
    args = {"label": 0, "seed": 0, "sensor_size": SMALL, "duration_us": 100_000}
    args.update(kwargs)
    label, seed = args.pop("label"), args.pop("seed")
    with pytest.raises(ValueError, match=None) as err:
        simulate_gesture(label, seed, **args)
    assert needle in str(err.value)


def test_bad_video_arguments_raise():
    frames = _moving_square()
    for call, needle in (
        (lambda: video_to_events(frames[0], fps=10.0), "(24, 40)"),
        (lambda: video_to_events(frames[:1], fps=10.0), "at least 2"),
        (lambda: video_to_events(frames), "exactly one"),
        (lambda: video_to_events(frames, fps=10.0, timestamps_us=np.arange(12.0)), "exactly one"),
        (lambda: video_to_events(frames, fps=-2.0), "-2.0"),
        (lambda: video_to_events(frames, timestamps_us=np.zeros(12)), "strictly increasing"),
        (lambda: video_to_events(frames, timestamps_us=np.arange(5.0)), "(5,)"),
        (lambda: video_to_events(frames, fps=10.0, color_order="xyz"), "'xyz'"),
    ):
        with pytest.raises(ValueError) as err:
            call()
        assert needle in str(err.value)
