"""The registry of page kinds: every kind of participant page by name (oTree's page classes).

The flow, the web forms, the templates' choice, the progress rules and the bots read a kind here;
adding a kind is one `PageKind` in a family module (app.study.pages), or `register` from outside.
An unknown name is refused with the list of the known ones (dm_control's registry shape).
"""

from __future__ import annotations

from app.study.kinds import PageKind
from app.study.pages import endings, entry, intro, step

PAGE_KINDS: dict[str, PageKind] = {
    kind.name: kind for family in (entry, intro, step, endings) for kind in family.KINDS}


def kind_of(name: str) -> PageKind:
    """The page kind called `name`; an unknown name raises KeyError listing the known ones."""
    try:
        return PAGE_KINDS[name]
    except KeyError:
        raise KeyError(f"unknown page kind {name!r}; known: {sorted(PAGE_KINDS)}") from None


def register(kind: PageKind) -> PageKind:
    """Add `kind` to the registry (a plugin's or a test's page); a taken name is refused."""
    if kind.name in PAGE_KINDS:
        raise ValueError(f"page kind {kind.name!r} is registered already")
    PAGE_KINDS[kind.name] = kind
    return kind

