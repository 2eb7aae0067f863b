"""A study file's mistake as one sentence a person reads: file, line, key, and a "did you mean".

pydantic's ValidationError and tomllib's TOMLDecodeError say what is wrong in their own terms
(a location tuple, "Extra inputs are not permitted"); a lab editing a TOML file wants the line
and the key (issue 21). The line is found by reading the text the way TOML is written: a key
``name =`` after the ``[table]`` or the n-th ``[[array]]`` header its location names.
"""

from __future__ import annotations

import difflib
import re
import tomllib
import typing
from typing import Any

from pydantic import BaseModel, ValidationError


class StudyFileError(ValueError):
    """A study file that cannot be read or validated, explained in one message."""


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside an annotation (``list[TaskSpec]``, ``LearningSpec | None``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def _model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model that holds the last key of `loc` (list indices skipped)."""
    model: type[BaseModel] | None = root
    for part in loc[:-1]:
        if isinstance(part, int) or model is None:
            continue
        field = model.model_fields.get(part)
        model = _model_of(field.annotation) if field is not None else None
    return model


def _key(loc: tuple) -> str:
    """``tasks[1].episodes`` for ("tasks", 1, "episodes")."""
    out = ""
    for part in loc:
        out += f"[{part + 1}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def line_of(text: str, loc: tuple) -> int | None:
    """The 1-based line of `loc`'s key in TOML `text` (None when it is not written there)."""
    lines = text.splitlines()
    header = re.compile(r"^\s*\[")
    start, end, path, names = 0, len(lines), list(loc), []
    while len(path) > 1:
        names.append(str(path.pop(0)))
        index = path.pop(0) if path and isinstance(path[0], int) else 0
        dotted = r"\s*\.\s*".join(re.escape(n) for n in names)
        pattern = re.compile(rf"^\s*\[\[?\s*{dotted}\s*\]\]?\s*(#.*)?$")
        hits = [i for i in range(start, len(lines)) if pattern.match(lines[i])]
        if len(hits) <= index:
            return None
        start = hits[index] + 1
        end = next((i for i in range(start, len(lines)) if header.match(lines[i])), len(lines))
    if not path:
        return start or None  # the table's own header line
    key = re.compile(rf"^\s*{re.escape(str(path[0]))}\s*=")
    if start == 0:  # top-level keys come before the first table
        end = next((i for i, line in enumerate(lines) if header.match(line)), len(lines))
    return next((i + 1 for i in range(start, end) if key.match(lines[i])), None)


def _problem(error: dict[str, Any], root: type[BaseModel]) -> tuple[tuple, str]:
    """(location, what is wrong) of one pydantic error, in a study file's words."""
    loc, kind = tuple(error["loc"]), error["type"]
    key = str(loc[-1]) if loc else ""
    if kind == "extra_forbidden":
        model = _model_at(root, loc)
        allowed = sorted(model.model_fields) if model else []
        guess = difflib.get_close_matches(key, allowed, n=1)
        hint = f"did you mean {guess[0]!r}?" if guess else f"allowed: {', '.join(allowed)}"
        return loc, f"{key!r} is not a setting here; {hint}"
    if kind == "missing":
        return loc, f"{key!r} is required but missing"
    message = error["msg"].removeprefix("Value error, ")
    given = error.get("input")
    shown = "" if isinstance(given, dict | list) or given is None else f" (got {given!r})"
    return loc, message + shown


def explain(error: ValidationError | ValueError, text: str, origin: str,
            root: type[BaseModel]) -> StudyFileError:
    """One StudyFileError for a pydantic or TOML error of study file `origin`."""
    if isinstance(error, tomllib.TOMLDecodeError):
        return StudyFileError(f"{origin}: not valid TOML: {error}")
    if not isinstance(error, ValidationError):
        return StudyFileError(f"{origin}: {error}")
    errors = error.errors(include_url=False)
    # a misspelt key is reported as unknown, and the key it meant as missing: say the first
    errors.sort(key=lambda e: e["type"] != "extra_forbidden")
    problems = [_problem(e, root) for e in errors]
    meant = {(p[0][:-1], p[1].split("'")[-2]) for p in problems if "did you mean" in p[1]}
    problems = [p for p in problems
                if not (p[1].endswith("is required but missing") and
                        (p[0][:-1], str(p[0][-1])) in meant)]
    loc, what = problems[0]
    line = line_of(text, loc) if loc else None
    where = f"{origin}, line {line}" if line else origin
    key = f", key {_key(loc)}" if loc else ""
    more = ""
    if len(problems) > 1:
        rest = "; ".join(f"{_key(p[0]) or 'study'}: {p[1]}" for p in problems[1:3])
        more = f" (also {rest}" + (f" and {len(problems) - 3} more)" if len(problems) > 3
                                   else ")")
    return StudyFileError(f"{where}{key}: {what}{more}")


__all__ = ["StudyFileError", "explain", "line_of"]
