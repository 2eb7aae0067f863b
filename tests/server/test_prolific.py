"""The study file's [prolific] section: completion redirect with the configured code, the
screen-out code for a refused consent, the expected STUDY_ID; identified vs de-identified export."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import models as m
from tests.bots import API, Bot, run_session
from tests.conftest import SERVER_STUDIES, TestClient, make_settings

PROLIFIC = """
[prolific]
completion_code = "PCODE1"
screen_out_code = "NOCONS1"
study_id = "5fc0ffee0000000000000042"

[prolific.bonus]
fixed = 0.5
per_minute = 0.1
after_minutes = 0
max = 2.0
"""
COMPLETE = "https://app.prolific.com/submissions/complete?cc="


def _study_file(tmp_path: Path) -> Path:
    text = (SERVER_STUDIES / "test_a.toml").read_text()
    text = text.replace('id = "test_a"', 'id = "test_p"', 1) + PROLIFIC
    path = tmp_path / "test_p.toml"
    path.write_text(text)
    return path


@pytest.fixture
def client(db_url, tmp_path):
    from app.main import create_app

    settings = make_settings(db_url, tmp_path, studies=[_study_file(tmp_path)])
    with TestClient(create_app(settings)) as c:
        yield c


def _ids(n: int) -> dict[str, str]:
    return {"PROLIFIC_PID": f"5f{n:022d}", "STUDY_ID": "5fc0ffee0000000000000042",
            "SESSION_ID": f"5e{n:022d}"}


def _count(client, model) -> int:
    with client.app.state.sessionmaker() as db:
        return db.scalar(select(func.count()).select_from(model))


def test_a_completed_session_redirects_with_the_configured_code(client):
    record = run_session(client, "test_p", Bot(np.random.default_rng(1)), _ids(1))
    ctx = record.final["context"]
    assert ctx["completion_code"] == "PCODE1"
    assert ctx["redirect_url"] == COMPLETE + "PCODE1"
    html = client.get(f"/s/{record.token}").text
    assert f'url={COMPLETE}PCODE1"' in html and "PCODE1" in html


def test_a_session_without_a_prolific_pid_is_not_sent_to_prolific(client):
    """Issue 23: a lab pilot (no recruitment ids) gets its code, and no link to Prolific."""
    record = run_session(client, "test_p", Bot(np.random.default_rng(4)), {})
    ctx = record.final["context"]
    assert ctx["completion_code"] == "PCODE1" and ctx["redirect_url"] is None
    assert COMPLETE not in client.get(f"/s/{record.token}").text


def test_a_refused_consent_gets_the_screen_out_code_and_stores_nothing_else(client):
    start = client.post("/start/test_p", data={**_ids(2)}, follow_redirects=False)
    assert start.status_code == 303
    url = start.headers["location"]
    consent = client.get(url).text
    assert 'id="decline-form"' in consent and "I do not agree" in consent
    position = re.search(r'name="position" value="(\d+)"', consent).group(1)
    declined = client.post(url, data={"position": position, "kind": "consent", "decline": "yes"},
                           follow_redirects=True)
    assert declined.status_code == 200
    assert 'id="screen-out-code">NOCONS1<' in declined.text
    assert f"{COMPLETE}NOCONS1" in declined.text
    with client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession)).one()
        assert (sess.status, sess.page_kind, sess.completion_code) == (
            "screened_out", "screened_out", "NOCONS1")
    assert _count(client, m.Consent) == 0 and _count(client, m.Demographic) == 0
    again = client.post(url, data={"position": position, "kind": "consent", "decline": "yes"},
                        follow_redirects=True)
    assert "NOCONS1" in again.text  # a replay changes nothing

    api = client.post(f"{API}/studies/test_p/sessions", json={"recruitment": _ids(3)}).json()
    page = client.post(f"{API}/sessions/{api['token']}/submit", json={
        "position": api["page"]["position"], "kind": "consent", "payload": {"consent": False}})
    assert page.status_code == 200 and page.json()["kind"] == "screened_out"
    assert page.json()["context"]["screen_out_code"] == "NOCONS1"


def test_a_wrong_or_missing_study_id_is_refused_with_a_message(client):
    wrong = client.post(f"{API}/studies/test_p/sessions",
                        json={"recruitment": {**_ids(4), "STUDY_ID": "5fc0ffee00000000000000ff"}})
    assert wrong.status_code == 422
    assert "another Prolific study" in wrong.json()["detail"]
    missing = client.post(f"{API}/studies/test_p/sessions",
                          json={"recruitment": {"PROLIFIC_PID": "5f0000000000000000000004"}})
    assert missing.status_code == 422 and "STUDY_ID missing" in missing.json()["detail"]
    page = client.post("/start/test_p", data={**_ids(4), "STUDY_ID": "5fc0ffee00000000000000ff"})
    assert page.status_code == 422 and "another Prolific study" in page.text
    assert _count(client, m.StudySession) == 0 and _count(client, m.Participant) == 0
    pilot = client.post(f"{API}/studies/test_p/sessions", json={"recruitment": {}})
    assert pilot.status_code == 201  # a lab pilot without recruitment ids may start


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _export(client, out: Path, *flags: str) -> Path:
    from app.cli import main

    url = client.app.state.settings.database_url
    assert main(["export", "--study", "test_p", "--out", str(out), "--url", url, *flags]) == 0
    return out


def test_default_export_holds_no_recruitment_id_and_the_identified_one_joins_them(
        client, tmp_path):
    records = [run_session(client, "test_p", Bot(np.random.default_rng(n)), _ids(n))
               for n in (5, 6)]
    # the per-person ids; STUDY_ID is the study's own (its study file, exported, names it)
    values = [_ids(n)[k] for n in (5, 6) for k in ("PROLIFIC_PID", "SESSION_ID")]
    for fmt in ("csv", "parquet", "jsonl"):
        out = _export(client, tmp_path / f"plain-{fmt}", "--format", fmt)
        files = sorted(out.iterdir())
        assert len(files) > 10
        for path in files:
            blob = path.read_bytes()
            for value in values:
                assert value.encode() not in blob, (path.name, value)
        assert not (out / f"recruitment.{fmt}").exists()

    out = _export(client, tmp_path / "identified", "--identified")
    with client.app.state.sessionmaker() as db:
        by_token = dict(db.execute(select(m.StudySession.token, m.StudySession.id)).all())
    rows = _csv(out / "recruitment.csv")
    joined = {r["PROLIFIC_PID"]: int(r["session_id"]) for r in rows}
    assert joined == {_ids(n)["PROLIFIC_PID"]: by_token[rec.token]
                      for n, rec in zip((5, 6), records, strict=True)}
    assert {r["STUDY_ID"] for r in rows} == {"5fc0ffee0000000000000042"}
    payments = _csv(out / "payments.csv")
    assert [p["PROLIFIC_PID"] for p in payments] == [_ids(5)["PROLIFIC_PID"],
                                                      _ids(6)["PROLIFIC_PID"]]
    for p in payments:
        assert p["status"] == "completed" and p["completion_code"] == "PCODE1"
        minutes = float(p["minutes"])
        assert float(p["bonus"]) == pytest.approx(min(0.5 + 0.1 * minutes, 2.0), abs=0.011)
        assert p["currency"] == "GBP"
    assert "payments" in (out / "data-dictionary.md").read_text()
    dictionary = _csv(out / "data-dictionary.csv")
    assert {r["column"] for r in dictionary if r["table"] == "payments"} >= {
        "PROLIFIC_PID", "status", "completion_code", "minutes", "bonus"}
