"""What a submission reads (issue 26): the page it answers with is built from the rows its own
transaction loaded, the plan is cached per process only once committed, and a step's two
submissions run a bounded number of statements (before: 13 and 20 on SQLite, BEGINs aside)."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import pytest
from sqlalchemy import create_engine, event, select
from sqlalchemy.orm import Session

from app.db import models as m
from app.study import sessions
from app.study.sessions import plan_of
from tests.bots import API, Bot, start, submit

# a step's statements, BEGIN and COMMIT aside (both databases): before issue 26's cut the action
# ran 13 (SQLite) / 10 (PostgreSQL), the feedback 13-20 (one insert per unchosen label on SQLite)
ACTION_STATEMENTS = 7
FEEDBACK_STATEMENTS = 9


@contextmanager
def statements(app) -> Iterator[list[str]]:
    """The SQL the request threads send meanwhile (not the learner update worker's), with a
    ``COMMIT`` entry where a transaction committed."""
    seen: list[str] = []
    engine = app.state.engine
    dialect = engine.dialect
    commit = dialect.do_commit

    def mine() -> bool:
        return not threading.current_thread().name.startswith("learner-update")

    def before(_conn, _cursor, statement, *_args) -> None:
        if mine():
            seen.append(" ".join(statement.split()))

    def do_commit(dbapi_connection) -> None:
        if mine():
            seen.append("COMMIT")
        commit(dbapi_connection)

    event.listen(engine, "before_cursor_execute", before)
    dialect.do_commit = do_commit
    try:
        yield seen
    finally:
        event.remove(engine, "before_cursor_execute", before)
        dialect.do_commit = commit


def updates_done(app, token: str, timeout: float = 30.0) -> None:
    """Wait until the session's learner updates have all run (the action then never waits)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with app.state.sessionmaker() as db:
            open_ = db.scalars(select(m.LearnerUpdate.id).join(m.StudySession).where(
                m.StudySession.token == token, m.LearnerUpdate.status != "done")).all()
        if not open_:
            return
        time.sleep(0.02)
    raise AssertionError("learner updates did not finish")


def counted(seen: list[str]) -> list[str]:
    return [s for s in seen if s != "COMMIT" and not s.startswith("BEGIN")]


@pytest.mark.parametrize("study", ["test_a", "test_b"])
def test_the_page_a_submission_answers_is_the_page_a_fresh_read_shows(app_client, study):
    """Every submission of a whole session: its answer equals GET of the current page."""
    bot = Bot(np.random.default_rng(3))
    token, page = start(app_client, study)
    kinds = set()
    while page["kind"] != "complete":
        response = submit(app_client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        kinds.add(page["kind"])
        page = response.json()
        assert app_client.get(f"{API}/sessions/{token}").json() == page, kinds
    assert {"consent", "preference", "action", "feedback", "task_done"} <= kinds


def test_a_step_runs_few_statements_and_none_after_its_commit(app_client):
    """The action and the feedback: bounded statements, one insert of all unchosen labels, and
    nothing read after the commit (a round's end adds its event, the task summary reads the
    rounds); no submission of the session begins a writer after its commit."""
    app = app_client.app
    bot = Bot(np.random.default_rng(5))
    token, page = start(app_client, "test_a")
    steps = 0
    while page["kind"] != "complete":
        if page["kind"] == "action":
            updates_done(app, token)
        with statements(app) as seen:
            response = submit(app_client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        after = seen[len(seen) - seen[::-1].index("COMMIT"):]
        assert not any(s.startswith("BEGIN IMMEDIATE") for s in after), (page["kind"], after)
        if page["kind"] == "action":
            assert len(counted(seen)) <= ACTION_STATEMENTS, seen
            assert after == [], after
        if page["kind"] == "feedback" and response.json()["kind"] == "action":  # mid-round
            steps += 1
            assert len(counted(seen)) <= FEEDBACK_STATEMENTS, "\n".join(s[:90] for s in seen)
            assert after == [], after
            labels = [s for s in seen if s.startswith("INSERT INTO unchosen_labels")]
            assert len(labels) <= 1 and "RETURNING" not in "".join(labels), labels
        page = response.json()
    assert steps > 2


def test_stored_labels_are_those_submitted(app_client):
    """The one insert of a step's unchosen labels stores each label, ids in submission order."""
    token, page = start(app_client, "test_a")
    bot = Bot(np.random.default_rng(2))
    while page["kind"] != "feedback":
        page = submit(app_client, token, page, bot.answer(page)).json()
    payload = bot.answer(page)
    assert submit(app_client, token, page, payload).status_code == 200
    with app_client.app.state.sessionmaker() as db:
        rows = db.execute(select(m.UnchosenLabel.agent, m.UnchosenLabel.action_key,
                                 m.UnchosenLabel.accepted).order_by(m.UnchosenLabel.id)).all()
    sent = [(agent, k, v) for agent in ("robot", "human")
            for k, v in sorted((payload.get(f"{agent}_labels") or {}).items())]
    assert [tuple(r) for r in rows] == sent and sent


def _session(db, token: str) -> m.StudySession:
    return db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()


def test_a_plan_is_cached_only_once_its_transaction_committed(app_client):
    """A plan read in a transaction that rolls back (a consent that failed) is never served:
    the plan committed later is; a committed one is then read from the cache."""
    app = app_client.app
    token, _ = start(app_client, "test_a")  # at consent: no assignment yet
    with app.state.sessionmaker() as db:
        sess = _session(db, token)
        db.add(m.Assignment(session_id=sess.id, cell="rolled back", conditions=[],
                            task_order=[], plan=[{"rolled": "back"}]))
        db.flush()
        assert plan_of(db, sess) == [{"rolled": "back"}]
        db.rollback()
    with app.state.sessionmaker() as db:
        sess = _session(db, token)
        db.add(m.Assignment(session_id=sess.id, cell="kept", conditions=[], task_order=[],
                            plan=[{"kept": True}]))
        db.commit()
        assert plan_of(db, sess) == [{"kept": True}]
        db.commit()
    with app.state.sessionmaker() as db, statements(app) as seen:
        sess = _session(db, token)
        before = len(seen)
        assert plan_of(db, sess) == [{"kept": True}]
        assert len(seen) == before  # from the cache
        db.commit()


def test_the_plan_cache_is_keyed_by_token_too(app_client):
    """A row with the same id and another token (a database recreated under the same engine)
    never gets the cached plan of the first."""
    app = app_client.app
    token, _ = start(app_client, "test_a")
    with app.state.sessionmaker() as db:
        sess = _session(db, token)
        db.add(m.Assignment(session_id=sess.id, cell="c", conditions=[], task_order=[],
                            plan=[{"first": 1}]))
        db.commit()
        assert plan_of(db, sess) == [{"first": 1}]
        db.commit()
        assignment = db.scalars(select(m.Assignment).where(
            m.Assignment.session_id == sess.id)).one()
        assignment.plan = [{"second": 2}]  # (the app never does this: it stands in for a new DB)
        sess.token = "t" * 40
        db.commit()
        assert plan_of(db, sess) == [{"second": 2}]
        db.commit()


def test_a_plan_evicted_by_another_thread_meanwhile_is_still_served(monkeypatch):
    """The plan cache is shared by every request thread: a commit in another thread evicting the
    plan a lookup has just found (the cache full, that plan the oldest) must not fail the lookup
    (it raised KeyError in the submission's transaction: a 500)."""
    engine = create_engine("sqlite://")
    mine, theirs = SimpleNamespace(id=1, token="a" * 40), (2, "b" * 40)

    def commit_theirs() -> None:
        with Session(engine) as other:
            other.info[sessions._READ_PLANS] = {theirs: [{"theirs": True}]}
            sessions._cache_read_plans(other)  # what their after_commit does

    class Racing(OrderedDict):
        def get(self, key, default=None):
            found = super().get(key, default)
            if key == (mine.id, mine.token):  # the other thread's commit comes now
                other = threading.Thread(target=commit_theirs)
                other.start()
                other.join(timeout=1.0)
            return found

    monkeypatch.setattr(sessions, "PLAN_CACHE_SIZE", 1)
    monkeypatch.setitem(sessions._PLANS, engine, Racing({(mine.id, mine.token): [{"mine": 1}]}))
    try:
        with Session(engine) as db:
            assert plan_of(db, mine) == [{"mine": 1}]
        deadline = time.monotonic() + 5
        while theirs not in sessions._PLANS[engine] and time.monotonic() < deadline:
            time.sleep(0.01)
        assert theirs in sessions._PLANS[engine]  # their commit did go in, after the lookup
    finally:
        engine.dispose()


@pytest.mark.parametrize("domain", ["sandwich", "block_sorting", "pizza"])
def test_a_state_in_words_is_the_same_remembered(domain):
    """The step pages' remembered state text equals `state_text` along random walks."""
    from app.domains import get_domain
    from app.domains.feasible import feasible
    from app.study.pages.step import step_state_text
    from app.study.wording import state_text

    dom = get_domain(domain)
    rng = np.random.default_rng(0)
    for state_id in list(dom.initial_state_ids)[:3]:
        state = dom.initial_state(state_id)
        for _ in range(8):
            as_dict = dom.state_to_dict(state)
            assert step_state_text(domain, as_dict) == state_text(domain, as_dict)
            assert step_state_text(domain, as_dict) == state_text(domain, as_dict)  # remembered
            robot, human = (rng.choice([a.key for a in feasible(dom, state, who)])
                            for who in ("robot", "human"))
            state = dom.step_outcome(state, str(robot), str(human))[0]


def test_two_feedbacks_queued_behind_the_session_lock_store_one_step(app_client):
    """A step page's submission reads the episode in its locked statement. On PostgreSQL one that
    waited for the lock gets the session row as committed meanwhile but the episode (and the
    block's earlier steps) as they were before the wait: the position check must refuse it before
    the episode is used. Two identical feedbacks held behind a third lock: one step, one stale."""
    from app.study import flow

    app = app_client.app
    bot = Bot(np.random.default_rng(5))
    token, page = start(app_client, "test_a")
    while page["kind"] != "feedback":
        page = submit(app_client, token, page, bot.answer(page)).json()
    payload = bot.answer(page)
    results: list[str] = []

    def feedback() -> None:
        with app.state.sessionmaker() as db:
            try:
                flow.apply(db, token, page["position"], "feedback", payload)
                results.append("stored")
            except flow.StaleSubmission:
                results.append("stale")

    with app.state.sessionmaker() as holder:
        holder.execute(select(m.StudySession.id).where(m.StudySession.token == token)
                       .with_for_update())  # (SQLite: this transaction is BEGIN IMMEDIATE)
        threads = [threading.Thread(target=feedback) for _ in range(2)]
        for thread in threads:
            thread.start()
        time.sleep(1.0)  # both wait for the lock
        holder.commit()
    for thread in threads:
        thread.join(60)
    assert sorted(results) == ["stale", "stored"]
    with app.state.sessionmaker() as db:
        sess = _session(db, token)
        episode = db.scalars(select(m.Episode).where(m.Episode.session_id == sess.id)
                             .order_by(m.Episode.id.desc())).first()
        steps = db.scalars(select(m.Step).where(m.Step.episode_id == episode.id)).all()
    assert sess.position == page["position"] + 1
    assert len(steps) == episode.steps_done == 1
    assert app_client.get(f"{API}/sessions/{token}").json()["position"] == sess.position


def test_a_submission_answers_the_bytes_its_response_model_gave(app_client, monkeypatch):
    """The submit route encodes its page itself: the body is byte for byte what FastAPI made of
    the returned PageOut (`response_model`: validated, then dumped by its TypeAdapter)."""
    from pydantic import TypeAdapter

    from app.web import api

    shown: list = []
    answer = api.flow.answer

    def recorded(*args, **kwargs):
        result = answer(*args, **kwargs)
        shown.append(result[0])
        return result

    monkeypatch.setattr(api.flow, "answer", recorded)
    adapter = TypeAdapter(api.PageOut)
    bot = Bot(np.random.default_rng(4))
    token, page = start(app_client, "test_a")
    while page["kind"] != "complete":
        response = submit(app_client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        assert response.headers["content-type"] == "application/json"
        value = adapter.validate_python(api.page_out(shown[-1]))
        assert response.content == adapter.dump_json(value, by_alias=True)
        page = response.json()


def test_each_submission_logs_its_event_in_order(app_client):
    """Every accepted submission's event (a plain insert, or an ORM row when the submission
    added others): one each, ids in the order submitted, naming the page that came next; a
    round's end logs its own event first (the order the unit of work always inserted them)."""
    bot = Bot(np.random.default_rng(6))
    token, page = start(app_client, "test_a")
    submitted: list[tuple[str, int, str]] = []
    while page["kind"] != "complete":
        response = submit(app_client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        following = response.json()
        submitted.append((f"submit:{page['kind']}", page["position"], following["kind"]))
        page = following
    with app_client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()
        events = db.scalars(select(m.Event).where(m.Event.session_id == sess.id,
                                                  m.Event.kind.startswith("submit:"))
                            .order_by(m.Event.id)).all()
        assert [(e.kind, e.position, e.data["next"]) for e in events] == submitted
        every = db.scalars(select(m.Event).where(m.Event.session_id == sess.id)
                           .order_by(m.Event.id)).all()
    ends = [i for i, e in enumerate(every) if e.kind in ("round_done", "task_done")]
    assert ends
    for i in ends:
        assert (every[i + 1].kind, every[i + 1].position) == ("submit:feedback",
                                                              every[i].position - 1)
