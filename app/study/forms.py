"""HTML form fields -> the payloads of the page kinds (server contract), so pages and API agree.

The parsers turn the browser's encoding (radio names, checkbox values, strings for numbers) into
the payload the JSON API would send; each page kind (app.study.pages) names the parser of its form.
They raise `ValueError` (a plain sentence a participant can read) only for what the payload cannot
express or what no page of ours sends: a label other than accept/reject, text in a number field.
Whether the answers are complete and allowed (unknown action keys, missing labels, missing
required fields) is the submission's decision.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any

LABEL_PREFIXES = {"robot_label:": "robot_labels", "human_label:": "human_labels"}
LABEL_VALUES = {"accept": True, "reject": False}
FEEDBACK_NONE = {"", "none"}  # the "no feedback this time" choice of Study B
CONSENT_YES = {"yes", "on", "true", "1"}

LABEL_LISTS = (("robot_label", "robot_labels", "robot_unchosen"),
               ("human_label", "human_labels", "human_unchosen"))
_INTEGER = re.compile(r"[+-]?[0-9]{1,15}")


class IncompleteForm(ValueError):
    """Answers a page requires are missing; `missing` holds their form names."""

    def __init__(self, message: str, missing: list[str]) -> None:
        super().__init__(message)
        self.missing = missing


def no_fields(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    """A page with only a Continue button (a notice) sends an empty payload."""
    return {}


def survey_form(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    """A survey page's answers, typed per the field specs of its context."""
    return parse_survey(fields, context.get("fields", []))


def parse_consent(fields: Mapping[str, str]) -> dict:
    """`{"consent": true}` once the box is ticked; `false` from the "I do not agree" button."""
    if fields.get("decline", "").strip().lower() in CONSENT_YES:
        return {"consent": False}
    if fields.get("consent", "").strip().lower() not in CONSENT_YES:
        raise ValueError("To take part, please tick the box to say that you agree.")
    return {"consent": True}


def parse_survey(fields: Mapping[str, str], specs: Iterable[Mapping[str, Any]]) -> dict:
    """Answers by field name, typed per the field spec; blank answers are left out."""
    answers: dict[str, Any] = {}
    for spec in specs:
        name = spec["name"]
        raw = fields.get(name, "").strip()
        if raw:
            answers[name] = _typed_answer(spec, raw)
    return answers


def _typed_answer(spec: Mapping[str, Any], raw: str) -> Any:
    """A select answer as the choice it names, a number as int/float, text as stripped text."""
    label = spec.get("label") or spec["name"]
    if spec.get("type") == "number":
        return _number(raw, label)
    if spec.get("type") == "select":
        for choice in spec.get("choices") or []:
            if raw == str(choice):
                return choice
        raise ValueError(f"{label}: please pick one of the listed answers.")
    return raw


def _number(raw: str, label: str) -> int | float:
    """`raw` as an int when it is one, else a finite float."""
    if _INTEGER.fullmatch(raw):
        return int(raw)
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{label}: please enter a number.") from None
    if not math.isfinite(value):
        raise ValueError(f"{label}: please enter a number.")
    return value


def parse_feedback(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    """Explicit feedback, every unchosen-action label sent, and the optional client time."""
    raw = fields.get("feedback", "").strip()
    if raw in FEEDBACK_NONE:
        if not context.get("feedback_optional", False):
            raise ValueError("Please say whether the robot's action was acceptable.")
        feedback = None
    elif raw in LABEL_VALUES:
        feedback = raw
    else:
        raise ValueError("Feedback must be accept or reject.")
    payload: dict[str, Any] = {"feedback": feedback, "robot_labels": {}, "human_labels": {}}
    for name, value in fields.items():
        for prefix, target in LABEL_PREFIXES.items():
            if name.startswith(prefix):
                label = _label(value)
                if label is not None:
                    payload[target][name[len(prefix) :]] = label
    payload = with_client_time(payload, fields)
    missing = missing_labels(payload, context)
    if missing:
        raise IncompleteForm("Please answer every question about the other actions.", missing)
    return payload


def missing_labels(payload: Mapping[str, Any], context: Mapping[str, Any]) -> list[str]:
    """Form names of the unchosen actions still unlabelled, when the page asks for all of them.

    The flow refuses such a step too, but one agent at a time; checking here lets the page list
    every missing answer at once.
    """
    if not context.get("label_unchosen", False):
        return []
    return [
        f"{prefix}:{act['key']}"
        for prefix, target, listed in LABEL_LISTS
        for act in context.get(listed, [])
        if act["key"] not in payload[target]
    ]


def _label(value: str) -> bool | None:
    """accept -> True, reject -> False, blank -> not answered."""
    value = value.strip()
    if not value:
        return None
    if value not in LABEL_VALUES:
        raise ValueError("Each label must be accept or reject.")
    return LABEL_VALUES[value]


def with_client_time(payload: dict, fields: Mapping[str, str]) -> dict:
    """`payload` plus the browser's decision time, when study.js stamped one."""
    client_time = fields.get("client_time", "").strip()
    if client_time:
        payload["client_time"] = _iso_time(client_time)
    return payload


def _iso_time(value: str) -> str:
    """`value` unchanged once it parses as an ISO 8601 time."""
    try:
        datetime.fromisoformat(value)
    except ValueError:
        raise ValueError("The browser sent an unreadable time; please reload the page.") from None
    return value


def required_choice(fields: Mapping[str, str], name: str, message: str) -> str:
    """The chosen radio value of `name`, which must be there."""
    value = fields.get(name, "").strip()
    if not value:
        raise ValueError(message)
    return value
