"""The background-activity filter: against a brute-force reference, packet by packet, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from eventtransact.events import make_events
from eventtransact.events.filters import (
    BackgroundActivityFilter,
    Chain,
    Denoise,
    background_activity_filter,
    background_activity_mask,
)


def _reference(events: np.ndarray, filter_us: int) -> np.ndarray:
    """Keep event i when an event at one of its 8 neighbours came earlier (in array order) at most filter_us before."""
    keep = np.zeros(events.shape[0], dtype=bool)
    for i in range(events.shape[0]):
        x, y, t = int(events["x"][i]), int(events["y"][i]), int(events["t"][i])
        for j in range(i):
            dx, dy = abs(int(events["x"][j]) - x), abs(int(events["y"][j]) - y)
            if max(dx, dy) == 1 and t - int(events["t"][j]) <= filter_us:
                # the neighbour's last event before i must be recent: a later event at that pixel replaces it
                later = [k for k in range(j + 1, i) if events["x"][k] == events["x"][j] and events["y"][k] == events["y"][j]]
                if not later:
                    keep[i] = True
                    break
    return keep


def _events(seed: int, n: int = 400, size=(8, 6), duration=200_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, duration, n))
    return make_events(rng.integers(0, size[0], n), rng.integers(0, size[1], n), t, rng.integers(0, 2, n))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mask_equals_the_brute_force_reference(seed):
    ev = _events(seed)
    mask = background_activity_mask(ev, (8, 6), 5_000)
    assert np.array_equal(mask, _reference(ev, 5_000))
    assert 0 < mask.sum() < ev.shape[0]  # the case is not trivial


def test_isolated_events_go_and_supported_ones_stay():
    # (5, 5) fires at t=0; its neighbour (6, 5) 3 ms later is supported; (20, 20) has no neighbour; the same pixel
    # twice does not support itself; a neighbour 20 ms later is too late for a 10 ms filter
    ev = make_events([5, 6, 20, 20, 7], [5, 5, 20, 20, 5], [0, 3_000, 4_000, 5_000, 30_000], [1, 0, 1, 1, 1])
    kept = background_activity_filter(ev, (32, 32), 10_000)
    assert kept["t"].tolist() == [3_000]


def test_packets_in_time_order_equal_the_whole_recording():
    ev = _events(3, n=3_000, size=(16, 16), duration=2_000_000)
    whole = background_activity_filter(ev, (16, 16), 20_000)
    live = BackgroundActivityFilter((16, 16), 20_000)
    parts = [live(ev[a:b]) for a, b in [(0, 1), (1, 700), (700, 700), (700, 2_999), (2_999, 3_000)]]
    assert np.array_equal(np.concatenate(parts), whole)
    assert live.seen == ev.shape[0] and live.kept == whole.shape[0]
    live.reset()
    assert live.seen == 0 and np.array_equal(live(ev), whole)


def test_denoise_and_chain_are_event_transforms():
    ev = _events(4)
    assert np.array_equal(Denoise((8, 6), 5_000)(ev), background_activity_filter(ev, (8, 6), 5_000))
    assert np.array_equal(Chain(Denoise((8, 6), 5_000), None)(ev), Denoise((8, 6), 5_000)(ev))
    assert Chain(None, None)(ev) is ev


def test_bad_input_is_refused_with_the_value():
    ev = make_events([1, 40], [1, 2], [0, 10], [1, 1])
    with pytest.raises(ValueError, match=r"event 1 at \(x=40, y=2\) lies outside the 32x32 sensor"):
        background_activity_filter(ev, (32, 32), 1_000)
    for bad in (0, -5, float("nan")):
        with pytest.raises(ValueError, match="filter_us must be > 0"):
            background_activity_mask(ev[:1], (32, 32), bad)
        with pytest.raises(ValueError, match="filter_us must be > 0"):
            Denoise((32, 32), bad)
    assert background_activity_filter(ev[:0], (32, 32), 1_000).shape == (0,)
