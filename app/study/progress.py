"""Where a participant is in the session: the progress line and the bar's percent.

The page kind's `stage` (app.study.kinds) says where its page sits; the plan says how many tasks
and rounds there are.
"""

from __future__ import annotations

import math
from typing import Any

from app.study.kinds import PageKind
from app.study.registry import kind_of
from app.study.sessions import View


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
    return {"task": task_no, "tasks": len(tasks), "episode": sess.episode_index + 1,
            "episodes": len(block["initial_states"]), "step": step, "method": method,
            "max_steps": view.cfg.max_steps,
            "percent": session_percent(plan, kind.name, sess.block_index, sess.episode_index,
                                       step, view.cfg.max_steps)}


def session_percent(plan: list[dict[str, Any]], kind: str, block_index: int,
                    episode_index: int, steps_done: int, max_steps: int) -> int:
    """Progress over the whole session in whole percent; it never goes down as pages advance.

    Every round (episode) of every block is one equal share; inside a round the share fills by
    steps done over the step cap (the true length is unknown in advance), and the rest of it is
    added when the round ends. Pages before the first round are 0, the final surveys 100.
    """
    stage = kind_of(kind).stage
    total = sum(len(b["initial_states"]) for b in plan) or 1
    if stage == "before":
        return 0
    if stage == "after":
        return 100
    done = float(sum(len(b["initial_states"]) for b in plan[:block_index]) + episode_index)
    if stage == "round_over":
        done += 1
    elif stage == "step":
        done += min(steps_done / max(max_steps, 1), 0.99)
    return min(100, math.floor(100 * done / total))
