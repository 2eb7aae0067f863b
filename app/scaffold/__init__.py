"""`implied new-domain`: an installable domain package that passes check-domain as generated.

The templates are the worked example (examples/toolbox_domain) with its names as tokens:
``__NAME__`` (domain id), ``__PACKAGE__`` (import name), ``__DIST__`` (distribution name),
``__CLASS__`` (rules class) and ``__OUT__`` (the package directory).
"""

from __future__ import annotations

import keyword
import re
from pathlib import Path

__all__ = ["new_domain"]

TEMPLATES = Path(__file__).with_name("templates")
NAME = re.compile(r"[a-z][a-z0-9_]{1,30}")


def _check(name: str) -> None:
    if not NAME.fullmatch(name) or keyword.iskeyword(name):
        raise ValueError(f"domain name {name!r}: 2-31 lower-case letters, digits and _, "
                         "starting with a letter (it is the id studies name)")


def new_domain(name: str, out: Path) -> list[Path]:
    """Write the package for domain `name` into `out` (must not exist or be empty)."""
    _check(name)
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out} exists and is not empty; choose a new directory")
    package = f"implied_{name}"
    dist = "implied-" + name.replace("_", "-")
    tokens = {"__NAME__": name, "__PACKAGE__": package, "__DIST__": dist,
              "__CLASS__": "".join(p.capitalize() for p in name.split("_")) + "Domain",
              "__OUT__": str(out)}
    written = []
    for template in sorted(TEMPLATES.rglob("*.tmpl")):
        rel = template.relative_to(TEMPLATES).with_suffix("")  # drop .tmpl
        parts = [package if p == "package" else p for p in rel.parts]
        target = out.joinpath(*parts)
        if target.name == "study.toml":
            target = target.with_name(f"{name}.toml")
        text = template.read_text(encoding="utf-8")
        for token, value in tokens.items():
            text = text.replace(token, value)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        written.append(target)
    return written
