"""Where a participant is in the session: the progress line and the bar's percent.

The page kind's `stage` (app.study.kinds) says where its page sits; the plan says how many tasks
and rounds there are; a round's share of the bar is its task's typical steps a round (simulated
participants of the study's own task, `typical_steps`), not the step cap (issue 23: the bar
counted steps against 60 and read 4 % after 18 steps, then jumped at the round's end). The
simulation runs at app startup (`warm`) for the versions new sessions start with, so no
participant's page waits for it (up to a second of CPU, issue 26).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from typing import Any

from sqlalchemy.orm import Session

from app.db.engine import read_only
from app.study.config import StudyConfig, TaskSpec
from app.study.kinds import PageKind
from app.study.registry import kind_of
from app.study.sessions import View, latest_config

ROLLOUTS = 2  # simulated participants a task's typical round length is the mean of
ROUND_FILL = 0.95  # a round fills the bar up to this share of its part until it ends
_TYPICAL: dict[tuple[int, str], tuple[StudyConfig, float]] = {}  # by config id and task key
_typical_lock = threading.Lock()  # guards the two dicts; each key is simulated under its own
_KEY_LOCKS: dict[tuple[int, str], threading.Lock] = {}


def progress(view: View, kind: PageKind) -> dict[str, int]:
    """Task, round and step numbers and the percent of the page `kind` that `view` shows."""
    if not kind.assigned:  # no plan yet: every cell has as many tasks
        cfg = view.cfg
        tasks = (1 if cfg.design == "between" else len(cfg.conditions)) * len(cfg.tasks)
        return {"task": 0, "tasks": tasks, "episode": 0, "episodes": 0, "step": 0,
                "max_steps": cfg.max_steps, "percent": 0}
    plan, sess = view.plan, view.sess
    tasks = [b for b in plan if not b["practice"]]
    block = plan[min(sess.block_index, len(plan) - 1)]
    task_no = sum(1 for b in plan[: block["index"] + 1] if not b["practice"])
    step = view.episode.steps_done if kind.stage == "step" else 0
    # within subjects the step pages name the method ("Method 1"), the comparison's answers
    method = (block.get("condition_number") or 0) if (
        view.cfg.design == "within" and not block["practice"]) else 0
    # one weighting on every page, so the bar never goes down (before/after pages need none)
    typical = [typical_steps(view.cfg, b) for b in plan] if kind.stage not in (
        "before", "after") else 1.0
    return {"task": task_no, "tasks": len(tasks), "episode": sess.episode_index + 1,
            "episodes": len(block["initial_states"]), "step": step, "method": method,
            "max_steps": view.cfg.max_steps,
            "percent": session_percent(plan, kind.name, sess.block_index, sess.episode_index,
                                       step, typical)}


def session_percent(plan: list[dict[str, Any]], kind: str, block_index: int,
                    episode_index: int, steps_done: int,
                    typical: Sequence[float] | float) -> int:
    """Progress over the whole session in whole percent; it never goes down as pages advance.

    Every round (episode) of a block is a share as large as the block's `typical` steps a round
    (one figure per block, or one for all): inside a round the share fills by steps done over
    that typical length, up to `ROUND_FILL` of it (a long round waits there), and the rest is
    added when the round ends. Pages before the first round are 0, the final surveys 100.
    """
    stage = kind_of(kind).stage
    if stage == "before":
        return 0
    if stage == "after":
        return 100
    per = list(typical) if isinstance(typical, Sequence) else [float(typical)] * len(plan)
    per = [max(float(t), 1.0) for t in per]
    total = sum(len(b["initial_states"]) * t for b, t in zip(plan, per, strict=True)) or 1.0
    done = sum(len(b["initial_states"]) * t for b, t in zip(plan[:block_index],
                                                             per[:block_index], strict=True))
    here = per[min(block_index, len(per) - 1)]
    done += episode_index * here
    if stage == "round_over":
        done += here
    elif stage == "step":
        done += min(steps_done, ROUND_FILL * here)
    return min(100, math.floor(100 * done / total))


def typical_steps(cfg: StudyConfig, block: dict[str, Any]) -> float:
    """The mean steps a round of `block`'s task takes: `ROLLOUTS` simulated participants play
    it with the study's learner and step cap (app.study.duration), once per config and task
    (one task's simulation never holds up a page of another's)."""
    key = (id(cfg), str(block.get("task", block["domain"])) + ("/practice" * block["practice"]))
    with _typical_lock:
        cached = _TYPICAL.get(key)
        if cached is not None and cached[0] is cfg:
            return cached[1]
        key_lock = _KEY_LOCKS.setdefault(key, threading.Lock())
    with key_lock:
        with _typical_lock:
            cached = _TYPICAL.get(key)
        if cached is None or cached[0] is not cfg:
            cached = (cfg, _simulated_round(cfg, block))
            with _typical_lock:
                _TYPICAL[key] = cached
    return cached[1]


def warm(db: Session, study_ids: Iterable[str]) -> None:
    """Simulate the typical round of every task of the studies' latest versions (the configs
    new sessions get) now, at app startup: no participant's page pays for it."""
    try:
        read_only(db)
        configs = [latest_config(db, study_id)[1] for study_id in study_ids]
        db.commit()
    except BaseException:
        db.rollback()
        raise
    for cfg in configs:
        for block in task_blocks(cfg):
            typical_steps(cfg, block)


def task_blocks(cfg: StudyConfig) -> list[dict[str, Any]]:
    """One plan block per task (and the practice): what `typical_steps` tells apart."""
    blocks: list[dict[str, Any]] = [{"task": t.key, "domain": t.domain, "practice": False}
                                    for t in cfg.tasks]
    if cfg.practice is not None:
        blocks.append({"domain": cfg.practice.domain, "practice": True})
    return blocks


def _simulated_round(cfg: StudyConfig, block: dict[str, Any]) -> float:
    from app.study.assignment import block_task
    from app.study.duration import simulate_counts

    if block["practice"] and cfg.practice is not None:
        task = TaskSpec(domain=cfg.practice.domain, title=cfg.practice.title, episodes=1,
                        initial_states=[cfg.practice.initial_state])
    else:
        task = block_task(cfg, block)
    if task is None:  # a plan naming a task the config no longer has: the cap's half
        return cfg.max_steps / 2
    implications = [c.implication for c in cfg.conditions]
    steps = [len(simulate_counts(cfg, task, implications[r % len(implications)], seed=r))
             / max(task.episodes, 1) for r in range(ROLLOUTS)]
    return max(1.0, min(float(cfg.max_steps), sum(steps) / len(steps)))
