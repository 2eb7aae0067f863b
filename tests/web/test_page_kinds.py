"""The page kinds' registry is the one place a kind lives: a kind registered from this test renders,
parses its HTML form, submits, and is answered by the bots, with no edit anywhere else."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from sqlalchemy import select, update

from app.bots import Bot
from app.db import models as m
from app.study import registry
from app.study.errors import FlowError
from app.study.forms import survey_form
from app.study.kinds import PageKind
from app.study.pages.entry import survey_bot
from app.study.validation import only_keys
from app.web import forms
from tests.bots import start, submit
from tests.web.htmlform import parse_form

READY = [{"name": "ready", "label": "Ready to go on?", "type": "select", "choices": ["yes", "no"],
          "required": True, "min": None, "max": None}]


def _submit_break(db, sess, cfg, payload):
    only_keys(payload, {"ready"})
    if payload.get("ready") not in ("yes", "no"):
        raise FlowError(422, "ready must be yes or no", {"missing": ["ready"]})
    db.add(m.Event(session_id=sess.id, kind="break", position=sess.position, data=payload))
    sess.page_kind = "demographics"


BREAK = PageKind("break", "survey.html", lambda view: {"fields": READY}, "before",
                 submit=_submit_break, form=survey_form, bot=survey_bot)


@pytest.fixture
def break_kind() -> Iterator[PageKind]:
    """The throwaway kind, registered for one test."""
    registry.register(BREAK)
    yield BREAK
    registry.PAGE_KINDS.pop(BREAK.name)


def put_on(client, token: str, kind: str) -> None:
    """Move the session onto page `kind` (as a family's transition would)."""
    with client.app.state.sessionmaker() as db:
        db.execute(update(m.StudySession).where(m.StudySession.token == token)
                   .values(page_kind=kind))
        db.commit()


def events(client, token: str, kind: str) -> list[dict]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(m.Event.data).join(
            m.StudySession, m.StudySession.id == m.Event.session_id)
            .where(m.StudySession.token == token, m.Event.kind == kind)))


def test_a_registered_kind_renders_and_submits_through_html_and_the_api(app_client, break_kind):
    token, page = start(app_client, "test_a")
    page = submit(app_client, token, page, {"consent": True}).json()
    put_on(app_client, token, "break")

    html = app_client.get(f"/s/{token}")  # the page, from the kind's template and context
    assert html.status_code == 200 and "Ready to go on?" in html.text
    form = parse_form(html.text)
    assert form.hidden() == {"position": str(page["position"]), "kind": "break"}
    refused = app_client.post(form.action, data={**form.hidden(), "ready": "maybe"})
    assert refused.status_code == 422  # the kind's form parser: not a listed answer
    answered = app_client.post(form.action, data={**form.hidden(), "ready": "yes"})
    assert answered.status_code == 200 and 'name="kind" value="demographics"' in answered.text
    assert events(app_client, token, "break") == [{"ready": "yes"}]

    put_on(app_client, token, "break")  # the JSON API and a bot: the kind's own bot answer
    page = app_client.get(f"/api/v1/sessions/{token}").json()
    assert page["kind"] == "break" and page["context"]["progress"]["percent"] == 0
    payload = Bot(np.random.default_rng(0)).answer(page)
    assert payload["ready"] in ("yes", "no")
    after = submit(app_client, token, page, payload)
    assert after.status_code == 200 and after.json()["kind"] == "demographics"
    assert len(events(app_client, token, "break")) == 2


def test_the_registry_refuses_a_taken_name_and_names_the_known_kinds(break_kind):
    assert "break" in forms.KINDS  # the web forms read the registry, no list of their own
    with pytest.raises(ValueError, match="registered already"):
        registry.register(BREAK)
    with pytest.raises(KeyError, match="known: .*'consent'"):
        registry.kind_of("nope")
