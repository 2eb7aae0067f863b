"""`implied bots` against a running `implied serve` (real HTTP): N sessions complete, timings and
PASS per session are printed, and the sessions are excluded from analysis by their label."""

from __future__ import annotations

import subprocess

import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.admin_models import SessionExclusion
from app.db.models import Participant, StudySession
from tests.system import live

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)


def test_bots_command_completes_n_sessions_against_a_live_server(tmp_path):
    with live.sqlite_server(tmp_path) as server:
        done = subprocess.run(
            [str(live.VENV_BIN / "implied"), "bots", "--url", server.url, "--study",
             live.TINY_STUDY_ID, "-n", "2", "--simulated", "--concurrency", "2"],
            capture_output=True, text=True, cwd=live.REPO, timeout=600)
        assert done.returncode == 0, done.stdout + done.stderr
        out = done.stdout
        assert "2 of 2 sessions passed" in out
        assert out.count(": PASS ") == 2
        for page in ("start session", "consent", "action", "feedback", "image"):
            assert f"\n{page} " in out, page
        failed = subprocess.run(
            [str(live.VENV_BIN / "implied"), "bots", "--url", server.url, "--study", "nope",
             "-n", "1"], capture_output=True, text=True, cwd=live.REPO, timeout=120)
        assert failed.returncode == 2 and "FAIL" not in failed.stdout  # one line, not N failures
        assert f"unknown study 'nope'; known: {live.TINY_STUDY_ID}" in failed.stderr
    engine = create_engine(server.db_url)
    with Session(engine) as db:
        rows = db.execute(select(StudySession.status, Participant.label, SessionExclusion.reason)
                          .join(Participant, Participant.id == StudySession.participant_id)
                          .outerjoin(SessionExclusion,
                                     SessionExclusion.session_id == StudySession.id)).all()
    engine.dispose()
    assert len(rows) == 2
    assert all(status == "completed" and label.startswith("bot:") and reason == "bot"
               for status, label, reason in rows)


STUDY_ID = "65a1f0c2b3d4e5f60718293a"


def test_prolific_bots_check_study_id_resume_by_pid_and_stay_out_of_payments(tmp_path):
    """`implied bots --prolific STUDY_ID`: 24-hex ids, a wrong STUDY_ID refused (nothing
    started), the reopened link resumes the same session, server timings reported."""
    import re

    from app.db.models import RecruitmentId
    from app.export.identified import payments_rows

    study = tmp_path / "sys_a_prolific.toml"
    study.write_text(live.TINY_STUDY.read_text() + f'\n[prolific]\ncompletion_code = "SYSBOT01"'
                                                   f'\nstudy_id = "{STUDY_ID}"\n')
    with live.sqlite_server(tmp_path, studies=[study]) as server:
        done = subprocess.run(
            [str(live.VENV_BIN / "implied"), "bots", "--url", server.url, "--study",
             live.TINY_STUDY_ID, "-n", "2", "--prolific", STUDY_ID, "--no-images"],
            capture_output=True, text=True, cwd=live.REPO, timeout=600)
    out = done.stdout
    assert done.returncode == 0, out + done.stderr
    assert "2 of 2 sessions passed" in out and "code SYSBOT01" in out
    assert out.count("wrong STUDY_ID refused") == 2 and out.count("resumed by PROLIFIC_PID") == 2
    assert "server50" in out and "db50" in out
    row = re.search(r"\nconsent\s+(\d+)\s+([\d.]+)\s+[\d.]+\s+[\d.]+\s+([\d.]+)\s+[\d.]+\s+"
                    r"([\d.]+)", out)
    assert row and float(row.group(4)) <= float(row.group(3)) <= float(row.group(2))
    engine = create_engine(server.db_url)
    with Session(engine) as db:
        sessions = list(db.scalars(select(StudySession.id)))
        ids = {(r.participant_id, r.name): r.value for r in db.scalars(select(RecruitmentId))}
        paid = list(payments_rows(db, sessions))
    engine.dispose()
    assert len(sessions) == 2  # neither the refused start nor the reopened link made one
    assert {v for (_, name), v in ids.items() if name == "STUDY_ID"} == {STUDY_ID}
    pids = [v for (_, name), v in ids.items() if name == "PROLIFIC_PID"]
    assert len(set(pids)) == 2 and all(re.fullmatch(r"[0-9a-f]{24}", p) for p in pids)
    assert paid == []  # bots are nobody to pay
