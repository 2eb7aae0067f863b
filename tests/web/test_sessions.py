"""Whole sessions through the HTML forms only (no JSON API, no JavaScript) on the real flow."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from urllib.parse import urlencode

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import models as m
from tests.web.htmlform import Form, parse_form

FORM = {"content-type": "application/x-www-form-urlencoded"}
PROLIFIC = {"PROLIFIC_PID": "5f1a2b3c4d5e6f7a8b9c0d1e", "STUDY_ID": "s1", "SESSION_ID": "x1"}


@dataclass
class Walk:
    """What an HTML bot sent, page by page, and where it ended."""

    url: str = ""
    sent: list[dict[str, str]] = field(default_factory=list)
    final_html: str = ""
    pages: list[tuple[str, str]] = field(default_factory=list)  # (kind, HTML) as answered

    def of_kind(self, *kinds: str) -> list[dict[str, str]]:
        return [s for s in self.sent if s["kind"] in kinds]


def start(client, study_id: str) -> tuple[str, str]:
    """Open the start page with Prolific ids, press Begin; (session URL, first page HTML)."""
    page = client.get(f"/start/{study_id}", params=PROLIFIC)
    assert page.status_code == 200
    form = parse_form(page.text)
    response = client.post(form.action, data=form.defaults())
    assert response.status_code == 200 and "/s/" in str(response.url)
    return response.url.path, response.text


def submit(client, form: Form, data: dict[str, str]):
    """Post `data` as the browser would, following the 303 to the next page."""
    return client.post(form.action, data=data)


def walk(client, study_id: str, seed: int = 0, max_pages: int = 500) -> Walk:
    """Answer every page with a complete random answer until the completion page."""
    rng = np.random.default_rng(seed)
    url, html = start(client, study_id)
    record = Walk(url=url)
    for _ in range(max_pages):
        if 'id="completion-code"' in html:
            record.final_html = html
            return record
        form = parse_form(html)
        data = form.fill(rng)
        response = submit(client, form, data)
        assert response.status_code == 200, (data["kind"], response.text[:2000])
        assert 'role="alert"' not in response.text, (data["kind"], response.text[:2000])
        record.sent.append(data)
        record.pages.append((data["kind"], html))
        html = response.text
    raise AssertionError("no completion page")


def count(client, model, token: str) -> int:
    """Rows of `model` of the session with `token`."""
    with client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()
        return db.scalar(select(func.count()).select_from(model)
                         .where(model.session_id == sess.id))


def session_row(client, token: str) -> m.StudySession:
    with client.app.state.sessionmaker() as db:
        return db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()


def labels_stored(client, token: str) -> list[tuple[str, str, bool]]:
    with client.app.state.sessionmaker() as db:
        rows = db.execute(
            select(m.UnchosenLabel.agent, m.UnchosenLabel.action_key, m.UnchosenLabel.accepted)
            .join(m.Step, m.Step.id == m.UnchosenLabel.step_id)
            .join(m.StudySession, m.StudySession.id == m.Step.session_id)
            .where(m.StudySession.token == token)
            .order_by(m.Step.id, m.UnchosenLabel.agent, m.UnchosenLabel.action_key)
        ).all()
    return [tuple(r) for r in rows]


def labels_sent(walk_: Walk) -> list[tuple[str, str, bool]]:
    sent = []
    for data in walk_.of_kind("feedback"):
        pairs = [(name.split("_label:", 1)[0], name.split(":", 1)[1], value == "accept")
                 for name, value in data.items() if "_label:" in name]
        sent.extend(sorted(pairs))
    return sent


def test_study_a_session_through_html_forms(app_client):
    record = walk(app_client, "test_a", seed=1)
    token = record.url.rsplit("/", 1)[1]
    sess = session_row(app_client, token)
    assert sess.status == "completed" and sess.completion_code in record.final_html
    assert len(record.of_kind("consent", "demographics", "instructions")) == 3
    assert len(record.of_kind("preference")) == 2  # one per task, kept for its episodes
    feedback = record.of_kind("feedback")
    assert len(feedback) == len(record.of_kind("action")) == count(app_client, m.Step, token) > 0
    assert labels_stored(app_client, token) == labels_sent(record)
    assert any("_label:" in name for data in feedback for name in data)
    assert count(app_client, m.Consent, token) == 1
    assert count(app_client, m.Demographic, token) == 4


def test_study_b_session_through_html_forms(app_client):
    record = walk(app_client, "test_b", seed=2)
    token = record.url.rsplit("/", 1)[1]
    assert session_row(app_client, token).status == "completed"
    kinds = [s["kind"] for s in record.sent]
    assert "practice_intro" in kinds and kinds.count("condition_intro") == 2
    assert "comparison" in kinds
    feedback = record.of_kind("feedback")
    assert count(app_client, m.Step, token) == len(feedback) > 0
    assert labels_stored(app_client, token) == []
    assert not any("_label:" in name for data in feedback for name in data)
    explicit = sum(1 for data in feedback if data["feedback"] in ("accept", "reject"))
    with app_client.app.state.sessionmaker() as db:
        stored = db.scalar(select(func.count()).select_from(m.ExplicitFeedback)
                           .join(m.Step, m.Step.id == m.ExplicitFeedback.step_id)
                           .join(m.StudySession, m.StudySession.id == m.Step.session_id)
                           .where(m.StudySession.token == token))
    assert stored == explicit
    # issue 23: every step page of a part names its method; the comparison says what each was
    part, seen = 0, {0: set(), 1: set(), 2: set()}
    for kind, html in record.pages:
        part += kind == "condition_intro"
        if kind in ("action", "feedback"):
            progress = html.split('<p class="progress-text">', 1)[1].split("</p>", 1)[0]
            seen[part].add(re.search(r"Method \d|$", progress).group())
    assert seen == {0: {""}, 1: {"Method 1"}, 2: {"Method 2"}}
    comparison = dict(record.pages)["comparison"]
    said = " ".join(re.sub(r"<[^>]+>", "", comparison.split("data-methods", 1)[1]).split())
    assert said.startswith("> Method 1 is how the robot learned in part 1: round 1 after the "
                           "practice. Method 2 is how the robot learned in part 2: round 2 after")
    waits = [h for k, h in record.pages if k == "action" and 'id="forced-wait"' in h]
    assert all("You can still tell the robot" in h for h in waits)


def advance_to(client, html: str, kind: str, rng: np.random.Generator) -> tuple[str, Form]:
    """Fill pages until the page of `kind`; (its HTML, its form)."""
    for _ in range(50):
        form = parse_form(html)
        if form.hidden()["kind"] == kind:
            return html, form
        html = submit(client, form, form.fill(rng)).text
    raise AssertionError(f"never reached {kind}")


def test_refresh_back_and_double_submit_store_one_answer(app_client):
    rng = np.random.default_rng(3)
    url, html = start(app_client, "test_a")
    token = url.rsplit("/", 1)[1]
    html, preference = advance_to(app_client, html, "preference", rng)
    chosen = preference.fill(rng)
    action_page = submit(app_client, preference, chosen).text
    assert parse_form(action_page).hidden()["kind"] == "action"
    # back button + resubmit of the old preference form: nothing changes, current page shown
    again = submit(app_client, preference, {**chosen, "option": "F"})
    assert again.status_code == 200 and parse_form(again.text).hidden() == parse_form(
        action_page).hidden()
    assert count(app_client, m.Episode, token) == 1
    # refresh shows the same page at the same position
    assert parse_form(app_client.get(url).text).hidden() == parse_form(action_page).hidden()
    # act, then double-click the feedback form: one step stored
    action = parse_form(action_page)
    feedback_page = submit(app_client, action, action.fill(rng)).text
    feedback = parse_form(feedback_page)
    answer = feedback.fill(rng)
    first = submit(app_client, feedback, answer)
    second = submit(app_client, feedback, answer)
    assert first.status_code == second.status_code == 200
    assert parse_form(second.text).hidden() == parse_form(first.text).hidden()
    assert count(app_client, m.Step, token) == 1
    # a stale action post from the previous step is ignored too
    stale = submit(app_client, action, action.fill(rng))
    assert parse_form(stale.text).hidden() == parse_form(first.text).hidden()
    assert count(app_client, m.Step, token) == 1


def test_missing_and_unknown_labels_are_refused_and_listed(app_client):
    rng = np.random.default_rng(4)
    url, html = start(app_client, "test_a")
    token = url.rsplit("/", 1)[1]
    for _ in range(10):  # find a step where the robot has unchosen actions to label
        html, form = advance_to(app_client, html, "feedback", rng)
        if any(n.startswith("robot_label:") for n in form.names()):
            break
        html = submit(app_client, form, form.fill(rng)).text
    steps_before = count(app_client, m.Step, token)
    answer = form.fill(rng)
    unlabelled = {k: v for k, v in answer.items() if "_label:" not in k}
    refused = submit(app_client, form, unlabelled)
    assert refused.status_code == 422
    alert = refused.text.split('role="alert"', 1)[1].split("</div>", 1)[0]
    robot_names = [n for n in form.names() if n.startswith("robot_label:")]
    assert alert.count("<li>") == sum(1 for n in form.names() if "_label:" in n)
    assert "Robot: " in alert and len(robot_names) <= alert.count("Robot: ")
    refused = submit(app_client, form, {**answer, "robot_label:PICK moon storage": "accept"})
    assert refused.status_code == 422 and "this page did not offer" in refused.text
    assert "moon" not in refused.text  # the key stays in the JSON API and the log
    assert count(app_client, m.Step, token) == steps_before
    assert submit(app_client, form, answer).status_code == 200
    assert count(app_client, m.Step, token) == steps_before + 1


@pytest.mark.parametrize("path", ["/s/" + "A" * 43, "/s/short"])
def test_unknown_session_links_are_404_pages(app_client, path):
    response = app_client.get(path)
    assert response.status_code == 404 and "not valid" in response.text
    assert response.headers["cache-control"] == "no-store"
    assert response.headers["referrer-policy"] == "no-referrer"


def test_landing_lists_the_loaded_studies(app_client):
    studies = app_client.app.state.studies
    assert {"test_a", "test_b"} <= set(studies)
    response = app_client.get("/", follow_redirects=False)
    assert response.status_code == 200
    for study_id, config in studies.items():
        assert f'href="/start/{study_id}"' in response.text and config.title in response.text


SUBMISSION_TABLES = (m.Consent, m.Demographic, m.Episode, m.Step, m.ExplicitFeedback,
                     m.UnchosenLabel, m.SurveyAnswer, m.Event)
JUNK = ["", " ", "accept", "reject", "none", "yes", "maybe", "-1", "1e309", "nan", "A", "Z",
        "WAIT", "PICK moon storage", "<b>x</b>", "ä" * 10, "9" * 12]


def submission_rows(client) -> dict[str, int]:
    """Rows of the tables a participant's submission writes (learner tables excluded)."""
    with client.app.state.sessionmaker() as db:
        return {t.__tablename__: db.scalar(select(func.count()).select_from(t))
                for t in SUBMISSION_TABLES}


def mutate(answer: list[tuple[str, str]], rng: np.random.Generator) -> list[tuple[str, str]]:
    """`answer` with one random corruption a tampered or broken browser might send."""
    answer = list(answer)
    pick = int(rng.integers(6))
    i = int(rng.integers(len(answer)))
    junk = JUNK[int(rng.integers(len(JUNK)))]
    if pick == 0:
        del answer[i]
    elif pick == 1:
        answer[i] = (answer[i][0], junk)
    elif pick == 2:
        answer.append(answer[i])  # the same field twice
    elif pick == 3:
        answer.append((f"robot_label:{junk}", "accept"))
    elif pick == 4:
        answer.append((junk or "x", junk))
    else:
        answer = [(k, v) for k, v in answer if k not in ("position", "kind")] + [
            ("position", junk), ("kind", "feedback")]
    return answer


def test_corrupted_forms_get_4xx_or_stale_and_store_nothing(app_client):
    rng = np.random.default_rng(11)
    url, html = start(app_client, "test_a")
    outcomes = set()
    for _ in range(120):
        if 'id="completion-code"' in html:
            break
        form = parse_form(html)
        answer = list(form.fill(rng).items())
        corrupted = mutate(answer, rng)
        before = submission_rows(app_client)
        response = app_client.post(form.action, content=urlencode(corrupted), headers=FORM)
        assert response.status_code in (200, 400, 413, 422), response.text[:1000]
        if response.status_code != 200:
            assert submission_rows(app_client) == before
            outcomes.add(response.status_code)
        else:  # stored (the corruption was harmless) or a stale post redirected
            outcomes.add("ok")
        html = app_client.get(url).text
        if rng.random() < 0.5 and "completion-code" not in html:  # a clean answer half the time
            clean = parse_form(html)
            html = submit(app_client, clean, clean.fill(rng)).text
    assert {422, "ok"} <= outcomes
