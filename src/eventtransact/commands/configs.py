"""The configs shipped with the package (``eventtransact/configs/``; a checkout's ``configs/`` is the same
folder): ``eventtransact configs`` lists them, and ``--config NAME`` (``synthetic``, ``folder.yaml``,
``accuracy_latency/nmnist``) resolves to one. A path that exists is always used as given; a missing
``configs/NAME.yaml`` (the examples' form, typed outside a checkout) falls back to the packaged file.

Imports nothing heavy: a config that cannot be found is reported before Lightning or timm load.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from eventtransact.commands.errors import UserError

CONFIG_FLAG = "--config"


def configs_dir() -> Path:
    """The folder of the packaged configs."""
    return Path(__file__).resolve().parents[1] / "configs"


def packaged_configs() -> dict[str, Path]:
    """Name (relative path without ``.yaml``, e.g. ``synthetic``, ``accuracy_latency/nmnist``) -> file."""
    root = configs_dir()
    files = sorted(root.rglob("*.yaml"), key=lambda p: (len(p.relative_to(root).parts), p.as_posix()))
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in files}  # the top folder's first


def describe_config(path: Path) -> str:
    """The first comment line of a config (what it is for)."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
        if line.strip():
            break
    return ""


def resolve_config(value: str) -> str:
    """The file ``--config VALUE`` names: an existing path, else a packaged config's name (with or without
    ``.yaml``, with or without a leading ``configs/``). Anything else is a :class:`UserError` listing the
    closest packaged names."""
    if value.lstrip().startswith(("{", "[")) or "\n" in value:  # an inline YAML document
        return value
    path = Path(value).expanduser()
    if path.exists():
        return value
    known = packaged_configs()
    key = Path(value).as_posix().removeprefix("./").removeprefix("configs/").removesuffix(".yaml").removesuffix(".yml")
    if key in known:
        return str(known[key])
    close = difflib.get_close_matches(key, list(known), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise UserError(f"--config: no file {value!r} and no packaged config of that name{hint} "
                    "(`eventtransact configs` lists the packaged configs; a path is used as given)")


def resolve_config_args(argv: list[str]) -> list[str]:
    """``argv`` with every ``--config VALUE`` / ``--config=VALUE`` resolved by :func:`resolve_config`."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == CONFIG_FLAG and i + 1 < len(argv):
            out += [tok, resolve_config(argv[i + 1])]
            i += 2
            continue
        if tok.startswith(CONFIG_FLAG + "="):
            tok = f"{CONFIG_FLAG}={resolve_config(tok.split('=', 1)[1])}"
        out.append(tok)
        i += 1
    return out


def main(argv: list[str]) -> int:
    """``eventtransact configs [NAME]``: the packaged configs, one a line; with NAME, print that config."""
    if argv and argv[0] in ("-h", "--help"):
        print("usage: eventtransact configs [NAME]\n\nThe configs shipped with eventtransact: `--config NAME` uses one "
              "(e.g. `eventtransact fit --config synthetic`); `eventtransact configs NAME` prints it, to copy and edit.")
        return 0
    if argv:
        print(Path(resolve_config(argv[0])).read_text(), end="")
        return 0
    known = packaged_configs()
    width = max(len(n) for n in known)
    print(f"packaged configs ({configs_dir()}); use one with --config NAME:")
    for name, path in known.items():
        print(f"  {name:<{width}}  {describe_config(path)}")
    return 0
