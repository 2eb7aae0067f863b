"""Block and episode transitions: which page comes next when a task, round or intro ends.

Each sets the session's next `page_kind` (and creates the episode a round plays in); they are
called by the page kinds' submissions (app.study.pages) and write in the caller's transaction.
"""

from __future__ import annotations

from datetime import timedelta

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.models import Assignment, Episode, Event, Study, StudySession
from app.domains import get_domain, get_plugin
from app.study import assignment, beliefs, completion
from app.study.config import StudyConfig
from app.study.sessions import keep_episode, plan_of


def assign(db: Session, sess: StudySession, cfg: StudyConfig, position: int) -> None:
    """The balanced cell and plan of a session that has just consented (once).

    Runs under a lock of the study row (PostgreSQL; SQLite's write lock serialises anyway) so
    that concurrent consents see each other's cells. The lock is held until the commit, so the
    caller flushes everything else first: under it run only the count and two inserts."""
    db.execute(select(Study.id).where(Study.id == cfg.id).with_for_update())
    if db.scalar(select(Assignment.id).where(Assignment.session_id == sess.id)) is not None:
        return  # assigned at start by an earlier version of the server
    now = utcnow()
    counts = assignment.cell_counts(db, cfg.id, timedelta(minutes=cfg.reservation_minutes), now,
                                    cfg.rebalance_excluded, cfg.bots_occupy_cells)
    cell = assignment.choose_cell(cfg, counts)
    plan = assignment.build_plan(cfg, cell, np.random.default_rng([sess.seed, 9]))
    db.add(Assignment(session_id=sess.id, cell=assignment.cell_key(cell),
                      conditions=list(cell[0]), task_order=list(cell[1]), plan=plan,
                      assigned_at=now))
    db.add(Event(session_id=sess.id, kind="assign", position=position,
                 data={"cell": assignment.cell_key(cell), "study_version": sess.study_version_id}))


def enter_block(db: Session, sess: StudySession, cfg: StudyConfig, index: int) -> None:
    """Go to block `index`'s first page, or to the final surveys after the last block."""
    plan = plan_of(db, sess)
    if index >= len(plan):
        sess.block_index = len(plan) - 1
        final_surveys(db, sess, cfg)
        return
    sess.block_index, sess.episode_index = index, 0
    block = plan[index]
    if block["practice"]:
        sess.page_kind = "practice_intro"
    elif block["condition_intro"]:
        sess.page_kind = "condition_intro"
    else:
        after_intro(db, sess, cfg)


def after_intro(db: Session, sess: StudySession, cfg: StudyConfig) -> None:
    """After a block's intro: ask for the preference, or reuse the block's source preference."""
    block = plan_of(db, sess)[sess.block_index]
    if block["preference_from"] is None:
        sess.page_kind = "preference"
    else:
        start_episode(db, sess, cfg, option=reused_option(db, sess, block))


def reused_option(db: Session, sess: StudySession, block: dict) -> str:
    """The preference a block takes over from an earlier one (Study B's second condition)."""
    return db.scalars(select(Episode.true_option).where(
        Episode.session_id == sess.id, Episode.block_index == block["preference_from"])
        .limit(1)).one()


def start_episode(db: Session, sess: StudySession, cfg: StudyConfig, option: str | None) -> None:
    """Create the current episode (and the block's initial belief when it is the first)."""
    block = plan_of(db, sess)[sess.block_index]
    dom = get_domain(block["domain"])
    state_id = block["initial_states"][sess.episode_index]
    state = dom.initial_state(int(state_id) if state_id.isdigit() else state_id)
    if block["practice"]:
        weights = beliefs.practice_weights(dom, cfg.practice.weights)
    else:
        weights = np.asarray(dom.preference_options[option], dtype=float)
    block_seed = beliefs.block_seed(sess.seed, sess.block_index)
    db.add(keep_episode(db, Episode(
        session_id=sess.id, block_index=sess.block_index, episode_index=sess.episode_index,
        condition=block["condition"], implication=block["implication"],
        practice=block["practice"], domain=dom.NAME, domain_version=str(dom.VERSION),
        domain_fingerprint=_fingerprint(block["domain"]), initial_state_id=state_id,
        initial_state=dom.state_to_dict(state), true_option=option,
        true_weights=[float(w) for w in weights], seed=block_seed,
        current_state=dom.state_to_dict(state),
    )))
    if sess.episode_index == 0:
        beliefs.store_initial(db, sess.id, sess.block_index, len(dom.feature_names), block_seed,
                              cfg.learning.weight_samples)
    sess.page_kind = "action"


def _fingerprint(name: str) -> dict[str, str]:
    """The domain's fingerprint, recorded with each episode (computed once per process)."""
    # looked up when called (tests replace it)
    from app.domains.fingerprint import fingerprint

    return fingerprint(get_plugin(name))


def end_round(db: Session, sess: StudySession, cfg: StudyConfig, ep: Episode) -> None:
    """A finished episode: its summary page ("Round j done", or "Task done" after the last)."""
    block = plan_of(db, sess)[sess.block_index]
    last = sess.episode_index + 1 >= len(block["initial_states"])
    if last and block["practice"] and cfg.practice.fit_beta:
        sess.fitted_beta = beliefs.fit_practice_beta(db, sess, cfg, ep)
        db.add(Event(session_id=sess.id, kind="beta_fit", position=sess.position,
                     data=dict(sess.fitted_beta)))
    sess.page_kind = "task_done" if last else "round_done"
    db.add(Event(session_id=sess.id, kind=sess.page_kind, position=sess.position + 1,
                 data={"episode_id": ep.id, "block_index": ep.block_index,
                       "episode_index": ep.episode_index, "steps": ep.steps_done,
                       "status": ep.status}))


def final_surveys(db: Session, sess: StudySession, cfg: StudyConfig) -> None:
    """After the last block: the comparison survey, the post-study survey, or completion."""
    if cfg.comparison:
        sess.page_kind = "comparison"
    elif cfg.post_study:
        sess.page_kind = "post_study"
    else:
        completion.complete(db, sess, cfg)
