"""The README and the documentation site: the README stays short, every relative link resolves, every module
is named in the architecture tour, and the site builds with ``mkdocs build --strict``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
PACKAGE = REPO / "src" / "eventtransact"

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HTML_SRC = re.compile(r"<(?:img|a)\s[^>]*(?:src|href)=\"([^\"]+)\"")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
EXTERNAL = ("http://", "https://", "mailto:", "data:")


def markdown_files() -> list[Path]:
    return [REPO / "README.md", *sorted(p for p in DOCS.rglob("*.md") if "hooks" not in p.parts)]


def relative_links(text: str) -> list[str]:
    """The relative link and image targets of a Markdown text, outside code, without their anchors."""
    text = INLINE_CODE.sub("", FENCE.sub("", text))
    targets = [m.group(1) for m in LINK.finditer(text)] + [m.group(1) for m in HTML_SRC.finditer(text)]
    out = []
    for target in targets:
        if target.startswith(EXTERNAL) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0].split("?", 1)[0]
        if path:
            out.append(path)
    return out


def test_link_scanner_finds_links_and_skips_code() -> None:
    text = ("See [a](docs/a.md#x) and ![pic](img/p.png \"title\") and [web](https://x.org).\n"
            "`[not](code.md)`\n```\n[nor](this.md)\n```\n<img src=\"img/q.png\" alt=\"q\">\n[top](#anchor)\n")
    assert relative_links(text) == ["docs/a.md", "img/p.png", "img/q.png"]


def test_readme_is_at_most_300_lines() -> None:
    lines = (REPO / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= 300, f"README.md has {lines} lines; the rest belongs in docs/"


def test_readme_keeps_its_generated_blocks_and_test_command() -> None:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    for name in ("GLANCE", "DEMO"):
        assert text.count(f"<!-- {name}-RESULT -->") == 1 and text.count(f"<!-- /{name}-RESULT -->") == 1, name
    assert "make test" in text  # CI runs the README's test command


def test_readme_names_every_command() -> None:
    from eventtransact.commands import COMMANDS

    text = (REPO / "README.md").read_text(encoding="utf-8")
    missing = [name for name in COMMANDS if f"`eventtransact {name}" not in text and f"`{name}`" not in text]
    assert not missing, f"the README's table of commands lacks: {missing}"


@pytest.mark.parametrize("md", markdown_files(), ids=lambda p: p.relative_to(REPO).as_posix())
def test_relative_links_resolve(md: Path) -> None:
    missing = [t for t in relative_links(md.read_text(encoding="utf-8")) if not (md.parent / t).exists()]
    assert not missing, f"{md.relative_to(REPO)} links to files that do not exist: {missing}"


def test_every_module_is_named_in_the_architecture_tour() -> None:
    tour = (DOCS / "architecture.md").read_text(encoding="utf-8")
    modules = sorted(p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py") if p.name != "__init__.py")
    packages = sorted(p.parent.relative_to(PACKAGE).as_posix() + "/" for p in PACKAGE.rglob("__init__.py")
                      if p.parent != PACKAGE)
    unnamed = [name for name in modules + packages if f"`{name}`" not in tour]
    assert not unnamed, f"docs/architecture.md does not name: {unnamed}"


def test_site_builds_strict(tmp_path: Path) -> None:
    """A broken link, a missing page, a failing docstring reference or a failing ``--help`` fails the build."""
    site = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=REPO,
                       capture_output=True, text=True, timeout=600, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-6000:]
    cli = (site / "cli" / "index.html").read_text(encoding="utf-8")
    assert "--trainer.max_epochs" in cli and "--ckpt_path" in cli  # fit's and predict's own --help texts
    assert "<!-- CLI-HELP -->" not in cli
    api = (site / "api" / "training" / "index.html").read_text(encoding="utf-8")
    assert "event_contrastive_loss" in api  # rendered from the docstrings


def _hook(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"docs_hook_{name}", DOCS / "hooks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_links_to_repository_files_are_rewritten_for_the_site(caplog) -> None:
    from types import SimpleNamespace

    hook = _hook("repo_files")
    config = {"docs_dir": str(DOCS)}
    page = SimpleNamespace(file=SimpleNamespace(src_uri="results/x.md"))
    md = ("![plot](../../benchmarks/results/demo.json) [in docs](../index.md) [web](https://x.org)\n"
          "```\n[code](../../README.md)\n```\n[gone](../../no/such/file.png#a)\n")
    out = hook.on_page_markdown(md, page, config, files=None)
    assert "![plot](../benchmarks/results/demo.json)" in out  # where the site copies the file
    assert "[in docs](../index.md)" in out and "[code](../../README.md)" in out
    assert "[gone](../../no/such/file.png#a)" in out and "no/such/file.png" in caplog.text  # a warning: --strict fails


def test_api_pages_cover_every_module() -> None:
    hook = _hook("api_pages")
    packages = hook.packages(REPO / "src")
    pages = "\n".join(hook.page(name, mods) for name, mods in packages.items())
    modules = {"eventtransact." + p.relative_to(PACKAGE).with_suffix("").as_posix().replace("/", ".")
               for p in PACKAGE.rglob("*.py")
               if p.name != "__init__.py" and p.parent != PACKAGE}
    rendered = set(re.findall(r"^::: (\S+)$", pages, re.M))
    assert not modules - rendered, sorted(modules - rendered)


def test_sphinx_roles_of_docstrings_shown_as_code() -> None:
    hook = _hook("api_pages")
    html = "a :class:<code>~eventtransact.models.VTN</code> and :func:<code>.errors.run</code>; <code>x</code>"
    assert hook.plain_roles(html) == "a <code>VTN</code> and <code>.errors.run</code>; <code>x</code>"


def test_user_facing_files_do_not_send_readers_to_the_developers_data_folder():
    """Users have the repository only: the README, the docs (results pages included), the package and its configs
    never point at the developers' data folder beside the checkout (tests and benchmarks may read it)."""
    files = [REPO / "README.md", REPO / "mkdocs.yml", *(REPO / "docs").rglob("*.md"),
             *(REPO / "src" / "eventtransact").rglob("*.py"), *(REPO / "src" / "eventtransact" / "configs").rglob("*.yaml")]
    hits = [f"{f.relative_to(REPO)}:{i}" for f in files for i, line in enumerate(f.read_text().splitlines(), 1)
            if "../shared" in line]
    assert not hits, hits
