"""Every format × identified/de-identified × CLI/dashboard reads back to the tables (issue 21),
an export never mixes with another's files, and a failed one leaves nothing and is audited."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from app.cli import main
from app.db.admin_models import AuditEntry
from app.export import jobs, tables, writers
from app.export.reader import read_export
from tests.admin.conftest import csrf_of, finished_export, login
from tests.bots import Bot, run_session
from tests.conftest import SERVER_STUDIES, TestClient, make_settings
from tests.export.conftest import wait_for_updates

PID, SESSION = "5f00000000000000000000a1", "5e00000000000000000000a1"
LISTS = ["prolific-approve.txt", "prolific-bonus.csv"]  # the review list is empty: no PID
PROLIFIC = '\n[prolific]\ncompletion_code = "PCODE1"\nstudy_id = "5fc0ffee0000000000000042"\n' \
           '\n[prolific.bonus]\nfixed = 0.5\n'


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One Prolific bot session of a [prolific] copy of the test Study A (SQLite, admin alice)."""
    from app.admin.auth import create_user
    from tests.admin.conftest import PASSWORD, admin_app
    from tests.conftest import migrate

    tmp = tmp_path_factory.mktemp("matrix")
    path = tmp / "test_p.toml"
    text = (SERVER_STUDIES / "test_a.toml").read_text()
    path.write_text(text.replace('id = "test_a"', 'id = "test_p"', 1) + PROLIFIC)
    url = f"sqlite:///{tmp / 'study.sqlite'}"
    migrate(url)
    with TestClient(admin_app(make_settings(url, tmp, studies=[path]))) as client:
        with client.app.state.sessionmaker() as db:
            create_user(db, "alice", PASSWORD, "admin")
            db.commit()
        run_session(client, "test_p", Bot(np.random.default_rng(3)),
                    {"PROLIFIC_PID": PID, "STUDY_ID": "5fc0ffee0000000000000042",
                     "SESSION_ID": SESSION})
        wait_for_updates(client)
        login(client)
        yield url, client


def _expected(client, identified: bool) -> dict[str, list[dict]]:
    with client.app.state.sessionmaker() as db:
        return tables.build(db, "test_p", identified=identified)


def _jsonable(rows):
    from datetime import datetime

    return [{k: v if isinstance(v, datetime) else json.loads(json.dumps(v))
             for k, v in r.items()} for r in rows]


def _cli(url: str, out: Path, fmt: str, identified: bool) -> int:
    flags = ["--identified"] if identified else []
    return main(["export", "--study", "test_p", "--format", fmt, "--out", str(out),
                 "--url", url, *flags])


def _dashboard(client, out: Path, fmt: str, identified: bool, monkeypatch) -> Path:
    """The dashboard's job, run in this process (the subprocess itself: test_export_job.py)."""

    class Ended:
        returncode = 0

        def poll(self) -> int:
            return 0

    def launch(job_id, url, var_dir):
        jobs.run_job(client.app.state.sessionmaker, job_id, var_dir)
        return Ended()

    monkeypatch.setattr(jobs, "launch", launch)
    data = {"format": fmt, "csrf_token": csrf_of(client)}
    if identified:
        data["identified"] = "true"
    response = client.post("/admin/studies/test_p/export", data=data, follow_redirects=False)
    zipfile.ZipFile(io.BytesIO(finished_export(client, response))).extractall(out)
    return out


def _pid_files(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if PID.encode() in p.read_bytes())


@pytest.mark.parametrize("identified", [False, True], ids=["deidentified", "identified"])
@pytest.mark.parametrize("fmt", writers.FORMATS)
def test_every_format_and_kind_reads_back_from_cli_and_dashboard(study, fmt, identified,
                                                                 tmp_path, monkeypatch):
    url, client = study
    expected = _expected(client, identified)
    assert _cli(url, tmp_path / "cli", fmt, identified) == 0
    outs = [tmp_path / "cli", _dashboard(client, tmp_path / "web", fmt, identified, monkeypatch)]
    for out in outs:
        back = read_export(out)
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["identified"] is identified and manifest["format"] == fmt
        assert sorted(p.name for p in out.iterdir()) == sorted([*manifest["files"],
                                                                "manifest.json"])
        assert set(back) == set(expected)
        for name, rows in expected.items():
            assert back[name] == _jsonable(rows), (out.name, name)
        if identified:
            assert back["payments"][0]["PROLIFIC_PID"] == PID
            assert back["payments"][0]["finished_at"].tzinfo is not None  # a time, not text
            assert _pid_files(out) == sorted([f"recruitment.{fmt}", f"payments.{fmt}", *LISTS])
        else:
            assert _pid_files(out) == []
    newest = client.get("/admin/studies/test_p").text.split("/admin/exports/")[1]
    newest = newest.split("</tr>")[0]  # the dashboard's list, newest job first
    assert ("identified</strong> (PROLIFIC_PID, payments)" in newest) is identified
    assert ("de-identified" in newest) is not identified


def test_a_deidentified_export_where_an_identified_one_was_holds_no_pid(study, tmp_path):
    url, _ = study
    out = tmp_path / "out"
    assert _cli(url, out, "csv", True) == 0
    assert _pid_files(out) == sorted(["payments.csv", "recruitment.csv", *LISTS])
    assert _cli(url, out, "parquet", False) == 0
    assert _pid_files(out) == []
    assert not (out / "recruitment.csv").exists() and not (out / "payments.csv").exists()
    assert json.loads((out / "manifest.json").read_text())["identified"] is False
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder left beside it


def test_a_folder_with_other_files_is_refused_and_left_as_it_was(study, tmp_path, capsys):
    url, _ = study
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert _cli(url, out, "csv", False) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def _audits(client, action: str) -> list[AuditEntry]:
    with client.app.state.sessionmaker() as db:
        return list(db.scalars(select(AuditEntry).where(AuditEntry.action == action)))


def test_a_failed_export_leaves_nothing_logs_its_traceback_and_is_audited(
        study, tmp_path, monkeypatch, caplog):
    url, client = study

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setitem(writers._WRITERS, "jsonl", broken)
    before = len(_audits(client, "export_failed"))
    assert _cli(url, tmp_path / "cli", "jsonl", True) == 1
    assert list(tmp_path.iterdir()) == []
    assert "disk on fire" in caplog.text and "Traceback" in caplog.text
    with client.app.state.sessionmaker() as db:
        job, _ = jobs.request_job(db, "test_p", "jsonl", {"identified": True}, "alice")
    var_dir = tmp_path / "var"
    assert jobs.run_job(client.app.state.sessionmaker, job.id, var_dir) == "failed"
    assert not jobs.job_dir(var_dir, job.id).exists()
    failed = _audits(client, "export_failed")[before:]
    assert [(e.actor, e.detail["identified"]) for e in failed] == [("cli", True), ("alice", True)]
    assert all("disk on fire" in e.detail["error"] for e in failed)
    assert failed[1].role == "admin" and failed[1].detail["job"] == job.id
    assert caplog.text.count("Traceback") == 2


def test_payments_leave_bots_out_and_send_the_excluded_to_review(study, tmp_path):
    """Issue 21 item 5: the payments table and Prolific's bulk lists (approve, review, bonus)."""
    from app.db.admin_models import SessionExclusion
    from app.db.models import StudySession
    from app.export import identified
    from tests.bots import start

    url, client = study
    start(client, "test_p", label="bot:pay-0")  # a bot: no one to pay

    def rows():
        with client.app.state.sessionmaker() as db:
            return list(identified.payments_rows(db, tables.session_ids(db, "test_p")))

    (row,) = rows()
    assert (row["PROLIFIC_PID"], row["decision"], row["excluded"], row["bonus"]) == (
        PID, "approve", False, 0.5)
    assert identified.prolific_lists([row]) == {"prolific-approve.txt": f"{PID}\n",
                                                "prolific-review.txt": "",
                                                "prolific-bonus.csv": f"{PID},0.50\n"}
    with client.app.state.sessionmaker() as db:
        sid = db.scalar(select(StudySession.id).order_by(StudySession.id).limit(1))
        db.add(SessionExclusion(session_id=sid, reason="inattentive", note="failed 2 checks",
                                excluded_by="alice"))
        db.commit()
    try:
        assert _cli(url, tmp_path / "out", "csv", True) == 0
        out = tmp_path / "out"
        assert (out / "prolific-approve.txt").read_text() == ""
        assert (out / "prolific-review.txt").read_text() == f"{PID}\n"
        assert (out / "prolific-bonus.csv").read_text() == ""
        (paid,) = read_export(out)["payments"]
        assert (paid["decision"], paid["excluded"], paid["exclusion_reason"], paid["bonus"]) == (
            "review", True, "inattentive", 0.0)
        manifest = json.loads((out / "manifest.json").read_text())
        assert set(identified.LISTS) <= set(manifest["files"])
    finally:
        with client.app.state.sessionmaker() as db:
            db.query(SessionExclusion).filter_by(session_id=sid).delete()
            db.commit()


def test_an_analyst_reads_vectors_labels_and_numbers_without_the_code(study):
    """Issue 21 item 8: feature names per domain, one final derived label per unchosen action,
    number answers as numbers, the statuses and label meanings in plain words."""
    from collections import Counter

    from app.export import dictionary

    _, client = study
    data = _expected(client, False)
    names = {(f["domain"], f["index"]): f["feature"] for f in data["features"]}
    for e in data["episodes"]:
        width = len(e["true_weights"])
        assert [names[(e["domain"], i)] for i in range(width)]  # every weight is named
        assert (e["domain"], width) not in names
    def key(d):
        return d["session_id"], d["block_index"], d["step_id"], d["agent"], d["action_key"]

    finals = Counter(key(d) for d in data["derived_labels"])
    assert finals and set(finals.values()) == {1}  # one final label per unchosen action
    last_revision = {}
    for d in sorted(data["derived_label_history"], key=lambda d: d["update_id"]):
        last_revision[key(d)] = d["acceptable"]
    assert {key(d): d["acceptable"] for d in data["derived_labels"]} == {
        k: v for k, v in last_revision.items() if v is not None}
    assert all(d["changed"] for d in data["derived_label_history"])  # --derived final
    shown = {(o["kind"], o["domain"], o["option"]): o for o in data["options"]}
    for e in data["episodes"]:  # the preference each participant chose, in the words shown
        if e["true_option"] is not None:
            assert shown[("preference", e["domain"], e["true_option"])]["text"]
    domains = {e["episode_id"]: e["domain"] for e in data["episodes"]}
    step_domain = {s["step_id"]: domains[s["episode_id"]] for s in data["steps"]}
    for a in data["actions_offered"]:  # every action offered, in the page's words
        assert shown[("action", step_domain[a["step_id"]], a["action_key"])]["text"]
    (row,) = [r for r in data["participants_wide"] if r["participant_label"] is None]
    assert isinstance(row["demographics.age"], float)
    cols = {c.name: c for c in tables.columns("participants_wide", data)}
    assert dictionary.column_kind(cols["demographics.age"]) == "float"
    sessions = {c.name: c.meaning for c in tables.columns("sessions")}
    assert "screened_out" in sessions["status"]
    assert '"Acceptable"' in {c.name: c.meaning for c in tables.columns("labels")}["acceptable"]
