"""MkDocs hook: links from a page to files of the repository outside ``docs/`` (a config, a results file,
a plot under ``benchmarks/results/``) work on the site as they do when the Markdown is read in the repository.

Each such file is copied into the site at its path in the repository and the link is rewritten to point
there; a link to a file that does not exist is a warning, so ``mkdocs build --strict`` fails on it.
"""

from __future__ import annotations

import logging
import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File, Files

log = logging.getLogger("mkdocs.hooks.repo_files")

#: ``[text](target)`` and ``![alt](target)``, with an optional title after the target
LINK = re.compile(r"(!?\[[^\]]*\]\()([^)\s]+)((?:\s+\"[^\"]*\")?\))")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
SKIP = ("http://", "https://", "mailto:", "#", "/", "data:")


class RepoFile(File):
    """A repository file copied as it is (a Markdown file outside ``docs/`` is not rendered as a page)."""

    def is_documentation_page(self) -> bool:
        return False


def _outside_target(page_src: str, target: str, docs: Path, repo: Path) -> str | None:
    """The repository path a page's link points to when it lies outside ``docs/``, else None."""
    if target.startswith(SKIP):
        return None
    path = target.split("#", 1)[0].split("?", 1)[0]
    if not path:
        return None
    resolved = Path(posixpath.normpath(posixpath.join(str(docs), posixpath.dirname(page_src), path)))
    try:
        resolved.relative_to(docs)
        return None
    except ValueError:
        pass
    try:
        return resolved.relative_to(repo).as_posix()
    except ValueError:
        return None


def _links(markdown: str):
    """Links outside fenced code blocks: (match) for each."""
    pos = 0
    for fence in FENCE.finditer(markdown):
        yield from LINK.finditer(markdown, pos, fence.start())
        pos = fence.end()
    yield from LINK.finditer(markdown, pos)


def on_files(files: Files, config) -> Files:
    docs = Path(config["docs_dir"]).resolve()
    repo = docs.parent
    wanted: set[str] = set()
    for md in docs.rglob("*.md"):
        src = md.relative_to(docs).as_posix()
        for m in _links(md.read_text(encoding="utf-8")):
            rel = _outside_target(src, m.group(2), docs, repo)
            if rel is not None and (repo / rel).is_file():
                wanted.add(rel)
    for rel in sorted(wanted):
        if files.get_file_from_path(rel) is None:
            files.append(RepoFile(rel, str(repo), config["site_dir"], config["use_directory_urls"], dest_uri=rel))
    return files


def on_page_markdown(markdown: str, page, config, files: Files) -> str:
    docs = Path(config["docs_dir"]).resolve()
    repo = docs.parent
    src = page.file.src_uri
    out, pos = [], 0
    for m in _links(markdown):
        target = m.group(2)
        rel = _outside_target(src, target, docs, repo)
        if rel is None:
            continue
        if not (repo / rel).is_file():
            log.warning("%s links to %s, which is not a file of the repository", src, target)
            continue
        fragment = target[len(target.split("#", 1)[0]):]
        new = posixpath.relpath(rel, posixpath.dirname(src) or ".") + fragment
        out.append(markdown[pos:m.start(2)] + new)
        pos = m.end(2)
    out.append(markdown[pos:])
    return "".join(out)
