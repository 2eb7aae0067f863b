"""Bots complete whole Study A / Study B sessions; every stored row matches what they submitted."""

from __future__ import annotations

import time

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import models as m
from tests.bots import Bot, run_session


def wait_updates_done(app, session_id: int, timeout: float = 30.0) -> list[m.LearnerUpdate]:
    """All learner updates of a session, once the worker has finished them."""
    deadline = time.monotonic() + timeout
    while True:
        with app.state.sessionmaker() as db:
            rows = db.scalars(select(m.LearnerUpdate).where(
                m.LearnerUpdate.session_id == session_id).order_by(m.LearnerUpdate.id)).all()
        if all(r.status == "done" for r in rows) or time.monotonic() > deadline:
            return rows
        time.sleep(0.05)


def check_stored(app, record, study_id: str) -> None:
    """Compare the DB rows of `record`'s session with the bot's submissions."""
    with app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == record.token)).one()
        version = db.get(m.StudyVersion, sess.study_version_id)
        assert version.study_id == study_id
        assert sess.status == "completed"
        assert sess.completion_code == record.final["context"]["completion_code"]
        consent = db.scalars(select(m.Consent).where(m.Consent.session_id == sess.id)).one()
        assert consent.version == record.of_kind("consent")[0].context["consent_version"]
        demo = dict(db.execute(select(m.Demographic.field, m.Demographic.value)
                               .where(m.Demographic.session_id == sess.id)).all())
        sent = record.of_kind("demographics")[0].payload
        assert demo == {k: str(v) for k, v in sent.items()}
        assignment = db.scalars(select(m.Assignment)
                                .where(m.Assignment.session_id == sess.id)).one()
        episodes = db.scalars(select(m.Episode).where(m.Episode.session_id == sess.id)
                              .order_by(m.Episode.block_index, m.Episode.episode_index)).all()
        task_episodes = [e for e in episodes if not e.practice]
        assert [e.domain for e in task_episodes] == [
            b["domain"] for b in assignment.plan if not b["practice"]
            for _ in b["initial_states"]]
        initial = db.scalars(select(m.BeliefSnapshot.block_index).where(
            m.BeliefSnapshot.session_id == sess.id, m.BeliefSnapshot.phase == "initial")).all()
        assert sorted(initial) == [b["index"] for b in assignment.plan]  # reset per block
        for block in assignment.plan:
            states = [e.initial_state_id for e in episodes if e.block_index == block["index"]]
            assert states == block["initial_states"]
            assert len(set(states)) == len(states)  # drawn without replacement
        prefs = [s.payload["option"] for s in record.of_kind("preference")]
        assert [e.true_option for e in task_episodes if e.true_option] and \
            set(e.true_option for e in task_episodes) <= set(prefs)
        steps = db.scalars(select(m.Step).where(m.Step.session_id == sess.id)
                           .order_by(m.Step.id)).all()
        actions, feedbacks = record.of_kind("action"), record.of_kind("feedback")
        assert len(steps) == len(actions) == len(feedbacks)
        assert sum(e.steps_done for e in episodes) == len(steps)
        for step, act, fb in zip(steps, actions, feedbacks, strict=True):
            _check_step(db, step, act, fb)
        surveys = dict(db.execute(select(m.SurveyAnswer.question, m.SurveyAnswer.value)
                                  .where(m.SurveyAnswer.session_id == sess.id)).all())
        sent = {}
        for kind in ("post_study", "comparison"):
            for sub in record.of_kind(kind):
                sent.update({k: str(v) for k, v in sub.payload.items() if v not in ("", None)})
        assert surveys == sent
        events = db.scalar(select(func.count()).select_from(m.Event)
                           .where(m.Event.session_id == sess.id))
        quiz = record.of_kind("quiz")
        # a submit event per submission, start, assign (at consent), [beta fit], complete,
        # one attempt event per quiz answer, one per round end
        assert events == len(record.submissions) + 2 + (1 if sess.fitted_beta else 0) + 1 + \
            len(quiz) + len(episodes)
        attempts = db.scalars(select(m.Event.data).where(
            m.Event.session_id == sess.id, m.Event.kind == "quiz").order_by(m.Event.id)).all()
        assert [a["answer"] for a in attempts] == [q.payload["answer"] for q in quiz]
        ends = db.scalars(select(m.Event.data).where(
            m.Event.session_id == sess.id, m.Event.kind.in_(("round_done", "task_done")))
            .order_by(m.Event.id)).all()
        assert [(e["episode_id"], e["steps"]) for e in ends] == \
            [(e.id, e.steps_done) for e in episodes]
        session_id = sess.id
    updates = wait_updates_done(app, session_id)
    assert [(u.status, u.error) for u in updates] == [("done", None)] * len(steps)
    with app.state.sessionmaker() as db:
        any_derived = False
        for upd in updates:
            phases = sorted(db.scalars(select(m.BeliefSnapshot.phase)
                                       .where(m.BeliefSnapshot.update_id == upd.id)).all())
            assert phases == ["after", "before"]
            derived = db.scalars(select(m.DerivedLabel).where(
                m.DerivedLabel.update_id == upd.id)).all()
            assert {d.model for d in derived} <= {upd.implication}
            any_derived = any_derived or bool(derived)
        assert any_derived


def _check_step(db, step, act, fb) -> None:
    ctx = fb.context
    assert step.human_action == act.payload["action"] == ctx["human_action"]["key"]
    assert step.robot_action == ctx["robot_action"]["key"]
    assert step.robot_blocked == ctx["robot_blocked"]
    assert step.state_before == act.context["state"]
    assert step.state_after == ctx["state_after"]
    assert step.human_action in step.human_feasible
    assert step.robot_action in step.robot_feasible
    assert np.isclose(sum(step.robot_probs), 1.0)
    assert len(step.robot_probs) == len(step.robot_feasible)
    assert step.client_time_action == act.payload["client_time"]
    assert step.client_time_feedback == fb.payload["client_time"]
    given = db.scalars(select(m.ExplicitFeedback.accepted)
                       .where(m.ExplicitFeedback.step_id == step.id)).all()
    expected = [] if fb.payload["feedback"] is None else [fb.payload["feedback"] == "accept"]
    assert given == expected
    labels = {(a, k): v for a, k, v in db.execute(
        select(m.UnchosenLabel.agent, m.UnchosenLabel.action_key, m.UnchosenLabel.accepted)
        .where(m.UnchosenLabel.step_id == step.id)).all()}
    sent = {("robot", k): v for k, v in fb.payload["robot_labels"].items()}
    sent.update({("human", k): v for k, v in fb.payload["human_labels"].items()})
    assert labels == sent
    if ctx["label_unchosen"]:
        assert {k for a, k in labels if a == "robot"} == \
            set(step.robot_feasible) - {step.robot_action}


@pytest.mark.parametrize("simulated", [True, False], ids=["simulated", "random"])
def test_study_a_session_is_stored_exactly(app_client, simulated):
    record = run_session(app_client, "test_a", Bot(np.random.default_rng(7), simulated=simulated),
                         recruitment={"PROLIFIC_PID": "p-1", "STUDY_ID": "s", "SESSION_ID": "x"})
    assert record.final["kind"] == "complete"
    check_stored(app_client.app, record, "test_a")
    with app_client.app.state.sessionmaker() as db:
        ids = dict(db.execute(select(m.RecruitmentId.name, m.RecruitmentId.value)).all())
    assert ids == {"PROLIFIC_PID": "p-1", "STUDY_ID": "s", "SESSION_ID": "x"}


def test_study_b_session_is_stored_exactly(app_client):
    if "test_b" not in app_client.app.state.studies:
        pytest.skip("the pizza domain has not landed yet")
    record = run_session(app_client, "test_b", Bot(np.random.default_rng(3), simulated=True))
    kinds = [s.kind for s in record.submissions]
    assert kinds.index("practice_intro") < kinds.index("condition_intro") < kinds.index(
        "comparison")
    assert kinds.count("condition_intro") == 2 and kinds.count("preference") == 1
    assert any(s.payload["feedback"] is None for s in record.of_kind("feedback"))
    check_stored(app_client.app, record, "test_b")
    with app_client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession)).one()
        assert set(sess.fitted_beta) == {"beta_imp", "beta_exp"}
        configs = db.scalars(select(m.LearnerUpdate.config)).all()
    # β fitted in practice is used by every later (non-practice) update
    assert configs[-1]["beta_imp"] == pytest.approx(sess.fitted_beta["beta_imp"])
    assert configs[-1]["beta_exp"] == pytest.approx(sess.fitted_beta["beta_exp"])
