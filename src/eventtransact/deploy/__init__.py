"""Inference and deployment: clip averaging (shared by test, predict, export and stream), prediction
tables, export to ONNX / OpenVINO and the NumPy-only input of an exported model.

The names are imported on first use, so a command that needs one of them does not pay for the rest.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "average_clip_probabilities": "inference",
    "predict_recording": "inference",
    "recording_clips": "inference",
    "Prediction": "predictions",
    "PredictionWriter": "predictions",
    "ExportReport": "export",
    "ExportVerificationError": "export",
    "ExportedModel": "export",
    "export_model": "export",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(f"eventtransact.deploy.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'eventtransact.deploy' has no attribute {name!r}")
