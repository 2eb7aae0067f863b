"""Read the participant form out of a page the way a browser would (no JavaScript), for tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from html.parser import HTMLParser

import numpy as np


@dataclass
class Control:
    """One form control: an input, a select (with its option values) or a textarea."""

    tag: str
    type: str
    name: str
    value: str
    required: bool
    checked: bool
    attrs: dict[str, str | None]
    options: list[str] = field(default_factory=list)


@dataclass
class Form:
    """The first form of a page: where it posts and its controls in document order."""

    action: str = ""
    method: str = ""
    controls: list[Control] = field(default_factory=list)

    def names(self) -> set[str]:
        """Every control name."""
        return {c.name for c in self.controls if c.name}

    def hidden(self) -> dict[str, str]:
        """Hidden inputs by name."""
        return {c.name: c.value for c in self.controls if c.type == "hidden"}

    def radio_values(self, name: str) -> list[str]:
        """The values offered by radio group `name`."""
        return [c.value for c in self.controls if c.type == "radio" and c.name == name]

    def radio_groups(self) -> dict[str, list[str]]:
        """Every radio group and its values."""
        groups: dict[str, list[str]] = {}
        for c in self.controls:
            if c.type == "radio":
                groups.setdefault(c.name, []).append(c.value)
        return groups

    def defaults(self) -> dict[str, str]:
        """What the browser would send untouched: hidden, text values, checked boxes and radios."""
        sent: dict[str, str] = {}
        for c in self.controls:
            if c.type in ("radio", "checkbox"):
                if c.checked:
                    sent[c.name] = c.value
            elif c.tag == "select":
                sent[c.name] = c.value or (c.options[0] if c.options else "")
            elif c.type != "submit" and c.name:
                sent[c.name] = c.value
        return sent

    def fill(self, rng: np.random.Generator) -> dict[str, str]:
        """A complete answer: a random choice in every radio group and select, every box ticked."""
        sent = self.defaults()
        for name, values in self.radio_groups().items():
            sent[name] = values[int(rng.integers(len(values)))]
        for c in self.controls:
            if c.type == "checkbox":
                sent[c.name] = c.value
            elif c.tag == "select":
                real = [o for o in c.options if o]
                sent[c.name] = real[int(rng.integers(len(real)))]
            elif c.type == "number":
                sent[c.name] = str(int(float(c.attrs.get("min") or 18)) + 7)
            elif c.tag == "textarea" or c.type == "text":
                sent[c.name] = sent.get(c.name) or "fine"
        return sent


class _FormParser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.forms: list[Form] = []
        self._in_form = False
        self._select: Control | None = None
        self._textarea: Control | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "form":
            self.forms.append(Form(a.get("action") or "", (a.get("method") or "get").lower()))
            self._in_form = True
        elif not self._in_form:
            return
        elif tag in ("input", "select", "textarea"):
            control = Control(
                tag=tag, type=(a.get("type") or tag).lower(), name=a.get("name") or "",
                value=a.get("value") or "", required="required" in a, checked="checked" in a,
                attrs=a,
            )
            self.forms[-1].controls.append(control)
            self._select = control if tag == "select" else self._select
            self._textarea = control if tag == "textarea" else None
        elif tag == "option" and self._select is not None:
            self._select.options.append(a.get("value") or "")
            if "selected" in a:
                self._select.value = a.get("value") or ""

    def handle_endtag(self, tag: str) -> None:
        if tag == "form":
            self._in_form = False
        elif tag == "select":
            self._select = None
        elif tag == "textarea":
            self._textarea = None

    def handle_data(self, data: str) -> None:
        if self._textarea is not None:
            self._textarea.value += data


def parse_form(html: str) -> Form:
    """The first form in `html` (AssertionError when there is none)."""
    parser = _FormParser()
    parser.feed(html)
    assert parser.forms, "the page has no form"
    return parser.forms[0]
