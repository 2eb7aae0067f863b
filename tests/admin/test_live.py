"""The live session page: the pending step as soon as it exists, polling that answers 204 until
something changes, and no participant token anywhere in the admin pages."""

from __future__ import annotations

import re

import numpy as np
from sqlalchemy import select

from app.db.admin_models import AuditEntry
from app.db.models import StudySession
from tests.admin.conftest import login, session_id_of
from tests.bots import Bot, continue_session, run_session, submit
from tests.export.conftest import wait_for_updates


def _tokens(client) -> list[str]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(StudySession.token)))


def test_pending_step_is_shown_live_and_no_page_holds_a_participant_token(client):
    bot = Bot(np.random.default_rng(3))
    record = run_session(client, "test_a", bot, stop_at="feedback")
    run_session(client, "test_a", Bot(np.random.default_rng(4)))  # another, finished session
    sid = session_id_of(client, record.token)
    login(client)
    page = client.get(f"/admin/sessions/{sid}")
    assert page.status_code == 200
    pending = record.final["context"]
    assert 'id="pending-step"' in page.text
    assert pending["human_action"]["key"] in page.text
    assert pending["robot_action"]["key"] in page.text
    stamp = re.search(r'data-stamp="([^"]+)"', page.text).group(1)

    pages = [page.text, client.get("/admin/studies/test_a").text, client.get("/admin/").text,
             client.get(f"/admin/sessions/{sid}/live").text, client.get("/admin/audit").text]
    tokens = _tokens(client)
    assert len(tokens) == 2
    for html in pages:
        for token in tokens:
            assert token not in html
    assert "/s/" not in page.text  # no participant route at all

    unchanged = client.get(f"/admin/sessions/{sid}/live", params={"since": stamp})
    assert unchanged.status_code == 204
    response = submit(client, record.token, record.final, bot.answer(record.final))
    assert response.status_code == 200
    changed = client.get(f"/admin/sessions/{sid}/live", params={"since": stamp})
    assert changed.status_code == 200 and "<html" not in changed.text
    assert 'id="pending-step"' not in changed.text  # the step was answered
    assert pending["robot_action"]["key"] in changed.text  # now in the step history
    continue_session(client, record, response.json(), bot, stop_at="feedback")

    ref = re.search(rf"/admin/sessions/{sid}/img/(e\d+t\d+)\.jpg",
                    client.get(f"/admin/sessions/{sid}").text).group(1)
    image = client.get(f"/admin/sessions/{sid}/img/{ref}.jpg")
    assert image.status_code == 200 and image.content[:2] == b"\xff\xd8"
    assert client.get(f"/admin/sessions/{sid}/img/e999999t0.jpg").status_code == 404
    with client.app.state.sessionmaker() as db:
        seen = list(db.scalars(select(AuditEntry).where(AuditEntry.action == "view_image")))
    assert [(e.target, e.detail["ref"]) for e in seen] == [(f"session:{sid}", ref)]


def _stamp(html: str) -> str:
    return re.search(r'data-stamp="([^"]+)"', html).group(1)


def test_answers_block_refreshes_with_the_live_part(client):
    bot = Bot(np.random.default_rng(5))
    record = run_session(client, "test_a", bot, stop_at="demographics")
    sid = session_id_of(client, record.token)
    login(client)
    page = client.get(f"/admin/sessions/{sid}")
    assert "Non-binary / third gender" not in page.text
    answers = {**bot.answer(record.final), "gender": "Non-binary / third gender", "age": 87}
    assert submit(client, record.token, record.final, answers).status_code == 200
    live = client.get(f"/admin/sessions/{sid}/live", params={"since": _stamp(page.text)})
    assert live.status_code == 200
    answers_block = live.text.split('id="answers"', 1)[1]
    assert "Non-binary / third gender" in answers_block and "<td>87</td>" in answers_block


def test_time_on_step_stops_when_the_session_ends(client):
    from datetime import timedelta

    from app.admin import monitor
    from app.db.base import utcnow

    done = session_id_of(client, run_session(client, "test_a", Bot(np.random.default_rng(6)))
                         .token)
    going = session_id_of(client, run_session(client, "test_a", Bot(np.random.default_rng(7)),
                                              stop_at="action").token)
    with client.app.state.sessionmaker() as db:
        now = utcnow()
        soon, later = ({r.id: r for r in monitor.session_rows(db, "test_a", now=t)}
                       for t in (now + timedelta(seconds=5), now + timedelta(minutes=30)))
    assert soon[done].status == "completed"
    assert soon[done].seconds_on_step is None and later[done].seconds_on_step is None
    assert later[going].seconds_on_step - soon[going].seconds_on_step >= 29 * 60
    login(client)
    row = next(r for r in client.get("/admin/studies/test_a/sessions").text.split("<tr")
               if f"/admin/sessions/{done}\"" in r)
    assert ">ended</span>" in row


def test_a_chart_is_drawn_once_per_learner_update(client, monkeypatch):
    from app.admin import live_charts, monitor

    drawn: list[tuple] = []
    draw = live_charts.draw
    monkeypatch.setattr(live_charts, "draw",
                        lambda db, s, b, c, *rest: drawn.append((s, b, c)) or draw(db, s, b, c,
                                                                                   *rest))
    bot = Bot(np.random.default_rng(8))
    record = run_session(client, "test_a", bot, stop_at="feedback")
    response = submit(client, record.token, record.final, bot.answer(record.final))
    sid = session_id_of(client, record.token)
    wait_for_updates(client)
    login(client)

    def charts_url() -> str:
        html = client.get(f"/admin/sessions/{sid}/live").text
        return re.search(rf'src="(/admin/sessions/{sid}/blocks/0/all\.svg\?v=[^"]+)"',
                         html).group(1)

    url = charts_url()
    first = client.get(url)
    assert first.status_code == 200 and "immutable" in first.headers["cache-control"]
    assert first.text.count("<polyline") >= 2
    assert sorted(c for *_, c in drawn) == ["belief", "f1", "l2"]
    for _ in range(3):  # polls and reloads, no learner update in between: nothing drawn
        assert client.get(url).content == first.content
        assert client.get(f"/admin/sessions/{sid}/blocks/0/f1.svg").status_code == 200
        assert charts_url() == url
    assert len(drawn) == 3
    stale = client.get(url.split("?")[0] + "?v=0.0")
    assert stale.headers["cache-control"] == "no-store" and stale.content == first.content

    page = response.json()  # the next action, then its feedback: one more learner update
    record = continue_session(client, record, page, bot, stop_at="feedback")
    assert submit(client, record.token, record.final, bot.answer(record.final)).status_code == 200
    wait_for_updates(client)
    newer = charts_url()
    assert newer != url
    assert client.get(newer).content != first.content
    assert len(drawn) == 6
    with client.app.state.sessionmaker() as db:  # the curve grown point by point: as if anew
        upto = monitor.belief_series(db, sid)[0]["n"][-1]
        grown = live_charts.f1_curves(db, sid, 0, upto)
        config = live_charts.learner_config(db, sid, 0)
        assert grown and grown == monitor.f1_series(db, sid, 0, config, upto_n=upto)
        assert all(len(curve) >= 2 for curve in grown.values())
