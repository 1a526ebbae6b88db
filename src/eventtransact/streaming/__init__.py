"""Streaming: online recognition on a live or replayed event stream.

:mod:`.types` (packets, decisions, the run summary), :mod:`.checks` (a packet's layout and order),
:mod:`.recognizer` (the recogniser), :mod:`.sources` (recordings in chunks, packets, pacing) and
:mod:`.backends` (PyTorch, ONNX Runtime, OpenVINO); :mod:`.live` (DV network streams and cameras through
dv-processing) and :mod:`.view` (the live view). The names are imported on first use, so
``eventtransact stream --help`` does not pay for torch and timm.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_HOMES = {
    "GAP_POLICIES": "types",
    "Decision": "types",
    "EventPacket": "types",
    "RunSummary": "types",
    "default_hop_us": "types",
    "StreamingRecognizer": "recognizer",
    "CHUNKED_FORMATS": "sources",
    "Pacer": "sources",
    "RecordingSource": "sources",
    "iter_packets": "sources",
    "open_recording": "sources",
    "paced": "sources",
    "CameraSource": "live",
    "DVNetworkSource": "live",
    "LiveRun": "live",
    "run_live": "live",
}
__all__ = sorted(_HOMES)

if TYPE_CHECKING:  # pragma: no cover
    from eventtransact.streaming.recognizer import StreamingRecognizer  # noqa: F401
    from eventtransact.streaming.sources import (  # noqa: F401
        CHUNKED_FORMATS,
        Pacer,
        RecordingSource,
        iter_packets,
        open_recording,
        paced,
    )
    from eventtransact.streaming.types import GAP_POLICIES, Decision, EventPacket, RunSummary, default_hop_us  # noqa: F401


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(f"eventtransact.streaming.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'eventtransact.streaming' has no attribute {name!r}")
