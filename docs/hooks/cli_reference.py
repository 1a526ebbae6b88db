"""MkDocs hook: the command line reference (``cli.md``) is generated from each command's own ``--help``.

Every ``eventtransact COMMAND --help`` runs once per build through the console script's entry point, in two
child processes side by side: the Lightning commands (whose parser takes seconds to import and build) in one,
so that their imports are paid once, and the other commands in the other. The texts are kept in
``.cache/docs/`` under a key of the package's sources and the versions that shape them, so an unchanged
checkout builds without running them again. A command whose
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
SLOW = ("fit", "validate", "test")  # the Lightning commands: one process of their own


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


#: run in a child process: each command's ``--help`` through the console script's own entry point, one
#: after the other, so that Lightning and the model classes are imported once for fit, validate and test
CHILD = """
import contextlib, io, json, sys
from eventtransact.commands import main
out = {}
for name in json.loads(sys.argv[1]):
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            rc = main(([name] if name else []) + ["--help"])
        except SystemExit as e:
            rc = e.code
        except Exception as e:  # reported as a failed --help
            rc, _ = 1, print(repr(e), file=sys.stderr)
    out[name] = [0 if rc in (0, None) else rc, stdout.getvalue(), stderr.getvalue()]
print(json.dumps(out))
"""


def _helps(repo: Path, names: list[str]) -> dict[str, tuple[int, str]]:
    """{name: (exit status, --help text)} of the commands ``names`` ("" for ``eventtransact --help``)."""
    env = dict(os.environ, COLUMNS=COLUMNS, PYTHONPATH=str(repo / "src"))
    env.pop("EVENTTRANSACT_TRACEBACK", None)
    p = subprocess.run([sys.executable, "-c", CHILD, json.dumps(names)], cwd=repo, env=env,
                       capture_output=True, text=True, timeout=600)
    try:
        done = json.loads(p.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return {n: (p.returncode or 1, p.stdout[-2000:] + p.stderr[-4000:]) for n in names}
    return {n: (rc, out if rc == 0 else out + err) for n, (rc, out, err) in done.items()}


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
    names = [c[0] for c in commands]
    groups = [[n for n in names if n in SLOW], ["", *(n for n in names if n not in SLOW)]]  # two processes at once
    done: dict[str, tuple[int, str]] = {}
    with ThreadPoolExecutor(max_workers=len(groups)) as pool:
        for part in pool.map(lambda group: _helps(repo, group), groups):
            done.update(part)
    failed = {n: text for n, (rc, text) in done.items() if rc != 0}
    texts = {n: text for n, (_rc, text) in done.items()}
    result = {"key": key, "commands": commands, "texts": texts, "failed": sorted(failed)}
    if not failed:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(result))
    return result


FOLD = 80  # a help text longer than this many lines is shown folded


def _block(text: str, title: str) -> list[str]:
    lines = text.rstrip().splitlines()
    if len(lines) <= FOLD:
        return ["```text", *lines, "```", ""]
    return [f'??? example "{title} ({len(lines)} lines: click to open)"', "", "    ```text",
            *(f"    {line}" if line else "" for line in lines), "    ```", ""]


def render(result: dict) -> str:
    parts = ["## eventtransact", "", *_block(result["texts"][""], "eventtransact --help")]
    for name, usage, what in result["commands"]:
        parts += [f"## {name}", "", f"`eventtransact {usage}`: {what}.", "",
                  *_block(result["texts"][name], f"eventtransact {name} --help")]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if page.file.src_uri != PAGE or MARKER not in markdown:
        return markdown
    result = helps(_repo(config))
    for name in result["failed"]:
        log.warning("`eventtransact %s --help` failed:\n%s", name, result["texts"][name][-2000:])
    return markdown.replace(MARKER, render(result))
