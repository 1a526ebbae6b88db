"""Write the backbone's pretrained-weights loading report into the run folder (``pretrained_report.json``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from torch import nn

REPORT_NAME = "pretrained_report.json"


def load_reports(module: nn.Module) -> dict[str, dict[str, Any]]:
    """The loading reports of every submodule that holds one (``load_report``), by submodule name."""
    reports: dict[str, dict[str, Any]] = {}
    for name, sub in module.named_modules():
        report = sub.__dict__.get("load_report")  # an attribute, not the VTN's property of the same name
        if report is not None:
            reports[name or "."] = report.as_dict()
    return reports


def write_report(module: nn.Module, folder: str | Path) -> Path | None:
    """Write :func:`load_reports` of ``module`` to ``folder/pretrained_report.json``; None (nothing
    written) when the model was built from random weights."""
    reports = load_reports(module)
    if not reports:
        return None
    path = Path(folder) / REPORT_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(reports, indent=2) + "\n")
    return path


class PretrainedReport(pl.Callback):
    """At the start of a fit, write the loading report of the pretrained backbone to ``trainer.log_dir``."""

    def on_fit_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.is_global_zero and trainer.log_dir is not None:
            path = write_report(pl_module, trainer.log_dir)
            if path is not None:
                print(f"pretrained weights report: {path}", flush=True)
