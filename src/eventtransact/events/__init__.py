"""Events: one representation (a structured array), readers for real sensor formats, binning to frames,
and an ESIM-style DVS simulator core (its gesture scenes are the synthetic data set's:
:mod:`eventtransact.data.synthetic_scenes`)."""

from eventtransact.events.binning import (
    frames_over_range,
    to_frames,
    to_frames_reference,
    uniform_centers,
    window_edges,
)
from eventtransact.events.describe import StreamSummary, describe
from eventtransact.events.io import READERS, SUFFIXES, detect_format, iter_chunks, read_events
from eventtransact.events.simulate import SimulatorConfig, log_frames_to_events, video_to_events
from eventtransact.events.types import (
    EVENT_DTYPE,
    MAX_TIME_US,
    EventFormatError,
    EventResourceError,
    EventStream,
    empty_events,
    make_events,
    validate_events,
)

__all__ = [
    "SimulatorConfig",
    "log_frames_to_events",
    "video_to_events",
    "StreamSummary",
    "describe",
    "READERS",
    "SUFFIXES",
    "iter_chunks",
    "detect_format",
    "read_events",
    "frames_over_range",
    "to_frames",
    "to_frames_reference",
    "uniform_centers",
    "window_edges",
    "EVENT_DTYPE",
    "MAX_TIME_US",
    "EventResourceError",
    "EventFormatError",
    "EventStream",
    "empty_events",
    "make_events",
    "validate_events",
]
