"""``eventtransact fit|validate|test`` and ``predict --config``: the Lightning CLI.

The data module's facts (class count, clip length, frame size, channels) are linked into the model,
and ``model.alpha`` into the data module (no twin view is made when ``alpha = 0``). ``fit`` keeps
``best.ckpt`` (by ``val/macro_acc``, balanced accuracy: a constant prediction cannot win it;
``--checkpoint.monitor=val/loss --checkpoint.mode=min`` selects on the loss) and ``last.ckpt`` (the state
at the end of the latest epoch, or where the fit was interrupted) in the run folder's ``checkpoints/``.

``fit --ckpt_path RUN/checkpoints/last.ckpt`` continues in the run folder ``RUN`` and keeps the rows of
its ``metrics.csv`` up to the checkpoint. A fit stopped by ``SIGTERM`` or Ctrl-C saves ``last.ckpt``,
prints the command that resumes it and exits with 143 (SIGTERM) or 130 (Ctrl-C).

``predict --config CFG --ckpt_path CKPT`` runs the model on the data module's test split and writes
``predictions.csv`` (one row per recording: predicted class, probabilities by class name) in its run folder.
Parse and instantiation errors are raised (``exit_on_error=False``), for the command boundary
(:mod:`eventtransact.commands.errors`) to report in one line.
"""

from __future__ import annotations

import csv
import logging
import os
import re
import shlex
import sys
import warnings
from argparse import ArgumentError
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lightning.pytorch import Callback, LightningModule, Trainer
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.utilities.exceptions import SIGTERMException
from lightning.pytorch.utilities.rank_zero import rank_zero_only

from eventtransact.commands.configs import resolve_config_args
from eventtransact.commands.errors import (
    EXIT_SIGINT,
    EXIT_SIGTERM,
    EXIT_USAGE,
    UserError,
    close_keys,
    did_you_mean,
)
from eventtransact.commands.trust import (
    check_ckpt_path,
    check_config,
    check_sub_configs,
    use_safe_checkpoint_io,
)
from eventtransact.data.base import EventDataModule
from eventtransact.deploy.predictions import Prediction, PredictionWriter
from eventtransact.training.callbacks import RunCheckpoint, RunFolder, TestReport
from eventtransact.training.checkpoint import CHECKPOINT_TYPES, read_checkpoint
from eventtransact.training.module import EventTransAct

__all__ = ["EXIT_SIGINT", "EXIT_SIGTERM", "EventTransActCLI", "FitInterrupted", "PredictionsCSV", "main",
           "run_lightning_cli"]


#: Options of the LightningModule that say how a model is tested, not how it was trained: a checkpoint's saved value
#: never replaces the one of the config or command line.
TEST_TIME_OPTIONS = ("test_shifts",)


class FitInterrupted(SystemExit):
    """A fit stopped by a signal after saving ``last.ckpt``; its ``code`` is the exit status."""


class EventTransActCLI(LightningCLI):
    """LightningCLI with the project's links and checkpointing defaults."""

    def __init__(self, *args: Any, args_list: list[str] | None = None, **kwargs: Any) -> None:
        #: The command-line arguments of this run (for the resume command of an interrupted fit).
        self.command_args = list(sys.argv[1:] if args_list is None else args_list)
        super().__init__(*args, **kwargs)

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        parser.add_lightning_class_args(RunCheckpoint, "checkpoint")
        parser.set_defaults(
            {
                "checkpoint.filename": "best",
                "checkpoint.monitor": "val/macro_acc",
                "checkpoint.mode": "max",
                "checkpoint.save_last": True,
                "checkpoint.auto_insert_metric_name": False,
            }
        )
        parser.add_lightning_class_args(RunFolder, "run_folder")
        parser.add_lightning_class_args(TestReport, "test_report")
        for source, target in (
            ("data.num_classes", "model.model.init_args.num_classes"),
            ("data.num_frames", "model.model.init_args.num_frames"),
            ("data.img_size", "model.model.init_args.img_size"),
            ("data.in_chans", "model.model.init_args.in_chans"),
        ):
            parser.link_arguments(source, target, apply_on="instantiate")
        parser.link_arguments("model.alpha", "data.init_args.make_twin", compute_fn=_alpha_needs_twin, apply_on="parse")

    def parse_arguments(self, parser: LightningArgumentParser, args: Any) -> None:
        """Lightning's parse; an unknown option is reported with the nearest valid ones."""
        try:
            super().parse_arguments(parser, args)
        except ArgumentError as err:
            unknown = re.match(r"unrecognized arguments: (\S+)|Subcommand '\w+' does not accept option '([^']+)'",
                               str(err))
            sub = self._subcommand_parsers.get(next((a for a in args or () if not a.startswith("-")), ""))
            if not unknown or sub is None:
                raise
            key = (unknown.group(1) or unknown.group(2)).split("=", 1)[0].lstrip("-")
            known = [a.dest for a in sub._actions if a.dest and a.dest != "help"]
            raise UserError(f"unknown option --{key}{did_you_mean(close_keys(key, known))} "
                            f"(`eventtransact {args[0]} --help` lists the options)") from err

    def _parse_ckpt_path(self) -> None:
        """LightningCLI reads a checkpoint's hyperparameters back over the config and the command line; the test-time
        options of :data:`TEST_TIME_OPTIONS` keep the run's values instead (checkpoints saved before these options
        were kept out of the hyperparameters still hold them)."""
        sub = self.config.get("subcommand") if hasattr(self.config, "get") else None
        model = self.config[sub].get("model") if sub else None
        kept = {k: model.get(k) for k in TEST_TIME_OPTIONS} if hasattr(model, "get") else {}
        check_ckpt_path(self.config)  # the project's loader first: a refused file is one line (docs/trust.md)
        with torch.serialization.safe_globals(list(CHECKPOINT_TYPES)):
            super()._parse_ckpt_path()
        model = self.config[sub].get("model") if sub else None
        for key, value in kept.items():
            model[key] = value

    def after_instantiate_classes(self) -> None:
        super().after_instantiate_classes()
        use_safe_checkpoint_io(self.trainer)  # every ckpt_path the Trainer reads goes through the project's loader
        if self.subcommand == "predict":
            self.trainer.callbacks.append(PredictionsCSV())
        from lightning.pytorch.callbacks import ModelSummary

        if self.subcommand == "fit" and not any(isinstance(c, ModelSummary) for c in self.trainer.callbacks):
            self.trainer.callbacks.append(ModelLine())
        if self.subcommand == "fit":
            self.trainer.callbacks.append(RandomState())

    def before_instantiate_classes(self) -> None:
        """``fit --ckpt_path RUN/checkpoints/last.ckpt`` continues in the same run folder ``RUN``; a new fit's
        ``model.init_from`` must exist, and a fit's ``model.distill_from`` (checked before any data is prepared)."""
        check_config(self.config[self.subcommand])  # callables and sizes (docs/trust.md), a checkpoint's hparams too
        if self.subcommand in ("test", "predict"):
            adopt_checkpoint_classes(self.config[self.subcommand])
        if self.subcommand != "fit":
            return
        config = self.config[self.subcommand]
        ckpt = config.get("ckpt_path")
        start = (config.get("model") or {}).get("init_from")
        if start and not ckpt and not Path(start).expanduser().is_file():
            raise FileNotFoundError(f"model.init_from: checkpoint not found: {Path(start).expanduser()}")
        teacher = (config.get("model") or {}).get("distill_from")
        if teacher and not Path(teacher).expanduser().is_file():
            raise FileNotFoundError(f"model.distill_from: teacher checkpoint not found: {Path(teacher).expanduser()}")
        logger = config.trainer.get("logger")
        if not ckpt or not hasattr(logger, "get") or logger.get("init_args") is None:
            return
        run = Path(ckpt).resolve().parent.parent
        init = logger["init_args"]
        if Path(ckpt).resolve().parent.name != "checkpoints" or init.get("version") is not None:
            return
        save_dir, name = init.get("save_dir"), init.get("name")
        if save_dir and name and run.parent == (Path(save_dir) / str(name)).resolve():
            tail = run.name.removeprefix("version_")
            init["version"] = int(tail) if run.name.startswith("version_") and tail.isdigit() else run.name

    def _run_subcommand(self, subcommand: str) -> None:
        """Lightning's run of the command; a command that fails leaves no run folder behind (see
        :func:`remove_failed_run`)."""
        trainer = self.trainer
        folder = None
        if not trainer.fast_dev_run and trainer.logger is not None and trainer.log_dir:
            folder = Path(trainer.log_dir).resolve()
        made = folder is not None and not folder.exists() and folder != Path.cwd().resolve()
        latest = folder.parent / "LATEST" if folder is not None else None
        before = latest.read_text() if latest is not None and latest.is_file() else None
        try:
            super()._run_subcommand(subcommand)
        except BaseException as err:
            if made and folder.exists() and not isinstance(err, FitInterrupted) and trainer.is_global_zero:
                remove_failed_run(folder, latest, before)
            raise

    def fit(self, **kwargs: Any) -> None:
        """``trainer.fit``, continuing a resumed run's ``metrics.csv`` and reporting an interruption."""
        trainer = self.trainer
        if kwargs.get("ckpt_path") and not trainer.fast_dev_run:
            keep_csv_rows(trainer.logger, kwargs["ckpt_path"])
        try:
            with torch.serialization.safe_globals(list(CHECKPOINT_TYPES)):  # Lightning loads weights_only too
                trainer.fit(**kwargs)
        except SystemExit as stop:  # Lightning turns SIGTERM and Ctrl-C into SystemExit
            if not trainer.interrupted:
                raise
            code = EXIT_SIGTERM if isinstance(stop, SIGTERMException) else EXIT_SIGINT
            if trainer.is_global_zero:
                print(interruption_message(trainer, self.command_args, code), flush=True)
            raise FitInterrupted(code) from None


class PredictionsCSV(Callback):
    """``predict`` with a data module: ``predictions.csv`` in the run folder, one row per recording of the
    predicted split (its name, true and predicted class, probabilities by class name)."""

    filename = "predictions.csv"

    def on_predict_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        self._rows: list[tuple[int, int, np.ndarray]] = []

    def on_predict_batch_end(self, trainer, pl_module, outputs, batch, batch_idx: int, dataloader_idx: int = 0) -> None:
        probs = outputs["probs"].detach().float().cpu().numpy()
        for i, y, p in zip(outputs["index"].tolist(), outputs["label"].tolist(), probs, strict=True):
            self._rows.append((int(i), int(y), p))

    def on_predict_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        folder = Path(trainer.log_dir or trainer.default_root_dir)
        if not trainer.is_global_zero:
            return
        dm = trainer.datamodule
        classes = list(getattr(dm, "classes", ()) or ())
        n = self._rows[0][2].shape[0] if self._rows else 0
        if len(classes) != n:
            classes = [str(i) for i in range(n)]
        ds = getattr(dm, "datasets", {}).get("test")
        names = [r.name for r in ds.recordings] if ds is not None else None
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / self.filename
        with path.open("w", newline="") as f:
            writer = PredictionWriter(f, classes, "csv")
            for i, y, p in sorted(self._rows, key=lambda r: r[0]):
                true = classes[y] if 0 <= y < len(classes) else None
                writer.write(Prediction(names[i] if names else str(i), p, None, true))
        print(f"predictions: {path} ({len(self._rows)} recordings)")


def adopt_checkpoint_classes(config) -> None:
    """``test``/``predict`` of a checkpoint on a folder: a data module whose ``classes`` are not set takes the
    checkpoint's (label order and count, whatever the folder holds), and one with no test split configured tests
    every recording under its root (``test_all``)."""
    ckpt, data = config.get("ckpt_path"), config.get("data")
    init = data.get("init_args") if hasattr(data, "get") else None
    if not ckpt or init is None or "classes" not in init or not Path(ckpt).is_file():
        return
    if not init.get("classes"):
        state = read_checkpoint(ckpt, mmap=True)
        found = [v["classes"] for k, v in state.items() if str(k).endswith("DataModule") and isinstance(v, dict)
                 and v.get("classes")]
        if found:
            init["classes"] = [str(c) for c in found[0]]
    no_test = init.get("test_fraction") == 0 and init.get("test_list") is None and init.get("folds") is None
    if "test_all" in init and not init.get("test_all") and no_test:
        init["test_all"] = True
        print(f"no test split configured: testing every recording under {init.get('root')} "
              "(--data.test_all=true)", file=sys.stderr)


def remove_failed_run(folder: Path, latest: Path | None = None, before: str | None = None) -> None:
    """Remove the run folder a failed command made, and put ``LATEST`` back; a folder holding a checkpoint of
    trained steps is kept, and the message says so."""
    import shutil

    kept = []
    for ckpt in sorted(folder.rglob("*.ckpt")):
        try:
            if int(read_checkpoint(ckpt, mmap=True).get("global_step", 0)) > 0:
                kept.append(ckpt)
        except Exception:  # noqa: BLE001 - an unreadable checkpoint is nothing to keep
            pass
    if kept:
        print(f"kept the run folder {folder}: it holds {kept[0].name} of the steps done before the error",
              file=sys.stderr)
        return
    shutil.rmtree(folder, ignore_errors=True)
    if latest is not None and latest.is_file() and latest.read_text().strip() == str(folder):
        if before is None:
            latest.unlink()
        else:
            latest.write_text(before)
    parent = folder.parent
    for empty in (parent, parent.parent):  # runs/NAME and runs, when this run made them
        if empty.is_dir() and not any(empty.iterdir()) and empty != Path.cwd().resolve():
            empty.rmdir()
    print(f"removed the run folder {folder} (made by the failed command)", file=sys.stderr)


def interruption_message(trainer, command_args: list[str], code: int) -> str:
    """What an interrupted fit prints: where it stopped, ``last.ckpt`` and the command that resumes it."""
    why = "SIGTERM" if code == EXIT_SIGTERM else "Ctrl-C"
    lines = [f"fit interrupted by {why} at epoch {trainer.current_epoch} (global step {trainer.global_step})"]
    cb = trainer.checkpoint_callback
    last = getattr(cb, "last_model_path", "") if cb is not None else ""
    if not last or not Path(last).is_file():
        lines.append("no checkpoint was saved: nothing to resume")
        return "\n".join(lines)
    lines.append(f"last checkpoint: {last}")
    lines.append(f"resume with: {resume_command(command_args, last)}")
    lines.append(f"  (from the folder {os.getcwd()})")
    return "\n".join(lines)


def resume_command(command_args: list[str], ckpt_path: str) -> str:
    """``eventtransact fit ...`` with the same arguments, any ``--ckpt_path`` replaced by ``ckpt_path``."""
    args, skip = [], False
    for a in command_args:
        if skip:
            skip = False
        elif a == "--ckpt_path":
            skip = True
        elif not a.startswith("--ckpt_path="):
            args.append(a)
    if args and args[0] == "fit":
        args = args[1:]
    return shlex.join(["eventtransact", "fit", *args, f"--ckpt_path={ckpt_path}"])


def keep_csv_rows(logger, ckpt_path: str | os.PathLike) -> None:
    """Keep the rows of a resumed run's ``metrics.csv`` logged before the checkpoint.

    Lightning's CSV logger deletes an existing ``metrics.csv`` when it starts; here the logger's writer is
    made first, then the earlier rows (``step`` below the checkpoint's ``global_step``) are put back and
    the writer told their columns, so the resumed epochs are appended.
    """
    if not isinstance(logger, CSVLogger) or rank_zero_only.rank != 0:
        return
    metrics = Path(logger.log_dir) / "metrics.csv"
    if not metrics.is_file():
        return
    with metrics.open(newline="") as f:
        reader = csv.DictReader(f)
        header, rows = list(reader.fieldnames or []), list(reader)
    step = int(read_checkpoint(ckpt_path, mmap=True).get("global_step", 0))
    rows = [r for r in rows if not (r.get("step") or "").isdigit() or int(r["step"]) < step]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*Previous log files in this directory will be deleted")
        writer = logger.experiment  # the writer deletes metrics.csv here
    header = sorted(header)
    with metrics.open("w", newline="") as f:
        out = csv.DictWriter(f, fieldnames=header)
        out.writeheader()
        out.writerows(rows)
    writer.metrics_keys = list(header)


def _alpha_needs_twin(alpha: float) -> bool:
    return alpha > 0


class _DropRecords(logging.Filter):
    """Drops log records whose message starts with ``prefix``."""

    def __init__(self, prefix: str) -> None:
        super().__init__()
        self.prefix = prefix

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.getMessage()).startswith(self.prefix)


_LITLOGGER_TIP = "💡 Tip: For seamless cloud logging and experiment tracking"


#: Lines every Trainer logs that say nothing on a machine without the device (and litlogger's advertisement).
_DROPPED_LINES = (_LITLOGGER_TIP, "GPU available: False", "TPU available: False", "HPU available: False",
                  "Seed set to ")  # the seed is in the run's config.yaml


def _quiet_lightning() -> None:
    """Drop Lightning's advertisement for litlogger and the lines about absent GPUs/TPUs/HPUs (logged by every
    Trainer)."""
    loggers = [logging.getLogger(n) for n in ("lightning", "lightning.pytorch", "lightning.fabric")]
    loggers += [lg for lg in logging.Logger.manager.loggerDict.values() if isinstance(lg, logging.Logger)]
    for log in loggers:  # handlers made at import write to the stderr of that time, which may be gone
        for handler in log.handlers:
            stale = getattr(handler.stream, "closed", False) if type(handler) is logging.StreamHandler else False
            if stale or (log.name.startswith("lightning") and type(handler) is logging.StreamHandler):
                handler.stream = sys.stderr  # not setStream: it flushes the old stream
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero",
                 "lightning.fabric.utilities.seed"):
        log = logging.getLogger(name)
        for prefix in _DROPPED_LINES:
            if not any(isinstance(f, _DropRecords) and f.prefix == prefix for f in log.filters):
                log.addFilter(_DropRecords(prefix))


class RandomState(Callback):
    """Keeps torch's and Python's random state in the checkpoint, so a fit resumed mid-epoch draws what the
    uninterrupted fit would have (dropout, stochastic depth); the data's randomness is seeded per sample.

    The state is set when the checkpoint is restored, which is right for a checkpoint of an epoch's end: the next
    draw of both fits is the training DataLoader's iterator seed (a new epoch's iterator in the uninterrupted fit,
    the resumed fit's first one). A fit resumed mid-epoch also makes that iterator, where the uninterrupted fit goes
    straight on to its next batch; so there the state is set again just before the first batch after the resume.

    A checkpoint written during a training step (Ctrl-C or SIGTERM in its forward or backward pass, before its
    optimizer step) holds the random state of the step's start and the fit loop's batch counts of the steps done,
    as one written between steps: the resumed fit does that step again, with the same draws, logged at the same
    step (Lightning counts a step it finds started but not done as logged, one too many).
    """

    _pending: dict[str, Any] | None = None
    #: While a training step runs: the global step and the random state at its start.
    _step_start: tuple[int, dict[str, Any]] | None = None

    def state_dict(self) -> dict[str, Any]:
        import random

        return {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]),
                "python_version": random.getstate()[0], "python_gauss": random.getstate()[2]}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._pending = state_dict
        self._set(state_dict)

    def on_train_batch_start(self, trainer: Trainer, pl_module: LightningModule, batch: Any, batch_idx: int) -> None:
        state, self._pending = self._pending, None
        if state is not None and batch_idx > 0:  # resumed mid-epoch: the iterator's seed was drawn since the restore
            self._set(state)
        self._step_start = (trainer.global_step, self.state_dict())

    def on_train_batch_end(self, trainer: Trainer, pl_module: LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        self._step_start = None

    def on_save_checkpoint(self, trainer: Trainer, pl_module: LightningModule, checkpoint: dict[str, Any]) -> None:
        if self._step_start is None or self._step_start[0] != trainer.global_step:
            return  # between steps (or the step's optimizer step is done): the state as it is
        checkpoint.setdefault("callbacks", {})[self.state_key] = self._step_start[1]
        progress = checkpoint.get("loops", {}).get("fit_loop", {}).get("epoch_loop.batch_progress")
        if progress:  # the unfinished batch is not counted as fetched, started or trained
            for counts in (progress["total"], progress["current"]):
                for key in ("ready", "started", "processed"):
                    counts[key] = counts["completed"]
            progress["is_last_batch"] = False

    @staticmethod
    def _set(state_dict: dict[str, Any]) -> None:
        import random

        if "torch" in state_dict:
            torch.set_rng_state(state_dict["torch"])
        if "python" in state_dict:
            random.setstate((state_dict["python_version"], tuple(state_dict["python"]), state_dict["python_gauss"]))


class ModelLine(Callback):
    """One line about the model at the start of a fit, in place of Lightning's layer table (whose FLOPs column
    is 0 for these models; ``--trainer.enable_model_summary=true`` brings the table back)."""

    def on_fit_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        params = sum(p.numel() for p in pl_module.parameters())
        trainable = sum(p.numel() for p in pl_module.parameters() if p.requires_grad)
        net = getattr(pl_module, "model", pl_module)
        print(f"model: {type(net).__name__}, {params / 1e6:.2f} M parameters ({trainable / 1e6:.2f} M trainable)")


def short_class_names(args: list[str]) -> list[str]:
    """``--data.help EventFolderDataModule`` (any ``--KEY.help NAME``): a name without a dot is looked up in the
    project's packages (data modules, models), then in torch.optim and its schedulers."""
    import importlib

    out = list(args)
    for i, tok in enumerate(out):
        name, value = (tok.split("=", 1) + [None])[:2] if "=" in tok else (tok, out[i + 1] if i + 1 < len(out) else None)
        if not name.endswith(".help") or not value or "." in value:
            continue
        for package in ("eventtransact.data", "eventtransact.models", "torch.optim", "torch.optim.lr_scheduler"):
            if hasattr(importlib.import_module(package), value):
                full = f"{package}.{value}"
                if "=" in tok:
                    out[i] = f"{name}={full}"
                else:
                    out[i + 1] = full
                break
    return out


def run_lightning_cli(args: list[str]) -> EventTransActCLI:
    """Run the CLI on ``args`` (e.g. ``["fit", "--config", "configs/synthetic.yaml"]``)."""
    args = short_class_names(resolve_config_args(list(args)))
    check_sub_configs(args)  # a section given as a non-YAML file is not read (docs/trust.md)
    _quiet_lightning()
    with warnings.catch_warnings():
        # Lightning's batch transfer still uses torch's deprecated LeafSpec (lightning/pytorch/utilities/_pytree.py)
        warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
                                category=FutureWarning)
        # the console script passes its (config-resolved) sys.argv as args
        warnings.filterwarnings("ignore", message=r"LightningCLI's args parameter is intended")
        # a test of a fit's checkpoint runs in a new folder: the checkpoint callback's paths are not the run's
        warnings.filterwarnings("ignore", message=r"The dirpath has changed from")
        # a resumed fit continues in its run folder, whose checkpoints/ holds the checkpoint it resumes from
        warnings.filterwarnings("ignore", message=r"Checkpoint directory .* exists and is not empty")
        return EventTransActCLI(
            EventTransAct,
            EventDataModule,
            subclass_mode_data=True,
            parser_kwargs={"parser_mode": "omegaconf", "exit_on_error": False, "prog": "eventtransact"},
            args=args,
            args_list=args,
            save_config_kwargs={"overwrite": True},
            trainer_defaults={"enable_model_summary": False},  # ModelLine says it in one line
        )


FIT_USAGE = """usage: eventtransact {command} --config CFG [--config OVERRIDE.yaml] [--SECTION.KEY=VALUE ...]{ckpt}

  eventtransact {command} --config synthetic{example}

CFG is a YAML file or the name of a packaged config (`eventtransact configs` lists them).
`eventtransact {command} --help` lists every option of the trainer, the model and the data module."""


def main(argv: list[str]) -> int:
    """``eventtransact fit|validate|test|predict ARGS``; without ARGS, the command's usage (exit 2)."""
    command, rest = argv[0], argv[1:]
    if not rest:
        ckpt = "" if command == "fit" else " --ckpt_path CKPT"
        example = "" if command == "fit" else " --ckpt_path runs/synthetic/version_0/checkpoints/best.ckpt"
        print(FIT_USAGE.format(command=command, ckpt=ckpt, example=example), file=sys.stderr)
        return EXIT_USAGE
    run_lightning_cli(argv)
    return 0
