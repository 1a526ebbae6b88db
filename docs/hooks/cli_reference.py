"""MkDocs hook: the command line reference (``cli.md``) is generated from each command's own ``--help``.

Every ``eventtransact COMMAND --help`` runs once per build, all of them at once (the Lightning commands
take seconds each); the texts are kept in ``.cache/docs/`` under a key of the package's sources and the
versions that shape them, so an unchanged checkout builds without running them again. A command whose
``--help`` fails is a warning, so ``mkdocs build --strict`` fails on it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.cli_reference")

MARKER = "<!-- CLI-HELP -->"
PAGE = "cli.md"
COLUMNS = "100"
SLOW = ("fit", "validate", "test")  # Lightning's: started first


def _repo(config) -> Path:
    return Path(config["docs_dir"]).resolve().parent


def _key(repo: Path) -> str:
    h = hashlib.sha256(f"{sys.version}|{COLUMNS}".encode())
    for dist in ("lightning", "jsonargparse", "torch", "timm"):
        try:
            h.update(f"{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(dist.encode())
    src = repo / "src" / "eventtransact"
    for path in sorted(src.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".yaml"):
            h.update(path.relative_to(src).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _help(repo: Path, args: list[str]) -> tuple[int, str]:
    env = dict(os.environ, COLUMNS=COLUMNS, PYTHONPATH=str(repo / "src"))
    env.pop("EVENTTRANSACT_TRACEBACK", None)
    p = subprocess.run([sys.executable, "-m", "eventtransact", *args, "--help"], cwd=repo, env=env,
                       capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout if p.returncode == 0 else p.stdout + p.stderr


def _commands(repo: Path) -> list[tuple[str, str, str]]:
    sys.path.insert(0, str(repo / "src"))
    try:
        from eventtransact.commands import COMMANDS
    finally:
        sys.path.pop(0)
    return [(name, usage, what) for name, (_target, usage, what) in COMMANDS.items()]


def helps(repo: Path) -> dict:
    """{"commands": [[name, usage, what], ...], "texts": {name or "": help text}}, from the cache when fresh."""
    cache = repo / ".cache" / "docs" / "cli-help.json"
    key = _key(repo)
    if cache.is_file():
        kept = json.loads(cache.read_text())
        if kept.get("key") == key:
            return kept
    commands = _commands(repo)
    names = sorted((c[0] for c in commands), key=lambda n: n not in SLOW)
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        done = dict(zip(["", *names], pool.map(lambda n: _help(repo, [n] if n else []), ["", *names])))
    failed = {n: text for n, (rc, text) in done.items() if rc != 0}
    texts = {n: text for n, (_rc, text) in done.items()}
    result = {"key": key, "commands": commands, "texts": texts, "failed": sorted(failed)}
    if not failed:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(result))
    return result


def render(result: dict) -> str:
    parts = ["## eventtransact", "", "```text", result["texts"][""].rstrip(), "```", ""]
    for name, usage, what in result["commands"]:
        parts += [f"## {name}", "", f"`eventtransact {usage}`: {what}.", "", "```text",
                  result["texts"][name].rstrip(), "```", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if page.file.src_uri != PAGE or MARKER not in markdown:
        return markdown
    result = helps(_repo(config))
    for name in result["failed"]:
        log.warning("`eventtransact %s --help` failed:\n%s", name, result["texts"][name][-2000:])
    return markdown.replace(MARKER, render(result))
