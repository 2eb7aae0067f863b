"""A failed robot action corrected on the console: the corrected pending step (it carries the
correction) still shows on both screens and closes into a Step with the corrected outcome."""

from __future__ import annotations

from sqlalchemy import select, update

from app.db.lab_models import LabCommand
from app.db.models import Step
from app.lab import steps
from app.study.pending import pending_of
from app.study.sessions import session_by_token
from tests.bots import API
from tests.lab.conftest import OPERATOR, start_lab_session


def test_a_no_effect_correction_shows_and_closes_as_a_blocked_step(lab_client):
    token, sid, _ = start_lab_session(lab_client)
    assert lab_client.get(f"{API}/sessions/{token}").json()["kind"] == "action"
    offered = lab_client.get(f"/admin/lab/{sid}/status.json").json()["next_actions"]
    key = offered[0]
    with lab_client.app.state.sessionmaker() as db:
        command = steps.enter_action(db, sid, key, OPERATOR)
        db.execute(update(LabCommand).where(LabCommand.uid == command.uid)
                   .values(status="failed", reason="gripper slipped"))
        db.commit()
        steps.correct(db, sid, "no_effect", OPERATOR)
        corrected = pending_of(session_by_token(db, token))
        db.rollback()
    assert corrected.robot_blocked and corrected.lab_correction["what"] == "no_effect"

    shown = lab_client.get(f"{API}/sessions/{token}")  # the participant's screen
    assert shown.status_code == 200 and shown.json()["kind"] == "feedback"
    console = lab_client.get(f"/admin/lab/{sid}/status.json")
    assert console.status_code == 200 and console.json()["step"]["correction"] == "no_effect"

    with lab_client.app.state.sessionmaker() as db:
        steps.close_step(db, sid, OPERATOR)
        step = db.scalars(select(Step).where(Step.session_id == sid)).one()
        assert (step.robot_blocked, step.state_after) == (True, corrected.state_after)
        assert pending_of(session_by_token(db, token)) is None
