"""``eventtransact fit|validate|test|predict --help``: the options a user sets most, and every option of the data
modules of your own recordings (read from the source's docstrings, so the page prints before Lightning is
imported). ``--help-all`` is Lightning's full list; ``--data.help CLASS`` the options of another data module."""

from __future__ import annotations

import ast
import re
from pathlib import Path

_DATA = Path(__file__).resolve().parents[1] / "data"
#: (file, class) whose ``Args:`` sections the page lists, the subclass first.
DATA_CLASSES = (("folder.py", "EventFolderDataModule"), ("base.py", "EventDataModule"))

COMMON = """\
  --config CFG              a YAML config or a packaged config's name (`eventtransact configs` lists them);
                            repeat it to add overrides (later files win)
  --ckpt_path CKPT          fit: resume from this checkpoint; test/validate/predict: the model to use
  --seed_everything N       the seed of the run
  --print_config            print the merged config (a YAML to copy and edit) and stop
  --trainer.max_epochs N    --trainer.max_steps N    --trainer.limit_train_batches N|FRACTION
  --trainer.accelerator cpu|gpu|auto    --trainer.devices N    --trainer.precision 32|bf16-mixed
  --trainer.logger.init_args.save_dir DIR   where run folders are made (runs/NAME/version_K)
  --trainer.fast_dev_run=true                 one batch of each loop, nothing written
  --trainer.enable_model_summary=true         Lightning's table of the model's layers
  --model.alpha A           weight of the event-contrastive loss (0: off)
  --model.optimizer.lr LR   --model.model.backbone NAME (a timm model)  --model.init_from CKPT
  --checkpoint.monitor KEY  --checkpoint.mode min|max   (default val/macro_acc, max)
"""


def _args_section(source: str, cls: str) -> list[tuple[str, str]]:
    """(names, first sentence) of each entry of ``cls``'s docstring ``Args:`` section."""
    tree = ast.parse(source)
    node = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls), None)
    doc = ast.get_docstring(node) if node is not None else None
    if not doc or "Args:" not in doc:
        return []
    body = doc.split("Args:", 1)[1]
    entries: list[tuple[str, str]] = []
    for line in body.splitlines()[1:]:
        if line and not line.startswith(" "):
            break
        m = re.match(r"    (\w[\w, ]*): (.*)", line)
        if line.startswith("        ") and entries:  # a continuation line, even one with a colon in it
            entries[-1] = (entries[-1][0], entries[-1][1] + " " + line.strip())
        elif m:
            entries.append((m.group(1), m.group(2).strip()))
        elif not line.strip() and entries:
            break
    return entries


def _short(text: str, width: int = 88) -> str:
    text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: m.group(1).rsplit(".", 1)[-1], text).replace("``", "`")
    return text if len(text) <= width else text[: width - 3].rsplit(" ", 1)[0] + " ..."


def data_options() -> str:
    """The data options of :data:`DATA_CLASSES`, one a line."""
    rows, seen = [], set()
    for file, cls in DATA_CLASSES:
        for names, what in _args_section((_DATA / file).read_text(), cls):
            keys = [n.strip() for n in names.split(",") if n.strip() not in seen]
            if not keys:
                continue
            seen.update(keys)
            flag = "  ".join(f"--data.{k}" for k in keys)
            rows.append(f"  {flag}\n      {_short(what)}")
            if keys == ["frames"]:
                fields = _fields((_DATA / "transforms.py").read_text(), "FrameSpec")
                rows.append("      " + "  ".join(f"--data.frames.{f}" for f in fields))
    return "\n".join(rows)


def _fields(source: str, cls: str) -> list[str]:
    """The annotated fields of dataclass ``cls`` in ``source``."""
    node = next((n for n in ast.parse(source).body if isinstance(n, ast.ClassDef) and n.name == cls), None)
    return [n.target.id for n in getattr(node, "body", []) if isinstance(n, ast.AnnAssign)
            and isinstance(n.target, ast.Name)]


def fit_help(command: str) -> str:
    """The text of ``eventtransact COMMAND --help``."""
    return (
        f"usage: eventtransact {command} --config CFG [--config OVERRIDE.yaml] [--SECTION.KEY=VALUE ...]\n\n"
        f"  eventtransact {command} --config folder --data.root PATH      your own recordings, one folder per class\n"
        f"  eventtransact {command} --config synthetic                    the simulated gestures\n\n"
        f"options used most:\n{COMMON}\n"
        "data options of your own recordings (configs/folder.yaml: EventFolderDataModule; --data.KEY=VALUE):\n"
        f"{data_options()}\n\n"
        f"more: `eventtransact {command} --help-all` (every option of Lightning's trainer, the model and the data "
        "module),\n"
        f"  `eventtransact {command} --data.help CLASS` (another data module, e.g. NMNISTDataModule),\n"
        f"  `eventtransact {command} --config CFG --print_config` (every value a config sets).\n"
    )
