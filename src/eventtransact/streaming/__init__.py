"""Streaming: online recognition on a live or replayed event stream (see :mod:`.recognizer`).

The names are imported on first use, so ``eventtransact stream --help`` does not pay for torch and timm.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = [
    "CHUNKED_FORMATS",
    "GAP_POLICIES",
    "Decision",
    "EventPacket",
    "RecordingSource",
    "RunSummary",
    "StreamingRecognizer",
    "iter_packets",
    "open_recording",
    "paced",
]

if TYPE_CHECKING:  # pragma: no cover
    from eventtransact.streaming.recognizer import (  # noqa: F401
        CHUNKED_FORMATS,
        GAP_POLICIES,
        Decision,
        EventPacket,
        RecordingSource,
        RunSummary,
        StreamingRecognizer,
        iter_packets,
        open_recording,
        paced,
    )


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("eventtransact.streaming.recognizer"), name)
    raise AttributeError(f"module 'eventtransact.streaming' has no attribute {name!r}")
