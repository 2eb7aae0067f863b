"""Which stored state an image reference names, and which moves its picture marks.

``e<episode>t<t>``: the state before step t, untagged (the action page and the feedback page's
"Before" show it, so both are the same bytes). ``e<episode>m<t>``: the state after step t with
that step's moves marked ("After"): each agent's moved items, and the item the robot reached
for when it gave way (``blocked:<item>``). ``r<k>``: who reaches which place in the study's
task k (its first initial state, the places tinted; the instructions page); ``b<k>``: the table
block k of the plan starts from (the preference page). Issue 23.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any

from sqlalchemy import Engine, Select, Text, and_, bindparam, cast, select
from sqlalchemy.orm import Session

from app.db.engine import READ_ONLY, read_only
from app.db.models import Assignment, Episode, Step, StudySession
from app.domains import get_domain
from app.domains.common_scene import REACH_MARK
from app.study.errors import FlowError
from app.study.pending import PendingStep, pending_of
from app.study.sessions import _token_shaped, session_by_token, session_config

_REF = re.compile(r"^e(\d{1,12})([tm])(\d{1,6})$")
_TASK_REF = re.compile(r"^([rb])(\d{1,3})$")  # who reaches what in task k; block k's first table
_CLIP_REF = re.compile(r"^e(\d{1,12})t(\d{1,6})$")  # the clip of the step that led to state t


def image_state(db: Session, token: str, ref: str) -> tuple[str, dict[str, Any], tuple]:
    """(domain, state dict, highlight) of image `ref` of the token's session; 404 otherwise.

    A step picture (``e<episode>t<t>``, ``e<episode>m<t>``) is read in one statement of only
    the columns it needs, its JSON decoded and its marks computed once per content in this
    process (`_json`, `_stored_marks`): a participant's GET of a picture pays the access
    check, not the decoding (issue 26). The state dict returned is shared: read it, never
    change it.
    """
    step = _step_ref(token, ref)
    if step is None:  # a task picture, or no picture: the general reading
        return _image_state(db, ref, lambda: session_by_token(db, token))
    return _picture(_reading(db, lambda: db.execute(_FACTS, step).first()), step)


def read_image_state(engine: Engine, sessions: Callable[[], Session], token: str,
                     ref: str) -> tuple[str, dict[str, Any], tuple]:
    """`image_state` for the picture GET: a step picture on a reader connection of its own
    (no ORM session: three statements, BEGIN, the read, ROLLBACK), a task picture in a
    session from `sessions`."""
    step = _step_ref(token, ref)
    if step is None:
        with sessions() as db:
            return _image_state(db, ref, lambda: session_by_token(db, token))
    with engine.connect() as conn:  # a reader: never the write lock (SQLite)
        row = conn.execution_options(**{READ_ONLY: True}).execute(_FACTS, step).first()
    return _picture(row, step)


def _step_ref(token: str, ref: str) -> dict[str, Any] | None:
    """The parameters of `_FACTS` for a step picture `ref`; None for any other ref; 404 for a
    token no session can have."""
    match = _REF.match(ref)
    if match is None:
        return None
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    marked, t = match[2] == "m", int(match[3])
    return {"token": token, "episode": int(match[1]), "t": t, "marked": marked,
            "step": t if marked else t - 1}


def _picture(row: Any, step: dict[str, Any]) -> tuple[str, dict[str, Any], tuple]:
    """What `_image_state` finds, from the facts row: the same 404s in the same order."""
    if row is None:
        raise FlowError(404, "unknown session")
    episode_id, t = step["episode"], step["t"]
    found = None if row.steps_done is None else (
        _moves_from(row, episode_id, t) if step["marked"] else _before_from(row, episode_id, t))
    if found is None:
        raise FlowError(404, "unknown image")
    return row.domain, found[0], found[1]


def _facts(previous: bool = False) -> Select:
    """One row for (token, episode, step index): the episode's columns a picture needs (NULL
    when it is not the session's), the session's pending step and that stored step, JSON
    columns as their text (decoded only on a memo miss); with `previous`, whether the step
    before it is stored too (a clip's Before picture)."""
    sess, ep, step = StudySession.__table__, Episode.__table__, Step.__table__
    joined = (sess.outerjoin(ep, and_(ep.c.id == bindparam("episode"),
                                      ep.c.session_id == sess.c.id))
              .outerjoin(step, and_(step.c.episode_id == ep.c.id,
                                    step.c.t == bindparam("step"))))
    columns = [ep.c.domain, ep.c.steps_done, cast(sess.c.pending, Text).label("pending"),
               cast(ep.c.initial_state, Text).label("initial_state"),
               cast(ep.c.current_state, Text).label("current_state"),
               cast(step.c.state_before, Text).label("state_before"),
               cast(step.c.state_after, Text).label("state_after"),
               step.c.human_action, step.c.robot_action, step.c.robot_blocked]
    if previous:
        prev = Step.__table__.alias("previous")
        joined = joined.outerjoin(prev, and_(prev.c.episode_id == ep.c.id,
                                             prev.c.t == bindparam("previous")))
        columns.append(prev.c.id.label("previous_id"))
    return select(*columns).select_from(joined).where(sess.c.token == bindparam("token"))


_FACTS, _CLIP_FACTS = _facts(), _facts(previous=True)
MEMO = 1024  # decoded JSON values and marks kept per process, each (a few MB in all)


@lru_cache(maxsize=MEMO)
def _json(text: str | None) -> Any:
    """A JSON column's value from its text (shared by every caller: never changed)."""
    return None if text is None else json.loads(text)


def forget_memos() -> None:
    """Empty this process's memo of decoded states and marks (a bench's cold start, tests)."""
    for memo in (_json, _stored_marks, _pending_marks):
        memo.cache_clear()


def _pending_in(row: Any) -> PendingStep | None:
    data = _json(row.pending)
    return PendingStep(**data) if data else None


def _before_from(row: Any, episode_id: int, t: int) -> tuple[dict, tuple] | None:
    """`_state_before` from the facts row (its step is step t - 1)."""
    pending = _pending_in(row)
    if pending and pending.is_step(episode_id, t - 1):
        return pending.state_after, ()
    if t > row.steps_done:
        return None
    if t == row.steps_done:
        return _json(row.current_state), ()
    if t == 0:
        return _json(row.initial_state), ()
    return None if row.state_after is None else (_json(row.state_after), ())


def _moves_from(row: Any, episode_id: int, t: int) -> tuple[dict, tuple] | None:
    """`_moves_of` from the facts row (its step is step t)."""
    pending = _pending_in(row)
    if pending and pending.is_step(episode_id, t):
        return pending.state_after, _pending_marks(row.domain, row.current_state, row.pending)
    if t >= row.steps_done or row.state_after is None:
        return None
    return _json(row.state_after), _stored_marks(
        row.domain, row.state_before, row.state_after, row.human_action, row.robot_action,
        bool(row.robot_blocked))


@lru_cache(maxsize=MEMO)
def _stored_marks(domain: str, before: str, after: str, human: str, robot: str,
                  blocked: bool) -> tuple[str, ...]:
    """`marks` of a stored step, by its columns' text (the same step content, the same marks)."""
    return marks(domain, _json(before), {"robot_action": robot, "human_action": human,
                                         "robot_blocked": blocked, "state_after": _json(after)})


@lru_cache(maxsize=MEMO)
def _pending_marks(domain: str, current: str, pending: str) -> tuple[str, ...]:
    """`marks` of a pending step, by the text of the state it starts from and of the step."""
    return marks(domain, _json(current), PendingStep(**_json(pending)).moves())


def session_image_state(db: Session, session_id: int,
                        ref: str) -> tuple[str, dict[str, Any], tuple]:
    """The same for a session named by its id (the admin pages: no participant token)."""
    def load() -> StudySession:
        sess = db.get(StudySession, session_id, populate_existing=True)
        if sess is None:
            raise FlowError(404, "unknown session")
        return sess

    return _image_state(db, ref, load)


def _image_state(db: Session, ref: str, load) -> tuple[str, dict[str, Any], tuple]:  # noqa: ANN001
    if _TASK_REF.match(ref):
        found = _reading(db, lambda: _task_image(db, ref, load()))
        if found is None:
            raise FlowError(404, "unknown image")
        return found
    match = _REF.match(ref)
    if match is None:
        raise FlowError(404, "unknown image")
    episode_id, marked, t = int(match[1]), match[2] == "m", int(match[3])

    def read():
        sess = load()
        ep = db.get(Episode, episode_id)
        if ep is None or ep.session_id != sess.id:
            raise FlowError(404, "unknown image")
        return ep, _moves_of(db, sess, ep, t) if marked else _state_before(db, sess, ep, t)

    ep, found = _reading(db, read)
    if found is None:
        raise FlowError(404, "unknown image")
    return ep.domain, found[0], found[1]


def _task_image(db: Session, ref: str, sess: StudySession
                ) -> tuple[str, dict[str, Any], tuple] | None:
    """(domain, a task's first table, marks) of a ``r<k>`` or ``b<k>`` reference; None when
    the session's study has no task k, or its plan no block k."""
    match = _TASK_REF.match(ref)
    assert match is not None
    k = int(match[2])
    if match[1] == "r":
        tasks = session_config(db, sess).tasks
        if k >= len(tasks):
            return None
        domain, which, marks_ = tasks[k].domain, tasks[k].initial_states[0], (REACH_MARK,)
    else:
        plan = db.scalars(select(Assignment.plan).where(Assignment.session_id == sess.id)).first()
        if plan is None or k >= len(plan):
            return None
        domain, which, marks_ = plan[k]["domain"], plan[k]["initial_states"][0], ()
    dom = get_domain(domain)
    return domain, dom.state_to_dict(dom.initial_state(which)), marks_


def _reading(db: Session, read):
    """`read()` in one read-only transaction (committed, or rolled back when it raises)."""
    try:
        read_only(db)
        found = read()
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return found


# (domain, the step as ``ClipStep.of`` reads it, the Before picture's tags, the After's)
Clip = tuple[str, dict[str, Any], tuple, tuple]


def clip_step(db: Session, token: str, ref: str) -> Clip:
    """(domain, the step that led to image `ref`, Before and After tags) of the token's session.

    The step is what ``ClipStep.of`` reads (states and actions as stored); 404 when `ref` names
    no step (t = 0, a step not yet submitted, another session's episode).
    """
    parsed = clip_ref(ref)
    if parsed is None:
        raise FlowError(404, "unknown clip")
    episode_id, t = parsed
    found = _reading(db, lambda: _step_into(db, session_by_token(db, token), episode_id, t))
    if found is None:
        raise FlowError(404, "unknown clip")
    return found


def read_clip_step(engine: Engine, token: str, ref: str) -> Clip:
    """`clip_step` for the clip GET: one read on a reader connection of its own (no ORM
    session), the step's JSON and marks memoised by content as for pictures."""
    parsed = clip_ref(ref)
    if parsed is None:
        raise FlowError(404, "unknown clip")
    if not _token_shaped(token):
        raise FlowError(404, "unknown session")
    episode_id, t = parsed
    with engine.connect() as conn:  # a reader: never the write lock (SQLite)
        row = conn.execution_options(**{READ_ONLY: True}).execute(
            _CLIP_FACTS, {"token": token, "episode": episode_id, "step": t - 1,
                          "previous": t - 2}).first()
    if row is None:
        raise FlowError(404, "unknown session")
    found = None if row.steps_done is None else _clip_from(row, episode_id, t)
    if found is None:
        raise FlowError(404, "unknown clip")
    return found


def _clip_from(row: Any, episode_id: int, t: int) -> Clip | None:
    """`_step_into` from the clip facts row (its step is step t - 1, its previous t - 2)."""
    pending = _pending_in(row)
    before = t - 1  # the clip's Before picture: state t - 1, untagged
    has_before = ((pending is not None and pending.is_step(episode_id, before - 1))
                  or before == row.steps_done or (before < row.steps_done
                                                  and (before == 0
                                                       or row.previous_id is not None)))
    after = _moves_from(row, episode_id, t - 1)
    if not has_before or after is None:
        return None
    if pending and pending.is_step(episode_id, t - 1):
        step = {"state_before": _json(row.current_state), **pending.moves()}
    else:
        step = {"state_before": _json(row.state_before), "state_after": after[0],
                "robot_action": row.robot_action, "human_action": row.human_action,
                "robot_blocked": bool(row.robot_blocked)}
    return row.domain, step, (), after[1]


def clip_ref(ref: str) -> tuple[int, int] | None:
    """(episode_id, t) of the image `ref` a clip leads to, or None when it names no step."""
    match = _CLIP_REF.match(ref)
    return (int(match[1]), int(match[2])) if match and int(match[2]) >= 1 else None


def stored_clip_step(db: Session, session_id: int, episode_id: int, t: int) -> Clip | None:
    """`clip_step` by ids, for the admin pages and the CLI (no participant token)."""
    sess = db.get(StudySession, session_id)
    return None if sess is None else _step_into(db, sess, episode_id, t)


def pending_clip(db: Session, sess: StudySession) -> Clip | None:
    """The clip of the step `sess` has just decided, from the row in hand (the submission that
    decided it starts its render without reading the step back)."""
    pending = pending_of(sess)
    return None if pending is None else _step_into(db, sess, pending.episode_id, pending.t + 1)


def _step_into(db: Session, sess: Any, episode_id: int, t: int):
    ep = db.get(Episode, episode_id)
    if ep is None or ep.session_id != sess.id or t < 1:
        return None
    # the clip runs from the untagged Before picture to the After picture with this step's marks
    before, after = _state_before(db, sess, ep, t - 1), _moves_of(db, sess, ep, t - 1)
    if before is None or after is None:
        return None
    pending = pending_of(sess)
    if pending and pending.is_step(ep.id, t - 1):
        step = {"state_before": ep.current_state, **pending.moves()}
    else:
        row = db.scalars(select(Step).where(Step.episode_id == ep.id, Step.t == t - 1)).first()
        if row is None:
            return None
        step = {"state_before": row.state_before, "state_after": row.state_after,
                "robot_action": row.robot_action, "human_action": row.human_action,
                "robot_blocked": row.robot_blocked}
    return ep.domain, step, before[1], after[1]


def _state_before(db: Session, sess: Any, ep: Episode, t: int):
    """(state before step t, no marks): the current state, the pending after, or a step's."""
    pending = pending_of(sess)
    if pending and pending.is_step(ep.id, t - 1):
        return pending.state_after, ()
    if t > ep.steps_done:
        return None
    if t == ep.steps_done:
        return ep.current_state, ()
    if t == 0:
        return ep.initial_state, ()
    step = _step(db, ep, t - 1)
    return None if step is None else (step.state_after, ())


def _moves_of(db: Session, sess: Any, ep: Episode, t: int):
    """(state after step t, the marks of step t's moves): pending or stored step t."""
    pending = pending_of(sess)
    if pending and pending.is_step(ep.id, t):
        return pending.state_after, marks(ep.domain, ep.current_state, pending.moves())
    step = _step(db, ep, t) if t < ep.steps_done else None
    if step is None:
        return None
    done = {"robot_action": step.robot_action, "human_action": step.human_action,
            "robot_blocked": step.robot_blocked, "state_after": step.state_after}
    return step.state_after, marks(ep.domain, step.state_before, done)


def _step(db: Session, ep: Episode, t: int) -> Step | None:
    return db.scalars(select(Step).where(Step.episode_id == ep.id, Step.t == t)).first()


def marks(domain: str, before: dict, step: dict) -> tuple[str, ...]:
    """Highlight entries of one step: ``human:<item>``, ``robot:<item>``, ``blocked:<item>``.

    The human's moves are what the human's action alone does to `before` (the domain's own
    step with the robot waiting); whatever else changed was the robot's. A blocked robot moved
    nothing: the item its action names (the one the human took, or the one in its hand) is
    marked as given way.
    """
    dom = get_domain(domain)
    state = dom.state_from_dict(before)
    human_only = dom.step_outcome(state, "WAIT", step["human_action"])[0]
    after = dom.state_from_dict(step["state_after"])
    human = _moved(state, human_only)
    robot = _moved(human_only, after)
    tags = [f"human:{i}" for i in sorted(human)] + [f"robot:{i}" for i in sorted(robot - human)]
    if step.get("robot_blocked"):
        named = [i for i in _items(state) if _names(step["robot_action"], i)]
        reached = [i for i in named if i in human] or named
        tags += [f"blocked:{i}" for i in reached[:1]]
    return tuple(tags)


def _moved(before, after) -> set[str]:
    """Items whose location differs between two states."""
    return {item for item, _ in set(_places(before)) ^ set(_places(after))}


def _places(state) -> list[tuple[str, str]]:
    return [(item, loc) for loc, items in state.locations for item in items]


def _items(state) -> list[str]:
    return [item for _, items in state.locations for item in items]


def _names(key: str, item: str) -> bool:
    """Whether action `key` names `item` by instance (``cheese3``) or by kind (``cheese``)."""
    parts = key.split()
    return len(parts) == 3 and (parts[1] == item or parts[1] == item.rstrip("0123456789"))
