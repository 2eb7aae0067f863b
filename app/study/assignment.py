"""Balanced assignment of condition order and task order (counterbalancing cells).

A cell counts the sessions that completed plus those active within the reservation window, so a
participant who abandons frees their cell once the reservation expires (dropouts do not unbalance).
Excluded sessions free their cell too (the study file's ``rebalance_excluded``, default on), and
bot sessions (label ``bot:…``) never hold one unless ``bots_occupy_cells`` (issue 21): the cells
balance the sample that is analysed.
Ties go to the first cell in the fixed cell order: assignment is deterministic and testable.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from itertools import permutations
from typing import Any

import numpy as np
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from app.db.admin_models import SessionExclusion
from app.db.models import Assignment, Participant, StudySession, StudyVersion
from app.study.config import StudyConfig

BOT_LABEL = "bot:"  # a session label starting so is a pilot bot's: excluded from analysis


def cells(config: StudyConfig) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """Every (condition order, task order) the design counterbalances."""
    names = [c.name for c in config.conditions]
    if config.design == "between":
        condition_orders = [(n,) for n in names]
    else:
        condition_orders = list(permutations(names))
    keys = tuple(t.key for t in config.tasks)  # a task's id, else its domain (issue 22)
    task_orders = list(permutations(keys)) if config.counterbalance_tasks else [keys]
    return [(c, t) for c in condition_orders for t in task_orders]


def cell_key(cell: tuple[tuple[str, ...], tuple[str, ...]]) -> str:
    """A stable text key of a cell, e.g. ``fixed|sandwich,block_sorting``."""
    return ",".join(cell[0]) + "|" + ",".join(cell[1])


def cell_counts(db: Session, study_id: str, reservation: timedelta, now: datetime,
                rebalance_excluded: bool = True, bots_occupy_cells: bool = False) -> dict:
    """Sessions per cell that completed, or are active and seen within the reservation window;
    without the excluded ones (`rebalance_excluded`) and the bots (unless `bots_occupy_cells`)."""
    live = or_(
        StudySession.status == "completed",
        (StudySession.status == "active") & (StudySession.last_activity >= now - reservation),
    )
    query = (
        select(Assignment.cell, func.count())
        .join(StudySession, StudySession.id == Assignment.session_id)
        .join(StudyVersion, StudyVersion.id == StudySession.study_version_id)
        .where(StudyVersion.study_id == study_id, live)
    )
    bot = Participant.label.startswith(BOT_LABEL, autoescape=True)
    if not bots_occupy_cells:
        query = query.join(Participant, Participant.id == StudySession.participant_id).where(
            or_(Participant.label.is_(None), ~bot))
    if rebalance_excluded:
        excluded = select(SessionExclusion.session_id).where(
            SessionExclusion.session_id == StudySession.id)
        if bots_occupy_cells:  # a bot's own exclusion (reason "bot") then keeps its cell
            excluded = excluded.where(SessionExclusion.reason != "bot")
        query = query.where(~excluded.exists())
    return {cell: count for cell, count in db.execute(query.group_by(Assignment.cell))}


def choose_cell(config: StudyConfig, counts: dict[str, int]) -> tuple:
    """The least-filled cell (first in cell order on ties)."""
    options = cells(config)
    return min(options, key=lambda c: (counts.get(cell_key(c), 0), options.index(c)))


def build_plan(config: StudyConfig, cell: tuple, rng: np.random.Generator) -> list[dict[str, Any]]:
    """The blocks a participant plays: [practice], then per condition per task its episodes.

    Initial states are drawn without replacement per task; in a within design the same states
    (recipes) are used under every condition, as the paper's Study B does.
    """
    condition_order, task_order = cell
    tasks = {t.key: t for t in config.tasks}
    states = {}
    for key in task_order:
        task = tasks[key]
        pool = list(task.initial_states)
        if task.shuffle_states:
            pool = [pool[i] for i in rng.permutation(len(pool))]
        states[key] = pool[: task.episodes]
    blocks: list[dict[str, Any]] = []
    if config.practice is not None:
        blocks.append(_block(len(blocks), "practice", "fixed", config.practice.domain,
                             [config.practice.initial_state], practice=True))
    seen: dict[str, int] = {}
    for ci, condition in enumerate(condition_order):
        implication = config.condition(condition).implication
        for ti, key in enumerate(task_order):
            block = _block(len(blocks), condition, implication, tasks[key].domain, states[key])
            block["task"] = key
            block["condition_intro"] = config.design == "within" and ti == 0
            block["condition_number"] = ci + 1
            block["preference_from"] = seen.get(key)  # the same task under the next condition
            seen.setdefault(key, block["index"])
            blocks.append(block)
    return blocks


def block_task(config: StudyConfig, block: dict[str, Any]) -> Any:
    """The TaskSpec a plan block plays (plans made before tasks had keys name the domain)."""
    key = block.get("task", block["domain"])
    return next((t for t in config.tasks if t.key == key), None)


def _block(index: int, condition: str, implication: str, domain: str, states: list[str],
           practice: bool = False) -> dict[str, Any]:
    return {
        "index": index, "condition": condition, "implication": implication, "domain": domain,
        "initial_states": states, "practice": practice, "condition_intro": False,
        "condition_number": 0, "preference_from": None,
    }
