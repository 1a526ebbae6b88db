"""Every ``eventtransact`` command: one module per command family, one error convention (:mod:`.errors`),
one config parser (jsonargparse: LightningCLI for fit/validate/test/predict, :mod:`.config` for the data
section the other commands read).

Nothing heavy is imported before a command runs: ``eventtransact --help`` and a command's ``--help``
(fit's aside, whose options come from Lightning) import neither Lightning nor timm.
"""

from __future__ import annotations

import importlib
import sys

from eventtransact.commands.configs import resolve_config_args
from eventtransact.commands.errors import EXIT_USAGE, run_command

#: name -> ("module:function" taking argv and returning an exit status, one line of usage, what it does)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "describe": ("eventtransact.commands.describe:main", "describe FILE [FILE ...]",
                 "summarise recordings (events, duration, sensor, rate, polarity)"),
    "show": ("eventtransact.commands.show:show", "show FILE | --config CFG --index I",
             "render a recording as event frames (PNG grid or GIF)"),
    "show-clip": ("eventtransact.commands.show:show_clip", "show-clip --config CFG --index I",
                  "the clip the model sees and its twin view, side by side"),
    "show-errors": ("eventtransact.commands.show:show_errors", "show-errors --ckpt_path CKPT --config CFG",
                    "confusion matrix and misclassified test clips of a trained model"),
    "predict": ("eventtransact.commands.predict:main", "predict --ckpt_path CKPT --input FILE|FOLDER --output OUT",
                "class probabilities of recordings (CSV or JSON lines); with --config: Lightning's predict"),
    "stream": ("eventtransact.commands.stream:main", "stream --ckpt_path CKPT --input FILE",
               "online recognition on an event stream (JSON lines)"),
    "export": ("eventtransact.commands.export:main", "export --ckpt_path CKPT --format onnx|torchscript --output FILE",
               "export a trained model for deployment"),
    "simulate": ("eventtransact.commands.simulate:main", "simulate VIDEO --out DIR",
                 "events a DVS would record watching a video, written as recordings"),
    "cache": ("eventtransact.commands.cache:main", "cache --config CFG",
              "decode a data set's recordings into the on-disk cache ahead of training"),
    "download": ("eventtransact.commands.download:main", "download dvs-gesture --root PATH",
                 "fetch DVS128 Gesture (tonic's archives, md5-checked) into PATH"),
    "configs": ("eventtransact.commands.configs:main", "configs [NAME]",
                "the configs shipped with the package (--config NAME uses one)"),
    "fit": ("eventtransact.commands.lightning:main", "fit --config CFG", "train with a YAML config (Lightning CLI)"),
    "validate": ("eventtransact.commands.lightning:main", "validate --config CFG --ckpt_path CKPT",
                 "validate a checkpoint"),
    "test": ("eventtransact.commands.lightning:main", "test --config CFG --ckpt_path CKPT",
             "test a checkpoint (5 clips per recording, confusion matrix)"),
}


def usage() -> str:
    """The text of ``eventtransact --help``."""
    rows = []
    for usage_line, what in ((u, w) for _, u, w in COMMANDS.values()):
        rows.append(f"  {usage_line}" if len(usage_line) > 26 else f"  {usage_line:<26} {what}")
        if len(usage_line) > 26:
            rows.append(f"  {'':<26} {what}")
    return (
        "usage: eventtransact COMMAND [ARGS] [--traceback]\n\n"
        "Event-camera action recognition with video transformers (EventTransAct).\n\n"
        "commands:\n" + "\n".join(rows) + "\n\n"
        "Run `eventtransact COMMAND --help` for the options of a command. Exit status: 0 done, 2 a usage or\n"
        "input error (one line; --traceback or EVENTTRANSACT_TRACEBACK=1 shows the traceback), 1 an unexpected\n"
        "error, 130/143 interrupted.\n"
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: dispatch ``argv[0]`` to its command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"eventtransact: unknown command {command!r}\n\n{usage()}", file=sys.stderr)
        return EXIT_USAGE
    module, func = COMMANDS[command][0].split(":")
    lightning = module.endswith(".lightning")
    if lightning and any(a in ("-h", "--help") for a in rest):  # the short page, before Lightning is imported
        from eventtransact.commands.fit_help import fit_help

        print(fit_help(command), end="")
        return 0
    rest = ["--help" if a == "--help-all" else a for a in rest]

    def run(args: list[str]) -> int | None:
        args = resolve_config_args(args)  # a config name, or a missing file, before the command's imports
        entry = getattr(importlib.import_module(module), func)
        return entry([command, *args]) if lightning else entry(args)

    return run_command(run, rest, f"eventtransact {command}")
