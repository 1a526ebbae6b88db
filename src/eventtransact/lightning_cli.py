"""The Lightning CLI behind ``eventtransact fit|validate|test|predict``.

The data module's facts (class count, clip length, frame size, channels) are linked into the model,
and ``model.alpha`` into the data module (no twin view is made when ``alpha = 0``). ``fit`` keeps
``best.ckpt`` (by ``val/macro_acc``, balanced accuracy: a constant prediction cannot win it;
``--checkpoint.monitor=val/loss --checkpoint.mode=min`` selects on the loss) and ``last.ckpt`` in the run folder's ``checkpoints/``.
"""

from __future__ import annotations

from pathlib import Path

from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI

from eventtransact.callbacks import RunFolder
from eventtransact.data.base import EventDataModule
from eventtransact.module import EventTransAct


class EventTransActCLI(LightningCLI):
    """LightningCLI with the project's links and checkpointing defaults."""

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        parser.add_lightning_class_args(ModelCheckpoint, "checkpoint")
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
        for source, target in (
            ("data.num_classes", "model.model.init_args.num_classes"),
            ("data.num_frames", "model.model.init_args.num_frames"),
            ("data.img_size", "model.model.init_args.img_size"),
            ("data.in_chans", "model.model.init_args.in_chans"),
        ):
            parser.link_arguments(source, target, apply_on="instantiate")
        parser.link_arguments("model.alpha", "data.init_args.make_twin", compute_fn=_alpha_needs_twin, apply_on="parse")

    def before_instantiate_classes(self) -> None:
        """``fit --ckpt_path RUN/checkpoints/last.ckpt`` continues in the same run folder ``RUN``."""
        if self.subcommand != "fit":
            return
        config = self.config[self.subcommand]
        ckpt = config.get("ckpt_path")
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


def _alpha_needs_twin(alpha: float) -> bool:
    return alpha > 0


def run_lightning_cli(args: list[str]) -> EventTransActCLI:
    """Run the CLI on ``args`` (e.g. ``["fit", "--config", "configs/synthetic.yaml"]``)."""
    return EventTransActCLI(
        EventTransAct,
        EventDataModule,
        subclass_mode_data=True,
        parser_kwargs={"parser_mode": "omegaconf"},
        args=args,
        save_config_kwargs={"overwrite": True},
    )
