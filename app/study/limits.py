"""Limits on what participants and the study link may send, checked before anything is stored.

Issue 20 found 500s on participant input: a 400-digit integer in a number field (it overflowed
the float conversion), a lone surrogate ``\\ud800`` in text (neither database can encode it) and
NUL in text or the start label (PostgreSQL text cannot hold it). Each is now a 422 naming the
field. Recruitment ids: a study recruited through Prolific (a ``[prolific]`` section) expects
Prolific's ids, 24 hexadecimal characters (``[prolific] id_pattern`` relaxes it for another
panel); other studies accept 1-64 letters, digits, ``_ - .`` (never CR/LF, spaces or HTML).
"""

from __future__ import annotations

import math
import re
import tomllib
from typing import Any

from app.study.errors import FlowError
from app.study.validation import RECRUITMENT_KEYS

PROLIFIC_ID = r"^[0-9a-fA-F]{24}$"
GENERIC_ID = r"^[A-Za-z0-9_\-.]{1,64}$"
MAX_INT = 2**53  # exactly representable as a float (and as a JSON number anywhere)
MAX_DEPTH = 8  # nesting of a submitted payload
TOML_MAX_BYTES = 64 * 1024
TOML_MAX_DEPTH = 10


def text_problem(value: str) -> str | None:
    """Why `value` cannot be stored as text (None: it can)."""
    if "\x00" in value:
        return "must not contain NUL characters"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return "must be valid Unicode (no unpaired surrogates)"
    return None


def check_text(name: str, value: str | None) -> None:
    """FlowError 422 naming `name` when its text cannot be stored."""
    problem = None if value is None else text_problem(value)
    if problem:
        raise FlowError(422, f"{name}: {problem}", {"invalid": [name]},
                        say="Some of the text you entered contains characters that cannot be "
                            "stored; please retype it.")


def check_payload(value: Any, name: str = "payload", depth: int = 0) -> None:
    """FlowError 422 naming the first field of a submission that no database can store."""
    if depth > MAX_DEPTH:
        raise FlowError(422, f"{name}: nested more than {MAX_DEPTH} levels", {"invalid": [name]})
    if isinstance(value, str):
        check_text(name, value)
    elif isinstance(value, bool) or value is None:
        return
    elif isinstance(value, int) and abs(value) > MAX_INT:
        raise FlowError(422, f"{name}: integers must lie within ±2**53", {"invalid": [name]},
                        say="A number you entered is far too large; please check it.")
    elif isinstance(value, float) and not math.isfinite(value):
        raise FlowError(422, f"{name}: numbers must be finite", {"invalid": [name]})
    elif isinstance(value, dict):
        for key, item in value.items():
            check_text(f"{name} key", str(key))
            check_payload(item, f"{name}.{key}" if name != "payload" else str(key), depth + 1)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            check_payload(item, f"{name}[{i}]", depth + 1)


def id_pattern(config: Any) -> str:
    """The pattern recruitment ids of this study must match (see the module docstring)."""
    prolific = getattr(config, "prolific", None)
    if prolific is None:
        return GENERIC_ID
    return getattr(prolific, "id_pattern", None) or PROLIFIC_ID


def recruitment_problem(config: Any, recruitment: dict[str, str]) -> tuple[str, str] | None:
    """(key, why) of the first recruitment id this study does not accept, else None."""
    pattern = re.compile(id_pattern(config))
    for key in RECRUITMENT_KEYS:
        value = recruitment.get(key)
        if value is not None and not pattern.fullmatch(value):
            shape = ("Prolific's 24-character hexadecimal id" if pattern.pattern == PROLIFIC_ID
                     else f"an id matching {pattern.pattern}")
            return key, f"{key} must be {shape}"
    return None


def check_start(config: Any, recruitment: dict[str, str], label: str | None) -> None:
    """FlowError 422 naming the recruitment id or label a start cannot use."""
    found = recruitment_problem(config, recruitment)
    if found:
        raise FlowError(422, found[1], {"invalid": [found[0]]})
    if getattr(config, "require_recruitment", False) and "PROLIFIC_PID" not in recruitment:
        raise FlowError(422, "this study starts only from its recruitment link (PROLIFIC_PID "
                             "missing)", {"missing": ["PROLIFIC_PID"]},
                        say="Please open this study from its recruitment link (for Prolific: "
                            "your Prolific study page).")
    check_text("label", label)


def parse_toml(source: str) -> dict[str, Any]:
    """`source` parsed, bounded in size and nesting (ValueError says which bound)."""
    if len(source.encode("utf-8", "surrogatepass")) > TOML_MAX_BYTES:
        raise ValueError(f"a study file may have at most {TOML_MAX_BYTES // 1024} KiB")
    try:
        data = tomllib.loads(source)
    except RecursionError:
        raise ValueError(f"nested more than {TOML_MAX_DEPTH} levels") from None
    if _depth(data) > TOML_MAX_DEPTH:
        raise ValueError(f"nested more than {TOML_MAX_DEPTH} levels")
    return data


def _depth(value: Any) -> int:
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    return 0
