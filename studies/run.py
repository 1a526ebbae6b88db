"""Rerun one study of ``studies/manifest.yaml``: its commands in order, from the repository's root
(``make study NAME=<name>``). ``--list`` names the studies; ``--dry-run`` prints the commands.

``python`` in a command runs with this interpreter; a command that names ``$DVS128_ROOT`` needs it set (the
folder of the DVS128 recordings). Then ``python benchmarks/summarize.py`` rewrites the results pages.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
MANIFEST = REPO / "studies" / "manifest.yaml"


def commands(entry: dict) -> list[str]:
    """The study's commands, ``python`` replaced by this interpreter."""
    cmds = entry["command"] if isinstance(entry["command"], list) else [entry["command"]]
    return [re.sub(r"^python ", shlex.quote(sys.executable) + " ", c) for c in cmds]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", nargs="?", help="the study's name in studies/manifest.yaml")
    parser.add_argument("--list", action="store_true", help="name every study, with its page")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    args = parser.parse_args(argv)
    studies = {s["name"]: s for s in yaml.safe_load(MANIFEST.read_text())["studies"]}
    if args.list or not args.name:
        for name, s in studies.items():
            print(f"{name:32} docs/results/{s['page']}.md")
        return 0 if args.list else 2
    if args.name not in studies:
        parser.error(f"no study {args.name!r} in {MANIFEST.relative_to(REPO)} (--list names them)")
    cmds = commands(studies[args.name])
    if any("$DVS128_ROOT" in c for c in cmds) and not os.environ.get("DVS128_ROOT") and not args.dry_run:
        parser.error("this study needs DVS128_ROOT=PATH, the folder of the DVS128 recordings")
    for c in cmds:
        print(f"+ {c}", flush=True)
        if not args.dry_run:
            subprocess.run(["bash", "-c", c], cwd=REPO, check=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
