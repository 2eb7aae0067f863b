"""Validation of what participants and recruiters send: ids, answers, fields, browser times.

Every refusal is a FlowError 422 that says what was wrong and what is allowed, with a plain
sentence (`say`) for the participant's page.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import numpy as np

from app.study.config import FieldSpec
from app.study.errors import FlowError

RECRUITMENT_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
MAX_TEXT = 2000


def check_recruitment(recruitment: dict[str, str], label: str | None) -> None:
    """FlowError 422 unless the recruitment ids and label have the accepted keys and sizes."""
    if not isinstance(recruitment, dict):
        raise FlowError(422, "recruitment ids must be an object")
    unknown = sorted(set(recruitment) - set(RECRUITMENT_KEYS))
    if unknown:
        raise FlowError(422, f"unknown recruitment ids {unknown}; allowed: {RECRUITMENT_KEYS}",
                        {"unknown": unknown})
    for key, value in recruitment.items():
        if not isinstance(value, str) or not 0 < len(value) <= 200:
            raise FlowError(422, f"{key} must be a text of 1-200 characters")
    if label is not None and (not isinstance(label, str) or len(label) > 200):
        raise FlowError(422, "label must be a text of at most 200 characters")


def only_keys(payload: dict, allowed: set[str]) -> None:
    """FlowError 422 naming the payload's fields that this page does not take."""
    unknown = sorted(str(k) for k in set(payload) - allowed)
    if unknown:
        raise FlowError(422, f"unknown fields {unknown}; allowed: {sorted(allowed)}",
                        {"unknown": unknown})


def answers(specs: list[FieldSpec], payload: dict) -> dict[str, str]:
    """Validated survey answers as text; FlowError 422 lists missing and unknown fields."""
    by_name = {s.name: s for s in specs}
    only_keys(payload, set(by_name))
    missing = [s.name for s in specs if s.required and payload.get(s.name) in (None, "")]
    if missing:
        raise FlowError(422, f"please answer: {', '.join(missing)}", {"missing": missing},
                        say="Please answer every question that is not marked optional.")
    given = {}
    for name, value in payload.items():
        if value in (None, ""):
            continue
        given[name] = _answer(by_name[name], value)
    return given


def _answer(spec: FieldSpec, value: Any) -> str:
    if spec.type == "select":
        if str(value) not in spec.choices:
            raise FlowError(422, f"{spec.name}: {value!r} is not one of {spec.choices}",
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please pick one of the listed answers.")
        return str(value)
    if spec.type == "number":
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise FlowError(422, f"{spec.name}: a number is required",
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please enter a number.") from None
        if isinstance(value, bool) or not np.isfinite(number) or \
                (spec.min is not None and number < spec.min) or \
                (spec.max is not None and number > spec.max):
            raise FlowError(422, f"{spec.name}: must be between {spec.min} and {spec.max}",
                            {"invalid": [spec.name]},
                            say=f"{spec.label}: please enter a number from {spec.min:g} to "
                                f"{spec.max:g}." if spec.min is not None and spec.max is not None
                            else f"{spec.label}: this number is outside the allowed range.")
        return f"{number:g}"
    if not isinstance(value, str) or len(value) > MAX_TEXT:
        raise FlowError(422, f"{spec.name}: text of at most {MAX_TEXT} characters",
                        {"invalid": [spec.name]},
                        say=f"{spec.label}: please write at most {MAX_TEXT} characters.")
    return value


def client_time(payload: dict) -> str | None:
    """The browser's ISO 8601 time of the decision, when sent (FlowError 422 if unreadable)."""
    value = payload.get("client_time")
    if value is None:
        return None
    try:
        datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    except ValueError:
        raise FlowError(422, "client_time must be an ISO 8601 time",
                        say="The page sent an unreadable time; please reload the page.") from None
    return str(value)[:64]
