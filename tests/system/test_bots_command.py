"""`implied bots` against a running `implied serve` (real HTTP): N sessions complete, timings and
PASS per session are printed, and the sessions are excluded from analysis by their label."""

from __future__ import annotations

import subprocess

from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.admin_models import SessionExclusion
from app.db.models import Participant, StudySession
from tests.system import live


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
        assert failed.returncode == 1 and "FAIL" in failed.stdout and "HTTP 404" in failed.stdout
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
