"""The step pictures: "Before" is the untagged state the participant chose in; "After" marks
exactly this step's moves (each agent's, and the item the robot gave way on)."""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import get_domain
from app.study.images import marks
from tests.bots import Bot, continue_session, run_session


def _step(domain: str, state, robot: str, human: str) -> dict:
    dom = get_domain(domain)
    after, blocked = dom.step_outcome(state, robot, human)
    return {"robot_action": robot, "human_action": human, "robot_blocked": blocked,
            "state_after": dom.state_to_dict(after)}


def test_marks_name_each_agents_own_move_and_the_item_the_robot_gave_way_on():
    dom = get_domain("block_sorting")
    state = dom.initial_state("1")
    before = dom.state_to_dict(state)
    both = _step("block_sorting", state, "PICK blue_square left", "PICK pink_square mid")
    assert marks("block_sorting", before, both) == ("human:pink_square", "robot:blue_square")
    collide = _step("block_sorting", state, "PICK blue_polygon mid", "PICK blue_polygon mid")
    assert collide["robot_blocked"]
    assert marks("block_sorting", before, collide) == ("human:blue_polygon",
                                                       "blocked:blue_polygon")
    waits = _step("block_sorting", state, "WAIT", "PICK pink_square mid")
    assert marks("block_sorting", before, waits) == ("human:pink_square",)


def test_same_kind_moves_are_told_apart_by_agent():
    """Both agents move a cheese: each is tagged with its own agent (the kind alone cannot)."""
    dom = get_domain("sandwich")
    state = dom.initial_state("1").move("cheese3", "human_hand")
    human = next(a.key for a in dom.feasible_actions(state, "human") if a.verb == "PUT"
                 and a.location == "sandwich")
    step = _step("sandwich", state, "PICK cheese storage", human)
    assert not step["robot_blocked"]
    tags = marks("sandwich", dom.state_to_dict(state), step)
    assert tags == ("human:cheese3", "robot:cheese1")


def _highlight(client, url: str) -> tuple:
    from app.study.images import image_state

    token, ref = url.split("/")[2], url.rsplit("/", 1)[1].removesuffix(".jpg")
    with client.app.state.sessionmaker() as db:
        return image_state(db, token, ref)[2]


def test_before_of_the_next_step_is_the_untagged_state_never_the_last_steps_tags(app_client):
    from app.render import render_jpeg
    from app.render.probe import render_status

    if render_status() != "ok":
        pytest.skip(f"no GL backend: {render_status()}")
    client = app_client
    bot = Bot(np.random.default_rng(3))
    record = run_session(client, "test_a", bot, stop_at="feedback")
    for _ in range(10):  # a step in which something moved, so its After carries tags
        first = record.final["context"]
        if _highlight(client, first["after_image_url"]):
            break
        record = continue_session(client, record, record.final, bot, stop_at="action")
        record = continue_session(client, record, record.final, bot, stop_at="feedback")
    tags = _highlight(client, first["after_image_url"])
    assert tags and all(t.split(":")[0] in ("robot", "human", "blocked") for t in tags)
    after_t = client.get(first["after_image_url"]).content
    record = continue_session(client, record, record.final, bot, stop_at="action")
    action = record.final["context"]
    record = continue_session(client, record, record.final, bot, stop_at="feedback")
    second = record.final["context"]
    assert second["before_image_url"] == action["image_url"]  # one picture, fetched once
    assert _highlight(client, second["before_image_url"]) == ()
    before = client.get(second["before_image_url"]).content
    settings = client.app.state.settings
    untagged = render_jpeg(second["domain"], first["state_after"], settings.render_width,
                           settings.render_height, (), "table")
    assert before == untagged
    assert before != after_t  # the same state, but without step t's "moved" tags


def test_the_instructions_show_who_reaches_what_and_the_preference_page_the_first_table(
        app_client):
    """Issue 23: a who-reaches-what picture per task on the instructions page (its places tinted
    by who reaches them, the same in words in its alt text), and on the preference page the
    table the task starts from; a task the study does not have is a 404."""
    from sqlalchemy import select

    from app.db.models import Assignment, StudySession
    from app.domains.common_scene import REACH_MARK
    from app.study.errors import FlowError
    from app.study.images import image_state

    client = app_client
    bot = Bot(np.random.default_rng(5))
    record = run_session(client, "test_a", bot, stop_at="instructions")
    pictures = record.final["context"]["reach_pictures"]
    assert [p["domain"] for p in pictures] == ["sandwich", "block_sorting"]
    assert "Only the robot reaches: Storage shelf" in pictures[0]["text"]
    assert "You and the robot reach: Middle area" in pictures[1]["text"]
    token = record.token
    with client.app.state.sessionmaker() as db:
        domain, _, marks_ = image_state(db, token, "r1")
        assert (domain, marks_) == ("block_sorting", (REACH_MARK,))
        with pytest.raises(FlowError, match="unknown image"):
            image_state(db, token, "r9")
    record = continue_session(client, record, record.final, bot, stop_at="preference")
    context = record.final["context"]
    assert context["image_url"] == f"/s/{token}/img/b0.jpg"
    with client.app.state.sessionmaker() as db:
        domain, state, marks_ = image_state(db, token, "b0")
        sess = db.scalars(select(StudySession).where(StudySession.token == token)).one()
        plan = db.scalars(select(Assignment.plan).where(Assignment.session_id == sess.id)).one()
    dom = get_domain(plan[0]["domain"])
    assert (domain, marks_) == (plan[0]["domain"], ())
    assert state == dom.state_to_dict(dom.initial_state(plan[0]["initial_states"][0]))
    assert client.get(f"/s/{token}/img/b99.jpg").status_code == 404


def _general(db, token: str, ref: str):
    """The general reading of a picture (whole rows, as the admin pages read it): what the
    lean step picture lookup must agree with."""
    from app.study.errors import FlowError
    from app.study.images import _image_state
    from app.study.sessions import session_by_token

    try:
        return _image_state(db, ref, lambda: session_by_token(db, token))
    except FlowError as exc:
        return exc.status, exc.message


def _lean(client, token: str, ref: str):
    from app.study.errors import FlowError
    from app.study.images import forget_memos, read_image_state

    state = client.app.state
    try:
        return read_image_state(state.engine, state.sessionmaker, token, ref)
    except FlowError as exc:
        return exc.status, exc.message
    finally:
        if ref.endswith("1"):
            forget_memos()  # memo cold and warm alike


def test_a_step_picture_lookup_names_what_the_general_reading_names(app_client):
    """Every ref of a session, at its action page and with a step pending: the same (domain,
    state, marks) or the same 404 as reading the whole rows, for the token's own session and
    none for another session's token; the same for the clip of every step."""
    from sqlalchemy import select

    from app.db.models import Episode, StudySession
    from app.study.images import clip_step, read_clip_step

    client = app_client
    bot = Bot(np.random.default_rng(4))
    mine = run_session(client, "test_a", bot, stop_at="action")
    other = run_session(client, "test_a", Bot(np.random.default_rng(5)), stop_at="action")
    seen = clips = 0
    for stop in ("feedback", "action", "feedback", "action", "feedback"):
        mine = continue_session(client, mine, mine.final, bot, stop_at=stop)
        with client.app.state.sessionmaker() as db:
            sid = db.scalar(select(StudySession.id).where(StudySession.token == mine.token))
            episodes = db.scalars(select(Episode).where(Episode.session_id == sid)).all()
            for ep in episodes:
                for ref in ([f"e{ep.id}t{t}" for t in range(ep.steps_done + 3)]
                            + [f"e{ep.id}m{t}" for t in range(ep.steps_done + 2)]
                            + [f"e{ep.id + 999}t0", f"e{ep.id}x1", "r0", "b0", "r9"]):
                    expected = _general(db, mine.token, ref)
                    assert _lean(client, mine.token, ref) == expected, ref
                    assert _lean(client, other.token, ref) == _general(db, other.token, ref)
                    if ref.startswith("e") and isinstance(expected, tuple) and len(expected) == 3:
                        seen += 1
                        assert _lean(client, other.token, ref) == (404, "unknown image")
                    for token in ("x" * 30, "short"):
                        assert _lean(client, token, ref) == _general(db, token, ref)
                for ref in [f"e{ep.id}t{t}" for t in range(ep.steps_done + 3)] + ["e1m1"]:
                    for token in (mine.token, other.token, "x" * 30):
                        expected = _answer(clip_step, db, token, ref)
                        assert _answer(read_clip_step, client.app.state.engine, token,
                                       ref) == expected, ref
                        clips += len(expected) == 4
    assert seen >= 10  # pending and stored steps, Before and After pictures
    assert clips >= 5  # clips of pending and of stored steps


def _answer(lookup, *args):  # noqa: ANN001
    from app.study.errors import FlowError

    try:
        return lookup(*args)
    except FlowError as exc:
        return exc.status, exc.message


def test_another_sessions_token_or_a_withdrawn_session_gets_the_same_404(app_client):
    """A step picture GET: one read (BEGIN, the SELECT, ROLLBACK on SQLite); another session's
    token, an unknown token or ref, and the session's own token once the session is withdrawn
    all answer 404 as before, though the picture's lookup was made before."""
    from sqlalchemy import event, select

    from app.admin.withdraw import withdraw_session
    from app.db.models import StudySession
    from app.study.images import read_image_state

    client = app_client
    bot = Bot(np.random.default_rng(3))
    record = run_session(client, "test_a", bot, stop_at="feedback")
    other = run_session(client, "test_a", Bot(np.random.default_rng(6)), stop_at="action")
    ctx = record.final["context"]
    refs = [ctx[k].rsplit("/", 1)[1].removesuffix(".jpg")
            for k in ("before_image_url", "after_image_url")]
    state = client.app.state
    ran: list[str] = []
    event.listen(state.engine, "before_cursor_execute", lambda *a: ran.append(a[2]))
    event.listen(state.engine, "rollback", lambda *a: ran.append("rollback"))
    event.listen(state.engine, "commit", lambda *a: ran.append("commit"))
    for ref in refs:
        ran.clear()
        read_image_state(state.engine, state.sessionmaker, record.token, ref)
        if state.engine.dialect.name == "sqlite":
            assert [s.split()[0] for s in ran] == ["BEGIN", "SELECT", "rollback"]
        else:
            assert [s.split()[0] for s in ran] == ["SELECT", "rollback"]
    for token, ref, detail in [(other.token, refs[0], "unknown image"),
                               (other.token, refs[1], "unknown image"),
                               ("y" * 43, refs[0], "unknown session"),
                               (record.token, "e99999t0", "unknown image"),
                               (record.token, "e1t0x", "unknown image")]:
        answer = client.get(f"/s/{token}/img/{ref}.jpg")
        assert (answer.status_code, answer.json()["detail"]) == (404, detail)
    with state.sessionmaker() as db:
        withdraw_session(db, db.scalar(select(StudySession.id)
                                       .where(StudySession.token == record.token)))
        db.commit()
    for ref in refs:
        answer = client.get(f"/s/{record.token}/img/{ref}.jpg")
        assert (answer.status_code, answer.json()["detail"]) == (404, "unknown session")
