"""Training: the LightningModule (VTN + L_C + alpha * L_EC), its losses and schedules, callbacks,
distillation, test reports and checkpoint loading.

The names are imported on first use, so a command that needs one of them does not pay for the rest.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "EventTransAct": "module",
    "default_optimizer": "module",
    "EventContrastiveLoss": "losses",
    "event_contrastive_loss": "losses",
    "distillation_loss": "losses",
    "WarmupCosineLR": "schedules",
    "warmup_cosine_factor": "schedules",
    "FrameNormCalibration": "callbacks",
    "PretrainedReport": "callbacks",
    "RunCheckpoint": "callbacks",
    "RunFolder": "callbacks",
    "TestReport": "callbacks",
    "Teacher": "distill",
    "load_teacher": "distill",
    "balanced_accuracy": "reports",
    "evaluation_report": "reports",
    "CheckpointError": "checkpoint",
    "InitReport": "checkpoint",
    "TrainedModel": "checkpoint",
    "init_from_checkpoint": "checkpoint",
    "load_trained": "checkpoint",
    "read_checkpoint": "checkpoint",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(f"eventtransact.training.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'eventtransact.training' has no attribute {name!r}")
