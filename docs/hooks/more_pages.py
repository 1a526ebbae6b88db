"""MkDocs hook: a page of ``docs/`` that ``mkdocs.yml``'s nav does not list still appears in the navigation,
under "More" at its end, so a page added to the folder is never reachable only by its links."""

from __future__ import annotations

from mkdocs.structure.nav import Navigation, Section
from mkdocs.structure.pages import Page


def on_nav(nav: Navigation, config, files) -> Navigation:
    listed = set(id(p) for p in nav.pages)
    extra = sorted((f.page for f in files.documentation_pages()
                    if isinstance(f.page, Page) and id(f.page) not in listed), key=lambda p: p.file.src_uri)
    if not extra:
        return nav
    section = Section("More", list(extra))
    for page in extra:
        page.parent = section
    nav.items.append(section)
    ordered = [*nav.pages, *extra]
    for before, page, after in zip([None, *ordered[:-1]], ordered, [*ordered[1:], None], strict=True):
        page.previous_page, page.next_page = before, after
    nav.pages[:] = ordered
    return nav
