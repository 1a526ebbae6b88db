"""to_frames is exact against a naive reference, on random and real streams and on edge cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eventtransact.events import (
    EventFormatError,
    frames_over_range,
    make_events,
    to_frames,
    to_frames_reference,
    uniform_centers,
    window_edges,
)


def random_events(rng: np.random.Generator, n: int, size=(128, 128), t_max=1_000_000) -> np.ndarray:
    t = np.sort(rng.integers(0, t_max, n))
    return make_events(rng.integers(0, size[0], n), rng.integers(0, size[1], n), t, rng.integers(0, 2, n))


@pytest.mark.parametrize("size", [(128, 128), (346, 260), (320, 240), (34, 34), (1, 1), (7, 3)])
@pytest.mark.parametrize("parallel", [False, True])
def test_matches_reference_random(size, parallel):
    rng = np.random.default_rng(sum(size))
    ev = random_events(rng, 20_000, size)
    centers = rng.uniform(-50_000, 1_050_000, 9)  # some windows reach past both ends
    windows = rng.uniform(1, 300_000, 9)  # overlapping, finer and coarser than the spacing
    got = to_frames(ev, size, centers, windows, parallel=parallel)
    assert got.shape == (9, 2, size[1], size[0]) and got.dtype == np.float32
    np.testing.assert_array_equal(got, to_frames_reference(ev, size, centers, windows))


def test_edges_are_half_open():
    ev = make_events([1, 2, 3], [0, 0, 0], [100, 150, 200], [1, 0, 1])
    # window [100, 200): includes t=100 and t=150, excludes t=200
    f = to_frames(ev, (4, 1), [150.0], 100.0)
    assert f[0, 1, 0, 1] == 1 and f[0, 0, 0, 2] == 1 and f[0, 1, 0, 3] == 0
    # fractional edges: window 101 around 150 -> [99.5, 200.5) includes all three
    assert to_frames(ev, (4, 1), [150.0], 101.0).sum() == 3
    lo, hi = window_edges(np.array([150.0]), 101.0)
    assert (lo[0], hi[0]) == (100, 201)


def test_empty_windows_and_empty_stream():
    ev = make_events([0], [0], [10], [1])
    f = to_frames(ev, (2, 2), [1000.0, 10.0], 5.0)
    assert f[0].sum() == 0 and f[1, 1, 0, 0] == 1  # a single event, and an empty window
    empty = make_events([], [], [], [])
    f = to_frames(empty, (5, 3), [0.0, 1.0], 1.0)
    assert f.shape == (2, 2, 3, 5) and not f.any()
    assert to_frames(ev, (2, 2), [], 5.0).shape == (0, 2, 2, 2)


def test_out_buffer_is_reused_and_cleared():
    rng = np.random.default_rng(1)
    ev = random_events(rng, 1000, (16, 16))
    buf = np.full((3, 2, 16, 16), 7.0, dtype=np.float32)
    got = to_frames(ev, (16, 16), [1e5, 5e5, 9e5], 2e5, out=buf)
    assert got is buf
    np.testing.assert_array_equal(buf, to_frames_reference(ev, (16, 16), [1e5, 5e5, 9e5], 2e5))
    with pytest.raises(ValueError, match="out must be"):
        to_frames(ev, (16, 16), [1e5], 2e5, out=np.zeros((1, 2, 8, 8), np.float32))


def test_bad_input_raises_clear_errors():
    ev = make_events([0, 200], [0, 0], [0, 10], [0, 1])
    with pytest.raises(EventFormatError, match="event 1 has x=200 outside 0..127"):
        to_frames(ev, (128, 128), [5.0], 100.0)
    ev = make_events([0, 1], [0, 0], [0, 10], [0, 3])
    with pytest.raises(EventFormatError, match="polarity p=3"):
        to_frames(ev, (128, 128), [5.0], 100.0)
    ev = make_events([0, 1, 2], [0, 0, 0], [0, 20, 10], [0, 1, 1])
    with pytest.raises(EventFormatError, match="sorted"):
        to_frames(ev, (128, 128), [15.0], 100.0)
    with pytest.raises(ValueError, match="window must be positive"):
        to_frames(ev, (128, 128), [15.0], 0.0)
    with pytest.raises(ValueError, match="sensor_size"):
        to_frames(ev, (0, 128), [15.0], 1.0)
    with pytest.raises(EventFormatError, match="structured event array"):
        to_frames(np.zeros((3, 4)), (128, 128), [15.0], 1.0)


def test_uniform_frames_tile_the_recording():
    rng = np.random.default_rng(2)
    ev = random_events(rng, 5000, (32, 32))
    f = frames_over_range(ev, (32, 32), 7)
    assert f.sum() == len(ev)  # adjacent, non-overlapping windows count each event exactly once
    centers, window = uniform_centers(0, 700, 7)
    np.testing.assert_allclose(np.diff(centers), 100.0)
    assert window == 100.0
    with pytest.raises(ValueError):
        uniform_centers(10, 10, 3)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    n=st.integers(0, 300),
    width=st.integers(1, 40),
    height=st.integers(1, 40),
    t_max=st.integers(1, 5000),
    centers=st.lists(st.floats(-1000, 6000, allow_nan=False), min_size=0, max_size=6),
    window=st.floats(0.5, 8000, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_matches_reference(n, width, height, t_max, centers, window, seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    ev = make_events(rng.integers(0, width, n), rng.integers(0, height, n), t, rng.integers(0, 2, n))
    got = to_frames(ev, (width, height), centers, window)
    np.testing.assert_array_equal(got, to_frames_reference(ev, (width, height), centers, window))


def test_real_recording_matches_reference(shared_data):
    from eventtransact.events import read_events

    for path, n_frames in [
        (shared_data / "davis346_aedat4" / "davis.aedat4", 5),
        (shared_data / "dvs128_edvs_desk_scene" / "DVS128-2017-03-21-short.aedat", 16),
    ]:
        stream = read_events(path)
        centers, window = uniform_centers(stream.t_start, stream.t_end, n_frames)
        centers = centers[: n_frames]
        got = to_frames(stream.events, stream.sensor_size, centers, window * 1.7)  # overlapping windows
        np.testing.assert_array_equal(got, to_frames_reference(stream.events, stream.sensor_size, centers, window * 1.7))
        assert got.shape[2:] == (stream.height, stream.width)


# -- the kernels themselves: the split by event ranges, error order, dtypes ---------------------------

from eventtransact.events import binning  # noqa: E402


def _kernels(ev, size, centers, windows, parts):
    """Frames and return code of the serial kernel and of the threaded one cut into ``parts`` ranges."""
    centers = np.asarray(centers, dtype=np.float64)
    windows = np.ascontiguousarray(np.broadcast_to(np.asarray(windows, dtype=np.float64), centers.shape))
    shape = (centers.shape[0], 2, size[1], size[0])
    a, b = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
    code_a = binning._bin_serial(ev, centers, windows, a.reshape(-1), size[0], size[1])
    code_b = binning._bin_threads(ev, centers, windows, b.reshape(-1), size[0], size[1], parts)
    return a, code_a, b, code_b


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    n=st.integers(0, 400),
    width=st.integers(1, 24),
    height=st.integers(1, 24),
    t_max=st.integers(1, 3000),
    centers=st.lists(st.floats(-2000, 5000, allow_nan=False), min_size=1, max_size=7),
    windows=st.lists(st.floats(0.5, 4000, allow_nan=False), min_size=1, max_size=1) | st.just([]),
    parts=st.integers(1, 9),
    seed=st.integers(0, 2**32 - 1),
)
def test_property_thread_split_matches_reference(n, width, height, t_max, centers, windows, parts, seed):
    """Unsorted, repeated, overlapping, empty and out-of-range windows, one window or one per frame,
    cut into 1-9 event ranges (more than the threads: the ranges then queue)."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    ev = make_events(rng.integers(0, width, n), rng.integers(0, height, n), t, rng.integers(0, 2, n))
    w = windows[0] if windows else rng.uniform(0.5, 4000, len(centers))
    ref = to_frames_reference(ev, (width, height), centers, w)
    a, code_a, b, code_b = _kernels(ev, (width, height), centers, w, parts)
    assert code_a == code_b == -1
    np.testing.assert_array_equal(a, ref)
    np.testing.assert_array_equal(b, ref)


@pytest.mark.parametrize("parts", [1, 2, 3, 5, 16, 100])
def test_thread_split_one_frame_many_parts_and_single_events(parts):
    rng = np.random.default_rng(parts)
    ev = random_events(rng, 5000, (20, 10))
    for centers, window in [([5e5], 2e6), ([5e5, 5e5, 1e5], 3e5), ([2e6, -1e6], 10.0)]:
        a, _, b, code = _kernels(ev, (20, 10), centers, window, parts)
        assert code == -1
        np.testing.assert_array_equal(b, to_frames_reference(ev, (20, 10), centers, window))
    one = make_events([3], [2], [7], [1])
    a, _, b, code = _kernels(one, (4, 4), [7.0, 100.0, 6.5], [1.0, 5.0, 2.0], parts)
    assert code == -1 and b.sum() == 2 and b[0, 1, 2, 3] == 1 and b[2, 1, 2, 3] == 1


def test_public_parallel_path_matches_serial_for_one_and_two_threads():
    import numba

    rng = np.random.default_rng(7)
    ev = random_events(rng, 30_000, (64, 48))
    centers = rng.uniform(-1e5, 1.1e6, 5)
    before = numba.get_num_threads()
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            for c, w in [(centers, 4e5), (np.array([5e5]), 1e6)]:
                got = to_frames(ev, (64, 48), c, w, parallel=True)
                np.testing.assert_array_equal(got, to_frames_reference(ev, (64, 48), c, w))
    finally:
        numba.set_num_threads(before)


@pytest.mark.parametrize("parts", [1, 2, 3, 4, 7])
@pytest.mark.parametrize("fault", ["x", "neg_y", "p", "t"])
def test_bad_event_in_a_later_range_is_named_as_the_serial_kernel_names_it(parts, fault):
    rng = np.random.default_rng(11)
    n = 4000
    for i_bad in (1, 999, 2000, 2001, 3999):  # in the first, a middle and the last range, at boundaries
        ev = random_events(rng, n, (32, 32), t_max=100_000)
        i_second = min(i_bad + 500, n - 1)
        for i in (i_bad, i_second):  # two bad events: the first one is named
            if fault == "x":
                ev["x"][i] = 32
            elif fault == "neg_y":
                ev["y"][i] = -1
            elif fault == "p":
                ev["p"][i] = 2
            else:
                ev["t"][i] = ev["t"][i - 1] - 1
        centers, window = uniform_centers(0, 100_000, 8)  # sorted, adjacent windows over every event
        _, code_a, _, code_b = _kernels(ev, (32, 32), centers, window, parts)
        assert code_a == code_b == i_bad
        with pytest.raises(EventFormatError, match=f"event {i_bad} has"):
            to_frames(ev, (32, 32), centers, window, parallel=parts > 1)
        # overlapping, unsorted windows over every event: both kernels name the same one
        centers = np.array([70_000.0, 10_000.0, 50_000.0, 30_000.0])
        _, code_a, _, code_b = _kernels(ev, (32, 32), centers, 60_000.0, parts)
        assert code_a == code_b and code_a in (i_bad, i_second)


def test_bad_event_messages_and_argument_errors_come_first():
    ev = make_events([0, -1, 0], [0, 0, 0], [0, 10, 20], [0, 1, 0])
    with pytest.raises(EventFormatError, match="event 1 has x=-1 outside 0..127"):
        to_frames(ev, (128, 128), [10.0], 100.0)
    with pytest.raises(EventFormatError, match="event 1 has x=-1"):
        to_frames(ev, (128, 128), [10.0], 100.0, parallel=True)
    ev = make_events([0, 1, 2], [0, 0, 0], [0, 20, 10], [0, 1, 1])
    with pytest.raises(EventFormatError, match=r"event 2 has t=10 us before the previous event's t=20 us"):
        to_frames(ev, (128, 128), [15.0], 100.0, parallel=True)
    # a bad centre or window is reported before any bad event, and before a bad out buffer
    for centers, window, match in [([np.nan], 100.0, "centers must be finite"), ([15.0], -1.0, "window must be"),
                                   ([15.0, 1.0], [100.0, np.inf], "window must be"), ([[1.0]], 1.0, "1-D")]:
        with pytest.raises(ValueError, match=match):
            to_frames(ev, (128, 128), centers, window)
        with pytest.raises(ValueError, match=match):
            to_frames(ev[:0], (128, 128), centers, window)
        with pytest.raises(ValueError, match=match):
            to_frames(ev, (128, 128), centers, window, out=np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError):
        to_frames(ev, (128, 128), [1.0, 2.0, 3.0], [1.0, 2.0])  # windows that do not broadcast


def test_huge_centres_and_windows_clip_like_the_reference():
    ev = make_events([0, 1], [0, 0], [-5, 10**12], [1, 0])
    for centers, window in [([1e300], 1e301), ([-1e300], 1.0), ([1e300], 1.0), ([0.0], 1e25)]:
        np.testing.assert_array_equal(to_frames(ev, (2, 1), centers, window),
                                      to_frames_reference(ev, (2, 1), centers, window))
        lo, hi = window_edges(np.array(centers), window)
        assert lo.dtype == hi.dtype == np.int64 and lo[0] <= hi[0]


def test_event_dtypes_bin_alike():
    """Any integer widths (bool polarity), field order, alignment, byte order, extra fields, strides."""
    rng = np.random.default_rng(5)
    base = random_events(rng, 3000, (40, 30))
    centers, window = [2e5, 5e5, 9e5], 3e5
    want = to_frames_reference(base, (40, 30), centers, window)
    dtypes = [
        [("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")],  # tonic
        [("t", "<i8"), ("x", "<i8"), ("y", "<i8"), ("p", "<i8")],
        [("x", "<u2"), ("y", "<u2"), ("t", "<u8"), ("p", "?")],
        [("x", "<i4"), ("y", "<i4"), ("t", "<f8"), ("p", "<u1")],
        np.dtype([("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i1")], align=True),
        [("x", ">i2"), ("y", ">i2"), ("t", ">i8"), ("p", "i1")],
        [("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i1"), ("label", "O")],
    ]
    for dt in dtypes:
        ev = np.zeros(base.shape, dtype=dt)
        for f in "xytp":
            ev[f] = base[f]
        for parallel in (False, True):
            np.testing.assert_array_equal(to_frames(ev, (40, 30), centers, window, parallel=parallel), want, err_msg=str(dt))
    np.testing.assert_array_equal(to_frames(base[::3], (40, 30), centers, window),
                                  to_frames_reference(base[::3], (40, 30), centers, window))
    floats = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("t", "<i8"), ("p", "<i1")])
    with pytest.raises(EventFormatError, match="must be integers"):
        to_frames(floats, (4, 4), [1.0], 1.0)


def test_time_bins_tile_each_window_into_consecutive_parts() -> None:
    """bin_frames with time bins: part j of a frame counts the events of its share of the window's integer
    microseconds, OFF then ON of each part; the parts sum to the frame, and 1 bin is to_frames itself."""
    from eventtransact.data.transforms import FrameSpec, bin_frames
    from eventtransact.events import make_events, to_frames, to_frames_reference

    rng = np.random.default_rng(3)
    n = 5000
    ev = make_events(rng.integers(0, 9, n), rng.integers(0, 7, n), np.sort(rng.integers(0, 100_000, n)),
                     rng.integers(0, 2, n))
    centers = np.array([20_000.0, 50_000.5, 70_001.25])
    whole = to_frames(ev, (9, 7), centers, 30_001.0)
    assert np.array_equal(bin_frames(ev, (9, 7), centers, 30_001.0, 1), whole)
    for k in (2, 3, 5):
        parts = bin_frames(ev, (9, 7), centers, 30_001.0, k)
        assert parts.shape == (3, 2 * k, 7, 9) and parts.dtype == np.float32
        assert np.array_equal(parts.reshape(3, k, 2, 7, 9).sum(1), whole)
    lo = int(np.ceil(centers[0] - 15_000.5))  # 3 parts of frame 0, by hand: edges lo + round(j * 30001 / 3)
    edges = [lo + round(j * 30_001 / 3) for j in range(4)]
    parts = bin_frames(ev, (9, 7), centers[:1], 30_001.0, 3)[0].reshape(3, 2, 7, 9)
    for j in range(3):
        ref = to_frames_reference(ev, (9, 7), np.array([(edges[j] + edges[j + 1]) / 2]), edges[j + 1] - edges[j])
        assert np.array_equal(parts[j], ref[0])
    assert FrameSpec(time_bins=4).channels == 8 and FrameSpec(in_chans=3).channels == 3
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="time_bins"):
            FrameSpec(time_bins=bad)
    with pytest.raises(ValueError, match="in_chans: 3"):
        FrameSpec(in_chans=3, time_bins=2)
