"""Assignment (made at consent) is balanced over completed + recently active sessions; stale
reservations expire; a start that never consents takes no cell."""

from __future__ import annotations

from collections import Counter
from datetime import timedelta

import numpy as np
from sqlalchemy import select, update

from app.db import models as m
from app.db.base import utcnow
from app.study.assignment import build_plan, cells
from app.study.config import load_study_file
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
