"""Callbacks of a run: checkpoints named and linked in the run folder, the frame-norm calibration, the run
folder's files, the test report line, and the pretrained-weights loading report (``pretrained_report.json``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any
from weakref import proxy

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.trainer.states import TrainerFn
from torch import nn


class RunCheckpoint(ModelCheckpoint):
    """:class:`~lightning.pytorch.callbacks.ModelCheckpoint` whose ``last.ckpt`` is always the latest state.

    Lightning writes ``last.ckpt`` only when a top-k checkpoint was written at the same step, so an epoch
    that does not improve the monitored metric left ``last.ckpt`` behind. Here it is written at the end of
    every training epoch and of every validation within one (whatever validation does) and when the fit is
    interrupted (an exception, ``SIGTERM``, Ctrl-C); a dry run (``fast_dev_run``) writes nothing.

    With no monitor (``checkpoint.monitor: null``: keep the final epoch) ``best.ckpt`` and ``last.ckpt`` are written
    at the same step with the same state; ``last.ckpt`` is then a hard link to ``best.ckpt`` rather than a second
    copy (a 33 M-parameter model with its AdamW state writes 400 MB a file, every epoch). A linked file is written
    again beside itself and then put in its place, so that writing one name never changes the other.
    """

    @property
    def state_key(self) -> str:
        """``ModelCheckpoint{...}`` as Lightning's own: checkpoints of earlier runs resume with their best score,
        and tools that look the callback's state up by that name find it."""
        return "ModelCheckpoint" + super().state_key.removeprefix(type(self).__qualname__)

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_validation_end(trainer, pl_module)
        if not self._should_save_on_train_epoch_end(trainer):  # else top-k is chosen at the epoch end, after this
            self.save_latest(trainer)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        self.save_latest(trainer)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.fast_dev_run:  # Lightning's own end-of-fit save ignores fast_dev_run
            super().on_train_end(trainer, pl_module)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        super().on_exception(trainer, pl_module, exception)  # top-k on exception only with save_on_exception
        self.save_latest(trainer)

    def _save_none_monitor_checkpoint(self, trainer: L.Trainer, monitor_candidates: dict) -> None:
        # best.ckpt holds the state that last.ckpt is about to hold: name last.ckpt in it already, as Lightning
        # does before it writes last.ckpt itself, with the same version counter (a resumed fit then keeps writing
        # last.ckpt, and a folder that already holds one gets last-v1.ckpt, as Lightning would write)
        if self.save_last is True and not self.last_model_path:
            path = self.format_checkpoint_name(monitor_candidates, self.CHECKPOINT_NAME_LAST)
            version = self.STARTING_VERSION
            while self._enable_version_counter and self.file_exists(path, trainer):
                path = self.format_checkpoint_name(monitor_candidates, self.CHECKPOINT_NAME_LAST, ver=version)
                version += 1
            self.last_model_path = path
        super()._save_none_monitor_checkpoint(trainer, monitor_candidates)

    def _save_checkpoint(self, trainer: L.Trainer, filepath: str) -> None:
        same_state = (
            self.monitor is None
            and filepath == self.last_model_path
            and self.best_model_path not in ("", filepath)
            and self._last_checkpoint_saved == self.best_model_path
            and self._last_global_step_saved == trainer.global_step
        )
        if same_state and self._link(trainer, self.best_model_path, filepath):  # the step is already this one
            self._last_checkpoint_saved = filepath
            if trainer.is_global_zero:
                for logger in trainer.loggers:
                    logger.after_save_checkpoint(proxy(self))
            return
        if not trainer.strategy.broadcast(trainer.is_global_zero and _is_linked(filepath)):
            super()._save_checkpoint(trainer, filepath)
            return
        # a link to the other checkpoint: a write into it could go through to both names (a copy across file
        # systems writes in place), so write a file of its own beside it and put that in its place; the old file
        # stays whole until the new one is
        part = filepath + ".part"
        super()._save_checkpoint(trainer, part)
        if trainer.is_global_zero:
            os.replace(part, filepath)
        trainer.strategy.barrier()
        self._last_checkpoint_saved = filepath

    @staticmethod
    def _link(trainer: L.Trainer, source: str, target: str) -> bool:
        """Hard-link ``target`` to ``source`` (on the main process), replacing ``target`` in one step; False where
        the file system cannot link."""
        linked = True
        if trainer.is_global_zero:
            tmp = target + ".link"
            try:
                if not (os.path.isfile(target) and os.path.samefile(source, target)):  # else linked already
                    if os.path.lexists(tmp):
                        os.remove(tmp)
                    os.link(source, tmp)
                    os.replace(tmp, target)
            except OSError:  # not a local file system, or one without hard links: the caller writes a copy
                linked = False
        linked = trainer.strategy.broadcast(linked)
        trainer.strategy.barrier()
        return linked

    def save_latest(self, trainer: L.Trainer) -> None:
        """Write ``last.ckpt`` unless it already holds this step (or this is not a real fit)."""
        if (
            not self.save_last
            or trainer.fast_dev_run
            or trainer.sanity_checking
            or trainer.state.fn != TrainerFn.FITTING
            or (self._last_global_step_saved == trainer.global_step and self.last_model_path
                and self._last_checkpoint_saved == self.last_model_path)
        ):
            return
        self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))


def _is_linked(path: str) -> bool:
    """Whether ``path`` is a symbolic link or a file with another hard link to it (a local path only)."""
    return os.path.islink(path) or (os.path.isfile(path) and os.stat(path).st_nlink > 1)


class FrameNormCalibration(L.Callback):
    """Recomputes a VTN's frame-norm statistics (:func:`eventtransact.models.recalibrate_frame_norm`) over
    ``batches`` training batches whenever training has moved the weights since the last time: before each
    validation and at each training epoch's end (before the checkpoints are written), so that validation,
    test and every checkpoint use statistics of the weights they hold. Added by the module when its VTN has
    ``frame_norm``."""

    def __init__(self, batches: int = 16) -> None:
        if batches < 1:
            raise ValueError(f"batches={batches}: need at least one training batch to compute the statistics from")
        self.batches = batches
        self._step = -1  # the global step the statistics belong to

    def _calibrate(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or trainer.global_step == self._step or trainer.state.fn != TrainerFn.FITTING:
            return
        from itertools import islice

        from eventtransact.models import recalibrate_frame_norm

        loader = trainer.train_dataloader
        if loader is None:
            return
        clips = (batch["clip"].to(pl_module.device) for batch in islice(iter(loader), self.batches))
        recalibrate_frame_norm(pl_module.model, clips)
        self._step = trainer.global_step

    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._calibrate(trainer, pl_module)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._calibrate(trainer, pl_module)


class RunFolder(L.Callback):
    """Prints the run folder at the start and the checkpoints at the end of ``fit``, and records the
    latest run folder in ``<logger save_dir>/<name>/LATEST`` so scripts can find ``best.ckpt``. A dry run
    (``fast_dev_run``) has no run folder: it says so and writes nothing."""

    def _folder(self, trainer: L.Trainer) -> Path:
        """The run folder. ``trainer.log_dir`` is a collective (a broadcast): call it on every process."""
        return Path(trainer.log_dir or trainer.default_root_dir).resolve()

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.fast_dev_run:
            if trainer.is_global_zero:
                print("dry run (fast_dev_run): no run folder, no checkpoints or logs are written")
            return
        folder = self._folder(trainer)
        if not trainer.is_global_zero:
            return
        folder.mkdir(parents=True, exist_ok=True)
        (folder.parent / "LATEST").write_text(str(folder) + "\n")
        print(f"run folder: {folder}")

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.fast_dev_run:
            if trainer.is_global_zero:
                print("dry run (fast_dev_run) finished: nothing was written")
            return
        folder = self._folder(trainer)
        if not trainer.is_global_zero:
            return
        cb = trainer.checkpoint_callback
        if cb is not None:
            if cb.best_model_path:
                print(f"best checkpoint ({cb.monitor}={_fmt(cb.best_model_score)}): {cb.best_model_path}")
            if getattr(cb, "last_model_path", ""):
                print(f"last checkpoint: {cb.last_model_path}")
        print(f"run folder: {folder}")


def _fmt(score) -> str:
    return "n/a" if score is None else f"{float(score):.4f}"


class TestReport(L.Callback):
    """Writes the test figures the module computed (``pl_module.test_report``) into the test's run folder:
    the confusion matrices (PNG, CSV with per-class accuracy), ``predictions.csv`` and ``test_report.json``
    (see :func:`eventtransact.training.reports.write_report`)."""

    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        folder = Path(trainer.log_dir or trainer.default_root_dir)  # a broadcast: on every process
        report = getattr(pl_module, "test_report", None)
        if not trainer.is_global_zero or report is None:
            return
        from eventtransact.training.reports import write_report

        paths = write_report(report, folder)
        print(f"confusion matrix: {paths[0]} and {paths[1]}")
        print(f"test report: {paths[-1]}")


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


class PretrainedReport(L.Callback):
    """At the start of a fit, write the loading report of the pretrained backbone to ``trainer.log_dir``."""

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.is_global_zero and trainer.log_dir is not None:
            path = write_report(pl_module, trainer.log_dir)
            if path is not None:
                print(f"pretrained weights report: {path}", flush=True)
