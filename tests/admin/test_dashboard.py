"""Dashboard pages with a real bot session: tables, charts, exclusion, withdrawal, export, audit."""

from __future__ import annotations

import csv
import io
import zipfile

from sqlalchemy import func, select

from app.db import models as m
from app.db.admin_models import AuditEntry, SessionExclusion
from tests.admin.conftest import csrf_of, finished_export, login, run_bot, session_id_of


def _audit(client) -> list[AuditEntry]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(AuditEntry).order_by(AuditEntry.id)))


def test_pages_show_the_session_and_its_learning(client):
    record = run_bot(client)
    sid = session_id_of(client, record.token)
    login(client)
    index = client.get("/admin/")
    assert index.status_code == 200 and "test_a" in index.text
    study = client.get("/admin/studies/test_a")
    assert study.status_code == 200 and f"/admin/sessions/{sid}" in study.text
    assert 'hx-trigger="every 5s"' in study.text and "completed" in study.text
    assert study.headers["cache-control"] == "no-store"
    partial = client.get("/admin/studies/test_a/sessions", headers={"HX-Request": "true"})
    assert partial.status_code == 200 and "<html" not in partial.text
    page = client.get(f"/admin/sessions/{sid}")
    assert page.status_code == 200
    assert f"/admin/sessions/{sid}/img/" in page.text  # the current render, by admin login
    assert record.token not in page.text
    with client.app.state.sessionmaker() as db:
        n_steps = db.scalar(select(func.count()).select_from(m.Step)
                            .where(m.Step.session_id == sid))
        robot_action = db.scalars(select(m.Step.robot_action)
                                  .where(m.Step.session_id == sid)).first()
    assert n_steps > 0 and robot_action in page.text
    for chart in ("belief", "l2", "f1"):
        svg = client.get(f"/admin/sessions/{sid}/blocks/0/{chart}.svg")
        assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg")
        assert svg.text.count("<polyline") >= 1  # lines were drawn


def test_exclusion_is_recorded_audited_and_flagged_in_export(client):
    record = run_bot(client)
    sid = session_id_of(client, record.token)
    login(client)
    token = csrf_of(client)
    cell_row = '<td class="analysed">{}</td><td class="active">0</td><td class="excluded">{}</td>'
    assert cell_row.format(1, 0) in client.get("/admin/studies/test_a/sessions").text
    r = client.post(f"/admin/sessions/{sid}/exclude",
                    data={"reason": "bot", "note": "scripted", "csrf_token": token},
                    follow_redirects=False)
    assert r.status_code == 303
    assert client.post(f"/admin/sessions/{sid}/exclude",
                       data={"reason": "nonsense", "csrf_token": token}).status_code == 422
    with client.app.state.sessionmaker() as db:
        row = db.scalar(select(SessionExclusion).where(SessionExclusion.session_id == sid))
        assert (row.reason, row.note, row.excluded_by) == ("bot", "scripted", "alice")
    assert cell_row.format(0, 1) in client.get("/admin/studies/test_a/sessions").text
    flagged = finished_export(client, client.post(
        "/admin/studies/test_a/export", data={"format": "jsonl", "csrf_token": token},
        follow_redirects=False))
    files = zipfile.ZipFile(io.BytesIO(flagged))
    assert {"sessions.jsonl", "steps.jsonl", "data-dictionary.md", "manifest.json"} <= set(
        files.namelist())
    assert '"excluded": true' in files.read("sessions.jsonl").decode()
    omitted = finished_export(client, client.post(
        "/admin/studies/test_a/export",
        data={"format": "csv", "exclude_excluded": "true", "csrf_token": token},
        follow_redirects=False))
    sessions_csv = zipfile.ZipFile(io.BytesIO(omitted)).read("sessions.csv").decode()
    assert len(sessions_csv.strip().splitlines()) == 1  # header only
    actions = [(e.action, e.target) for e in _audit(client)]
    assert ("exclude", f"session:{sid}") in actions
    assert actions.count(("export", "study:test_a")) == 2


def test_withdrawal_deletes_every_row_of_the_session_and_keeps_an_audit_entry(client):
    keep = session_id_of(client, run_bot(client, seed=1).token)
    record = run_bot(client, seed=2)
    sid = session_id_of(client, record.token)
    login(client, "eve")  # experimenters may not delete
    r = client.post(f"/admin/sessions/{sid}/withdraw",
                    data={"confirm": "WITHDRAW", "csrf_token": csrf_of(client)})
    assert r.status_code == 403
    client.cookies.clear()
    login(client)
    token = csrf_of(client)
    assert client.post(f"/admin/sessions/{sid}/withdraw",
                       data={"confirm": "no", "csrf_token": token}).status_code == 422
    with client.app.state.sessionmaker() as db:
        participant = db.get(m.StudySession, sid).participant_id
    r = client.post(f"/admin/sessions/{sid}/withdraw",
                    data={"confirm": "WITHDRAW", "csrf_token": token}, follow_redirects=False)
    assert r.status_code == 303
    with client.app.state.sessionmaker() as db:
        for model in (m.Step, m.Episode, m.BeliefSnapshot, m.LearnerUpdate, m.Event,
                      m.Demographic, m.SurveyAnswer, m.Consent, m.Assignment):
            left = db.scalar(select(func.count()).select_from(model)
                             .where(model.session_id == sid))
            assert left == 0, model.__tablename__
            kept = db.scalar(select(func.count()).select_from(model)
                             .where(model.session_id == keep))
            assert model in (m.SurveyAnswer,) or kept > 0, model.__tablename__
        assert db.get(m.StudySession, sid) is None and db.get(m.Participant, participant) is None
        assert db.scalar(select(func.count()).select_from(m.RecruitmentId)
                         .where(m.RecruitmentId.participant_id == participant)) == 0
        for model in (m.UnchosenLabel, m.ExplicitFeedback, m.DerivedLabel):
            orphans = db.scalar(select(func.count()).select_from(model)
                                .where(model.step_id.not_in(select(m.Step.id))))
            assert orphans == 0, model.__tablename__
    entry = [e for e in _audit(client) if e.action == "withdraw"][-1]
    assert entry.target == f"session:{sid}" and entry.detail["participant"] == participant
    assert entry.detail["deleted"]["steps"] > 0
    assert client.get(f"/api/v1/sessions/{record.token}").status_code == 404


def test_audit_log_view_and_export_record_each_action(client):
    login(client)
    token = csrf_of(client)
    view = client.get("/admin/audit")
    assert view.status_code == 200 and "login" in view.text
    csv_text = client.post("/admin/audit/export", data={"csrf_token": token}).text
    assert csv_text.splitlines()[0].startswith("id,at,actor,role,action")
    assert ",login," in csv_text and ",audit_export," in csv_text
    client.post("/admin/logout", data={"csrf_token": token})
    assert [e.action for e in _audit(client)] == ["login", "audit_export", "logout"]


def test_sessions_table_flags_stalled_and_abandoned_sessions(client):
    from datetime import timedelta

    from app.admin import monitor
    from app.db.base import utcnow
    from tests.bots import start

    tokens = [start(client, "test_a", None)[0] for _ in range(3)]
    ids = [session_id_of(client, t) for t in tokens]
    with client.app.state.sessionmaker() as db:
        for sid, idle in zip(ids, (timedelta(0), timedelta(minutes=10), timedelta(hours=3)),
                             strict=True):
            db.get(m.StudySession, sid).last_activity = utcnow() - idle
        db.commit()
        rows = {r.id: r for r in monitor.session_rows(db, "test_a")}
    assert [(rows[i].status, rows[i].stalled) for i in ids] == [
        ("active", False), ("active", True), ("abandoned", False)]
    assert rows[ids[1]].seconds_idle >= 600
    cells = monitor.cell_counts(list(rows.values()))
    assert sum(c.get("active", 0) for c in cells.values()) == 2
    assert sum(c.get("abandoned", 0) for c in cells.values()) == 1
    login(client)
    table = client.get("/admin/studies/test_a/sessions").text
    assert table.count("stalled</td>") == 1 and "abandoned" in table


def test_abandoned_follows_the_study_reservation_minutes(client):
    """A study with a 30-minute reservation calls a session idle for 45 minutes abandoned (the
    90-minute default would not): the same window in which it stops holding a cell."""
    from datetime import timedelta

    from app.admin import monitor
    from app.db.base import utcnow
    from tests.bots import start

    sid = session_id_of(client, start(client, "test_a", None)[0])
    with client.app.state.sessionmaker() as db:
        sess = db.get(m.StudySession, sid)
        sess.last_activity = utcnow() - timedelta(minutes=45)
        version = db.get(m.StudyVersion, sess.study_version_id)
        assert version.config.get("reservation_minutes", 90) == 90
        rows = {r.id: r for r in monitor.session_rows(db, "test_a")}
        assert rows[sid].status == "active"
        version.config = {**version.config, "reservation_minutes": 30}
        db.commit()
        assert {r.id: r for r in monitor.session_rows(db, "test_a")}[sid].status == "abandoned"
        counts = next(s["counts"] for s in monitor.studies(db) if s["study"].id == "test_a")
    assert counts == {"abandoned": 1}


def test_config_upload_stores_a_new_version_and_is_audited(client):
    from pathlib import Path

    from app.study.config import parse_study

    source = (Path(__file__).parent.parent / "server" / "studies" / "test_a.toml").read_text()
    changed = source.replace('title = "Test study A (short)"', 'title = "Test A, version 2"')
    assert changed != source
    login(client, "eve")
    assert client.post("/admin/studies/upload", data={
        "source": changed, "csrf_token": csrf_of(client)}).status_code == 403
    client.cookies.clear()
    login(client)
    token = csrf_of(client)
    bad = client.post("/admin/studies/upload", data={"source": "id = [", "csrf_token": token})
    assert bad.status_code == 422 and "config rejected" in bad.text
    typo = client.post("/admin/studies/upload", data={  # the key, its line, a did-you-mean
        "source": changed.replace("max_steps =", "max_step =", 1), "csrf_token": token})
    assert typo.status_code == 422
    assert "key max_step: &#39;max_step&#39; is not a setting here; did you mean " \
           "&#39;max_steps&#39;?" in typo.text
    r = client.post("/admin/studies/upload", data={"source": changed, "csrf_token": token},
                    follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/admin/studies/test_a"
    with client.app.state.sessionmaker() as db:
        versions = db.scalars(select(m.StudyVersion).where(m.StudyVersion.study_id == "test_a")
                              .order_by(m.StudyVersion.id)).all()
        assert len(versions) == 2 and versions[-1].source == changed
        assert parse_study(versions[-1].source).title == "Test A, version 2"
    uploads = [e for e in _audit(client) if e.action == "config_upload"]
    assert len(uploads) == 1 and uploads[0].detail["version_id"] == versions[-1].id
    record = run_bot(client, seed=5)  # a new session runs on the new version
    with client.app.state.sessionmaker() as db:
        sess = db.get(m.StudySession, session_id_of(client, record.token))
        assert sess.study_version_id == versions[-1].id


def test_dashboard_pages_load_their_stylesheets(client):
    page = client.get("/admin/login").text
    for sheet in ("/static/style.css", "/static/admin.css"):
        assert f'href="{sheet}"' in page
        assert client.get(sheet).headers["content-type"].startswith("text/css")


def _add_answers(client, sid: int) -> str:
    """A hostile free-text answer and two quiz attempts (as the quiz page stores them)."""
    text = "<script>alert('x')</script> & | more"
    with client.app.state.sessionmaker() as db:
        row = db.scalar(select(m.SurveyAnswer).where(m.SurveyAnswer.session_id == sid,
                                                     m.SurveyAnswer.question == "comments"))
        if row is None:  # the bot skips the optional question half of the time
            db.add(m.SurveyAnswer(session_id=sid, survey="post_study", question="comments",
                                  value=text))
        else:
            row.value = text
        db.add_all(m.Event(session_id=sid, kind="quiz", position=2,
                           data={"item": 0, "question": "Who acts <first>?", "answer": a,
                                 "correct": ok})
                   for a, ok in (("the robot", False), ("both at once", True)))
        db.commit()
    return text


def test_session_page_shows_every_answer_escaped_with_its_wording(client):
    sid = session_id_of(client, run_bot(client).token)
    text = _add_answers(client, sid)
    login(client)
    page = client.get(f"/admin/sessions/{sid}").text
    assert "<script>alert" not in page and "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;" in page
    assert "Who acts &lt;first&gt;?" in page and "both at once" in page
    with client.app.state.sessionmaker() as db:
        demographics = list(db.scalars(select(m.Demographic)
                                       .where(m.Demographic.session_id == sid)))
        surveys = list(db.scalars(select(m.SurveyAnswer).where(m.SurveyAnswer.session_id == sid)))
    assert demographics and surveys
    assert "Age (years)" in page and "Gender" in page  # the wording, from the study file
    for d in demographics:
        assert f"<td>{d.value}</td>" in page
    assert text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace(
        "'", "&#39;") in page


def test_data_page_has_one_row_per_participant_and_the_long_tables_a_click_away(client):
    from app.export import tables

    sids = [session_id_of(client, run_bot(client, seed=s).token) for s in (3, 4)]
    _add_answers(client, sids[0])
    assert client.get("/admin/studies/test_a/data", follow_redirects=False).status_code in (
        303, 401)
    login(client)
    page = client.get("/admin/studies/test_a/data")
    assert page.status_code == 200 and page.headers["cache-control"] == "no-store"
    with client.app.state.sessionmaker() as db:
        data = tables.build(db, "test_a")
    wide = page.text.split('id="wide"')[1].split("</table>")[0]
    assert wide.count("<tr") == 1 + len(data["participants_wide"]) == 3
    for c in tables.columns("participants_wide", data):
        assert f">{c.name}</th>" in wide
    assert "<script>" not in page.text and "&lt;script&gt;" in wide
    for sid in sids:
        assert f'/admin/sessions/{sid}">{sid}</a>' in wide
    for name in tables.TABLES:
        if name != "participants_wide":
            assert f"/admin/studies/test_a/data/{name}\"" in page.text
    steps = client.get("/admin/studies/test_a/data/steps?limit=2")
    long = steps.text.split('id="long"')[1].split("</table>")[0]
    assert steps.status_code == 200 and long.count("<tr") == 3 and "next</a>" in steps.text
    assert client.get("/admin/studies/test_a/data/quiz_attempts").text.count("both at once") == 1
    versions = client.get("/admin/studies/test_a/data/study_versions").text
    assert 'id = &#34;test_a&#34;' in versions or "id = &quot;test_a&quot;" in versions
    missing = client.get("/admin/studies/test_a/data/nope")
    assert missing.status_code == 404 and "valid: sessions" in missing.text
    assert client.get("/admin/studies/test_a/data/steps?offset=-1").status_code == 422
    assert client.get("/admin/studies/nope/data").status_code == 404
    download = client.get("/admin/studies/test_a/data.csv")
    assert download.status_code == 200 and download.headers["cache-control"] == "no-store"
    assert 'filename="test_a-participants_wide.csv"' in download.headers["content-disposition"]
    table = list(csv.DictReader(io.StringIO(download.text)))
    assert list(table[0]) == [c.name for c in tables.columns("participants_wide", data)]
    assert sorted(int(r["session_id"]) for r in table) == sorted(sids)
    assert "/data.csv" in page.text and _audit(client)[-1].action == "data_csv"
