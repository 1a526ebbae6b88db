"""The ``eventtransact`` command.

Light commands (``describe``) are dispatched before anything heavy is imported, so they start fast;
``fit``/``validate``/``test``/``predict`` hand over to the Lightning CLI.
"""

from __future__ import annotations

import argparse
import json
import sys

LIGHTNING_COMMANDS = ("fit", "validate", "test", "predict")

#: Light commands: name -> "module:function" taking argv and returning an exit status. Imported only
#: when called, so ``eventtransact describe`` does not pay for importing Lightning.
COMMANDS = {
    "stream": "eventtransact.streaming.cli:main",
    "export": "eventtransact.export:main",
    "show": "eventtransact.viz.cli:show_main",
    "show-clip": "eventtransact.viz.cli:show_clip_main",
    "show-errors": "eventtransact.viz.cli:show_errors_main",
    "cache": "eventtransact.data.cache:main",
    "download": "eventtransact.data.download:main",
}

USAGE = """usage: eventtransact COMMAND [ARGS]

Event-camera action recognition with video transformers (EventTransAct).

commands:
  describe FILE [FILE ...]   summarise recordings (events, duration, sensor, rate, polarity)
  show FILE | --config CFG --index I
                             render a recording as event frames (PNG grid or GIF)
  show-clip --config CFG --index I
                             the clip the model sees and its twin view, side by side
  show-errors --ckpt_path CKPT --config CFG
                             confusion matrix and misclassified test clips of a trained model
  stream --ckpt_path CKPT --input FILE
                             online recognition on an event stream (JSON lines)
  export --ckpt_path CKPT --format onnx|torchscript --output FILE
                             export a trained model for deployment
  cache --config CFG         decode a data set's recordings into the on-disk cache ahead of training
  download dvs-gesture --root PATH
                             fetch DVS128 Gesture (tonic's archives, md5-checked) into PATH
  fit | validate | test | predict
                             train / evaluate with a YAML config (Lightning CLI; see --help of each)

Run `eventtransact COMMAND --help` for the options of a command.
"""


def _describe(argv: list[str]) -> int:
    from eventtransact.events import EventFormatError, describe, read_events

    parser = argparse.ArgumentParser(prog="eventtransact describe", description="Summarise event recordings.")
    parser.add_argument("files", nargs="+", help="recordings in any supported format")
    parser.add_argument("--json", action="store_true", help="print one JSON object per file")
    parser.add_argument("--sort", action="store_true", help="sort unsorted timestamps instead of failing")
    args = parser.parse_args(argv)
    status = 0
    for i, path in enumerate(args.files):
        try:
            summary = describe(read_events(path, sort=args.sort, allow_empty=True))
        except (EventFormatError, FileNotFoundError) as err:
            print(f"error: {err}", file=sys.stderr)
            status = 1
            continue
        if args.json:
            print(json.dumps(summary.as_dict()))
        else:
            print(("\n" if i else "") + str(summary))
    return status


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    command, rest = argv[0], argv[1:]
    if command == "describe":
        return _describe(rest)
    if command in COMMANDS:
        import importlib

        module, func = COMMANDS[command].split(":")
        return int(getattr(importlib.import_module(module), func)(rest) or 0)
    if command in LIGHTNING_COMMANDS:
        from eventtransact.lightning_cli import run_lightning_cli

        run_lightning_cli([command, *rest])
        return 0
    print(f"eventtransact: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
