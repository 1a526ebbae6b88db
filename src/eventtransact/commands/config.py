"""The data module of a training YAML, for the commands and benchmarks that need only its data (show,
show-clip, show-errors, cache): a thin adapter over jsonargparse, the parser LightningCLI uses.

The config files are merged and their ``${...}`` interpolations resolved as LightningCLI's omegaconf mode
does; their ``data:`` section and the ``--data.KEY=VALUE`` / ``--data.init_args.KEY VALUE`` overrides are
then parsed, checked and instantiated by jsonargparse (``add_subclass_arguments(EventDataModule, "data")``),
so a value is read, validated and reported exactly as ``eventtransact fit`` would.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Sequence
from pathlib import Path


class ConfigError(ValueError):
    """A config file or a ``--data.*`` override is wrong; the message names it."""


def split_data_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Separate ``--data.KEY=VALUE`` / ``--data.KEY VALUE`` tokens from the command's own arguments."""
    own, data = [], []
    i = 0
    argv = list(argv)
    while i < len(argv):
        tok = argv[i]
        if tok.startswith("--data.") or tok == "--data":
            take = 1 if "=" in tok else 2
            data += argv[i : i + take]
            i += take
        else:
            own.append(tok)
            i += 1
    return own, data


def data_section(config: str | Path | Sequence[str | Path]) -> dict:
    """The ``data`` section of one or more YAML configs (later files win; interpolations resolved). A file
    holding only a data section (``class_path`` at the top) works too."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    paths = [Path(c) for c in (config if isinstance(config, (list, tuple)) else [config])]
    merged = OmegaConf.create({})
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"config not found: {p}")
        try:
            merged = OmegaConf.merge(merged, OmegaConf.load(p))
        except (OmegaConfBaseException, ValueError) as err:
            raise ConfigError(f"{p}: not a readable YAML config ({str(err).splitlines()[0]})") from None
    where = ", ".join(map(str, paths))
    try:
        cfg = OmegaConf.to_container(merged, resolve=True)
    except OmegaConfBaseException as err:
        raise ConfigError(f"{where}: {str(err).splitlines()[0]}") from None
    if not isinstance(cfg, dict):
        raise ConfigError(f"{where}: expected a YAML mapping")
    section = cfg.get("data", cfg if "class_path" in cfg else None)
    if not isinstance(section, dict) or "class_path" not in section:
        raise ConfigError(f"{where}: no data section with a class_path (expected `data: {{class_path: ..., init_args: ...}}`)")
    return section


def summarize_parse_error(message: str) -> str:
    """The useful line of a jsonargparse error (which nests every Union subtype it tried): the dotted key
    and the innermost reason, e.g. ``data.batch_size: Expected a <class 'int'>. Got value: abc``."""
    lines = [ln.strip() for ln in str(message).splitlines() if ln.strip()]
    keys, reason, cls = [], None, None
    for ln in lines:
        key = re.fullmatch(r'(?:- )?Parser key "([^"]+)":?(.*)', ln)
        if key:
            keys.append(key.group(1))
            if key.group(2).strip():
                reason = key.group(2).strip()
                break
            continue
        if ln.removeprefix("- ").startswith("Problem with given class_path"):
            m = re.search(r"'([\w.]+)'", ln)
            cls = m.group(1).rsplit(".", 1)[-1] if m else None
            continue
        if ln.startswith(("Does not validate against", "Subtypes:", "Errors:", "Given value")):
            continue
        if "Expected a <class 'NoneType'>" in ln:
            continue
        reason = ln.removeprefix("- ")
        break
    if reason is None:
        return lines[0] if lines else "invalid arguments"
    where = ".".join(k for k in keys if k) + ": " if keys else ""
    return f"{where}{reason}" + (f" ({cls})" if cls and cls not in reason else "")


def data_parser():
    """The jsonargparse parser of a data section (raises instead of exiting on a bad value)."""
    import jsonargparse

    from eventtransact.data.base import EventDataModule

    parser = jsonargparse.ArgumentParser(exit_on_error=False, prog="--data")
    parser.add_subclass_arguments(EventDataModule, "data", required=True)
    return parser


def load_data_module(config: str | Path | Sequence[str | Path], overrides: Sequence[str] = ()):
    """Build the data module of a YAML config's ``data`` section (the other sections are ignored) with
    ``--data.*`` overrides, parsed and instantiated by jsonargparse."""
    overrides = list(overrides)
    stray = [t for t in overrides if t.startswith("--") and not (t == "--data" or t.startswith("--data."))]
    if stray:
        raise ConfigError(f"unrecognised argument {stray[0]!r} (data settings are given as --data.KEY=VALUE)")
    from eventtransact.commands.trust import check_callables, check_sizes, check_sub_configs

    check_sub_configs([*(f"--config={c}" for c in (config if isinstance(config, (list, tuple)) else [config])),
                       *overrides])  # docs/trust.md
    section = data_section(config)
    parser = data_parser()
    from argparse import ArgumentError

    with warnings.catch_warnings():  # jsonargparse notes the switch from the base class's defaults
        warnings.simplefilter("ignore")
        try:
            ns = parser.parse_args(["--data", json.dumps(section), *overrides])
        except ArgumentError as err:
            raise ConfigError(summarize_parse_error(str(err))) from err
        try:
            check_callables(ns)
            check_sizes(ns.data)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        init = parser.instantiate(ns) if hasattr(parser, "instantiate") else parser.instantiate_classes(ns)
    return init.data
