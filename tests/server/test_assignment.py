"""Assignment (made at consent) is balanced over completed + recently active sessions; stale
reservations expire; a start that never consents takes no cell; a concurrent launch (batched
starts, simultaneous consents) stays balanced with one session per recruit."""

from __future__ import annotations

import threading
from collections import Counter
from datetime import timedelta

import numpy as np
from sqlalchemy import func, select, update

from app.db import models as m
from app.db.admin_models import SessionExclusion
from app.db.base import utcnow
from app.study import flow
from app.study.assignment import build_plan, cells
from app.study.config import load_study_file
from app.study.starts import StartRequest, start_many
from tests.bots import Bot, run_session, start, submit
from tests.conftest import SERVER_STUDIES


def cell_counts(app) -> Counter:
    with app.state.sessionmaker() as db:
        return Counter(db.scalars(select(m.Assignment.cell)).all())


def test_cells_of_the_shipped_designs():
    a = load_study_file(SERVER_STUDIES.parent.parent.parent / "studies" / "study_a.toml")[0]
    b = load_study_file(SERVER_STUDIES.parent.parent.parent / "studies" / "study_b.toml")[0]
    assert len(cells(a)) == 4  # 2 conditions x 2 task orders
    assert {c[0] for c in cells(b)} == {("implied", "fixed"), ("fixed", "implied")}


def test_within_plan_reuses_recipes_and_resets_belief_per_condition():
    b = load_study_file(SERVER_STUDIES.parent.parent.parent / "studies" / "study_b.toml")[0]
    plan = build_plan(b, cells(b)[1], np.random.default_rng(0))
    assert [blk["condition"] for blk in plan] == ["practice", "fixed", "implied"]
    assert plan[0]["practice"] and plan[0]["initial_states"] == ["practice"]
    assert plan[1]["initial_states"] == plan[2]["initial_states"]
    assert len(set(plan[1]["initial_states"])) == 2
    assert plan[2]["preference_from"] == 1  # same pizza preference in both conditions


def consented(client, study_id: str) -> str:
    """Start a session and consent (the assignment is made then); its token."""
    token, page = start(client, study_id)
    assert submit(client, token, page, {"consent": True}).status_code == 200
    return token


def test_many_bots_are_balanced(app_client):
    for _ in range(5):
        start(app_client, "test_a")  # never consent: no cell taken
    assert cell_counts(app_client.app) == Counter()
    for _ in range(24):
        consented(app_client, "test_a")
    counts = cell_counts(app_client.app)
    assert len(counts) == 4 and set(counts.values()) == {6}


def test_expired_reservations_do_not_count(app_client):
    app = app_client.app
    for _ in range(4):
        consented(app_client, "test_a")
    # a completed session keeps its cell; abandoned ones past the window free theirs
    done = run_session(app_client, "test_a", Bot(np.random.default_rng(2)))
    with app.state.sessionmaker() as db:
        done_cell = db.scalars(select(m.Assignment.cell).join(
            m.StudySession, m.StudySession.id == m.Assignment.session_id)
            .where(m.StudySession.token == done.token)).one()
        db.execute(update(m.StudySession).where(m.StudySession.status == "active")
                   .values(last_activity=utcnow() - timedelta(hours=3)))
        db.commit()
    new_cells = []
    for _ in range(3):
        token = consented(app_client, "test_a")
        with app.state.sessionmaker() as db:
            new_cells.append(db.scalars(select(m.Assignment.cell).join(
                m.StudySession, m.StudySession.id == m.Assignment.session_id)
                .where(m.StudySession.token == token)).one())
    assert done_cell not in new_cells
    assert len(set(new_cells)) == 3


def test_a_concurrent_launch_is_balanced_with_one_session_per_recruit(app_client):
    """24 recruits each open their link (same SESSION_ID: issue 20) twice at the same moment
    (the starts are batched), then all consent at once: one session per recruit, and the 24
    cells are balanced 6/6/6/6."""
    app = app_client.app
    pids = [f"5f{n:022d}" for n in range(24)]
    barrier = threading.Barrier(len(pids) * 2)
    tokens: dict[str, list[str]] = {pid: [] for pid in pids}

    def open_link(pid: str) -> None:
        barrier.wait()
        tokens[pid].append(start(app_client, "test_a", {"PROLIFIC_PID": pid,
                                                        "SESSION_ID": "5e" + pid[2:]})[0])

    run_threads([lambda pid=pid: open_link(pid) for pid in pids for _ in range(2)])
    assert all(len(set(t)) == 1 and len(t) == 2 for t in tokens.values()), tokens
    with app.state.sessionmaker() as db:
        assert db.scalar(select(func.count()).select_from(m.StudySession)) == len(pids)
        assert db.scalar(select(func.count()).select_from(m.Participant)) == len(pids)
        assert db.scalar(select(func.count()).select_from(m.Event)
                         .where(m.Event.kind == "start")) == len(pids)
    consent_barrier = threading.Barrier(len(pids))

    def consent(token: str) -> None:
        with app.state.sessionmaker() as db:
            page = flow.current_page(db, token)
            consent_barrier.wait()
            flow.submit(db, token, page.position, page.kind, {"consent": True})

    run_threads([lambda t=t[0]: consent(t) for t in tokens.values()])
    counts = cell_counts(app)
    assert len(counts) == 4 and set(counts.values()) == {6}, counts


def test_a_batch_of_starts_answers_each_on_its_own(app_client):
    """One batch: a refused start (unknown study, wrong STUDY_ID) fails alone; the same recruit
    twice in the batch, or again later, gets one session (with its SESSION_ID; the PID alone
    is refused, issue 20)."""
    factory = app_client.app.state.sessionmaker
    pid = {"PROLIFIC_PID": "5f0000000000000000000099", "SESSION_ID": "5e0000000000000000000099"}
    requests = [StartRequest("test_a", pid), StartRequest("nope", {}),
                StartRequest("test_a", {}, "lab-1"), StartRequest("test_a", pid)]
    with factory() as db:
        out = start_many(db, requests)
    assert isinstance(out[1], flow.FlowError) and out[1].status == 404
    assert out[0][0] == out[3][0] and out[0][0] != out[2][0]
    assert out[0][1].kind == out[2][1].kind == "consent"
    with factory() as db:
        again = start_many(db, [StartRequest("test_a", pid),
                                StartRequest("test_a", {"PROLIFIC_PID": pid["PROLIFIC_PID"]})])
        assert again[0][0] == out[0][0]
        assert isinstance(again[1], flow.FlowError) and again[1].status == 409
        assert db.scalar(select(func.count()).select_from(m.StudySession)) == 2


def test_a_batch_stores_what_single_starts_store(app_client):
    """The batch's insert (PostgreSQL: one statement of column arrays) stores each start's
    participant, recruitment ids, session and start event as one start alone does."""
    factory = app_client.app.state.sessionmaker
    recruits = [{"PROLIFIC_PID": f"5f00000000000000000001{i:02d}", "STUDY_ID": "s1",
                 "SESSION_ID": f"x{i}"} for i in range(3)]
    batch = [StartRequest("test_a", r) for r in recruits[:2]] + [
        StartRequest("test_a", {}, "lab-2"), StartRequest("test_a", {}, f"{flow.BOT_LABEL}-7")]
    with factory() as db:
        tokens = [t for t, _ in start_many(db, batch)]
    with factory() as db:
        tokens += [t for t, _ in start_many(db, [StartRequest("test_a", recruits[2])])]
        rows = {}
        for token in tokens:
            sess = db.scalar(select(m.StudySession).where(m.StudySession.token == token))
            person = db.get(m.Participant, sess.participant_id)
            ids = dict(db.execute(select(m.RecruitmentId.name, m.RecruitmentId.value).where(
                m.RecruitmentId.participant_id == person.id)).all())
            events = db.execute(select(m.Event.kind, m.Event.position, m.Event.data,
                                       m.Event.created_at)
                                .where(m.Event.session_id == sess.id)).all()
            assert [(e.kind, e.position, e.data) for e in events] == [
                ("start", 0, {"study_version": sess.study_version_id})]
            assert events[0].created_at == sess.started_at == person.created_at
            assert (sess.status, sess.position, sess.page_kind) == ("active", 0, "consent")
            excluded = db.scalar(select(func.count()).select_from(SessionExclusion)
                                 .where(SessionExclusion.session_id == sess.id))
            rows[token] = (person.label, ids, excluded)
    assert list(rows.values()) == [
        (None, recruits[0], 0), (None, recruits[1], 0), ("lab-2", {}, 0),
        (f"{flow.BOT_LABEL}-7", {}, 1), (None, recruits[2], 0)]


def run_threads(targets) -> None:
    threads = [threading.Thread(target=t) for t in targets]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)


def _cell_of(app, token: str) -> str:
    with app.state.sessionmaker() as db:
        return db.scalars(select(m.Assignment.cell).join(
            m.StudySession, m.StudySession.id == m.Assignment.session_id)
            .where(m.StudySession.token == token)).one()


def test_an_excluded_session_or_a_bot_frees_its_cell_for_the_next_recruit(app_client):
    """Issue 21: the cells balance the analysed sample. Four recruits fill the four cells; the
    last cell's one is excluded, so the next recruit gets that cell (without the rule the tie
    would go to the first cell); a bot takes a cell but holds none."""
    from app.study import assignment

    app = app_client.app
    tokens = [consented(app_client, "test_a") for _ in range(4)]
    order = [_cell_of(app, t) for t in tokens]
    assert len(set(order)) == 4
    with app.state.sessionmaker() as db:
        sid = db.scalar(select(m.StudySession.id).where(m.StudySession.token == tokens[-1]))
        db.add(SessionExclusion(session_id=sid, reason="inattentive", excluded_by="alice"))
        db.commit()
    refill = consented(app_client, "test_a")
    assert _cell_of(app, refill) == order[-1]
    bot, page = start(app_client, "test_a", label="bot:run-0")  # excluded at start (reason bot)
    assert submit(app_client, bot, page, {"consent": True}).status_code == 200
    after_bot = consented(app_client, "test_a")
    assert _cell_of(app, after_bot) == _cell_of(app, bot)
    with app.state.sessionmaker() as db:  # the study file's switches bring the old counts back
        now, window = utcnow(), timedelta(minutes=90)
        assert sum(assignment.cell_counts(db, "test_a", window, now).values()) == 5
        kept = assignment.cell_counts(db, "test_a", window, now, rebalance_excluded=False)
        assert kept[order[-1]] == 2 and sum(kept.values()) == 6
        with_bots = assignment.cell_counts(db, "test_a", window, now, bots_occupy_cells=True)
        assert sum(with_bots.values()) == 6
