"""The task panel's words and the session's progress under their first module name.

The words live in app.study.task_panel, the progress rule in app.study.progress (it reads the
page kinds' registry, which the step pages' panel words must not import).
"""

from app.study.progress import session_percent
from app.study.task_panel import goal, option_label, round_summary, task_panel

__all__ = ["goal", "option_label", "round_summary", "session_percent", "task_panel"]
