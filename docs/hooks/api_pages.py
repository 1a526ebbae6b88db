"""MkDocs hook: the API reference, one page per subpackage (``api/<name>.md``), each rendering the package's
docstring and then every module in it through mkdocstrings (``::: eventtransact.<package>.<module>``).

The pages are made at build time from the package's folders, so a new module is documented without a
page to edit; what a module says is its docstrings'.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File, Files

#: a Sphinx role of a docstring as rendered (``:class:`~a.b.C``` -> ``:class:<code>~a.b.C</code>``)
ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj):<code>(~?)([^<]+)</code>")

#: subpackage -> page name (``api/<name>.md``); a package not listed gets its dotted name
PAGES = {"events.io": "io"}
#: the modules of a page in the order a reader meets them, lowest layer first; the rest follow by name
ORDER = {
    "events": ["types", "binning", "filters", "describe", "simulate", "video"],
    "events.io": ["reading", "registry", "common"],
    "data": ["clips", "augment", "transforms", "dataset", "splits", "cache", "base"],
    "models": ["vtn", "temporal", "heads", "encoders", "baselines"],
    "training": ["module", "losses", "schedules", "callbacks"],
    "deploy": ["inference", "predictions", "export", "numpy_input"],
    "streaming": ["types", "checks", "recognizer", "sources", "backends"],
    "commands": ["errors", "checks", "config"],
}


def packages(src: Path) -> dict[str, list[str]]:
    """{"events.io": ["reading", ...], ...}: every subpackage of eventtransact and its modules."""
    root = src / "eventtransact"
    out = {}
    for init in sorted(root.rglob("__init__.py")):
        folder = init.parent
        if folder == root:
            continue
        name = folder.relative_to(root).as_posix().replace("/", ".")
        mods = sorted(p.stem for p in folder.glob("*.py") if p.name != "__init__.py")
        first = [m for m in ORDER.get(name, []) if m in mods]
        out[name] = first + [m for m in mods if m not in first]
    return out


def page(package: str, modules: list[str]) -> str:
    lines = [f"# `eventtransact.{package}`", "",
             f"::: eventtransact.{package}", "    options:", "      show_root_heading: false", "      members: false", ""]
    for mod in modules:
        lines += [f"::: eventtransact.{package}.{mod}", ""]
    return "\n".join(lines)


def plain_roles(html: str) -> str:
    """The docstrings' Sphinx roles shown as code: ``~a.b.C`` as ``C``, any other target as written."""
    return ROLE.sub(lambda m: f"<code>{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}</code>", html)


def on_page_content(html: str, page, config, files) -> str:
    return plain_roles(html) if page.file.src_uri.startswith("api/") else html


def on_files(files: Files, config) -> Files:
    src = Path(config["docs_dir"]).resolve().parent / "src"
    for package, modules in packages(src).items():
        uri = f"api/{PAGES.get(package, package)}.md"
        if files.get_file_from_path(uri) is None:
            files.append(File.generated(config, uri, content=page(package, modules)))
    return files
