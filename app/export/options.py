"""``options``: every option's text as the participant saw it (issue 21 item 8).

The preference options (A–F, or a task's own list) with the words the preference page showed,
per study version and task; the practice task's preference text; and the words of every action
key the exported steps offered (the action and feedback pages list actions by these words, the
long tables by their keys). Survey and quiz choices are in the ``questions`` table.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.domains import get_domain
from app.export.answers import versions
from app.export.columns import Col
from app.export.rows import batched
from app.study.pages.step import offered
from app.study.sessions import study_config
from app.study.task_panel import option_label
from app.study.wording import action_text

OPTIONS = [
    Col("kind", "preference (an option of the preference page) | practice_preference (the "
        "practice task's fixed preference) | action (an action as the action and feedback "
        "pages list it)", kind="str"),
    Col("study_version_id", "config version that offered it (empty for action rows: their "
        "words come from the domain, the same in every version)", kind="int"),
    Col("task", "task id (tasks.id, else its domain) the option was offered in (empty for "
        "action rows)", kind="str"),
    Col("domain", "task domain", kind="str"),
    Col("option", "the key the long tables use: episodes.true_option for preferences, "
        "action_key in actions_offered, choices, labels and derived_labels", kind="str"),
    Col("label", "what the page showed before the words (\"A\"), empty when the key is an "
        "identifier and only the words were shown", kind="str"),
    Col("position", "order on the page, from 1 (action rows: the keys' sorted order within the "
        "domain; the page lists the feasible ones in actions_offered.index order)", kind="int"),
    Col("text", "the words shown to the participant", kind="str"),
]


def options_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """The preference options per version and task, then the actions the steps offered."""
    for version in versions(db, ids):
        config = study_config(version)
        for task in config.tasks:
            dom = get_domain(task.domain)
            for i, key in enumerate(offered(task, dom)):
                yield {"kind": "preference", "study_version_id": version.id, "task": task.key,
                       "domain": task.domain, "option": key, "label": option_label(key) or None,
                       "position": i + 1, "text": dom.preference_descriptions[key]}
        practice = config.practice
        if practice is not None and practice.preference_text:
            yield {"kind": "practice_preference", "study_version_id": version.id,
                   "task": "practice", "domain": practice.domain, "option": None, "label": None,
                   "position": 1, "text": practice.preference_text}
    yield from _action_rows(db, ids)


def _action_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per (domain, action key) any exported step offered either agent."""
    seen: set[tuple[str, str]] = set()
    query = (select(m.Episode.domain, m.Step.robot_feasible, m.Step.human_feasible)
             .join(m.Episode, m.Episode.id == m.Step.episode_id)
             .where(m.Step.session_id.in_(ids)).order_by(m.Step.id))
    for domain, robot, human in batched(db, query):
        seen.update((domain, key) for key in (*robot, *human))
    position: dict[str, int] = {}
    for domain, key in sorted(seen):
        position[domain] = position.get(domain, 0) + 1
        yield {"kind": "action", "study_version_id": None, "task": None, "domain": domain,
               "option": key, "label": None, "position": position[domain],
               "text": action_text(domain, key)}
