"""The entry pages: consent (or declining it) and the demographics survey."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

from app.db.models import Consent, Demographic
from app.study import completion
from app.study.errors import FlowError
from app.study.forms import parse_consent, survey_form
from app.study.kinds import PageKind
from app.study.sessions import View
from app.study.transitions import assign
from app.study.validation import answers, only_keys


def fields(specs: list) -> list[dict[str, Any]]:
    """A survey's field specs as the plain dicts its template and the bots read."""
    return [s.model_dump() for s in specs]


def survey_bot(bot: Any, ctx: dict[str, Any]) -> dict[str, Any]:
    """A bot's answer to every field of a survey page."""
    return {f["name"]: bot.field(f) for f in ctx["fields"]}


def _consent_context(view: View) -> dict[str, Any]:
    return {"consent_text": view.cfg.consent_text, "consent_version": view.cfg.consent_version,
            "can_decline": completion.can_screen_out(view.cfg)}


def _consent_form(fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    return parse_consent(fields)


def _submit_consent(db, sess, cfg, payload):
    only_keys(payload, {"consent"})
    if payload.get("consent") is False and completion.can_screen_out(cfg):
        completion.screen_out(db, sess, cfg)  # declined: the screen-out code, nothing else
        return None
    if payload.get("consent") is not True:
        raise FlowError(422, "consent is required to take part", {"missing": ["consent"]},
                        say="To take part, please tick the box to say that you agree.")
    db.add(Consent(session_id=sess.id, version=cfg.consent_version))
    sess.page_kind = "demographics"
    return functools.partial(assign, db, sess, cfg, sess.position)  # apply runs it last


def _submit_demographics(db, sess, cfg, payload):
    given = answers(cfg.demographics, payload)
    db.add_all(Demographic(session_id=sess.id, field=k, value=v) for k, v in given.items())
    sess.page_kind = "instructions"


CONSENT = PageKind(
    "consent", "consent.html", _consent_context, "before", submit=_submit_consent,
    form=_consent_form, bot=lambda bot, ctx: {"consent": True}, assigned=False)
DEMOGRAPHICS = PageKind(
    "demographics", "demographics.html", lambda view: {"fields": fields(view.cfg.demographics)},
    "before", submit=_submit_demographics, form=survey_form, bot=survey_bot)

KINDS = (CONSENT, DEMOGRAPHICS)
